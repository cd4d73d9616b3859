//! Every key of the run file, declared once: its range, whether it may be set while the node
//! runs (and what a change does), and what it means. The field, its type and its default live
//! in the section's struct (serde reads the file into it); everything else about a key is here,
//! in [`KEYS`], and is read from here:
//!
//! - `apc check` / [`Config::validate`](super::Config::validate) range-check every value by its
//!   declared [`Range`] ([`check_ranges`]); checks that join keys (a command type against the
//!   control mode, names against ROS 2's rules) stay with their section;
//! - the node's settable ROS parameters are the keys declared [`Key::settable`] ([`settable`]);
//! - docs/CONFIG.md's key tables are [`markdown`] of the defaults and the shipped configs
//!   (`apc check --keys` prints them; a test compares);
//! - tests hold every leaf of every shipped config and every ROS parameter the node declares to
//!   one declaration each, and each declaration to a key that exists.
//!
//! The model is generate_parameter_library's `parameters.yaml` (diff_drive_controller's):
//! one entry per parameter with its validation, description and read-only flag.

use serde_json::Value;
use serde_yaml::Value as Yaml;

/// The values a key may take, beyond its type (serde checks the type and an enum's choices).
/// A null value (an unset option) passes every range; a list is checked element by element.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Range {
    /// Any value of the type.
    Any,
    /// At least this (integers).
    AtLeast(f64),
    /// A finite number above 0.
    Positive,
    /// A finite number of at least 0.
    NonNegative,
    /// `[lo, hi]`.
    Closed(f64, f64),
    /// `[lo, hi)`.
    ClosedOpen(f64, f64),
    /// `(lo, hi]`.
    OpenClosed(f64, f64),
    /// 0 (off), or `[lo, hi]`.
    OffOr(f64, f64),
}

impl Range {
    /// Whether `x` lies in the range.
    pub fn contains(self, x: f64) -> bool {
        x.is_finite()
            && match self {
                Self::Any => true,
                Self::AtLeast(lo) => x >= lo,
                Self::Positive => x > 0.0,
                Self::NonNegative => x >= 0.0,
                Self::Closed(lo, hi) => lo <= x && x <= hi,
                Self::ClosedOpen(lo, hi) => lo <= x && x < hi,
                Self::OpenClosed(lo, hi) => lo < x && x <= hi,
                Self::OffOr(lo, hi) => x == 0.0 || (lo <= x && x <= hi),
            }
    }

    /// What a value must be, as an error says it (`be at least 1`).
    pub fn phrase(self) -> String {
        match self {
            Self::Any => "be of its type".into(),
            Self::AtLeast(lo) => format!("be at least {lo}"),
            Self::Positive => "be a finite number > 0".into(),
            Self::NonNegative => "be a finite number >= 0".into(),
            Self::OffOr(lo, hi) => format!("be 0 (off) or in [{lo}, {hi}]"),
            other => format!("be in {}", other.text()),
        }
    }

    /// The range as the docs' table writes it (`""` for [`Range::Any`]).
    pub fn text(self) -> String {
        match self {
            Self::Any => String::new(),
            Self::AtLeast(lo) => format!(">= {lo}"),
            Self::Positive => "> 0".into(),
            Self::NonNegative => ">= 0".into(),
            Self::Closed(lo, hi) => format!("[{lo}, {hi}]"),
            Self::ClosedOpen(lo, hi) => format!("[{lo}, {hi})"),
            Self::OpenClosed(lo, hi) => format!("({lo}, {hi}]"),
            Self::OffOr(lo, hi) => format!("0 or [{lo}, {hi}]"),
        }
    }
}

/// One key of the run file.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// The dotted key (`node.watchdog_timeout_ms`), or a family of them written
    /// `prefix.{a, b}`; a key also covers every key below it (`node.command.topic` covers
    /// `node.command.topic.qos.depth`).
    pub key: &'static str,
    /// Its values.
    pub range: Range,
    /// Settable while the node runs: what a change does. `None`: read-only (a change needs a
    /// restart).
    pub settable: Option<&'static str>,
    /// Its value in the docs' table where the shipped configs' values do not say it well (a
    /// family of topics); `None`: the shipped configs' values.
    pub shown: Option<&'static str>,
    /// What it means (Markdown).
    pub meaning: &'static str,
}

const fn key(key: &'static str, range: Range, meaning: &'static str) -> Key {
    Key {
        key,
        range,
        settable: None,
        shown: None,
        meaning,
    }
}

impl Key {
    const fn settable(self, effect: &'static str) -> Self {
        Self {
            settable: Some(effect),
            ..self
        }
    }

    const fn shown(self, shown: &'static str) -> Self {
        Self {
            shown: Some(shown),
            ..self
        }
    }

