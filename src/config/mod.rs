//! The run configuration: one YAML file per task, with the paper's values as defaults.
//!
//! Unknown keys are rejected (a typo must not silently fall back to a default) and every value
//! is range-checked; errors name the file, the key and the reason.

use crate::apc::{AgentSpec, ApcConfig, CriticKind, Method};
use crate::backend::BackendKind;
use crate::flow::FlowConfig;
use crate::sac::SacConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub mod keys;
pub mod names;
pub mod node;
use node::NodeConfig;

pub use crate::task::TaskConfig;

/// Everything a run needs, as loaded from YAML.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The task.
    pub task: TaskConfig,
    /// Seed of every random stream of the run.
    #[serde(default)]
    pub seed: u64,
    /// Compute backend.
    #[serde(default)]
    pub backend: BackendKind,
    /// The SAC learners (shared by every actor).
    #[serde(default)]
    pub sac: SacConfig,
    /// The flow priors' architecture and fitting.
    #[serde(default)]
    pub flow: FlowConfig,
    /// The agent: method, selector, reward sharing, priors.
    #[serde(default)]
    pub apc: ApcConfig,
    /// The ROS 2 node (`apc run`): topics, features, commands, control mode, safety.
    #[serde(default)]
    pub node: NodeConfig,
}

/// A configuration that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The YAML is malformed, has an unknown key or a value of the wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message (it names the key and the line).
        message: String,
    },
    /// A value is out of range.
    #[error("{file}: `{key}` {reason}")]
    Invalid {
        /// The file.
        file: String,
        /// Dotted key path, e.g. `sac.gamma`.
        key: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl Config {
    /// Loads and validates a YAML file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_yaml(&text, &file)
    }

    /// Parses and validates YAML text; `origin` names it in errors.
    pub fn from_yaml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: Config = serde_yaml::from_str(text).map_err(|e| ConfigError::Parse {
            file: origin.to_string(),
            message: e.to_string(),
        })?;
        config.validate(origin)?;
        Ok(config)
    }

    /// What the agent is built from and its weights depend on (the checkpoint compares this).
    pub fn agent_spec(&self) -> AgentSpec {
        AgentSpec {
            task: self.task.clone(),
            seed: self.seed,
            sac: self.sac.clone(),
            apc: self.apc.clone(),
        }
    }

    /// Whether the agent of this config has a prior actor (APC or PARROT with a prior).
    pub fn has_prior_actors(&self) -> bool {
        matches!(self.apc.method, Method::Apc | Method::Parrot) && !self.apc.priors.is_empty()
    }

    /// The warm-up acting the node uses (`node.acting.warmup` resolved for the control mode).
    pub fn warmup(&self) -> crate::apc::Warmup {
        self.node
            .acting
            .warmup(self.node.mode, self.has_prior_actors())
    }

    /// The config a run file naming only `task` gets: every other section's defaults.
    pub fn defaults_for(task: TaskConfig) -> Self {
        Self {
            task,
            seed: 0,
            backend: BackendKind::default(),
            sac: SacConfig::default(),
            flow: FlowConfig::default(),
            apc: ApcConfig::default(),
            node: NodeConfig::default(),
        }
    }

    /// The config as YAML (what a run folder stores as its resolved config).
    pub fn to_yaml(&self) -> String {
        serde_yaml::to_string(self).unwrap_or_default()
    }

    /// Checks every value against its declared range ([`keys::KEYS`]) and the values that
    /// must agree with each other.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let mut v = Validator {
            file: origin,
            error: None,
        };
        // Each value against its declared range (keys::KEYS), then what joins keys.
        if let Some((key, reason)) = serde_yaml::to_value(self)
            .ok()
            .as_ref()
            .and_then(keys::check_ranges)
        {
            v.check(&key, false, &reason);
        }
        v.check(
            "task.name",
            !self.task.name.trim().is_empty(),
            "must not be empty",
        );
        let s = &self.sac;
        v.check(
            "sac.log_std_min",
            s.log_std_min.is_finite() && s.log_std_max.is_finite() && s.log_std_min < s.log_std_max,
            "must be finite and below sac.log_std_max",
        );
        let a = &self.apc;
        v.check(
            "apc.critic",
            !(a.critic == CriticKind::Shared && a.method == Method::Parrot),
            "`shared` is the prior-free actor's critic over actions, which PARROT does not have",
        );
        if a.method == Method::Parrot {
            v.check(
                "apc.priors",
                a.priors.len() == 1,
                &format!("PARROT needs exactly one prior, {} listed", a.priors.len()),
            );
        }
        let mut names: Vec<&str> = a.priors.iter().map(|p| p.name.as_str()).collect();
        names.sort_unstable();
        v.check(
            "apc.priors",
            names.windows(2).all(|w| w[0] != w[1]),
            "prior names must be unique",
        );
        v.check(
            "apc.priors",
            !names.contains(&"prior_free"),
            "`prior_free` is the name of actor 0",
        );
        self.node
            .validate(&self.task, &mut |key, ok, reason| v.check(key, ok, reason));
        v.check(
            "node.acting.warmup",
            self.node.acting.warmup != crate::config::node::WarmupChoice::Priors
                || self.has_prior_actors(),
            "`priors` needs a prior actor: list one in apc.priors with method apc or parrot",
        );
        v.check(
            "node.learner",
            self.node.learner == crate::config::node::LearnerPlace::Local
                || self.apc.selector != crate::apc::SelectorKind::Learned,
            "`remote` needs apc.selector: arbitrator (a learned selector is not in a policy snapshot)",
        );
        match v.error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

