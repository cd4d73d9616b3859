//! The node's services, under its private namespace (`/apc/...`, `/robot1/apc/...`):
//! - `~/save_checkpoint` (std_srvs/Trigger): write a checkpoint now; answered once it is on disk
//!   (or with the reason it is not);
//! - `~/set_learning` (std_srvs/SetBool): `false` pauses the update rounds (steps are still
//!   stored), `true` resumes them;
//! - `~/set_explore` (std_srvs/SetBool): `false` acts deterministically (each actor's mean
//!   latent, the arbitrator's most probable actor), `true` explores again.
//!
//! Each server runs as a task that hands the call to the control loop (which owns the learner
//! and the checkpoint directory) and sends back the answer it gets.

use anyhow::{Context, Result};
use futures::StreamExt;
use ros2_client::{Message, Name, Node, QosProfile, Server, ServiceMapping, ServiceTypeName};
use serde::{Deserialize, Serialize};
use std::future::Future;
use tokio::sync::oneshot;

/// An empty request (std_srvs/Trigger's, lifecycle_msgs/GetState's, ...): rosidl gives an empty
/// structure one placeholder byte.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct EmptyRequest {
    /// rosidl's placeholder member of an empty structure.
    pub structure_needs_at_least_one_member: u8,
}
impl Message for EmptyRequest {}

/// std_srvs/srv/SetBool request.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SetBoolRequest {
    /// The value to set.
    pub data: bool,
}
impl Message for SetBoolRequest {}

/// The response of both std_srvs/Trigger and std_srvs/SetBool.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SuccessResponse {
    /// Whether the call did what it asked.
    pub success: bool,
    /// What happened, or why not.
    pub message: String,
}
impl Message for SuccessResponse {}

/// A call the control loop answers.
#[derive(Debug)]
pub enum Call {
    /// `~/save_checkpoint`.
    SaveCheckpoint,
    /// `~/set_learning`.
    SetLearning(bool),
    /// `~/set_explore`.
    SetExplore(bool),
}

/// A call with the channel for its answer (`success`, `message`).
pub type Pending = (Call, oneshot::Sender<(bool, String)>);

/// The services' QoS, rclcpp's default for services (reliable, volatile, keep the last 10).
pub fn qos() -> QosProfile {
    QosProfile::publisher_default().history(ros2_client::qos::History::KeepLast { depth: 10 })
}

/// A task on the current runtime that answers every call of `server` (named `shown` in the
/// logs) with `answer(request)`; a bad request or an answer that cannot be sent is warned about.
pub fn spawn_server<Req, Res, F, Fut>(server: Server<Req, Res>, shown: String, answer: F)
where
    Req: Message + Clone + Send + Sync + 'static,
    Res: Message + Clone + Send + Sync + 'static,
    F: Fn(Req) -> Fut + Send + 'static,
    Fut: Future<Output = Res> + Send,
{
    tokio::spawn(async move {
        let requests = server.receive_request_stream();
        futures::pin_mut!(requests);
        while let Some(r) = requests.next().await {
            match r {
                Ok((id, request)) => {
                    let response = answer(request).await;
                    if let Err(e) = server.async_send_response(id, response).await {
                        tracing::warn!("{shown}: cannot send the answer: {e:?}");
                    }
                }
                Err(e) => tracing::warn!("{shown}: bad request: {e:?}"),
            }
        }
    });
}

/// Creates the three servers on `node` (fully qualified name `fqn`) and their tasks on the
/// current runtime; each call goes to `forward`.
pub fn start(
    node: &mut Node,
    fqn: &str,
    forward: impl Fn(Pending) -> bool + Clone + Send + Sync + 'static,
) -> Result<()> {
    let qos = qos();
    let name = |n: &str| Name::new(fqn, n).with_context(|| format!("service {fqn}/{n}"));
    let trigger = ServiceTypeName::new("std_srvs", "Trigger");
    let set_bool = ServiceTypeName::new("std_srvs", "SetBool");

    let save = node
        .create_server::<EmptyRequest, SuccessResponse>(
            ServiceMapping::Enhanced,
            &name("save_checkpoint")?,
            &trigger,
            qos.clone(),
            qos.clone(),
        )
        .context("cannot create ~/save_checkpoint")?;
    let f = forward.clone();
    spawn_server(save, "~/save_checkpoint".into(), move |_| {
        let f = f.clone();
        async move { answer(&f, Call::SaveCheckpoint).await }
    });

    for (service, make) in [
        ("set_learning", Call::SetLearning as fn(bool) -> Call),
        ("set_explore", Call::SetExplore as fn(bool) -> Call),
    ] {
        let server = node
            .create_server::<SetBoolRequest, SuccessResponse>(
                ServiceMapping::Enhanced,
                &name(service)?,
                &set_bool,
                qos.clone(),
                qos.clone(),
            )
            .with_context(|| format!("cannot create ~/{service}"))?;
        let f = forward.clone();
        spawn_server(
            server,
            format!("~/{service}"),
            move |req: SetBoolRequest| {
                let f = f.clone();
                async move { answer(&f, make(req.data)).await }
            },
        );
    }
    Ok(())
}

/// The control loop's answer to `call`, as the services' response.
async fn answer(forward: &impl Fn(Pending) -> bool, call: Call) -> SuccessResponse {
    let (tx, rx) = oneshot::channel();
    let (success, message) = if forward((call, tx)) {
        rx.await
            .unwrap_or((false, "the node stopped before answering".into()))
    } else {
        (false, "the node is shutting down".into())
    };
    SuccessResponse { success, message }
}