    /// The keys this declaration names: itself, or each member of its family.
    pub fn names(&self) -> Vec<String> {
        match self.key.split_once(".{") {
            Some((head, group)) => group
                .trim_end_matches('}')
                .split(',')
                .map(|m| format!("{head}.{}", m.trim()))
                .collect(),
            None => vec![self.key.to_string()],
        }
    }

    /// Whether the leaf `leaf` (a dotted key) is this declaration's (read without building
    /// [`Key::names`]: every leaf of a config is looked up on each check).
    pub fn covers(&self, leaf: &str) -> bool {
        // `rest` is a name's end, or what follows it: a name itself, or a key below it
        let named = |rest: Option<&str>| rest.is_some_and(|r| r.is_empty() || r.starts_with('.'));
        match self.key.split_once(".{") {
            Some((head, group)) => leaf
                .strip_prefix(head)
                .and_then(|r| r.strip_prefix('.'))
                .is_some_and(|r| {
                    group
                        .trim_end_matches('}')
                        .split(',')
                        .any(|m| named(r.strip_prefix(m.trim())))
                }),
            None => named(leaf.strip_prefix(self.key)),
        }
    }

    /// The section a key belongs to in the docs (`task`, `sac`, ..., `node`).
    fn section(&self) -> &'static str {
        self.key.split('.').next().unwrap_or(self.key)
    }
}

use Range::{Any, AtLeast, Closed, ClosedOpen, NonNegative, OffOr, OpenClosed, Positive};

const MS: Range = Closed(1.0, 3_600_000.0);

