//! ROS 2 command-line arguments (`--ros-args ... [--]`), as rcl defines them, for `apc run`:
//! parsing, and applying them to a [`Config`].
//!
//! Written here because the node speaks DDS through ros2-client, which has no rcl and so no
//! argument parser, and no Rust crate parses rcl's grammar. What it takes:
//! - `-r` / `--remap` `__node:=NAME`, `__ns:=/NS` (`__name:=` too), `from:=to` topic remaps, and
//!   node-targeted ones `NODE:from:=to` (applied only when NODE is this node's name);
//! - `-p` / `--param` `name:=value` (the value is YAML, as rcl reads it) and
//!   `--params-file FILE` (the standard `/**: ros__parameters:` file; node keys `/**`, `NAME`,
//!   `/NAME`, `/NS/NAME`, `/**/NAME` apply): a parameter is a config value under its dotted
//!   key (`apc.eta`, `node.watchdog_timeout_ms`; ROS 2's `use_sim_time` is
//!   `node.use_sim_time`), files first, then `-p` in order, and the result is validated like a
//!   config file;
//! - `--log-level LEVEL` or `--log-level NAME:=LEVEL` (debug, info, warn, error, fatal);
//! - `--enable-stdout-logs` / `--disable-stdout-logs`.
//!
//! - `-e` / `--enclave /NAME`: the DDS Security enclave ([`super::security`]).
//!
//! Everything else rcl knows but apc_rl does not do (a log config file, rosout and
//! external-library switches) and anything rcl does not know is an error that names it.

use crate::config::{Config, ConfigError};
use serde_yaml::Value;
use std::path::{Path, PathBuf};

/// A bad ROS argument or parameter: what was wrong, named.
#[derive(Debug, thiserror::Error)]
pub enum RosArgsError {
    /// The command line does not follow rcl's grammar.
    #[error("--ros-args: {0}")]
    Syntax(String),
    /// A parameter names no config value, or its value does not fit.
    #[error("--ros-args: parameter `{name}`: {reason}")]
    Parameter {
        /// The dotted key.
        name: String,
        /// Why it was refused.
        reason: String,
    },
    /// A `--params-file` cannot be read or parsed.
    #[error("--ros-args --params-file {file}: {reason}")]
    ParamsFile {
        /// The file.
        file: String,
        /// Why.
        reason: String,
    },
    /// The config with the arguments applied is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// One `-r` rule.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Remap {
    /// `NODE:` of a node-targeted rule.
    pub node: Option<String>,
    /// The name to match.
    pub from: String,
    /// Its replacement.
    pub to: String,
}

/// Where a parameter came from, for error messages and the log.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamSource {
    /// `-p name:=value`.
    CommandLine,
    /// `--params-file FILE`.
    File(PathBuf),
}

/// The parsed ROS arguments.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RosArgs {
    /// `-r __node:=NAME`.
    pub node_name: Option<String>,
    /// `-r __ns:=/NS`.
    pub namespace: Option<String>,
    /// Topic remaps, in order.
    pub remaps: Vec<Remap>,
    /// `-p name:=value`, in order.
    pub params: Vec<(String, Value)>,
    /// `--params-file FILE`, in order.
    pub params_files: Vec<PathBuf>,
    /// `--log-level`: `(None, level)` for the default, `(Some(logger), level)` for one logger.
    pub log_levels: Vec<(Option<String>, String)>,
    /// `--disable-stdout-logs` (false) / `--enable-stdout-logs` (true); last one wins.
    pub stdout_logs: Option<bool>,
    /// `-e` / `--enclave /NAME`: the DDS Security enclave (`ROS_SECURITY_ENCLAVE_OVERRIDE` wins).
    pub enclave: Option<String>,
}

