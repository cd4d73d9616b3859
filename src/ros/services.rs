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
use ros2_client::{Message, Name, Node, QosProfile, ServiceMapping, ServiceTypeName};
use serde::{Deserialize, Serialize};
use tokio::sync::oneshot;

/// std_srvs/srv/Trigger request (an empty message: rosidl gives it one placeholder byte).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct TriggerRequest {
    /// rosidl's placeholder member of an empty structure.
    pub structure_needs_at_least_one_member: u8,
}
impl Message for TriggerRequest {}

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

/// Creates the three servers on `node` (fully qualified name `fqn`) and their tasks on the
/// current runtime; each call goes to `forward`.
pub fn start(
    node: &mut Node,
    fqn: &str,
    forward: impl Fn(Pending) -> bool + Clone + Send + Sync + 'static,
) -> Result<()> {
    let qos =
        QosProfile::publisher_default().history(ros2_client::qos::History::KeepLast { depth: 10 });
    let name = |n: &str| Name::new(fqn, n).with_context(|| format!("service {fqn}/{n}"));
    let trigger = ServiceTypeName::new("std_srvs", "Trigger");
    let set_bool = ServiceTypeName::new("std_srvs", "SetBool");

    let save = node
        .create_server::<TriggerRequest, SuccessResponse>(
            ServiceMapping::Enhanced,
            &name("save_checkpoint")?,
            &trigger,
            qos.clone(),
            qos.clone(),
        )
        .context("cannot create ~/save_checkpoint")?;
    let f = forward.clone();
    tokio::spawn(async move {
        let requests = save.receive_request_stream();
        futures::pin_mut!(requests);
        while let Some(r) = requests.next().await {
            match r {
                Ok((id, _)) => {
                    let answer = ask(&f, Call::SaveCheckpoint).await;
                    respond(&save, id, answer, "save_checkpoint").await;
                }
                Err(e) => tracing::warn!("~/save_checkpoint: bad request: {e:?}"),
            }
        }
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
        tokio::spawn(async move {
            let requests = server.receive_request_stream();
            futures::pin_mut!(requests);
            while let Some(r) = requests.next().await {
                match r {
                    Ok((id, req)) => {
                        let answer = ask(&f, make(req.data)).await;
                        respond(&server, id, answer, service).await;
                    }
                    Err(e) => tracing::warn!("~/{service}: bad request: {e:?}"),
                }
            }
        });
    }
    Ok(())
}

async fn ask(forward: &impl Fn(Pending) -> bool, call: Call) -> (bool, String) {
    let (tx, rx) = oneshot::channel();
    if !forward((call, tx)) {
        return (false, "the node is shutting down".into());
    }
    rx.await
        .unwrap_or((false, "the node stopped before answering".into()))
}

async fn respond<Req: Message + Clone + 'static>(
    server: &ros2_client::Server<Req, SuccessResponse>,
    id: ros2_client::RmwRequestId,
    (success, message): (bool, String),
    service: &str,
) {
    if let Err(e) = server
        .async_send_response(id, SuccessResponse { success, message })
        .await
    {
        tracing::warn!("~/{service}: cannot send the answer: {e:?}");
    }
}
