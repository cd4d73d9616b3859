//! The node's health as diagnostic_msgs/DiagnosticArray on `/diagnostics`, the topic ROS 2's
//! tools read (rqt_robot_monitor, diagnostic_aggregator): three statuses, each at the level a
//! ROS user expects (OK, WARN, ERROR), with the counts as key / values.
//! - `<node>: software stop`: OK while enabled, WARN while the zero command is held.
//! - `<node>: inputs`: WARN when inputs were rejected or went stale since the last report (with
//!   the zero and limited command counts).
//! - `<node>: learner`: OK (warm-up / learning / paused), ERROR once the learner has died.

use crate::msgs::{DiagnosticArray, DiagnosticStatus, Header, KeyValue};

/// diagnostic_msgs/DiagnosticStatus levels.
pub const OK: u8 = 0;
/// Something to look at.
pub const WARN: u8 = 1;
/// Something is wrong.
pub const ERROR: u8 = 2;

/// What one report says.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Health {
    /// The software stop allows acting.
    pub enabled: bool,
    /// Inputs rejected, in all and since the last report.
    pub rejected: (u64, u64),
    /// Times inputs went stale, in all and since the last report.
    pub stale: (u64, u64),
    /// Zero commands published.
    pub zero_commands: u64,
    /// Commands cut by `node.command.limits`.
    pub limited: u64,
    /// Environment steps and update rounds.
    pub steps: u64,
    /// Update rounds.
    pub update_rounds: u64,
    /// The warm-up is over.
    pub learning: bool,
    /// `~/set_learning false`.
    pub paused: bool,
    /// Why the learner died, if it has.
    pub learner_failure: Option<String>,
}

/// The DiagnosticArray of node `fqn` (e.g. `/apc`) stamped `header`.
pub fn report(fqn: &str, header: Header, h: &Health) -> DiagnosticArray {
    let kv = |k: &str, v: String| KeyValue {
        key: k.into(),
        value: v,
    };
    let status = |level: u8, what: &str, message: String, values: Vec<KeyValue>| DiagnosticStatus {
        level,
        name: format!("{}: {what}", fqn.trim_start_matches('/')),
        message,
        hardware_id: fqn.to_string(),
        values,
    };
    let stop = if h.enabled {
        status(OK, "software stop", "enabled".into(), vec![])
    } else {
        status(
            WARN,
            "software stop",
            "stopped: zero command held (~/enable)".into(),
            vec![],
        )
    };
    let (rejected, new_rejected) = h.rejected;
    let (stale, new_stale) = h.stale;
    let inputs = status(
        if new_rejected + new_stale > 0 {
            WARN
        } else {
            OK
        },
        "inputs",
        if new_rejected + new_stale > 0 {
            format!("{new_rejected} rejected, {new_stale} stale since the last report")
        } else {
            "ok".into()
        },
        vec![
            kv("rejected", rejected.to_string()),
            kv("stale", stale.to_string()),
            kv("zero_commands", h.zero_commands.to_string()),
            kv("limited_commands", h.limited.to_string()),
        ],
    );
    let learner = match &h.learner_failure {
        Some(why) => status(ERROR, "learner", why.clone(), vec![]),
        None => status(
            OK,
            "learner",
            if h.paused {
                "paused (~/set_learning)".into()
            } else if h.learning {
                "learning".into()
            } else {
                "warm-up".into()
            },
            vec![
                kv("steps", h.steps.to_string()),
                kv("update_rounds", h.update_rounds.to_string()),
            ],
        ),
    };
    DiagnosticArray {
        header,
        status: vec![stop, inputs, learner],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_follow_the_node_s_state() {
        let healthy = Health {
            enabled: true,
            learning: true,
            ..Health::default()
        };
        let r = report("/robot1/apc", Header::default(), &healthy);
        let levels: Vec<u8> = r.status.iter().map(|s| s.level).collect();
        assert_eq!(levels, [OK, OK, OK]);
        assert_eq!(r.status[0].name, "robot1/apc: software stop");
        assert_eq!(r.status[2].message, "learning");

        let troubled = Health {
            enabled: false,
            rejected: (7, 2),
            stale: (1, 0),
            learner_failure: Some("the learner thread panicked: boom".into()),
            ..Health::default()
        };
        let r = report("/apc", Header::default(), &troubled);
        let levels: Vec<u8> = r.status.iter().map(|s| s.level).collect();
        assert_eq!(levels, [WARN, WARN, ERROR]);
        assert_eq!(
            r.status[1].message,
            "2 rejected, 0 stale since the last report"
        );
        assert_eq!(r.status[1].values[0].value, "7");
        assert!(r.status[2].message.contains("boom"));
    }
}
