//! `node.lifecycle: true`: the node as a managed lifecycle node, on the wire as
//! rclcpp_lifecycle's: the services `~/change_state` (lifecycle_msgs/ChangeState),
//! `~/get_state`, `~/get_available_states`, `~/get_available_transitions` and
//! `~/get_transition_graph`, and the topic `~/transition_event` (lifecycle_msgs/TransitionEvent,
//! one event per edge taken: into the transition state, and out of it).
//!
//! The queries are answered here from the shared current state; a `~/change_state` call goes
//! to the control loop, which runs the transition's work (configure, activate, ...) and answers
//! `success`. What each transition does to the node is the control loop's
//! (`node::event_loop`); the state machine itself is [`machine`], pure. The same services are
//! called from the command line by [`call`] (`apc lifecycle`).

pub mod machine;

use super::services::{EmptyRequest, qos, spawn_server};
use crate::msgs::lifecycle::TransitionEvent;
use anyhow::{Context as _, Result};
use machine::{Edge, Outcome, State};
use ros2_client::{Message, Name, Node, Publisher, ServiceMapping, ServiceTypeName};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};
use tokio::sync::oneshot;

/// lifecycle_msgs/srv/ChangeState request.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ChangeStateRequest {
    pub transition: crate::msgs::lifecycle::Transition,
}
impl Message for ChangeStateRequest {}

/// lifecycle_msgs/srv/ChangeState response.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ChangeStateResponse {
    pub success: bool,
}
impl Message for ChangeStateResponse {}

/// lifecycle_msgs/srv/GetState response.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct GetStateResponse {
    pub current_state: crate::msgs::lifecycle::State,
}
impl Message for GetStateResponse {}

/// lifecycle_msgs/srv/GetAvailableStates response.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct GetAvailableStatesResponse {
    pub available_states: Vec<crate::msgs::lifecycle::State>,
}
impl Message for GetAvailableStatesResponse {}

/// lifecycle_msgs/srv/GetAvailableTransitions response (also `~/get_transition_graph`'s).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct GetAvailableTransitionsResponse {
    pub available_transitions: Vec<crate::msgs::lifecycle::TransitionDescription>,
}
impl Message for GetAvailableTransitionsResponse {}

/// A `~/change_state` call for the control loop, with the channel for its `success`.
pub type Pending = (crate::msgs::lifecycle::Transition, oneshot::Sender<bool>);

/// The node's lifecycle state and its `~/transition_event` publisher.
pub struct Lifecycle {
    state: Arc<Mutex<State>>,
    events: Publisher<TransitionEvent>,
}

impl Lifecycle {
    /// Creates the servers and the event topic on `node` (fully qualified name `fqn`), in
    /// state unconfigured; `~/change_state` calls go to `forward`.
    pub fn start(
        node: &mut Node,
        fqn: &str,
        forward: impl Fn(Pending) -> bool + Send + Sync + 'static,
    ) -> Result<Self> {
        let qos = qos();
        let name = |n: &str| Name::new(fqn, n).with_context(|| format!("{fqn}/{n}"));
        let ty = |n: &str| ServiceTypeName::new("lifecycle_msgs", n);
        let state = Arc::new(Mutex::new(State::Unconfigured));

        let change = node
            .create_server::<ChangeStateRequest, ChangeStateResponse>(
                ServiceMapping::Enhanced,
                &name("change_state")?,
                &ty("ChangeState"),
                qos.clone(),
                qos.clone(),
            )
            .context("cannot create ~/change_state")?;
        let forward = Arc::new(forward);
        spawn_server(
            change,
            "~/change_state".into(),
            move |req: ChangeStateRequest| {
                let forward = forward.clone();
                async move {
                    let (tx, rx) = oneshot::channel();
                    let success = forward((req.transition, tx)) && rx.await.unwrap_or(false);
                    ChangeStateResponse { success }
                }
            },
        );

        let current = state.clone();
        serve(node, name("get_state")?, ty("GetState"), &qos, move || {
            GetStateResponse {
                current_state: super::learner::lock(&current).msg(),
            }
        })?;
        serve(
            node,
            name("get_available_states")?,
            ty("GetAvailableStates"),
            &qos,
            || GetAvailableStatesResponse {
                available_states: State::ALL.iter().map(|s| s.msg()).collect(),
            },
        )?;
        let current = state.clone();
        serve(
            node,
            name("get_available_transitions")?,
            ty("GetAvailableTransitions"),
            &qos,
            move || GetAvailableTransitionsResponse {
                available_transitions: machine::available(*super::learner::lock(&current))
                    .map(Edge::msg)
                    .collect(),
            },
        )?;
        serve(
            node,
            name("get_transition_graph")?,
            ty("GetAvailableTransitions"),
            &qos,
            || GetAvailableTransitionsResponse {
                available_transitions: machine::GRAPH.iter().map(Edge::msg).collect(),
            },
        )?;

        // rcl_lifecycle's publisher options: the default QoS (reliable, volatile, depth 10)
        let events = super::io::publisher(
            node,
            &crate::config::node::TopicConfig {
                name: format!("{}/transition_event", fqn.trim_end_matches('/')),
                qos: Default::default(),
            },
        )?;
        Ok(Self { state, events })
    }