struct Validator<'a> {
    file: &'a str,
    error: Option<ConfigError>,
}

impl Validator<'_> {
    fn check(&mut self, key: &str, ok: bool, reason: &str) {
        if !ok && self.error.is_none() {
            self.error = Some(ConfigError::Invalid {
                file: self.file.to_string(),
                key: key.to_string(),
                reason: reason.to_string(),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: [&str; 3] = ["pointmaze.yaml", "franka_kitchen.yaml", "car_racing.yaml"];

    fn shipped(name: &str) -> String {
        format!("{}/config/{name}", env!("CARGO_MANIFEST_DIR"))
    }

    #[test]
    fn every_shipped_config_loads_with_the_paper_s_values() {
        for name in SHIPPED {
            let c = Config::load(shipped(name)).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(c.sac.actor_hidden, vec![512, 256], "{name}");
            assert_eq!(c.sac.batch_size, 256, "{name}");
            assert_eq!(c.flow.couplings, 10, "{name}");
            assert_eq!(c.flow.base_variance, 0.2, "{name}");
            assert!(!c.sac.autotune_alpha, "{name}");
        }
        let car = Config::load(shipped("car_racing.yaml")).unwrap();
        assert_eq!(
            (
                car.sac.gamma,
                car.sac.tau,
                car.sac.alpha,
                car.flow.batch_size
            ),
            (0.995, 0.005, 0.005, 1024)
        );
        let kitchen = Config::load(shipped("franka_kitchen.yaml")).unwrap();
        assert_eq!(
            (
                kitchen.task.obs_dim,
                kitchen.task.action_dim,
                kitchen.sac.gamma
            ),
            (59, 9, 0.995)
        );
        let maze = Config::load(shipped("pointmaze.yaml")).unwrap();
        assert_eq!(
            (
                maze.task.obs_dim,
                maze.sac.gamma,
                maze.sac.tau,
                maze.sac.alpha
            ),
            (4, 0.99, 0.01, 0.1)
        );
    }

    #[test]
    fn the_paper_configs_hold_the_authors_settings() {
        let load = |name: &str| {
            Config::load(shipped(&format!("paper/{name}"))).unwrap_or_else(|e| panic!("{e}"))
        };
        let maze = load("pointmaze.yaml");
        assert_eq!(
            (maze.task.max_episode_steps, maze.sac.gamma, maze.sac.tau),
            (400, 0.995, 0.005)
        );
        assert_eq!(
            (
                maze.apc.learning_starts,
                maze.apc.update_every,
                maze.node.environments.len()
            ),
            (50_000, 5, 5)
        );
        assert_eq!(maze.apc.imitation_weight, 0.5);
        let kitchen = load("franka_kitchen.yaml");
        assert_eq!(
            (
                kitchen.apc.learning_starts,
                kitchen.apc.update_every,
                kitchen.node.environments.len(),
                kitchen.sac.tau,
                kitchen.apc.imitation_weight
            ),
            (100_000, 10, 10, 0.01, 2.0)
        );
        let car = load("car_racing.yaml");
        assert_eq!(
            (
                car.apc.learning_starts,
                car.apc.update_every,
                car.flow.epochs,
                car.flow.batch_size,
                car.flow.weight_decay,
                car.sac.alpha
            ),
            (1000, 1, 50, 1024, 1e-6, 0.005)
        );
        for c in [&maze, &kitchen, &car] {
            assert_eq!(c.flow.conditioner, crate::flow::Conditioner::Joint);
            assert_eq!(c.flow.hidden, vec![256, 256]);
            assert_eq!((c.flow.holdout_fraction, c.flow.min_steps), (0.0, 0));
            assert_eq!(c.sac.actor_hidden, vec![512, 256]);
            assert!(!c.apc.clip_shared_latents);
        }
    }

    fn base() -> String {
        std::fs::read_to_string(shipped("pointmaze.yaml")).unwrap()
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_it() {
        let text = base().replace("  eta:", "  etaa:");
        let err = Config::from_yaml(&text, "x.yaml").unwrap_err().to_string();
        assert!(err.contains("etaa") && err.contains("x.yaml"), "{err}");
        let text = format!("{}\nbogus_top_level: 1\n", base());
        let err = Config::from_yaml(&text, "x.yaml").unwrap_err().to_string();
        assert!(err.contains("bogus_top_level"), "{err}");
    }

    #[test]
    fn an_out_of_range_value_is_an_error_naming_the_key() {
        let text = base().replace("gamma: 0.99", "gamma: 1.5");
        let err = Config::from_yaml(&text, "x.yaml").unwrap_err();
        assert!(
            matches!(&err, ConfigError::Invalid { key, .. } if key == "sac.gamma"),
            "{err}"
        );
        assert!(err.to_string().contains("sac.gamma") && err.to_string().contains("1.5"));
        let text = base().replace("base_variance: 0.2", "base_variance: -1");
        let err = Config::from_yaml(&text, "x.yaml").unwrap_err();
        assert!(err.to_string().contains("flow.base_variance"), "{err}");
        let text = base().replace("  eta: 1.0", "  eta: 0");
        let err = Config::from_yaml(&text, "x.yaml").unwrap_err();
        assert!(err.to_string().contains("apc.eta"), "{err}");
        let text = base().replace("  method: apc ", "  critic: shared\n  method: parrot ");
        let err = Config::from_yaml(&text, "x.yaml").unwrap_err().to_string();
        assert!(
            err.contains("apc.critic") && err.contains("PARROT"),
            "{err}"
        );
        let text = base().replace("  method: apc ", "  critic: shared\n  method: apc ");
        assert_eq!(
            Config::from_yaml(&text, "x.yaml").unwrap().apc.critic,
            CriticKind::Shared
        );
        let text = base().replace("keep_warm_us: 2000", "keep_warm_us: 50");
        let err = Config::from_yaml(&text, "x.yaml").unwrap_err().to_string();
        assert!(
            err.contains("node.keep_warm_us") && err.contains("50"),
            "{err}"
        );
        let text = base().replace("after_act_delay_us: 3000", "after_act_delay_us: 2000000");
        let err = Config::from_yaml(&text, "x.yaml").unwrap_err().to_string();
        assert!(
            err.contains("node.after_act_delay_us") && err.contains("2000000"),
            "{err}"
        );
        // The fleet's settings: a bad one, and a remote learner with a learned selector.
        let node = "node:                    # apc run: the ROS 2 node\n";
        let remote = |section: &str| base().replace(node, &format!("{node}  {section}\n"));
        let err = Config::from_yaml(&remote("remote: {chunk_kib: 4096}"), "x.yaml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("node.remote.chunk_kib"), "{err}");
        let err = Config::from_yaml(
            &remote("remote: {link_timeout_ms: 50, status_period_ms: 100}"),
            "x.yaml",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("node.remote.link_timeout_ms"), "{err}");
        let learned =
            remote("learner: remote").replace("selector: arbitrator", "selector: learned");
        assert!(
            learned.contains("selector: learned"),
            "the apc section moved"
        );
        let err = Config::from_yaml(&learned, "x.yaml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("node.learner") && err.contains("arbitrator"),
            "{err}"
        );
        let off = base().replace("keep_warm_us: 2000", "keep_warm_us: 0");
        assert_eq!(
            Config::from_yaml(&off, "x.yaml").unwrap().node.keep_warm_us,
            0
        );
    }

    #[test]
    fn free_running_takes_twist_stamped_in_its_frame_but_not_joint_state() {
        let free = base().replace("mode: lockstep", "mode: free_running");
        let c = Config::from_yaml(&free, "x.yaml").unwrap();
        assert_eq!(c.node.command.frame_id, "base_link");
        let framed = free.replace("frame_id: base_link", "frame_id: chassis");
        assert_eq!(
            Config::from_yaml(&framed, "x.yaml")
                .unwrap()
                .node
                .command
                .frame_id,
            "chassis"
        );
        let joints = std::fs::read_to_string(shipped("franka_kitchen.yaml"))
            .unwrap()
            .replace("mode: lockstep", "mode: free_running");
        let err = Config::from_yaml(&joints, "k.yaml").unwrap_err();
        assert!(
            err.to_string().contains("node.command.type")
                && err.to_string().contains("joint_state"),
            "{err}"
        );
    }

    #[test]
    fn on_a_robot_the_warm_up_never_acts_at_random() {
        use crate::apc::Warmup;
        let free = base().replace("mode: lockstep", "mode: free_running");
        // auto: random in simulation, the priors on a robot, zero without a prior.
        assert_eq!(
            Config::from_yaml(&base(), "x").unwrap().warmup(),
            Warmup::Random
        );
        let with_prior = free.replace("priors: []", "priors: [{name: p, path: p.flow}]");
        let c = Config::from_yaml(&with_prior, "x").unwrap();
        assert_eq!(c.warmup(), Warmup::Priors);
        let c = Config::from_yaml(&free, "x").unwrap();
        assert!(!c.has_prior_actors());
        assert_eq!(c.warmup(), Warmup::Zero);
        let random = free.replace("node:   ", "node:\n  acting: {warmup: random}\n");
        let err = Config::from_yaml(&random, "x.yaml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("node.acting.warmup") && err.contains("random"),
            "{err}"
        );
        let priors = base().replace("node:   ", "node:\n  acting: {warmup: priors}\n");
        let err = Config::from_yaml(&priors, "x.yaml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("needs a prior"), "{err}");
        let eval = base().replace(
            "node:   ",
            "node:\n  acting: {mode: deterministic, learn: false, warmup: zero}\n",
        );
        let c = Config::from_yaml(&eval, "x").unwrap();
        assert_eq!(c.node.acting.mode, crate::apc::ActMode::Deterministic);
        assert!(!c.node.acting.learn);
        assert_eq!(c.warmup(), Warmup::Zero);
    }

    #[test]
    fn a_wrongly_typed_value_is_an_error_naming_the_key() {
        let text = base().replace("batch_size: 256", "batch_size: many");
        let err = Config::from_yaml(&text, "x.yaml").unwrap_err().to_string();
        assert!(err.contains("batch_size"), "{err}");
    }

    /// The shipped configs a declaration is tested against.
    fn every_shipped() -> Vec<(String, Config)> {
        let mut names: Vec<String> = SHIPPED.iter().map(|s| s.to_string()).collect();
        names.extend(SHIPPED.iter().map(|s| format!("paper/{s}")));
        names.push("arm3.yaml".into()); // the example of a robot of its own (docs/ROBOTS.md)
        names
            .into_iter()
            .map(|n| {
                let c = Config::load(shipped(&n)).unwrap();
                (n, c)
            })
            .collect()
    }

    #[test]
    fn every_key_of_every_shipped_config_is_declared_once_and_every_declaration_is_a_key() {
        let mut seen = std::collections::BTreeSet::new();
        for (name, c) in every_shipped() {
            let v = serde_yaml::to_value(&c).unwrap();
            for (leaf, _) in keys::leaves(&v) {
                let n = keys::KEYS.iter().filter(|k| k.covers(&leaf)).count();
                assert_eq!(
                    n, 1,
                    "{leaf} ({name}) has {n} declarations in src/config/keys.rs"
                );
                seen.insert(keys::find(&leaf).unwrap().key);
            }
        }
        for k in keys::KEYS {
            assert!(
                seen.contains(k.key),
                "{} is declared but no config has it",
                k.key
            );
        }
    }

    #[test]
    fn a_declared_range_is_the_range_the_check_enforces() {
        // Each declared bound, and a value just past it, through the whole check.
        let base = Config::load(shipped("pointmaze.yaml")).unwrap();
        for k in keys::KEYS.iter().filter(|k| k.range != keys::Range::Any) {
            let mut v = serde_yaml::to_value(&base).unwrap();
            let leaf = keys::leaves(&v)
                .into_iter()
                .find(|(l, x)| k.covers(l) && (x.is_number() || x.is_null() || x.is_sequence()))
                .map(|(l, _)| l)
                .unwrap_or_else(|| panic!("{}: no numeric leaf", k.key));
            let past = match k.range {
                keys::Range::AtLeast(lo) => lo - 1.0,
                keys::Range::Positive | keys::Range::OpenClosed(..) => 0.0,
                keys::Range::NonNegative => -1.0,
                keys::Range::Closed(_, hi) | keys::Range::ClosedOpen(_, hi) => hi + 1.0,
                keys::Range::OffOr(lo, _) => lo / 2.0,
                keys::Range::Any => unreachable!(),
            };
            let slot = leaf
                .split('.')
                .try_fold(&mut v, |v, part| v.get_mut(part))
                .unwrap();
            // an integer key gets an integer (serde refuses 0.0 for a u64)
            let past_value: serde_yaml::Value = if past.fract() == 0.0 && past >= 0.0 {
                (past as u64).into()
            } else {
                past.into()
            };
            *slot = if slot.is_sequence() {
                serde_yaml::Value::Sequence(vec![past_value])
            } else {
                past_value
            };
            let err = serde_yaml::from_value::<Config>(v)
                .map_err(|e| e.to_string())
                .and_then(|c| c.validate("x.yaml").map_err(|e| e.to_string()));
            match err {
                Err(e) => assert!(e.contains(&leaf), "{leaf} = {past}: {e}"),
                Ok(()) => panic!("{leaf} = {past} passed the check"),
            }
        }
    }

    #[test]
    fn docs_config_md_is_the_declared_key_reference() {
        let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/CONFIG.md"))
            .unwrap();
        let configs: Vec<(String, serde_json::Value)> = SHIPPED
            .iter()
            .map(|s| {
                let c = Config::load(shipped(s)).unwrap();
                (
                    s.trim_end_matches(".yaml").to_string(),
                    serde_json::to_value(&c).unwrap(),
                )
            })
            .collect();
        let defaults = serde_json::to_value(Config::defaults_for(
            Config::load(shipped("pointmaze.yaml")).unwrap().task,
        ))
        .unwrap();
        let begin = "<!-- keys: apc check --keys config/pointmaze.yaml config/franka_kitchen.yaml config/car_racing.yaml -->\n";
        let end = "<!-- end of keys -->";
        let start = doc
            .find(begin)
            .expect("docs/CONFIG.md has the keys' begin marker")
            + begin.len();
        let stop = doc[start..].find(end).expect("and their end marker") + start;
        assert!(
            doc[start..stop] == keys::markdown(&defaults, &configs),
            "docs/CONFIG.md's key tables are not the declarations': regenerate them with \
             `apc check --keys config/pointmaze.yaml config/franka_kitchen.yaml config/car_racing.yaml`"
        );
    }

    #[test]
    fn the_resolved_config_round_trips_through_yaml() {
        for name in SHIPPED.iter().chain(&["arm3.yaml"]) {
            let c = Config::load(shipped(name)).unwrap();
            let back = Config::from_yaml(&c.to_yaml(), "resolved")
                .unwrap_or_else(|e| panic!("{name}: {e}\n{}", c.to_yaml()));
            assert_eq!(back, c, "{name}");
        }
    }
}
