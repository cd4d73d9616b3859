# The APC authors' own training settings (frietz58/apc-rl, configs/kitchen.yaml, runner_kitchen.sh), which made
# the paper's plots. Where a value differs from the paper's appendix tables (or from apc_rl's
# shipped config/franka_kitchen.yaml), the comment gives both. Sizes: [512, 256] SAC, the authors' flow.
# Run with 10 simulators (`--instances 10`): one update round per vector step of 10 transitions.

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
  conditioner: joint     # authors' code: one net -> (s, t), s = w tanh(raw); the paper's text: separate v / q nets
  hidden: [256, 256]     # authors' code: two hidden layers; the paper's Tab. 2: one of 256
  activation: relu
  base_variance: 0.2
  scale_clamp: 5.0       # soft clamp of the couplings' log-scales (keeps exp finite)
  lr: 0.0001
  batch_size: 64
  epochs: 100
  min_steps: 0           # authors: exactly `epochs` passes
  weight_decay: 0.0
  grad_clip: 1.0
  lambda_ic: 0.001
  lambda_fs: 0.001
  noise_std: 0.01
  holdout_fraction: 0.0  # authors: fit on every pair, keep the last epoch (apc_rl's default: 10 % held out, best kept)
  patience: null         # epochs without better held-out NLL before stopping; null = never

apc:
  method: apc            # apc | sac | parrot | il | qfilter
  eta: 1.0               # arbitrator temperature
  reward_sharing: true
  selector: arbitrator   # arbitrator | learned
  learning_starts: 100000 # authors: 10,000 vector steps x 10 environments (shipped: 1000)
  update_every: 10       # authors: one update round per vector step of 10 environments (shipped: 1)
  buffer_size: 1000000
  latent_bound: 1.0      # prior actors' latents in [-1, 1] (about 2.2 sigma of the base)
  clip_shared_latents: false # reward sharing stores T~(a; s) unclipped (the authors' way); counted either way
  imitation_weight: 2.0  # authors' runner_kitchen.sh: --il_coef 2.0 (shipped: 1.0)
  parallel_updates: true # update the actors on one OS thread each (same results, faster on several cores)
  learned_selector:      # selector: learned only
    hidden: [256, 256]
    lr: null             # null: the task's sac.policy_lr
    alpha: null          # null: sac.alpha
    gamma: null          # null: sac.gamma
    tau: null            # null: sac.tau
  priors: []             # e.g. [{name: top_left, path: priors/pointmaze_top_left}]

node:                    # apc run: the ROS 2 node
  name: apc
  mode: lockstep         # lockstep (simulation) | free_running (hardware: fixed-rate timer)
  rate_hz: 20.0          # free_running control rate
  environments: [/env0, /env1, /env2, /env3, /env4, /env5, /env6, /env7, /env8, /env9]  # --instances 10
  watchdog_timeout_ms: 1000 # zero command when the newest observation is older than this (10 MuJoCo simulators on 2 cores take over 100 ms a step at times)
  updates_per_step: 1    # lockstep: update rounds (one update per actor each) per env step
  free_running_updates: when_idle # free_running: update rounds when_idle (as many as the CPU allows) | per_step (updates_per_step per stored step)
  update_timing: before_act  # lockstep: before_act (paper's order) | after_act (command first, updates while the simulator steps)
  after_act_delay_us: 3000  # after_act: the updates start this long after the command, once it is on its way
  update_priority: auto  # auto (before_act: normal; after_act, free_running: background) | background (SCHED_IDLE: commands, DDS, simulator first) | normal
  snapshot_every: 20     # free_running: refresh the acting policy every N update rounds
  keep_warm_us: 2000     # lock-step: read the acting weights through the caches this often while waiting (0: off)
  status_period_s: 1.0   # TrainingStatus period
  warn_period_s: 5.0     # at most one warning per kind of rejected input per period
  use_sim_time: false    # stamp what the node publishes in ROS time from /clock (ROS 2's use_sim_time; the bridge publishes /clock in lock-step)
  features:
    kind: franka_kitchen # 59-D from topics.joint_states, topics.object_states, topics.kettle_odom
    object_joints: []    # [] = FrankaKitchen's 14 object joints
  command:
    type: joint_state    # joint_state (lock-step, stamped) | float64_multi_array (free-running)
    topic: {name: joint_command}
    layout: null
    urdf: robots/franka_kitchen.urdf  # joint order and velocity limits (relative to the working directory)
    scale: 2.0           # joint velocity per unit action (FrankaKitchen: its action is velocity / 2)
    joints: []           # the command's joint order, as the controller's joints: list gives it; [] = the URDF's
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
