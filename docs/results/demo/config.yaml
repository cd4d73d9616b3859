task:
  name: pointmaze
  obs_dim: 4
  action_dim: 2
  action_bound: 1.0
  max_episode_steps: 200
seed: 0
backend: flex
sac:
  gamma: 0.99
  tau: 0.01
  alpha: 0.1
  autotune_alpha: false
  target_entropy: null
  batch_size: 256
  policy_lr: 0.0003
  q_lr: 0.001
  actor_hidden:
  - 256
  - 256
  critic_hidden:
  - 256
  - 256
  activation: tanh
  log_std_min: -5.0
  log_std_max: 2.0
  engine: auto
  precision: f32
  act_precision: f32
flow:
  couplings: 10
  conditioner: separate
  hidden:
  - 256
  activation: relu
  base_variance: 0.2
  scale_clamp: 5.0
  lr: 0.0001
  batch_size: 64
  epochs: 100
  min_steps: 20000
  weight_decay: 0.0
  grad_clip: 1.0
  lambda_ic: 0.001
  lambda_fs: 0.001
  noise_std: 0.01
  holdout_fraction: 0.1
  patience: null
apc:
  method: apc
  eta: 1.0
  reward_sharing: true
  selector: arbitrator
  compose: select
  critic: per_actor
  learning_starts: 1000
  update_every: 1
  buffer_size: 1000000
  latent_bound: 1.0
  clip_shared_latents: false
  imitation_weight: 1.0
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
  - name: pointmaze_top_left
    path: priors/pointmaze_top_left
  - name: pointmaze_bottom_right
    path: priors/pointmaze_bottom_right
node:
  name: apc
  namespace: ''
  remap: {}
  mode: lockstep
  rate_hz: 20.0
  environments:
  - ''
  watchdog_timeout_ms: 100
  updates_per_step: 1
  update_timing: before_act
  after_act_delay_us: 3000
  update_priority: auto
  snapshot_every: 20
  cpu_dma_latency_us: null
  keep_warm_us: 2000
  status_period_s: 1.0
  warn_period_s: 5.0
  features:
    kind: pointmaze
  command:
    type: twist_stamped
    topic:
      name: cmd_vel
      qos:
        reliability: reliable
        durability: volatile
        depth: 10
    layout: holonomic
    urdf: null
    scale: 1.0
    joints: []
    limits:
      linear: null
      angular: null
      linear_accel: null
      angular_accel: null
    limit_joints: null
    joint_limits: null
    frame_id: base_link
  topics:
    odom:
      name: odom
      qos:
        reliability: reliable
        durability: volatile
        depth: 10
    joint_states:
      name: joint_states
      qos:
        reliability: reliable
        durability: volatile
        depth: 10
    object_states:
      name: object_states
      qos:
        reliability: reliable
        durability: volatile
        depth: 10
    kettle_odom:
      name: kettle/odom
      qos:
        reliability: reliable
        durability: volatile
        depth: 10
    track:
      name: track
      qos:
        reliability: reliable
        durability: transient_local
        depth: 1
    step:
      name: apc/step
      qos:
        reliability: reliable
        durability: volatile
        depth: 10
    selection:
      name: apc/selection
      qos:
        reliability: reliable
        durability: volatile
        depth: 10
    status:
      name: apc/status
      qos:
        reliability: reliable
        durability: volatile
        depth: 10
  checkpoint:
    dir: null
    every_steps: 10000
    replay: true
  enable:
    required: false
    topic:
      name: ~/enable
      qos:
        reliability: reliable
        durability: transient_local
        depth: 1
  acting:
    mode: explore
    learn: true
    warmup: auto
  use_sim_time: false
  lifecycle: false
  learner: local
  remote:
    robot_id: ''
    learner_id: apc_learner
    buffer: 100000
    resend_after_ms: 1000
    link_timeout_ms: 1000
    max_snapshot_age_s: 0.0
    on_learner_lost: auto
    status_period_ms: 100
    snapshot_period_ms: 500
    chunk_kib: 256
    encoding: f32
    topics:
      transitions:
        name: /apc/transitions
        qos:
          reliability: best_effort
          durability: volatile
          depth: 5000
      snapshot:
        name: /apc/snapshot
        qos:
          reliability: reliable
          durability: volatile
          depth: 64
      learner:
        name: /apc/learner
        qos:
          reliability: reliable
          durability: volatile
          depth: 1
