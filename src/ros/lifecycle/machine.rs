//! The managed node's state machine, pure: rcl_lifecycle's default states and transitions
//! (ids and labels as lifecycle_msgs numbers and rcl_lifecycle names them), which primary
//! transition a request starts from a state, and where a transition state goes on its
//! callback's outcome. No DDS, no clock: the servers and the control loop use it
//! ([`super::Lifecycle`]).

/// A state of the node (lifecycle_msgs/msg/State's constants).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum State {
    Unknown = 0,
    Unconfigured = 1,
    Inactive = 2,
    Active = 3,
    Finalized = 4,
    Configuring = 10,
    CleaningUp = 11,
    ShuttingDown = 12,
    Activating = 13,
    Deactivating = 14,
    ErrorProcessing = 15,
}

impl State {
    /// Every state, in id order: what `~/get_available_states` lists.
    pub const ALL: [State; 11] = [
        State::Unknown,
        State::Unconfigured,
        State::Inactive,
        State::Active,
        State::Finalized,
        State::Configuring,
        State::CleaningUp,
        State::ShuttingDown,
        State::Activating,
        State::Deactivating,
        State::ErrorProcessing,
    ];

    pub fn id(self) -> u8 {
        self as u8
    }

    /// rcl_lifecycle's label of the state.
    pub fn label(self) -> &'static str {
        match self {
            State::Unknown => "unknown",
            State::Unconfigured => "unconfigured",
            State::Inactive => "inactive",
            State::Active => "active",
            State::Finalized => "finalized",
            State::Configuring => "configuring",
            State::CleaningUp => "cleaningup",
            State::ShuttingDown => "shuttingdown",
            State::Activating => "activating",
            State::Deactivating => "deactivating",
            State::ErrorProcessing => "errorprocessing",
        }
    }

    /// A transition state: the node is between two primary states, running a transition's
    /// callback.
    pub fn is_transition(self) -> bool {
        self.id() >= 10
    }

    pub fn msg(self) -> crate::msgs::lifecycle::State {
        crate::msgs::lifecycle::State {
            id: self.id(),
            label: self.label().to_string(),
        }
    }
}

/// What a transition's callback returned (rclcpp's `CallbackReturn`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Success,
    Failure,
    Error,
}

/// One edge of the state machine: a transition from `start` to `goal`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Edge {
    /// lifecycle_msgs/msg/Transition's id.
    pub id: u8,
    pub label: &'static str,
    pub start: State,
    pub goal: State,
}

impl Edge {
    pub fn msg(&self) -> crate::msgs::lifecycle::TransitionDescription {
        crate::msgs::lifecycle::TransitionDescription {
            transition: crate::msgs::lifecycle::Transition {
                id: self.id,
                label: self.label.to_string(),
            },
            start_state: self.start.msg(),
            goal_state: self.goal.msg(),
        }
    }
}

const fn edge(id: u8, label: &'static str, start: State, goal: State) -> Edge {
    Edge {
        id,
        label,
        start,
        goal,
    }
}

const SUCCESS: &str = "transition_success";
const FAILURE: &str = "transition_failure";
const ERROR: &str = "transition_error";

/// The whole graph, in rcl_lifecycle's order: what `~/get_transition_graph` lists. A primary
/// transition (id below 10) leaves a primary state for a transition state; the transition
/// state's callback outcome then takes one of its three edges.
pub const GRAPH: [Edge; 25] = {
    use State::*;
    [
        edge(1, "configure", Unconfigured, Configuring),
        edge(10, SUCCESS, Configuring, Inactive),
        edge(11, FAILURE, Configuring, Unconfigured),
        edge(12, ERROR, Configuring, ErrorProcessing),
        edge(2, "cleanup", Inactive, CleaningUp),
        edge(20, SUCCESS, CleaningUp, Unconfigured),
        edge(21, FAILURE, CleaningUp, Inactive),
        edge(22, ERROR, CleaningUp, ErrorProcessing),
        edge(3, "activate", Inactive, Activating),
        edge(30, SUCCESS, Activating, Active),
        edge(31, FAILURE, Activating, Inactive),
        edge(32, ERROR, Activating, ErrorProcessing),
        edge(4, "deactivate", Active, Deactivating),
        edge(40, SUCCESS, Deactivating, Inactive),
        edge(41, FAILURE, Deactivating, Active),
        edge(42, ERROR, Deactivating, ErrorProcessing),
        edge(5, "shutdown", Unconfigured, ShuttingDown),
        edge(6, "shutdown", Inactive, ShuttingDown),
        edge(7, "shutdown", Active, ShuttingDown),
        edge(50, SUCCESS, ShuttingDown, Finalized),
        edge(51, FAILURE, ShuttingDown, Finalized),
        edge(52, ERROR, ShuttingDown, ErrorProcessing),
        edge(60, SUCCESS, ErrorProcessing, Unconfigured),
        edge(61, FAILURE, ErrorProcessing, Finalized),
        edge(62, ERROR, ErrorProcessing, Finalized),
    ]
};