/// Every key, in the docs' order.
pub const KEYS: &[Key] = &[
    key("task.name", Any, "task name (run folders, logs); not empty"),
    key("task.obs_dim", AtLeast(1.0), "observation width"),
    key("task.action_dim", AtLeast(1.0), "action width"),
    key(
        "task.action_bound",
        Positive,
        "actions lie in `[-bound, bound]`; executed actions are clamped to it",
    ),
    key("task.max_episode_steps", AtLeast(1.0), "truncation limit"),
    key("seed", Any, "seed of every random stream"),
    key(
        "backend",
        Any,
        "`flex` (pure Rust), `tch`, `cuda`, `wgpu` (need the cargo feature of that name)",
    ),
    key("sac.gamma", ClosedOpen(0.0, 1.0), "discount"),
    key(
        "sac.tau",
        OpenClosed(0.0, 1.0),
        "Polyak coefficient of the target critics",
    ),
    key(
        "sac.alpha",
        Positive,
        "entropy coefficient (initial value if tuned)",
    ),
    key(
        "sac.autotune_alpha",
        Any,
        "learn alpha towards `sac.target_entropy`",
    ),
    key("sac.target_entropy", Any, "null = `-action_dim`"),
    key("sac.batch_size", AtLeast(1.0), "minibatch of every update"),
    key("sac.policy_lr", Positive, "the actors' Adam learning rate"),
    key(
        "sac.q_lr",
        Positive,
        "the critics' Adam learning rate (alpha's too)",
    ),
    key("sac.actor_hidden", AtLeast(1.0), "the actors' hidden widths"),
    key("sac.critic_hidden", AtLeast(1.0), "the critics' hidden widths"),
    key("sac.activation", Any, "`tanh` or `relu`"),
    key(
        "sac.log_std_min",
        Any,
        "lower bound of the actor's log standard deviation (below `sac.log_std_max`)",
    ),
    key(
        "sac.log_std_max",
        Any,
        "upper bound of the actor's log standard deviation",
    ),
    key(
        "sac.engine",
        Any,
        "how an update computes its gradients. `auto`: on the flex backend, the hand-written \
         forward and backward passes (`nn::dense`, `sac::fused`; the same gradients as autodiff, \
         tested) and Adam and Polyak steps in place over the learner's own weights (`nn::train`; \
         burn's Adam, tested), faster than autodiff at the paper's sizes (docs/PERFORMANCE.md); \
         with an imitation term (IL, QFilter) the actor's step, and on other backends every step, \
         through burn's autodiff; `autodiff`: burn's autodiff always. A checkpoint resumes under \
         either",
    ),
    key(
        "sac.precision",
        Any,
        "the element type of the hand-written update's matrix products (`sac.engine: auto` on \
         flex; autodiff, acting and the flows stay f32). `bf16`: products of at least 16 a side \
         on Intel AMX tiles (Sapphire Rapids and later), operands rounded to bf16 (8-bit \
         mantissa), sums in f32; weights, gradients, Adam and checkpoints stay f32. Without AMX \
         (CPU or kernel) the run logs a warning and stays f32. Its speed and its effect on \
         learning: docs/PERFORMANCE.md. A checkpoint resumes under either",
    ),
    key(
        "sac.act_precision",
        Any,
        "the element type of the acting copy's weights: each actor's policy and twin critics as \
         acting reads them for one observation (the arbitrator's Q estimates included; the \
         priors' flows stay f32). `bf16`: each weight rounded to bf16 once when the copy is made \
         (after each update round), widened to f32 as it is read, sums in f32; any CPU; half the \
         bytes an act reads. Actions and Q estimates move by the weights' rounding (under 1 % \
         relative, tested); training, its products and checkpoints are not touched \
         (docs/PERFORMANCE.md); a checkpoint resumes under either",
    ),
    key(
        "flow.couplings",
        AtLeast(1.0),
        "affine coupling layers (a flip follows each)",
    ),
    key(
        "flow.conditioner",
        Any,
        "`separate`: scale and shift nets (the paper's text; last layers zero, an untrained flow \
         is the identity); `joint`: one net giving (s, t), `s = w tanh(raw)` with a learnable \
         per-dimension `w` (the authors' code; config/paper/)",
    ),
    key(
        "flow.hidden",
        AtLeast(1.0),
        "hidden widths of each coupling's conditioner net(s)",
    ),
    key("flow.activation", Any, "their activation"),
    key(
        "flow.base_variance",
        Positive,
        "variance of the base `N(0, base_variance I)`",
    ),
    key(
        "flow.scale_clamp",
        Positive,
        "log-scales soft-clamped to `[-scale_clamp, scale_clamp]` so `exp` stays finite",
    ),
    key("flow.lr", Positive, "Adam learning rate"),
    key("flow.batch_size", AtLeast(1.0), "minibatch"),
    key(
        "flow.epochs",
        AtLeast(1.0),
        "passes over the training split (at least)",
    ),
    key(
        "flow.min_steps",
        Any,
        "at least this many optimiser steps: a small bag gets more epochs (0 = exactly `epochs`)",
    ),
    key(
        "flow.weight_decay",
        NonNegative,
        "Adam's L2 weight decay (the authors' CarRacing prior: 1e-6)",
    ),
    key(
        "flow.grad_clip",
        Positive,
        "global gradient-norm clip (as PyTorch's `clip_grad_norm_`)",
    ),
    key("flow.lambda_ic", NonNegative, "inverse-consistency penalty"),
    key("flow.lambda_fs", NonNegative, "forward-smoothness penalty"),
    key(
        "flow.noise_std",
        Positive,
        "std of the penalties' perturbations",
    ),
    key(
        "flow.holdout_fraction",
        ClosedOpen(0.0, 1.0),
        "share of demonstrations held out for the reported NLL (and the best epoch kept); 0 = fit \
         on all, keep the last (the authors')",
    ),
    key(
        "flow.patience",
        Any,
        "stop after this many epochs without a better held-out NLL; null: never",
    ),
    key(
        "apc.method",
        Any,
        "`apc`, or a baseline: `sac` (actor 0 alone), `parrot` (one prior alone), `il`, `qfilter`",
    ),
    key(
        "apc.eta",
        Positive,
        "arbitrator temperature: `p = softmax(Q / eta)`",
    )
    .settable("the arbitrator's temperature, from the next decision on"),
    key(
        "apc.reward_sharing",
        Any,
        "store every step for every actor via `T~_i(a; s)`",
    ),
    key(
        "apc.selector",
        Any,
        "`arbitrator`, or `learned` (a discrete SAC over the actor index; ablation)",
    ),
    key(
        "apc.compose",
        Any,
        "`select`: one actor acts each step, drawn from the selection probabilities (the paper's \
         APC); `blend`: every actor acts and the executed action is `sum_l p_l T_l(z_l; s)`, \
         weighted by the same probabilities (the paper's future work, a mixture over actors); \
         reward sharing then maps the blend back through every flow's inverse, and the logs name \
         the actor with the most weight (docs/RESULTS.md, \"A blend of the actors\")",
    ),
    key(
        "apc.critic",
        Any,
        "`per_actor`: every actor has its own twin critics over its latent space and every update \
         round steps every actor (the paper's APC); `shared`: one central critic, the prior-free \
         actor's twin critics over actions, scores every actor (`min Q(s, T_l(z_l; s))`) and \
         learns once per round from the shared replay, and only the actor of the latest decision \
         steps its policy, through its frozen flow (the paper's future work): a round costs one \
         critic and one policy step whatever the number of priors. Not with `method: parrot` (no \
         prior-free actor). Its cost and learning: docs/RESULTS.md, \"A shared critic\"",
    ),
    key(
        "apc.learning_starts",
        Any,
        "warm-up transitions before the first update (acting as `node.acting.warmup` says); with \
         N environments a vector step is N transitions",
    ),
    key(
        "apc.update_every",
        AtLeast(1.0),
        "one update round (every actor once) every N stored transitions; N = the number of \
         environments is the authors' one round per vector step",
    ),
    key("apc.buffer_size", AtLeast(1.0), "shared replay capacity"),
    key(
        "apc.latent_bound",
        Positive,
        "prior actors' latents lie in `[-latent_bound, latent_bound]`",
    ),
    key(
        "apc.clip_shared_latents",
        Any,
        "`false`: reward sharing stores `T~(a; s)` as it comes (the authors' way: clipped, the \
         latent would stand for another action); `true` clips to the bound. Either way the share \
         outside the bound is counted per actor: TrainingStatus `latents_out_of_bound`, \
         episodes.csv, values.png",
    ),
    key(
        "apc.imitation_weight",
        NonNegative,
        "weight of the IL / QFilter term",
    ),
    key(
        "apc.parallel_updates",
        Any,
        "spread the n + 1 actors' updates over the cores (a worker per core, the calling thread \
         one of them, each update split into its critics' and actor's halves); the result is \
         identical to updating them one after another (tested), only faster (docs/PERFORMANCE.md)",
    ),
    key(
        "apc.learned_selector.hidden",
        AtLeast(1.0),
        "the learned selector's hidden widths",
    ),
    key(
        "apc.learned_selector.lr",
        Positive,
        "its learning rate; null: `sac.policy_lr`",
    ),
    key(
        "apc.learned_selector.alpha",
        Positive,
        "its entropy coefficient; null: `sac.alpha`",
    ),
    key(
        "apc.learned_selector.gamma",
        ClosedOpen(0.0, 1.0),
        "its discount; null: `sac.gamma`",
    ),
    key(
        "apc.learned_selector.tau",
        OpenClosed(0.0, 1.0),
        "its Polyak coefficient; null: `sac.tau`",
    ),
    key(
        "apc.priors",
        Any,
        "`[{name, path}]`: one actor per prior; `path` is a prior directory (`prior.yaml` + \
         `weights.bpk`), relative to the working directory; names unique, not `prior_free`",
    ),
    key(
        "node.name",
        Any,
        "ROS node name (`--ros-args -r __node:=`): letters, digits and underscores",
    ),
    key(
        "node.namespace",
        Any,
        "the node's namespace (`-r __ns:=/robot1`); relative names resolve under it (docs/ROS.md, \
         \"Names\")",
    ),
    key(
        "node.remap",
        Any,
        "topic remaps `{from: to}` on fully resolved names (`-r from:=to`)",
    ),
    key(
        "node.mode",
        Any,
        "`lockstep` (simulation) or `free_running` (hardware)",
    ),
    key(
        "node.rate_hz",
        OpenClosed(0.0, 10_000.0),
        "free-running control rate",
    ),
    key(
        "node.environments",
        Any,
        "one namespace per environment instance (`\"\"` = the node's), e.g. `[env0, env1]` (under \
         `node.namespace`) or `[/env0, /env1]`; unique",
    ),
    key(
        "node.lifecycle",
        Any,
        "a managed lifecycle node (lifecycle_msgs services, `~/transition_event`): starts \
         unconfigured, acts once configured and activated (docs/ROS.md, \"Lifecycle\"); \
         config/arm3.yaml sets it",
    ),
    key(
        "node.use_sim_time",
        Any,
        "stamp what the node publishes in ROS time from `/clock` (`-p use_sim_time:=true`; the \
         bridge publishes `/clock` in lock-step)",
    ),
    key(
        "node.watchdog_timeout_ms",
        AtLeast(1.0),
        "zero command when the newest observation is older than this",
    )
    .settable("the zero-command watchdog's timeout, from its next check on"),
    key(
        "node.updates_per_step",
        Any,
        "lock-step: update rounds (one update per actor each) per environment step",
    ),
    key(
        "node.free_running_updates",
        Any,
        "free-running: `when_idle`, the learner thread runs update rounds whenever it has nothing \
         else to do (as many as the CPU allows: the update-to-data ratio follows the machine and \
         the control rate); `per_step`, `node.updates_per_step` rounds per due stored step \
         (`apc.update_every`), as lock-step and `apc learn` do, run between requests",
    ),
    key(
        "node.update_timing",
        Any,
        "lock-step: run a step's rounds before the next command (`before_act`, the paper's order) \
         or after it (`after_act`: command first, rounds while the simulator steps)",
    ),
    key(
        "node.after_act_delay_us",
        Closed(0.0, 1_000_000.0),
        "lock-step, `after_act`: owed update rounds start this long after the first command that \
         releases them, so that the command's way to the robot (the node's DDS writer, the wire, \
         the robot's receive) does not share the cores with a round; later requests do not put \
         them off further; 0: at once (its effect: docs/PERFORMANCE.md)",
    ),
    key(
        "node.update_priority",
        Any,
        "`background`: update rounds below everything else (Linux `SCHED_IDLE`: commands, DDS and \
         the simulator take a core from learning the moment they wake); `normal`: at the node's \
         priority; `auto`: `normal` in lock-step with `before_act` (the step waits for its round \
         anyway, and under `SCHED_IDLE` any other busy process starves it), `background` \
         otherwise",
    ),
    key(
        "node.cpu_dma_latency_us",
        Closed(0.0, 2_147_483_647.0),
        "hold a CPU wake-up latency request of this many us while the node runs (Linux PM QoS, \
         `/dev/cpu_dma_latency`, as real-time tuning does): 0 keeps idle CPUs polling instead of \
         sleeping, so a sleeping control loop wakes on a core that is still running \
         (docs/PERFORMANCE.md); needs root or write access to that file (a warning says so \
         otherwise); costs the power of CPUs that never sleep; null: none",
    ),
    key(
        "node.keep_warm_us",
        OffOr(100.0, 1_000_000.0),
        "lock-step: while the learner waits for the next observation and no update round comes \
         before its act (`after_act`, learning paused, evaluating), it reads the acting copy of \
         the networks through the caches every this many us, a layer at a time, stopping the \
         moment a request comes, so that the act does not read them from memory \
         (docs/PERFORMANCE.md); 0: off. Acting is unchanged by it",
    ),
    key(
        "node.learner",
        Any,
        "where the agent learns: `local` (this node's learner thread) or `remote` (an `apc learn` \
         process: this node acts on its newest policy snapshot and sends it every step; `apc run \
         --learner remote`; docs/FLEET.md; not with a learned selector)",
    ),
    key(
        "node.remote.robot_id",
        Any,
        "this robot's id in its steps (letters, digits, `_`, `-`, `/`); `\"\"`: the node's fully \
         qualified name (`/robot1/apc`)",
    ),
    key(
        "node.remote.learner_id",
        Any,
        "the learner a robot follows (another's heartbeat is named in a warning, its snapshots \
         ignored), and `apc learn`'s own id",
    ),
    key(
        "node.remote.buffer",
        AtLeast(1.0),
        "steps a robot keeps until the learner's checkpoint holds them; when full the oldest go, \
         counted (`dropped`)",
    ),
    key(
        "node.remote.resend_after_ms",
        MS,
        "a step the learner says it lacks, sent this long ago, is sent again (in windows of 256)",
    ),
    key(
        "node.remote.link_timeout_ms",
        MS,
        "no learner heartbeat for this long: the link is lost (logged once, /diagnostics ERROR); \
         more than `status_period_ms`",
    ),
    key(
        "node.remote.max_snapshot_age_s",
        NonNegative,
        "a snapshot older than this acts as `on_learner_lost` says; 0: no limit",
    ),
    key(
        "node.remote.on_learner_lost",
        Any,
        "while the learner is lost: `keep` (act on, exploring, with the last snapshot), \
         `deterministic` (its mean policy), `zero` (the zero command); `auto`: `keep` in \
         lock-step, `deterministic` free-running",
    ),
    key(
        "node.remote.status_period_ms",
        MS,
        "`apc learn`: the heartbeat period (LearnerStatus)",
    ),
    key(
        "node.remote.snapshot_period_ms",
        MS,
        "`apc learn`: a snapshot at most this often, after an update round",
    ),
    key(
        "node.remote.chunk_kib",
        Closed(1.0, 1024.0),
        "`apc learn`: snapshot chunks of at most this many KiB (Fast DDS readers lose larger \
         bursts, docs/ROS.md)",
    ),
    key(
        "node.remote.encoding",
        Any,
        "`apc learn`: weights on the wire as `f32` (exact) or `bf16` (half the bytes, rounded to \
         nearest even)",
    ),
    key(
        "node.remote.topics.{transitions, snapshot, learner}",
        Any,
        "the fleet's topics, absolute so that robots in any namespace meet one learner; steps go \
         best effort because they carry their own delivery (docs/FLEET.md)",
    )
    .shown(
        "`/apc/transitions` best effort depth 5000, `/apc/snapshot` reliable 64, `/apc/learner` \
         reliable 1",
    ),
    key(
        "node.snapshot_every",
        AtLeast(1.0),
        "free-running: the acting policy is refreshed every this many update rounds",
    ),
    key("node.status_period_s", Positive, "TrainingStatus period"),
    key(
        "node.warn_period_s",
        Positive,
        "at most one warning per kind of rejected input per period",
    )
    .settable("the period of the rate-limited input warnings"),
    key(
        "node.features.kind",
        Any,
        "`pointmaze`, `franka_kitchen`, `car_racing` (the three tasks' presets) or `custom`",
    ),
    key(
        "node.features.inputs",
        Any,
        "`custom`: the topics read, each `{name, topic: {name, qos}, type: \
         odometry|joint_state|path, latched}` (docs/ROBOTS.md)",
    ),
    key(
        "node.features.observation",
        Any,
        "`custom`: the observation's terms in order: `odometry: {input, fields, normalize}`, \
         `joints: {input, field, names, others, normalize}`, `track_frame: {odom, track, \
         half_width, lookahead, stride}` (docs/ROBOTS.md)",
    ),
    key(
        "node.features.object_joints",
        Any,
        "`franka_kitchen`: the object joints read from `/object_states`; [] = the 14 of \
         FrankaKitchen",
    ),
    key(
        "node.features.half_width",
        Any,
        "`car_racing`: the road's half width",
    ),
    key(
        "node.features.{lookahead, stride}",
        Any,
        "`car_racing`: the look-ahead points and their spacing in track points",
    ),
    key(
        "node.command.type",
        Any,
        "`twist_stamped` / `joint_state` (stamped, lock-step) or `twist` / `twist_stamped` / \
         `float64_multi_array` (free-running)",
    ),
    key(
        "node.command.limits",
        Positive,
        "planar commands: `linear` (m/s, the speed's norm for holonomic), `angular` (rad/s), \
         `linear_accel`, `angular_accel` (per control period `1 / rate_hz`), each null (no \
         limit) or a number; the command and the stored step are the limited action, each cut \
         counted (`limited`, /diagnostics)",
    )
    .shown("all null"),
    key(
        "node.command.frame_id",
        Any,
        "`header.frame_id` of TwistStamped commands (REP 105: the base frame)",
    ),
    key(
        "node.command.topic",
        Any,
        "output topic and QoS (relative: under each environment's namespace)",
    )
    .shown("`{name: cmd_vel}`"),
    key(
        "node.command.layout",
        Any,
        "planar: `holonomic` (linear.x, linear.y) or `steer_throttle` (angular.z, linear.x)",
    ),
    key(
        "node.command.urdf",
        Any,
        "joint commands: robot description (joint order, position ranges, velocity limits)",
    ),
    key(
        "node.command.limit_joints",
        Any,
        "joint commands: cut each command to the joints' position ranges (never past a limit \
         within `1 / rate_hz`), velocity and acceleration limits before it is published and \
         stored, counted (`limited`); null = on in free-running, off in lock-step",
    ),
    key(
        "node.command.joint_limits",
        Any,
        "joint commands: a ros2_control `joint_limits` YAML (`has_position_limits`, \
         `max_velocity`, `max_acceleration`, `max_deceleration`, ...); the stricter of it and the \
         URDF wins",
    ),
    key(
        "node.command.joints",
        Any,
        "joint commands: the order of the command's entries, as the controller's `joints:` list \
         (ros2_control forward_command_controller); `[]` = the URDF's; every URDF joint once, or \
         a named error",
    ),
    key(
        "node.command.scale",
        Positive,
        "joint commands: velocity = scale * action (FrankaKitchen's action is velocity / 2)",
    ),
    key(
        "node.topics.{odom, joint_states, object_states, kettle_odom, track, step, selection, status}",
        Any,
        "`{name, qos: {reliability: reliable|best_effort, durability: volatile|transient_local, \
         depth}}`: the node's inputs and outputs (docs/NODE.md, \"Topics\")",
    )
    .shown("see docs/NODE.md"),
    key(
        "node.checkpoint.dir",
        Any,
        "where checkpoints go; null: none",
    ),
    key(
        "node.checkpoint.every_steps",
        Any,
        "a checkpoint every this many steps, and on shutdown; 0 = only on shutdown",
    ),
    key(
        "node.checkpoint.replay",
        Any,
        "the replay memory beside each checkpoint (`agent.replay`), loaded by `--resume`: a \
         resumed run samples what an uninterrupted one would",
    ),
    key(
        "node.enable.required",
        Any,
        "the software stop: `true` (hardware) holds the zero command until `~/enable` says true, \
         and when its publisher is lost",
    ),
    key("node.enable.topic", Any, "its topic and QoS, latched")
        .shown("`{name: \"~/enable\"}`, latched"),
    key(
        "node.acting.mode",
        Any,
        "`explore` (training) or `deterministic` (evaluation: mean latents, the arbitrator's most \
         probable actor)",
    ),
    key(
        "node.acting.learn",
        Any,
        "run update rounds; `false` evaluates only (steps are still stored)",
    ),
    key(
        "node.acting.warmup",
        Any,
        "warm-up acting: `auto` (lock-step: `random`; free-running: `priors` with a prior, else \
         `zero`), `random` (a random actor's base latent; refused in free-running), `priors` (a \
         random prior's flow; needs one), `zero` (hold still), `policy` (the untrained actors)",
    ),
];

