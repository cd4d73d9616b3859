//! The run config as ROS 2 parameters: every config value is declared on the node under its
//! dotted key (`apc.eta`, `node.watchdog_timeout_ms`, `sac.actor_hidden`), so `ros2 param list /
//! get` and any parameter client see the settings the node runs with. A few may be set at run
//! time (those [`keys::KEYS`] declares settable); each change is validated as the config file is and logged. The rest are
//! read-only: a change would need a restart (networks, topics, priors), and setting one is
//! refused with that reason.
//!
//! ros2-client serves the parameter services and keeps the values; this module says which values
//! exist, their ROS types, and which changes are allowed.

use super::args::set_value;
use crate::config::{Config, keys};
use ros2_client::ParameterValue;
use ros2_client::parameters::{NumericRange, ParameterDescriptor};
use serde_yaml::Value;

/// Whether `name` may be set at run time (declared so in [`keys::KEYS`]).
pub fn settable(name: &str) -> bool {
    keys::settable().any(|(n, _)| n == name)
}

/// What `ros2 param describe` shows for the parameter `name` holding `value`: its key's
/// meaning, its range (as a ROS range where the range is closed), whether it is read-only
/// while the node runs and, if not, what a change does ([`keys::KEYS`]).
pub fn descriptor(name: &str, value: &ParameterValue) -> ParameterDescriptor {
    let Some(key) = keys::find(name) else {
        return ParameterDescriptor::from_value(name, value);
    };
    let integer = matches!(
        value,
        ParameterValue::Integer(_) | ParameterValue::IntegerArray(_)
    );
    let range = match (key.range, integer) {
        (keys::Range::Closed(lo, hi), true) => NumericRange::IntegerRange {
            from_value: lo as i64,
            to_value: hi as i64,
            step: 0,
        },
        (keys::Range::AtLeast(lo), true) => NumericRange::IntegerRange {
            from_value: lo as i64,
            to_value: i64::MAX,
            step: 0,
        },
        (keys::Range::Closed(lo, hi), false) => NumericRange::FloatingPointRange {
            from_value: lo,
            to_value: hi,
            step: 0.0,
        },
        _ => NumericRange::NotSpecified,
    };
    let mut constraints = match key.range {
        keys::Range::Any => String::new(),
        r => format!("must {}", r.phrase()),
    };
    if let Some(effect) = key.settable {
        if !constraints.is_empty() {
            constraints.push_str("; ");
        }
        constraints.push_str(&format!("settable at run time: {effect}"));
    }
    ParameterDescriptor {
        name: name.to_string(),
        param_type: value.to_parameter_type(),
        description: key.meaning.to_string(),
        additional_constraints: constraints,
        read_only: key.settable.is_none(),
        dynamic_typing: false,
        range,
    }
}

/// Every config value as `(dotted key, ROS parameter value)`. Values ROS parameters cannot hold
/// (lists of sections such as `apc.priors`, empty lists and sections) are not declared.
pub fn declared(config: &Config) -> Vec<(String, ParameterValue)> {
    let mut out = Vec::new();
    if let Ok(v) = serde_yaml::to_value(config) {
        leaves("", &v, &mut out);
    }
    out
}

