//! The command line's shared value types: each a clap `ValueEnum` mirroring a library type, so
//! `--help` lists the choices and the library stays free of clap.

use apc_rl::apc::Method;

/// `--method`: the algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    /// Adaptive Policy Composition: the prior-free actor and one actor per prior.
    Apc,
    /// The prior-free actor alone.
    Sac,
    /// One prior's actor alone.
    Parrot,
    /// The prior-free actor with an imitation term on the demonstrations.
    Il,
    /// The prior-free actor with the Q-filtered imitation term.
    Qfilter,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Apc => Method::Apc,
            MethodArg::Sac => Method::Sac,
            MethodArg::Parrot => Method::Parrot,
            MethodArg::Il => Method::Il,
            MethodArg::Qfilter => Method::Qfilter,
        }
    }
}

/// `--task`: one of the bridge's simulated robots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum TaskArg {
    /// PointMaze: a point mass to a goal (odometry in, a 2-D force out).
    Pointmaze,
    /// CarRacing: a car on a track (odometry and the track in, steering and throttle out).
    CarRacing,
    /// FrankaKitchen: a Panda arm (joint states in, joint velocities out).
    FrankaKitchen,
}

impl TaskArg {
    /// The task's name (its config file, the bridge's `--task`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Pointmaze => "pointmaze",
            Self::CarRacing => "car_racing",
            Self::FrankaKitchen => "franka_kitchen",
        }
    }
}

/// `--suite`: one of the paper's experiments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SuiteArg {
    /// (i) PointMaze, the prior from bottom_right's demonstrations, trained on the other goals.
    Misaligned,
    /// PointMaze, each goal with its own prior.
    Aligned,
    /// (iii) CarRacing with the sub-optimal driver's prior.
    Suboptimal,
    /// CarRacing: the arbitrator against the learned selector, reward sharing off.
    Ablation,
    /// FrankaKitchen microwave with each task's prior.
    Kitchen,
    /// Two short runs: a check of the runner.
    Tiny,
}

impl SuiteArg {
    /// The suite's name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Misaligned => "misaligned",
            Self::Aligned => "aligned",
            Self::Suboptimal => "suboptimal",
            Self::Ablation => "ablation",
            Self::Kitchen => "kitchen",
            Self::Tiny => "tiny",
        }
    }
}

impl std::fmt::Display for SuiteArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `--update-timing`: when a lock-step step's update rounds run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum UpdateTimingArg {
    /// Before the next command (the paper's and the authors' order).
    BeforeAct,
    /// After it, while the simulators step (the command acts with one round less).
    AfterAct,
}

/// `--precision` / `--act-precision`: the element type of the SAC update's large matrix
/// products' operands, or of the acting copy's weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum PrecisionArg {
    /// f32 operands and sums.
    F32,
    /// bf16 operands, f32 sums (the update's products on Intel AMX tiles: f32, with a
    /// warning, without them).
    Bf16,
}

impl From<PrecisionArg> for apc_rl::sac::Precision {
    fn from(p: PrecisionArg) -> Self {
        match p {
            PrecisionArg::F32 => Self::F32,
            PrecisionArg::Bf16 => Self::Bf16,
        }
    }
}

/// `--critic`: whose critics judge an actor (`apc.critic`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum CriticArg {
    /// Every actor its own twin critics; every round updates every actor (the paper's APC).
    PerActor,
    /// One central critic over actions; a round updates it and the latest decision's actor.
    Shared,
}

impl From<CriticArg> for apc_rl::apc::CriticKind {
    fn from(c: CriticArg) -> Self {
        match c {
            CriticArg::PerActor => Self::PerActor,
            CriticArg::Shared => Self::Shared,
        }
    }
}

/// `--compose`: how the arbitrator's probabilities become the executed action (`apc.compose`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum ComposeArg {
    /// One actor per step, drawn from the probabilities (the paper's APC).
    Select,
    /// Every actor's action, weighted by the probabilities.
    Blend,
}

impl From<ComposeArg> for apc_rl::apc::Compose {
    fn from(c: ComposeArg) -> Self {
        match c {
            ComposeArg::Select => Self::Select,
            ComposeArg::Blend => Self::Blend,
        }
    }
}

impl From<UpdateTimingArg> for apc_rl::config::node::UpdateTiming {
    fn from(t: UpdateTimingArg) -> Self {
        match t {
            UpdateTimingArg::BeforeAct => Self::BeforeAct,
            UpdateTimingArg::AfterAct => Self::AfterAct,
        }
    }
}
