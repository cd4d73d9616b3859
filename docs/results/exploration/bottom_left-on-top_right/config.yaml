task:
  name: pointmaze
  obs_dim: 4
  action_dim: 2
  action_bound: 1.0
  max_episode_steps: 400
seed: 0
backend: flex
sac:
  gamma: 0.995
  tau: 0.005
  alpha: 0.1
  autotune_alpha: false
  target_entropy: null
  batch_size: 256
  policy_lr: 0.0003
  q_lr: 0.001
  actor_hidden:
  - 512
  - 256
  critic_hidden:
  - 512
  - 256
  activation: tanh
  log_std_min: -5.0
  log_std_max: 2.0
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
apc:
  method: apc
  eta: 1.0
  reward_sharing: true
  selector: arbitrator
  learning_starts: 50000
  update_every: 5
  buffer_size: 1000000
  latent_bound: 1.0
  clip_shared_latents: false
  imitation_weight: 0.5
  parallel_updates: true
  learned_selector:
    hidden:
    - 256
    - 256
    lr: null
    alpha: null
    gamma: null
    tau: null
  priors:
  - name: bottom_left
    path: runs/paper/priors/pointmaze_bottom_left
node:
  name: apc
  mode: lockstep
  rate_hz: 20.0
  environments:
  - /env0
  - /env1
  - /env2
  - /env3
  - /env4
  watchdog_timeout_ms: 100
  updates_per_step: 1
  update_timing: before_act
  after_act_delay_us: 3000
  update_priority: auto
  snapshot_every: 20
  keep_warm_us: 2000
  status_period_s: 1.0
  warn_period_s: 5.0
  use_sim_time: false
  features:
    kind: pointmaze
  command:
    type: twist_stamped
    topic:
      name: cmd_vel
    layout: holonomic
    urdf: null
    scale: 1.0
    frame_id: base_link
    limits:
      linear: null
      angular: null
      linear_accel: null
      angular_accel: null
  topics:
    odom:
      name: odom
    joint_states:
      name: joint_states
    object_states:
      name: object_states
    kettle_odom:
      name: kettle/odom
    track:
      name: track
      qos:
        reliability: reliable
        durability: transient_local
        depth: 1
    step:
      name: apc/step
    selection:
      name: apc/selection
    status:
      name: apc/status
  enable:
    required: false
    topic:
      name: ~/enable
      qos:
        reliability: reliable
        durability: transient_local
        depth: 1
  checkpoint:
    dir: null
    every_steps: 10000
    replay: true
  acting:
    warmup: priors
    learn: false