fn leaves(prefix: &str, v: &Value, out: &mut Vec<(String, ParameterValue)>) {
    match v {
        Value::Mapping(m) => {
            for (k, child) in m {
                if let Some(k) = k.as_str() {
                    let key = if prefix.is_empty() {
                        k.to_string()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    leaves(&key, child, out);
                }
            }
        }
        Value::Tagged(t) => leaves(prefix, &t.value, out),
        other => {
            if let Some(p) = to_parameter(other) {
                out.push((prefix.to_string(), p));
            }
        }
    }
}

/// A YAML value as a ROS parameter value (`None`: not representable).
pub fn to_parameter(v: &Value) -> Option<ParameterValue> {
    Some(match v {
        Value::Null => ParameterValue::NotSet,
        Value::Bool(b) => ParameterValue::Boolean(*b),
        Value::Number(n) if n.is_i64() || n.is_u64() => ParameterValue::Integer(n.as_i64()?),
        Value::Number(n) => ParameterValue::Double(n.as_f64()?),
        Value::String(s) => ParameterValue::String(s.clone()),
        Value::Sequence(items) if items.is_empty() => return None,
        Value::Sequence(items) => {
            if items.iter().all(Value::is_bool) {
                ParameterValue::BooleanArray(items.iter().filter_map(Value::as_bool).collect())
            } else if items.iter().all(|i| i.is_i64() || i.is_u64()) {
                ParameterValue::IntegerArray(items.iter().filter_map(Value::as_i64).collect())
            } else if items.iter().all(Value::is_number) {
                ParameterValue::DoubleArray(items.iter().filter_map(Value::as_f64).collect())
            } else if items.iter().all(Value::is_string) {
                ParameterValue::StringArray(
                    items
                        .iter()
                        .filter_map(|i| i.as_str().map(String::from))
                        .collect(),
                )
            } else {
                return None;
            }
        }
        Value::Mapping(_) | Value::Tagged(_) => return None,
    })
}

/// The config's value of the parameter `name`, if it is one.
pub fn current(config: &Config, name: &str) -> Option<ParameterValue> {
    let mut v = serde_yaml::to_value(config).ok()?;
    for part in name.split('.') {
        v = match v {
            Value::Tagged(t) => t.value,
            other => other,
        };
        v = v
            .as_mapping()?
            .get(Value::String(part.to_string()))?
            .clone();
    }
    to_parameter(&v)
}

fn to_yaml(p: &ParameterValue) -> Value {
    match p {
        ParameterValue::NotSet => Value::Null,
        ParameterValue::Boolean(b) => Value::Bool(*b),
        ParameterValue::Integer(i) => Value::Number((*i).into()),
        ParameterValue::Double(d) => Value::Number((*d).into()),
        ParameterValue::String(s) => Value::String(s.clone()),
        ParameterValue::ByteArray(b) => {
            Value::Sequence(b.iter().map(|x| Value::Number((*x).into())).collect())
        }
        ParameterValue::BooleanArray(b) => {
            Value::Sequence(b.iter().map(|x| Value::Bool(*x)).collect())
        }
        ParameterValue::IntegerArray(b) => {
            Value::Sequence(b.iter().map(|x| Value::Number((*x).into())).collect())
        }
        ParameterValue::DoubleArray(b) => {
            Value::Sequence(b.iter().map(|x| Value::Number((*x).into())).collect())
        }
        ParameterValue::StringArray(b) => {
            Value::Sequence(b.iter().map(|x| Value::String(x.clone())).collect())
        }
    }
}

/// The config with `name` set to `value`, if that change is allowed at run time and the result
/// is a valid config; otherwise the reason, as a parameter client shows it.
pub fn check(config: &Config, name: &str, value: &ParameterValue) -> Result<Config, String> {
    // Declaring a parameter with the config's own value (which ros2-client validates too), or
    // setting one to what it is, changes nothing.
    if current(config, name).as_ref() == Some(value) {
        return Ok(config.clone());
    }
    if !settable(name) {
        let list: Vec<&str> = keys::settable().map(|(n, _)| n).collect();
        return Err(format!(
            "{name} is read-only while the node runs (a change needs a restart: set it in the \
             config or with --ros-args -p); settable: {}",
            list.join(", ")
        ));
    }
    let mut v = serde_yaml::to_value(config).map_err(|e| e.to_string())?;
    set_value(&mut v, name, to_yaml(value)).map_err(|e| e.to_string())?;
    let updated: Config = serde_yaml::from_value(v).map_err(|e| format!("{name}: {e}"))?;
    updated.validate("parameter").map_err(|e| e.to_string())?;
    Ok(updated)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn maze() -> Config {
        Config::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/pointmaze.yaml"
        ))
        .unwrap()
    }

    #[test]
    fn every_scalar_and_list_of_the_config_is_declared_with_its_ros_type() {
        let c = maze();
        let d: std::collections::HashMap<String, ParameterValue> =
            declared(&c).into_iter().collect();
        assert_eq!(d["apc.eta"], ParameterValue::Double(c.apc.eta));
        assert_eq!(
            d["node.watchdog_timeout_ms"],
            ParameterValue::Integer(c.node.watchdog_timeout_ms as i64)
        );
        assert_eq!(d["node.name"], ParameterValue::String("apc".into()));
        assert_eq!(
            d["node.topics.odom.name"],
            ParameterValue::String("odom".into())
        );
        assert_eq!(
            d["sac.actor_hidden"],
            ParameterValue::IntegerArray(c.sac.actor_hidden.iter().map(|&x| x as i64).collect())
        );
        assert_eq!(d["node.checkpoint.dir"], ParameterValue::NotSet);
        assert!(
            !d.contains_key("apc.priors"),
            "an empty list has no ROS type"
        );
        assert!(d.len() > 60, "{}", d.len());
    }

    #[test]
    fn every_declared_parameter_is_a_declared_key() {
        for name in [
            "pointmaze.yaml",
            "franka_kitchen.yaml",
            "car_racing.yaml",
            "arm3.yaml",
        ] {
            let c = Config::load(format!("{}/config/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
            for (param, _) in declared(&c) {
                assert!(
                    keys::find(&param).is_some(),
                    "{param} ({name}) has no declaration"
                );
            }
        }
        assert!(settable("apc.eta") && !settable("sac.gamma"));
    }

    #[test]
    fn a_parameter_is_described_by_its_key_s_declaration() {
        let eta = descriptor("apc.eta", &ParameterValue::Double(1.0));
        assert!(
            eta.description.contains("arbitrator temperature"),
            "{}",
            eta.description
        );
        assert!(!eta.read_only);
        assert!(eta.additional_constraints.contains("> 0"));
        assert!(eta.additional_constraints.contains("settable at run time"));
        let chunk = descriptor("node.remote.chunk_kib", &ParameterValue::Integer(256));
        assert!(chunk.read_only);
        assert!(matches!(
            chunk.range,
            NumericRange::IntegerRange {
                from_value: 1,
                to_value: 1024,
                ..
            }
        ));
        let depth = descriptor("node.topics.odom.qos.depth", &ParameterValue::Integer(10));
        assert!(
            depth.description.contains("qos"),
            "a family's member: {}",
            depth.description
        );
    }

    #[test]
    fn settable_changes_are_validated_and_the_rest_are_read_only() {
        let c = maze();
        let updated = check(&c, "apc.eta", &ParameterValue::Double(0.25)).unwrap();
        assert_eq!(updated.apc.eta, 0.25);
        let updated = check(
            &c,
            "node.watchdog_timeout_ms",
            &ParameterValue::Integer(250),
        )
        .unwrap();
        assert_eq!(updated.node.watchdog_timeout_ms, 250);
        let err = check(&c, "apc.eta", &ParameterValue::Double(-1.0)).unwrap_err();
        assert!(err.contains("apc.eta"), "{err}");
        let err = check(&c, "node.watchdog_timeout_ms", &ParameterValue::Integer(0)).unwrap_err();
        assert!(err.contains("node.watchdog_timeout_ms"), "{err}");
        let err = check(&c, "sac.gamma", &ParameterValue::Double(0.9)).unwrap_err();
        assert!(
            err.contains("read-only") && err.contains("apc.eta"),
            "{err}"
        );
        // every declared value passes as it is (ros2-client validates declarations too)
        for (name, value) in declared(&c) {
            assert_eq!(check(&c, &name, &value).unwrap(), c, "{name}");
        }
    }
}