/// Splits a command line into its non-ROS arguments and its ROS arguments: everything between a
/// `--ros-args` and the next `--` (or the end), as rcl does; several `--ros-args` blocks may
/// appear. The returned non-ROS arguments keep their order.
pub fn split(args: Vec<String>) -> (Vec<String>, Vec<String>) {
    let mut plain = Vec::new();
    let mut ros = Vec::new();
    let mut in_ros = false;
    for a in args {
        if a == "--ros-args" {
            in_ros = true;
        } else if in_ros && a == "--" {
            in_ros = false;
        } else if in_ros {
            ros.push(a);
        } else {
            plain.push(a);
        }
    }
    (plain, ros)
}

impl RosArgs {
    /// Parses the arguments of `--ros-args` blocks (without the `--ros-args` markers).
    pub fn parse(args: &[String]) -> Result<Self, RosArgsError> {
        let mut out = Self::default();
        let mut it = args.iter();
        while let Some(flag) = it.next() {
            let mut value = |what: &str| {
                it.next()
                    .cloned()
                    .ok_or_else(|| RosArgsError::Syntax(format!("{flag} needs {what}")))
            };
            match flag.as_str() {
                "-r" | "--remap" => out.remap(&value("a rule from:=to")?)?,
                "-p" | "--param" => {
                    let rule = value("name:=value")?;
                    let (name, raw) = rule.split_once(":=").ok_or_else(|| {
                        RosArgsError::Syntax(format!("-p {rule}: expected name:=value"))
                    })?;
                    if name.is_empty() {
                        return Err(RosArgsError::Syntax(format!("-p {rule}: empty name")));
                    }
                    let parsed: Value =
                        serde_yaml::from_str(raw).map_err(|e| RosArgsError::Parameter {
                            name: name.into(),
                            reason: format!("`{raw}` is not a YAML value: {e}"),
                        })?;
                    out.params.push((name.to_string(), parsed));
                }
                "--params-file" => out.params_files.push(value("a file")?.into()),
                "--log-level" => {
                    let rule = value("a level")?;
                    let (logger, level) = match rule.split_once(":=") {
                        Some((l, v)) => (Some(l.to_string()), v),
                        None => (None, rule.as_str()),
                    };
                    let level = level.to_ascii_lowercase();
                    if !["debug", "info", "warn", "error", "fatal", "unset"].contains(&&*level) {
                        return Err(RosArgsError::Syntax(format!(
                            "--log-level {rule}: expected debug, info, warn, error or fatal"
                        )));
                    }
                    out.log_levels.push((logger, level));
                }
                "--enable-stdout-logs" => out.stdout_logs = Some(true),
                "--disable-stdout-logs" => out.stdout_logs = Some(false),
                "-e" | "--enclave" => {
                    let name = value("an enclave, like /apc")?;
                    if !name.starts_with('/') {
                        return Err(RosArgsError::Syntax(format!(
                            "{flag} {name}: an enclave is absolute, like /apc"
                        )));
                    }
                    out.enclave = Some(name);
                }
                "--log-config-file" | "--log-file-name" => {
                    return Err(RosArgsError::Syntax(format!(
                        "{flag}: apc run logs with tracing to stderr, not through rcl's logger; \
                         use --log-level or RUST_LOG"
                    )));
                }
                "--enable-rosout-logs"
                | "--disable-rosout-logs"
                | "--enable-external-lib-logs"
                | "--disable-external-lib-logs" => {
                    return Err(RosArgsError::Syntax(format!(
                        "{flag} is not supported by apc run"
                    )));
                }
                other => {
                    return Err(RosArgsError::Syntax(format!(
                        "unknown ROS argument `{other}` (apc run takes -r, -p, --params-file, \
                         --log-level, --enable-stdout-logs, --disable-stdout-logs)"
                    )));
                }
            }
        }
        Ok(out)
    }