/// The declaration of the leaf `leaf`, if any.
pub fn find(leaf: &str) -> Option<&'static Key> {
    KEYS.iter().find(|k| k.covers(leaf))
}

/// The keys settable while the node runs, each with what a change does.
pub fn settable() -> impl Iterator<Item = (&'static str, &'static str)> {
    KEYS.iter()
        .filter_map(|k| k.settable.map(|effect| (k.key, effect)))
}

/// Every leaf of `v` (the run file as YAML) as `(dotted key, value)`: maps are walked (but
/// `node.remap`, a map of names, is one leaf), anything else is a leaf.
pub fn leaves(v: &Yaml) -> Vec<(String, &Yaml)> {
    fn walk<'a>(prefix: &str, v: &'a Yaml, out: &mut Vec<(String, &'a Yaml)>) {
        match v {
            Yaml::Mapping(m) if !m.is_empty() && prefix != "node.remap" => {
                for (k, x) in m {
                    let k = k.as_str().unwrap_or_default();
                    let key = if prefix.is_empty() {
                        k.to_string()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&key, x, out);
                }
            }
            Yaml::Tagged(t) => walk(prefix, &t.value, out),
            _ => out.push((prefix.to_string(), v)),
        }
    }
    let mut out = Vec::new();
    walk("", v, &mut out);
    out
}