/// The transitions a client may ask for in `state` (`~/get_available_transitions`): the
/// primary ones out of a primary state; none while a transition runs.
pub fn available(state: State) -> impl Iterator<Item = &'static Edge> {
    GRAPH.iter().filter(move |e| e.start == state && e.id < 10)
}

/// The transition a `~/change_state` request starts from `state`: by `label` when it is not
/// empty (as rclcpp looks it up), by `id` otherwise; or why it cannot.
pub fn begin(state: State, id: u8, label: &str) -> Result<&'static Edge, String> {
    let found = if label.is_empty() {
        available(state).find(|e| e.id == id)
    } else {
        available(state).find(|e| e.label == label)
    };
    found.ok_or_else(|| {
        let asked = if label.is_empty() {
            format!("transition {id}")
        } else {
            format!("transition '{label}'")
        };
        let can: Vec<String> = available(state)
            .map(|e| format!("{} ({})", e.label, e.id))
            .collect();
        if can.is_empty() {
            format!("{asked} refused: the node is {}", state.label())
        } else {
            format!(
                "{asked} refused: the node is {}, which allows {}",
                state.label(),
                can.join(", ")
            )
        }
    })
}

/// The edge out of the transition state `during` for its callback's `outcome`.
pub fn finish(during: State, outcome: Outcome) -> &'static Edge {
    let label = match outcome {
        Outcome::Success => SUCCESS,
        Outcome::Failure => FAILURE,
        Outcome::Error => ERROR,
    };
    GRAPH
        .iter()
        .find(|e| e.start == during && e.label == label)
        .unwrap_or_else(|| unreachable!("{} is not a transition state", during.label()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_transition_state_has_one_edge_per_outcome_and_every_primary_edge_ends_in_one() {
        for s in State::ALL.into_iter().filter(|s| s.is_transition()) {
            let out: Vec<&str> = GRAPH
                .iter()
                .filter(|e| e.start == s)
                .map(|e| e.label)
                .collect();
            assert_eq!(out, [SUCCESS, FAILURE, ERROR], "{}", s.label());
            for o in [Outcome::Success, Outcome::Failure, Outcome::Error] {
                assert!(!finish(s, o).goal.is_transition() || o == Outcome::Error);
            }
        }
        for e in GRAPH.iter().filter(|e| e.id < 10) {
            assert!(!e.start.is_transition() && e.goal.is_transition(), "{e:?}");
        }
        assert_eq!(available(State::Configuring).count(), 0);
        assert_eq!(available(State::Finalized).count(), 0);
    }

    #[test]
    fn a_request_starts_the_transition_its_label_or_id_names_from_the_current_state_only() {
        // by label: "shutdown" is a different transition from each primary state
        assert_eq!(begin(State::Unconfigured, 0, "shutdown").unwrap().id, 5);
        assert_eq!(begin(State::Inactive, 0, "shutdown").unwrap().id, 6);
        assert_eq!(begin(State::Active, 0, "shutdown").unwrap().id, 7);
        // the label wins over the id, as in rclcpp
        assert_eq!(begin(State::Inactive, 1, "activate").unwrap().id, 3);
        assert_eq!(
            begin(State::Unconfigured, 1, "").unwrap().goal,
            State::Configuring
        );
        let why = begin(State::Unconfigured, 3, "").unwrap_err();
        assert!(
            why.contains("transition 3 refused: the node is unconfigured, which allows configure (1), shutdown (5)"),
            "{why}"
        );
        let why = begin(State::Active, 0, "cleanup").unwrap_err();
        assert!(
            why.contains("'cleanup' refused: the node is active"),
            "{why}"
        );
        // the callbacks' edges are not for clients
        assert!(begin(State::Configuring, 10, "").is_err());
        assert!(begin(State::Finalized, 0, "configure").is_err());
        assert!(begin(State::Unconfigured, 0, "").is_err());
    }

    #[test]
    fn a_failed_callback_returns_to_the_state_it_left_and_an_error_goes_through_error_processing() {
        use Outcome::*;
        assert_eq!(finish(State::Configuring, Success).goal, State::Inactive);
        assert_eq!(
            finish(State::Configuring, Failure).goal,
            State::Unconfigured
        );
        assert_eq!(finish(State::Activating, Failure).goal, State::Inactive);
        assert_eq!(finish(State::Deactivating, Success).goal, State::Inactive);
        assert_eq!(finish(State::CleaningUp, Success).goal, State::Unconfigured);
        assert_eq!(finish(State::ShuttingDown, Failure).goal, State::Finalized);
        assert_eq!(
            finish(State::Activating, Error).goal,
            State::ErrorProcessing
        );
        assert_eq!(
            finish(State::ErrorProcessing, Success).goal,
            State::Unconfigured
        );
        assert_eq!(finish(State::ErrorProcessing, Error).goal, State::Finalized);
    }
}