    pub fn state(&self) -> State {
        *super::learner::lock(&self.state)
    }

    /// Starts the transition `asked` names from the current state: the node is then in the
    /// transition's state (its event published), and the edge is returned for the control
    /// loop to carry out; a refused request leaves the state as it is and says why.
    pub fn begin(
        &self,
        asked: &crate::msgs::lifecycle::Transition,
    ) -> Result<&'static Edge, String> {
        let edge = machine::begin(self.state(), asked.id, &asked.label)?;
        self.take(edge);
        Ok(edge)
    }

    /// Ends the running transition with its callback's `outcome`; returns the state it leads
    /// to (error processing after an error: call again with that callback's outcome).
    pub fn finish(&self, outcome: Outcome) -> State {
        let state = self.state();
        let edge = machine::finish(state, outcome);
        self.take(edge);
        edge.goal
    }

    fn take(&self, edge: &'static Edge) {
        *super::learner::lock(&self.state) = edge.goal;
        tracing::info!(
            "lifecycle: {} -> {} ({})",
            edge.start.label(),
            edge.goal.label(),
            edge.label
        );
        let d = edge.msg();
        let event = TransitionEvent {
            timestamp: super::io::wall_clock_ns().max(0) as u64,
            transition: d.transition,
            start_state: d.start_state,
            goal_state: d.goal_state,
        };
        if let Err(e) = self.events.publish(event) {
            tracing::warn!("~/transition_event: cannot publish: {e:?}");
        }
    }
}

/// A server answering every call of the empty-request service `name` with `answer()`.
fn serve<Res: Message + Clone + Serialize + Send + Sync + 'static>(
    node: &mut Node,
    name: Name,
    ty: ServiceTypeName,
    qos: &ros2_client::QosProfile,
    answer: impl Fn() -> Res + Send + Sync + 'static,
) -> Result<()> {
    let shown = name.to_string();
    let server = node
        .create_server::<EmptyRequest, Res>(
            ServiceMapping::Enhanced,
            &name,
            &ty,
            qos.clone(),
            qos.clone(),
        )
        .with_context(|| format!("cannot create {shown}"))?;
    let answer = Arc::new(answer);
    spawn_server(server, shown, move |_| {
        let answer = answer.clone();
        async move { answer() }
    });
    Ok(())
}

/// What `apc lifecycle` asks of a managed node.
#[derive(Clone, Debug)]
pub enum Ask {
    /// `~/get_state`.
    Get,
    /// `~/change_state` with this transition label (`configure`, `activate`, ...).
    Set(String),
}

/// Calls `node`'s (fully qualified, e.g. `/apc`) lifecycle service for `ask` from a node of its
/// own on `domain` (secured with `enclave` when given), as `ros2 lifecycle get|set` does, and
/// returns the line it would print: the state (`inactive [2]`), or `Transitioning successful`.
/// A refused transition, or a node that does not answer within `wait`, is an error naming it.
pub async fn call(
    domain: u16,
    enclave: Option<&super::security::Enclave>,
    node: &str,
    ask: &Ask,
    wait: std::time::Duration,
) -> Result<String> {
    let (_context, mut client) = super::io::start_node(domain, "apc_lifecycle_client", enclave)?;
    match ask {
        Ask::Get => {
            let r: GetStateResponse = call_service(
                &mut client,
                node,
                "get_state",
                "GetState",
                EmptyRequest::default(),
                wait,
            )
            .await?;
            Ok(format!(
                "{} [{}]",
                r.current_state.label, r.current_state.id
            ))
        }
        Ask::Set(label) => {
            let request = ChangeStateRequest {
                transition: crate::msgs::lifecycle::Transition {
                    id: 0,
                    label: label.clone(),
                },
            };
            let r: ChangeStateResponse = call_service(
                &mut client,
                node,
                "change_state",
                "ChangeState",
                request,
                wait,
            )
            .await?;
            if !r.success {
                anyhow::bail!(
                    "Transitioning failed: {node} refused '{label}' (its log says why; `apc \
                     lifecycle get {node}` gives its state)"
                );
            }
            Ok("Transitioning successful".to_string())
        }
    }
}

/// One call of `node`'s lifecycle_msgs service `service` (of type `ty`) from `client`, waiting
/// for the service and its answer at most `wait`.
async fn call_service<Req, Res>(
    client: &mut Node,
    node: &str,
    service: &str,
    ty: &str,
    request: Req,
    wait: std::time::Duration,
) -> Result<Res>
where
    Req: Message + Clone + 'static,
    Res: Message + Clone + 'static,
{
    let what = format!("{node}/{service}");
    let name = Name::new(node, service).with_context(|| what.clone())?;
    let qos = qos();
    let server = client.create_client::<Req, Res>(
        ServiceMapping::Enhanced,
        &name,
        &ServiceTypeName::new("lifecycle_msgs", ty),
        qos.clone(),
        qos,
    )?;
    let answer = async {
        server.wait_for_service(client).await;
        server.async_call_service(request).await
    };
    match tokio::time::timeout(wait, answer).await {
        Ok(r) => r.map_err(|e| anyhow::anyhow!("{what}: {e:?}")),
        Err(_) => anyhow::bail!("{what}: no answer within {} s", wait.as_secs_f64()),
    }
}