/// The first value of `config` (the run file as YAML, so that a NaN stays a number) outside
/// its key's range, as `(key, reason)`.
pub fn check_ranges(config: &Yaml) -> Option<(String, String)> {
    for (leaf, v) in leaves(config) {
        let Some(k) = find(&leaf) else { continue };
        if k.range == Any {
            continue;
        }
        let items: Vec<&Yaml> = match v {
            Yaml::Sequence(items) => items.iter().collect(),
            other => vec![other],
        };
        for item in items {
            // null: an unset option; a type without a number has no range
            let Some(x) = item.as_f64() else { continue };
            if !k.range.contains(x) {
                let what = if v.is_sequence() {
                    "every entry must"
                } else {
                    "must"
                };
                let got = serde_yaml::to_string(item).unwrap_or_default();
                return Some((
                    leaf,
                    format!("{what} {}, got {}", k.range.phrase(), got.trim()),
                ));
            }
        }
    }
    None
}

/// A value as the docs' table writes it: strings, lists and maps in code spans.
fn shown(v: &Value) -> String {
    fn inline(v: &Value) -> String {
        match v {
            Value::String(s) if s.is_empty() => "\"\"".into(),
            Value::String(s) => s.clone(),
            Value::Array(items) => {
                let items: Vec<String> = items.iter().map(inline).collect();
                format!("[{}]", items.join(", "))
            }
            Value::Object(m) => {
                let items: Vec<String> = m
                    .iter()
                    .map(|(k, x)| format!("{k}: {}", inline(x)))
                    .collect();
                format!("{{{}}}", items.join(", "))
            }
            other => other.to_string(),
        }
    }
    match v {
        Value::String(_) | Value::Array(_) | Value::Object(_) => format!("`{}`", inline(v)),
        other => other.to_string(),
    }
}

