# apc_rl configuration: FrankaKitchen 59-D state -> 9 joint velocities, 280-step episodes
# Values from the APC paper's appendix (Tab. 1 SAC, Tab. 2 flow prior) unless noted.
# Every key is listed; unknown keys are an error. See README.md for what each one means.

task:
  name: franka_kitchen
  obs_dim: 59            # observation vector width (see DESIGN: features per task)
  action_dim: 9
  action_bound: 1.0      # actions in [-1, 1]
  max_episode_steps: 280

seed: 0
backend: flex            # flex (pure Rust, default) | tch | cuda | wgpu (cargo features)

sac:
  gamma: 0.995
  tau: 0.01
  alpha: 0.1
  autotune_alpha: false
  target_entropy: null   # null = -action_dim (used only with autotune_alpha)
  batch_size: 256
  policy_lr: 0.0003
  q_lr: 0.001
  actor_hidden: [512, 256]
  critic_hidden: [512, 256]
  activation: tanh
  log_std_min: -5.0
  log_std_max: 2.0

flow:
  couplings: 10
  hidden: [256]
  activation: relu
  base_variance: 0.2
  scale_clamp: 5.0       # soft clamp of the couplings' log-scales (keeps exp finite)
  lr: 0.0001
  batch_size: 64
  epochs: 100
  grad_clip: 1.0
  lambda_ic: 0.001
  lambda_fs: 0.001
  noise_std: 0.01
  holdout_fraction: 0.1
  patience: null         # epochs without better held-out NLL before stopping; null = never

apc:
  method: apc            # apc | sac | parrot | il | qfilter
  eta: 1.0               # arbitrator temperature
  reward_sharing: true
  selector: arbitrator   # arbitrator | learned
  learning_starts: 1000
  buffer_size: 1000000
  latent_bound: 1.0      # prior actors' latents in [-1, 1] (about 2.2 sigma of the base)
  imitation_weight: 1.0  # IL / QFilter only
  learned_selector:      # selector: learned only
    hidden: [256, 256]
    lr: 0.0003
    alpha: 0.1
    gamma: 0.99
    tau: 0.01
  priors: []             # e.g. [{name: top_left, path: priors/pointmaze_top_left}]
