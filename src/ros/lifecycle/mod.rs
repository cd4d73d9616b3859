//! `node.lifecycle: true`: the node as a managed lifecycle node, on the wire as
//! rclcpp_lifecycle's: the services `~/change_state` (lifecycle_msgs/ChangeState),
//! `~/get_state`, `~/get_available_states`, `~/get_available_transitions` and
//! `~/get_transition_graph`, and the topic `~/transition_event` (lifecycle_msgs/TransitionEvent,
//! one event per edge taken: into the transition state, and out of it).
//!
//! The queries are answered here from the shared current state; a `~/change_state` call goes
//! to the control loop, which runs the transition's work (configure, activate, ...) and answers
//! `success`. What each transition does to the node is the control loop's
//! (`node::managed`); the state machine itself is [`machine`], pure.

pub mod machine;

use crate::msgs::lifecycle::TransitionEvent;
use anyhow::{Context as _, Result};
use futures::StreamExt;
use machine::{Edge, Outcome, State};
use ros2_client::{Message, Name, Node, Publisher, QosProfile, ServiceMapping, ServiceTypeName};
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

/// The request of GetState, GetAvailableStates and GetAvailableTransitions (empty: rosidl's
/// placeholder byte).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct EmptyRequest {
    pub structure_needs_at_least_one_member: u8,
}
impl Message for EmptyRequest {}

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
    /// The transition running, between [`Lifecycle::begin`] and [`Lifecycle::finish`].
    during: Option<&'static Edge>,
}

impl Lifecycle {
    /// Creates the servers and the event topic on `node` (fully qualified name `fqn`), in
    /// state unconfigured; `~/change_state` calls go to `forward`.
    pub fn start(
        node: &mut Node,
        fqn: &str,
        forward: impl Fn(Pending) -> bool + Send + Sync + 'static,
    ) -> Result<Self> {
        let qos = QosProfile::publisher_default()
            .history(ros2_client::qos::History::KeepLast { depth: 10 });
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
        tokio::spawn(async move {
            let requests = change.receive_request_stream();
            futures::pin_mut!(requests);
            while let Some(r) = requests.next().await {
                let (id, req) = match r {
                    Ok(r) => r,
                    Err(e) => {
                        tracing::warn!("~/change_state: bad request: {e:?}");
                        continue;
                    }
                };
                let (tx, rx) = oneshot::channel();
                let success = forward((req.transition, tx)) && rx.await.unwrap_or(false);
                if let Err(e) = change
                    .async_send_response(id, ChangeStateResponse { success })
                    .await
                {
                    tracing::warn!("~/change_state: cannot send the answer: {e:?}");
                }
            }
        });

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
            &crate::node_config::TopicConfig {
                name: format!("{}/transition_event", fqn.trim_end_matches('/')),
                qos: Default::default(),
            },
        )?;
        Ok(Self {
            state,
            events,
            during: None,
        })
    }

    pub fn state(&self) -> State {
        *super::learner::lock(&self.state)
    }

    /// Starts the transition `asked` names from the current state: the node is then in the
    /// transition's state (its event published), and the edge is returned for the control
    /// loop to carry out; a refused request leaves the state as it is and says why.
    pub fn begin(
        &mut self,
        asked: &crate::msgs::lifecycle::Transition,
    ) -> Result<&'static Edge, String> {
        let edge = machine::begin(self.state(), asked.id, &asked.label)?;
        self.take(edge);
        self.during = Some(edge);
        Ok(edge)
    }

    /// Ends the running transition with its callback's `outcome`; returns the state it leads
    /// to (error processing after an error: call again with that callback's outcome).
    pub fn finish(&mut self, outcome: Outcome) -> State {
        let state = self.state();
        let edge = machine::finish(state, outcome);
        self.take(edge);
        if !edge.goal.is_transition() {
            self.during = None;
        }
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
    qos: &QosProfile,
    answer: impl Fn() -> Res + Send + 'static,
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
    tokio::spawn(async move {
        let requests = server.receive_request_stream();
        futures::pin_mut!(requests);
        while let Some(r) = requests.next().await {
            match r {
                Ok((id, _)) => {
                    if let Err(e) = server.async_send_response(id, answer()).await {
                        tracing::warn!("{shown}: cannot send the answer: {e:?}");
                    }
                }
                Err(e) => tracing::warn!("{shown}: bad request: {e:?}"),
            }
        }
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
    let (_context, mut client_node) =
        super::io::start_node(domain, "apc_lifecycle_client", enclave)?;
    let qos =
        QosProfile::publisher_default().history(ros2_client::qos::History::KeepLast { depth: 10 });
    let name = |n: &str| Name::new(node, n).with_context(|| format!("{node}/{n}"));
    let ty = |n: &str| ServiceTypeName::new("lifecycle_msgs", n);
    let within = |what: String| async move {
        tokio::time::sleep(wait).await;
        anyhow::bail!("{what}: no answer within {} s", wait.as_secs_f64())
    };
    match ask {
        Ask::Get => {
            let client = client_node.create_client::<EmptyRequest, GetStateResponse>(
                ServiceMapping::Enhanced,
                &name("get_state")?,
                &ty("GetState"),
                qos.clone(),
                qos,
            )?;
            let what = format!("{node}/get_state");
            let answer = async {
                client.wait_for_service(&client_node).await;
                client
                    .async_call_service(EmptyRequest::default())
                    .await
                    .map_err(|e| anyhow::anyhow!("{what}: {e:?}"))
            };
            let s = tokio::select! {
                r = answer => r?.current_state,
                r = within(format!("{node}/get_state")) => return r,
            };
            Ok(format!("{} [{}]", s.label, s.id))
        }
        Ask::Set(label) => {
            let client = client_node.create_client::<ChangeStateRequest, ChangeStateResponse>(
                ServiceMapping::Enhanced,
                &name("change_state")?,
                &ty("ChangeState"),
                qos.clone(),
                qos,
            )?;
            let what = format!("{node}/change_state");
            let request = ChangeStateRequest {
                transition: crate::msgs::lifecycle::Transition {
                    id: 0,
                    label: label.clone(),
                },
            };
            let answer = async {
                client.wait_for_service(&client_node).await;
                client
                    .async_call_service(request)
                    .await
                    .map_err(|e| anyhow::anyhow!("{what}: {e:?}"))
            };
            let success = tokio::select! {
                r = answer => r?.success,
                r = within(format!("{node}/change_state")) => return r,
            };
            if !success {
                anyhow::bail!(
                    "Transitioning failed: {node} refused '{label}' (its log says why; `apc \
                     lifecycle get {node}` gives its state)"
                );
            }
            Ok("Transitioning successful".to_string())
        }
    }
}