/// The value of the declaration `k` in a config (as JSON): its own value, or each family
/// member's, `None` where the config has no such key.
fn value_of(k: &Key, config: &Value) -> Option<String> {
    let parts: Vec<String> = k
        .names()
        .iter()
        .filter_map(|n| n.split('.').try_fold(config, |v, p| v.get(p)).map(shown))
        .collect();
    (!parts.is_empty()).then(|| parts.join(", "))
}

/// docs/CONFIG.md's key tables: one row per declaration, in [`KEYS`]' order: its default (the
/// value a run file that leaves it out gets: `defaults`, the config of every section's
/// `Default`; `required` for the task's), the shipped `configs`' values where they differ from
/// it (`(name, resolved config as JSON)`), the range, and the meaning with whether it is
/// settable.
pub fn markdown<S: AsRef<str>>(defaults: &Value, configs: &[(S, Value)]) -> String {
    const HEADER: &str = "| key | default | shipped configs where they differ | range | meaning |\n|---|---|---|---|---|\n";
    let mut out = String::new();
    let mut section = "";
    for k in KEYS {
        let s = if k.section() == "node" { "node" } else { "run" };
        if s != section {
            if !section.is_empty() {
                out.push('\n');
            }
            out.push_str(if s == "node" {
                "### The `node:` section (`apc run`, `apc learn`)\n\n"
            } else {
                "### The task, the learners, the flows and the agent\n\n"
            });
            out.push_str(HEADER);
            section = s;
        }
        let default = match (k.section(), k.shown) {
            ("task", _) => Some("required".to_string()),
            (_, Some(text)) => Some(text.to_string()),
            (_, None) => value_of(k, defaults),
        };
        // each value the shipped configs give, with the configs that give it
        let mut differ: Vec<(String, Vec<&str>)> = Vec::new();
        if k.shown.is_none() {
            for (name, c) in configs {
                let Some(v) = value_of(k, c).filter(|v| Some(v) != default.as_ref()) else {
                    continue;
                };
                match differ.iter_mut().find(|(x, _)| *x == v) {
                    Some((_, names)) => names.push(name.as_ref()),
                    None => differ.push((v, vec![name.as_ref()])),
                }
            }
        }
        let differ: Vec<String> = differ
            .iter()
            .map(|(v, names)| format!("{v} ({})", names.join(", ")))
            .collect();
        let meaning = match k.settable {
            Some(effect) => format!("{}. **Settable at run time**: {effect}", k.meaning),
            None => k.meaning.to_string(),
        };
        let cell = |s: &str| s.replace('|', "\\|");
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | {} |\n",
            k.key,
            cell(default.as_deref().unwrap_or("-")),
            cell(&differ.join("; ")),
            cell(&k.range.text()),
            cell(&meaning)
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_say_what_they_hold() {
        assert!(AtLeast(1.0).contains(1.0) && !AtLeast(1.0).contains(0.0));
        assert!(Positive.contains(1e-9) && !Positive.contains(0.0));
        assert!(!Positive.contains(f64::INFINITY) && !Any.contains(f64::NAN));
        assert!(ClosedOpen(0.0, 1.0).contains(0.0) && !ClosedOpen(0.0, 1.0).contains(1.0));
        assert!(OpenClosed(0.0, 1.0).contains(1.0) && !OpenClosed(0.0, 1.0).contains(0.0));
        assert!(OffOr(100.0, 200.0).contains(0.0) && !OffOr(100.0, 200.0).contains(50.0));
        assert_eq!(OffOr(100.0, 1e6).text(), "0 or [100, 1000000]");
        assert_eq!(ClosedOpen(0.0, 1.0).text(), "[0, 1)");
    }

    #[test]
    fn a_family_covers_its_members_and_what_lies_below_them() {
        let k = find("node.topics.odom.qos.depth").unwrap();
        assert!(k.key.starts_with("node.topics.{"));
        assert!(k.covers("node.topics.status.name"));
        assert!(
            !k.covers("node.topics.odometer"),
            "a prefix of a name is not the name"
        );
        assert_eq!(
            find("node.remote.topics.snapshot.name")
                .unwrap()
                .names()
                .len(),
            3
        );
        assert!(find("node.no_such_key").is_none());
    }

    #[test]
    fn a_value_out_of_range_is_named_with_its_range() {
        let y = |text: &str| serde_yaml::from_str::<Yaml>(text).unwrap();
        let c = y("sac: {gamma: 1.0, actor_hidden: [64, 0]}");
        let (key, reason) = check_ranges(&c).unwrap();
        assert_eq!(key, "sac.gamma");
        assert_eq!(reason, "must be in [0, 1), got 1.0");
        let c = y("node: {keep_warm_us: 50}");
        assert_eq!(
            check_ranges(&c).unwrap().1,
            "must be 0 (off) or in [100, 1000000], got 50"
        );
        let c = y("{sac: {actor_hidden: [64, 0]}, flow: {patience: null}}");
        assert_eq!(
            check_ranges(&c),
            Some((
                "sac.actor_hidden".into(),
                "every entry must be at least 1, got 0".into()
            ))
        );
        assert_eq!(
            check_ranges(&y("node: {remap: {a: 1}}")),
            None,
            "a map of names"
        );
        let (key, reason) = check_ranges(&y("apc: {eta: .nan}")).unwrap();
        assert_eq!(
            (key.as_str(), reason.as_str()),
            ("apc.eta", "must be a finite number > 0, got .nan")
        );
        assert_eq!(
            check_ranges(&y(
                "node: {command: {limits: {linear: 0.5, angular: null}}}"
            )),
            None
        );
        assert_eq!(
            check_ranges(&y("node: {command: {limits: {angular: -1}}}"))
                .unwrap()
                .0,
            "node.command.limits.angular"
        );
    }

    #[test]
    fn only_the_declared_keys_are_settable() {
        let s: Vec<&str> = settable().map(|(k, _)| k).collect();
        assert_eq!(
            s,
            ["apc.eta", "node.watchdog_timeout_ms", "node.warn_period_s"]
        );
    }
}
