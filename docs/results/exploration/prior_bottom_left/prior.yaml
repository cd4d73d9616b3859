format: 1
obs_dim: 4
act_dim: 2
flow:
  couplings: 10
  conditioner: joint
  hidden:
  - 256
  - 256
  activation: relu
  base_variance: 0.2
  scale_clamp: 5.0
  lr: 0.0001
  batch_size: 64
  epochs: 100
  min_steps: 0
  weight_decay: 0.0
  grad_clip: 1.0
  lambda_ic: 0.001
  lambda_fs: 0.001
  noise_std: 0.01
  holdout_fraction: 0.0
  patience: null
sources:
- bags/pointmaze_bottom_left
data_hash: crc32:4760d6ef
pairs: 17298
heldout_nll: null
epochs: 100
steps: 27100
converged: false