    fn remap(&mut self, rule: &str) -> Result<(), RosArgsError> {
        let (lhs, to) = rule
            .split_once(":=")
            .ok_or_else(|| RosArgsError::Syntax(format!("-r {rule}: expected from:=to")))?;
        // `node:from` targets one node; a `~` or `/` starts a name, never a node prefix.
        let (node, from) = match lhs.split_once(':') {
            Some((n, f)) if !n.is_empty() && !n.contains(['/', '~']) => (Some(n.to_string()), f),
            _ => (None, lhs),
        };
        if from.is_empty() || to.is_empty() {
            return Err(RosArgsError::Syntax(format!("-r {rule}: empty name")));
        }
        match from {
            "__node" | "__name" => {
                if node.is_none() {
                    self.node_name = Some(to.to_string());
                }
            }
            "__ns" => {
                if node.is_none() {
                    // rcl makes a relative namespace absolute
                    self.namespace = Some(if to.starts_with('/') {
                        to.to_string()
                    } else {
                        format!("/{to}")
                    });
                }
            }
            f if f.starts_with("__") => {
                return Err(RosArgsError::Syntax(format!(
                    "-r {rule}: unknown special name `{f}` (__node, __ns)"
                )));
            }
            _ => self.remaps.push(Remap {
                node,
                from: from.to_string(),
                to: to.to_string(),
            }),
        }
        Ok(())
    }

    /// Applies the arguments to `config`: name and namespace, remaps (those targeting this node),
    /// parameters from files then from `-p`; validates the result. Returns the log lines that
    /// say what changed.
    pub fn apply(&self, config: &mut Config) -> Result<Vec<String>, RosArgsError> {
        let mut log = Vec::new();
        let mut value = serde_yaml::to_value(&*config).map_err(|e| RosArgsError::Parameter {
            name: "(config)".into(),
            reason: e.to_string(),
        })?;
        let mut params: Vec<(String, Value, ParamSource)> = Vec::new();
        // The node's name and namespace decide which params-file sections apply.
        let name = self.node_name.clone().unwrap_or(config.node.name.clone());
        let ns = match &self.namespace {
            Some(ns) if ns == "/" => String::new(),
            Some(ns) => ns.clone(),
            None => config.node.namespace.clone(),
        };
        for file in &self.params_files {
            for (k, v) in read_params_file(file, &ns, &name)? {
                params.push((k, v, ParamSource::File(file.clone())));
            }
        }
        for (k, v) in &self.params {
            params.push((k.clone(), v.clone(), ParamSource::CommandLine));
        }
        for (key, v, source) in params {
            // ROS 2's global parameter is the config's node.use_sim_time
            let key = if key == "use_sim_time" {
                "node.use_sim_time".to_string()
            } else {
                key
            };
            set_value(&mut value, &key, v.clone())?;
            // Type-check each value on its own, so that an error names its key.
            if let Err(e) = serde_yaml::from_value::<Config>(value.clone()) {
                return Err(RosArgsError::Parameter {
                    name: key,
                    reason: e.to_string(),
                });
            }
            log.push(format!(
                "parameter {key} = {} ({})",
                serde_yaml::to_string(&v).unwrap_or_default().trim(),
                match source {
                    ParamSource::CommandLine => "-p".to_string(),
                    ParamSource::File(f) => f.display().to_string(),
                }
            ));
        }
        let mut updated: Config =
            serde_yaml::from_value(value).map_err(|e| RosArgsError::Parameter {
                name: "(parameters)".into(),
                reason: e.to_string(),
            })?;
        if let Some(n) = &self.node_name {
            updated.node.name = n.clone();
            log.push(format!("node name {n} (-r __node)"));
        }
        if self.namespace.is_some() {
            updated.node.namespace = ns.clone();
            log.push(format!(
                "namespace {} (-r __ns)",
                if ns.is_empty() { "/" } else { &ns }
            ));
        }
        for r in &self.remaps {
            if r.node.as_deref().is_none_or(|n| n == updated.node.name) {
                updated.node.remap.insert(r.from.clone(), r.to.clone());
                log.push(format!("remap {} -> {}", r.from, r.to));
            }
        }
        updated.validate("--ros-args")?;
        *config = updated;
        Ok(log)
    }

