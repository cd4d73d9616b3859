//! The node's mode: one explicit state machine for whether it acts on its observations, beside
//! the lifecycle's (`ros::lifecycle::machine`, rclcpp_lifecycle's states, which says what a
//! `~/change_state` call may do). The lifecycle's transitions and the software stop
//! (`node.enable`) are its events; the control loop asks it only whether to act.
//!
//! | mode | commands | steps stored, learning |
//! |---|---|---|
//! | `unconfigured` | none (no topics) | no learner |
//! | `waiting` (configured, not active) | zero | no, paused |
//! | `stopped` (active, the software stop holds it) | zero | no |
//! | `enabled` (active, enabled) | the policy's | yes |
//! | `faulted` (the learner died, a checkpoint failed) | zero, then the run ends | no |
//!
//! An unmanaged node goes through `configure` and `activate` as it starts; cleanup and
//! shutdown release it from any mode but `faulted`. A fault is final; an event the mode does
//! not take is refused with its name, the mode unchanged.

use std::fmt;

/// Where the node stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Mode {
    Unconfigured,
    Waiting,
    Stopped,
    Enabled,
    Faulted,
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Unconfigured => "unconfigured",
            Self::Waiting => "waiting",
            Self::Stopped => "stopped",
            Self::Enabled => "enabled",
            Self::Faulted => "faulted",
        })
    }
}

/// What changes the mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum ModeEvent {
    Configure,
    Activate,
    Deactivate,
    /// Cleanup or shutdown: the learner and the topics released.
    Release,
    /// The software stop's state (`node.enable`): whether it allows acting.
    Enable(bool),
    Fault,
}

/// The mode after `event` in `mode`, with the software stop at `enable` (its value after the
/// event); `Err` names an event the mode does not take.
fn next(mode: Mode, enable: bool, event: ModeEvent) -> Result<Mode, String> {
    use Mode::*;
    use ModeEvent::*;
    let active = |enable: bool| if enable { Enabled } else { Stopped };
    Ok(match (mode, event) {
        (Faulted, _) => Faulted,
        (_, Fault) => Faulted,
        (Unconfigured, Configure) => Waiting,
        (Waiting, Activate) => active(enable),
        (Stopped | Enabled, Deactivate) => Waiting,
        (_, Release) => Unconfigured,
        (Stopped | Enabled, Enable(e)) => active(e),
        (m, Enable(_)) => m,
        (m, e) => return Err(format!("the node is {m}: {e:?} does not apply")),
    })
}

/// The node's mode and the software stop's latest state.
#[derive(Debug)]
pub(super) struct NodeMode {
    mode: Mode,
    enable: bool,
}

impl NodeMode {
    /// A node just configured, the software stop at `enable`.
    pub(super) fn configured(enable: bool) -> Self {
        let mut m = Self {
            mode: Mode::Unconfigured,
            enable,
        };
        m.on(ModeEvent::Configure);
        m
    }

    /// Applies `event`; a change is logged (debug), a refused event too (warning).
    pub(super) fn on(&mut self, event: ModeEvent) -> Mode {
        if let ModeEvent::Enable(e) = event {
            self.enable = e;
        }
        match next(self.mode, self.enable, event) {
            Ok(m) if m != self.mode => {
                tracing::debug!("mode: {} -> {m} ({event:?})", self.mode);
                self.mode = m;
            }
            Ok(_) => {}
            Err(why) => tracing::warn!("{why}"),
        }
        self.mode
    }

    /// Acts on its observations (and stores the steps): enabled.
    pub(super) fn acting(&self) -> bool {
        self.mode == Mode::Enabled
    }

    /// Active (lifecycle): enabled or stopped.
    pub(super) fn active(&self) -> bool {
        matches!(self.mode, Mode::Enabled | Mode::Stopped)
    }

    /// The software stop allows acting.
    pub(super) fn enabled(&self) -> bool {
        self.enable
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Mode::*;
    use ModeEvent::*;

    #[test]
    fn a_node_acts_only_when_active_and_enabled() {
        let mut m = NodeMode::configured(true);
        assert_eq!(m.mode, Waiting);
        assert!(!m.acting() && !m.active());
        assert_eq!(m.on(Activate), Enabled);
        assert!(m.acting() && m.active());
        assert_eq!(m.on(Enable(false)), Stopped);
        assert!(!m.acting() && m.active() && !m.enabled());
        assert_eq!(m.on(Enable(true)), Enabled);
        assert_eq!(m.on(Deactivate), Waiting);
        assert!(!m.acting());
        assert_eq!(m.on(Release), Unconfigured);
    }

    #[test]
    fn the_software_stop_is_remembered_while_waiting() {
        // a stop that comes before activation holds the node once it is activated
        let mut m = NodeMode::configured(true);
        assert_eq!(m.on(Enable(false)), Waiting);
        assert_eq!(m.on(Activate), Stopped);
        assert_eq!(m.on(Deactivate), Waiting);
        assert_eq!(m.on(Enable(true)), Waiting);
        assert_eq!(m.on(Activate), Enabled);
        // required and never yet enabled: activated into stopped
        let mut m = NodeMode::configured(false);
        assert_eq!(m.on(Activate), Stopped);
    }

    #[test]
    fn a_fault_is_final_and_an_event_out_of_place_is_refused() {
        let mut m = NodeMode::configured(true);
        m.on(Activate);
        assert_eq!(m.on(Fault), Faulted);
        for e in [Activate, Deactivate, Release, Enable(true), Configure] {
            assert_eq!(m.on(e), Faulted, "{e:?}");
        }
        assert!(!m.acting() && !m.active());
        // events a mode does not take leave it as it is
        assert!(
            next(Waiting, true, Deactivate)
                .unwrap_err()
                .contains("waiting")
        );
        assert!(next(Enabled, true, Activate).is_err());
        assert_eq!(
            next(Enabled, true, Release),
            Ok(Unconfigured),
            "shutdown from active"
        );
        assert!(next(Unconfigured, true, Activate).is_err());
        let mut m = NodeMode::configured(true);
        assert_eq!(m.on(Deactivate), Waiting);
    }
}
