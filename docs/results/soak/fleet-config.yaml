# apc_rl configuration: PointMaze (x, y, vx, vy) -> 2-D force; the paper truncates at 200 steps
# Values from the APC paper's appendix (Tab. 1 SAC, Tab. 2 flow prior) unless noted.
# Every key is listed; unknown keys are an error. See README.md for what each one means.

task:
  name: pointmaze
  obs_dim: 4            # observation vector width (see DESIGN: features per task)
  action_dim: 2
  action_bound: 1.0      # actions in [-1, 1]
  max_episode_steps: 200

seed: 0
backend: flex            # flex (pure Rust, default) | tch | cuda | wgpu (cargo features)

sac:
  gamma: 0.99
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
  conditioner: separate   # separate v / q nets (the paper's text) | joint (the authors' code; config/paper/)
  hidden: [256]
  activation: relu
  base_variance: 0.2
  scale_clamp: 5.0       # soft clamp of the couplings' log-scales (keeps exp finite)
  lr: 0.0001
  batch_size: 64
  epochs: 100
  min_steps: 20000       # at least this many optimiser steps (small bags get more epochs)
  weight_decay: 0.0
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
  update_every: 1        # one update round every N stored transitions (N environments: N)
  buffer_size: 50000
  latent_bound: 1.0      # prior actors' latents in [-1, 1] (about 2.2 sigma of the base)
  clip_shared_latents: false # reward sharing stores T~(a; s) unclipped (the authors' way); counted either way
  imitation_weight: 1.0  # IL / QFilter only
  parallel_updates: true # update the actors on one OS thread each (same results, faster on several cores)
  learned_selector:      # selector: learned only
    hidden: [256, 256]
    lr: null             # null: the task's sac.policy_lr
    alpha: null          # null: sac.alpha
    gamma: null          # null: sac.gamma
    tau: null            # null: sac.tau
  priors: [{name: top_left, path: priors/pointmaze_top_left}]

node:                    # apc run: the ROS 2 node
  name: apc
  mode: free_running         # lockstep (simulation) | free_running (hardware: fixed-rate timer)
  rate_hz: 50          # free_running control rate
  environments: [""]     # one namespace per environment instance, e.g. [env0, env1] (under node.namespace) or [/env0, /env1]
  watchdog_timeout_ms: 100 # zero command when the newest observation is older than this
  updates_per_step: 1    # lockstep: update rounds (one update per actor each) per env step
  free_running_updates: when_idle # free_running: update rounds when_idle (as many as the CPU allows) | per_step (updates_per_step per stored step)
  update_timing: before_act  # lockstep: before_act (paper's order) | after_act (command first, updates while the simulator steps)
  after_act_delay_us: 3000  # after_act: the updates start this long after the command, once it is on its way
  update_priority: normal  # auto (before_act: normal; after_act, free_running: background) | background (SCHED_IDLE: commands, DDS, simulator first) | normal
  snapshot_every: 20     # free_running: refresh the acting policy every N update rounds
  keep_warm_us: 2000     # lock-step: read the acting weights through the caches this often while waiting (0: off)
  status_period_s: 1.0   # TrainingStatus period
  warn_period_s: 5.0     # at most one warning per kind of rejected input per period
  use_sim_time: false    # stamp what the node publishes in ROS time from /clock (ROS 2's use_sim_time; the bridge publishes /clock in lock-step)
  features:
    kind: pointmaze      # (x, y, vx, vy) from topics.odom
  command:
    type: twist  # twist_stamped | joint_state (lock-step); twist | twist_stamped | float64_multi_array (free-running)
    topic: {name: cmd_vel}
    layout: holonomic    # holonomic: action = (linear.x, linear.y) | steer_throttle: (angular.z, linear.x)
    urdf: null           # joint commands only: robot description (joint order, velocity limits)
    scale: 1.0           # joint commands only: velocity = scale * action
    frame_id: base_link  # header.frame_id of TwistStamped commands (REP 105)
    limits: {linear: null, angular: null, linear_accel: null, angular_accel: null}  # planar: m/s, rad/s, m/s^2, rad/s^2 per control period 1/rate_hz; null = none
  topics:                # names (relative ones resolve under each environment namespace) and QoS
    odom: {name: odom}
    joint_states: {name: joint_states}
    object_states: {name: object_states}
    kettle_odom: {name: kettle/odom}
    track: {name: track, qos: {reliability: reliable, durability: transient_local, depth: 1}}
    step: {name: apc/step}
    selection: {name: apc/selection}
    status: {name: apc/status}
  enable:                # the software stop (not a hardware e-stop): std_msgs/Bool, latched
    required: false      # true on hardware: zero commands until it says true, and when its publisher is lost
    topic: {name: "~/enable", qos: {reliability: reliable, durability: transient_local, depth: 1}}
  checkpoint:
    dir: null            # directory for agent.ckpt; null = none
    every_steps: 10000   # and on shutdown (0 = only on shutdown)
    replay: true         # save the replay memory beside it (agent.replay): a resumed run continues exactly
