//! The node's health as diagnostic_msgs/DiagnosticArray on `/diagnostics`, the topic ROS 2's
//! tools read (rqt_robot_monitor, diagnostic_aggregator): three statuses, each at the level a
//! ROS user expects (OK, WARN, ERROR), with the counts as key / values.
//! - `<node>: software stop`: OK while enabled, WARN while the zero command is held (by the
//!   stop, or because a lifecycle node is inactive).
//! - `<node>: inputs`: WARN when inputs were rejected or went stale since the last report (with
//!   the zero and limited command counts).
//! - `<node>: learner`: OK (warm-up / learning / paused), ERROR once the learner has died.
//! - `<node>: learner link` (`node.learner: remote` only): OK while the learner's heartbeat
//!   comes, WARN before the first, ERROR while it is lost; the snapshot's version and age, the
//!   steps held for the learner and dropped.

use crate::msgs::{DiagnosticArray, DiagnosticStatus, Header, KeyValue};
use crate::ros::fleet::robot::{LinkState, RemoteStats};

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
    /// A lifecycle node configured but not activated: the zero command held, learning paused.
    pub inactive: bool,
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
    /// `node.learner: remote`: the link to the learner.
    pub remote: Option<RemoteStats>,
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
    let stop = if h.inactive {
        status(
            WARN,
            "software stop",
            "inactive: zero command held until activated (lifecycle)".into(),
            vec![],
        )
    } else if h.enabled {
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
            if h.inactive {
                "paused (inactive)".into()
            } else if h.paused {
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
    let mut statuses = vec![stop, inputs, learner];
    if let Some(r) = &h.remote {
        let (level, message) = match r.link {
            LinkState::Up => (OK, format!("learner `{}`: connected", r.learner_id)),
            LinkState::Waiting => (WARN, format!("learner `{}`: not heard yet", r.learner_id)),
            LinkState::Lost => (ERROR, format!("learner `{}`: lost", r.learner_id)),
        };
        statuses.push(status(
            level,
            "learner link",
            message,
            vec![
                kv("snapshot_version", r.version.to_string()),
                kv(
                    "snapshot_age_s",
                    r.snapshot_age_s
                        .map_or("none".into(), |a| format!("{a:.2}")),
                ),
                kv("snapshots", r.snapshots.to_string()),
                kv("steps_held", r.held.to_string()),
                kv("steps_dropped", r.dropped.to_string()),
                kv("times_lost", r.lost_intervals_s.len().to_string()),
            ],
        ));
    }
    DiagnosticArray {
        header,
        status: statuses,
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

        let inactive = Health {
            inactive: true,
            ..healthy.clone()
        };
        let r = report("/apc", Header::default(), &inactive);
        assert_eq!((r.status[0].level, r.status[2].level), (WARN, OK));
        assert!(r.status[0].message.starts_with("inactive"));
        assert_eq!(r.status[2].message, "paused (inactive)");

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

    #[test]
    fn a_remote_robot_reports_its_learner_link() {
        let mut h = Health {
            enabled: true,
            remote: Some(RemoteStats {
                learner_id: "apc_learner".into(),
                link: LinkState::Lost,
                version: 42,
                snapshot_age_s: Some(3.5),
                ..RemoteStats::default()
            }),
            ..Health::default()
        };
        let r = report("/apc", Header::default(), &h);
        assert_eq!(r.status.len(), 4);
        let link = &r.status[3];
        assert_eq!(
            (link.level, link.name.as_str()),
            (ERROR, "apc: learner link")
        );
        assert!(link.message.contains("lost"));
        let value = |k: &str| {
            link.values
                .iter()
                .find(|v| v.key == k)
                .unwrap()
                .value
                .clone()
        };
        assert_eq!(
            (value("snapshot_version"), value("snapshot_age_s")),
            ("42".into(), "3.50".into())
        );
        h.remote.as_mut().unwrap().link = LinkState::Up;
        assert_eq!(report("/apc", Header::default(), &h).status[3].level, OK);
        h.remote = None;
        assert_eq!(
            report("/apc", Header::default(), &h).status.len(),
            3,
            "local: no link"
        );
    }
}