    /// The tracing filter directive `--log-level` asks for (`None`: not given). A named logger
    /// other than this node's applies to nothing here and is ignored, as rcl ignores loggers
    /// that do not exist.
    pub fn log_filter(&self, node_name: &str) -> Option<String> {
        let level = self
            .log_levels
            .iter()
            .rev()
            .find(|(logger, _)| logger.as_deref().is_none_or(|l| l == node_name))?;
        Some(
            match level.1.as_str() {
                "fatal" => "error",
                "unset" => "info",
                l => l,
            }
            .to_string(),
        )
    }
}

/// Sets the config value at dotted `key` in the config's YAML form; the key must exist (a
/// parameter is a config value).
pub(crate) fn set_value(root: &mut Value, key: &str, v: Value) -> Result<(), RosArgsError> {
    let mut at = root;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let map = at.as_mapping_mut().ok_or_else(|| RosArgsError::Parameter {
            name: key.into(),
            reason: format!("`{}` is not a section", parts[..i].join(".")),
        })?;
        let k = Value::String((*part).to_string());
        let known: Vec<String> = map
            .keys()
            .filter_map(|k| k.as_str().map(String::from))
            .collect();
        let Some(slot) = map.get_mut(&k) else {
            return Err(RosArgsError::Parameter {
                name: key.into(),
                reason: format!(
                    "the config has no `{part}` here (expected one of: {})",
                    known.join(", ")
                ),
            });
        };
        if i + 1 == parts.len() {
            if slot.is_mapping() && !v.is_mapping() {
                return Err(RosArgsError::Parameter {
                    name: key.into(),
                    reason: "is a section: set its keys (e.g. a.b.c:=value)".into(),
                });
            }
            *slot = v;
            return Ok(());
        }
        at = slot;
    }
    Ok(())
}

/// The parameters of `file` that apply to the node `/ns/name`, flattened to dotted keys.
fn read_params_file(
    file: &Path,
    ns: &str,
    name: &str,
) -> Result<Vec<(String, Value)>, RosArgsError> {
    let err = |reason: String| RosArgsError::ParamsFile {
        file: file.display().to_string(),
        reason,
    };
    let text = std::fs::read_to_string(file).map_err(|e| err(e.to_string()))?;
    let doc: Value = serde_yaml::from_str(&text).map_err(|e| err(e.to_string()))?;
    let nodes = doc
        .as_mapping()
        .ok_or_else(|| err("expected a mapping of node names (e.g. /**:)".into()))?;
    let fqn = format!("{ns}/{name}");
    let mut out = Vec::new();
    for (node, section) in nodes {
        let node = node
            .as_str()
            .ok_or_else(|| err("node names must be strings".into()))?;
        let applies = node == "/**"
            || node == name
            || node == fqn
            || node == format!("/**/{name}")
            || (ns.is_empty() && node == format!("/{name}"));
        if !applies {
            continue;
        }
        let params = section
            .as_mapping()
            .and_then(|m| m.get(Value::String("ros__parameters".into())))
            .ok_or_else(|| err(format!("`{node}` has no ros__parameters")))?;
        flatten("", params, &mut out);
    }
    Ok(out)
}

/// `{a: {b: 1}}` -> `("a.b", 1)`; lists and scalars are values.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    match v.as_mapping() {
        Some(m) if !m.is_empty() => {
            for (k, child) in m {
                let k = match k {
                    Value::String(s) => s.clone(),
                    other => serde_yaml::to_string(other)
                        .unwrap_or_default()
                        .trim()
                        .into(),
                };
                let key = if prefix.is_empty() {
                    k
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, child, out);
            }
        }
        _ => out.push((prefix.to_string(), v.clone())),
    }
}

#[cfg(test)]
mod tests;
