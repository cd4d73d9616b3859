//! `apc lifecycle get|set NODE [TRANSITION]`: a managed node's state and its transitions from the
//! command line without a ROS install (what `ros2 lifecycle get|set` does with one).

use anyhow::Result;
use apc_rl::ros::lifecycle::{Ask, call};

/// What to ask.
#[derive(clap::Subcommand, Debug)]
pub enum LifecycleCommand {
    /// Print the node's state (`unconfigured [1]`, `inactive [2]`, `active [3]`, ...).
    Get {
        /// The node's fully qualified name, e.g. /apc or /robot1/apc.
        node: String,
        /// The SROS2 enclave (else ROS_SECURITY_ENCLAVE_OVERRIDE and the ROS_SECURITY_* variables).
        #[arg(long)]
        enclave: Option<String>,
        /// Seconds to wait for the node's answer.
        #[arg(long, default_value_t = 20.0)]
        timeout: f64,
    },
    /// Ask the node for a transition: configure, activate, deactivate, cleanup or shutdown.
    /// Exits non-zero when the node refuses it (the node logs why).
    Set {
        /// The node's fully qualified name, e.g. /apc.
        node: String,
        /// The transition's label.
        #[arg(value_parser = ["configure", "activate", "deactivate", "cleanup", "shutdown"])]
        transition: String,
        /// The SROS2 enclave (else ROS_SECURITY_ENCLAVE_OVERRIDE and the ROS_SECURITY_* variables).
        #[arg(long)]
        enclave: Option<String>,
        /// Seconds to wait for the node's answer (a configure loads the priors and checkpoint).
        #[arg(long, default_value_t = 60.0)]
        timeout: f64,
    },
}

pub fn lifecycle(what: LifecycleCommand) -> Result<()> {
    crate::logging_to(
        "warn,rustdds=error,rustdds::dds::pubsub=off,ros2_client=error",
        true,
    );
    let (node, ask, enclave, timeout) = match what {
        LifecycleCommand::Get {
            node,
            enclave,
            timeout,
        } => (node, Ask::Get, enclave, timeout),
        LifecycleCommand::Set {
            node,
            transition,
            enclave,
            timeout,
        } => (node, Ask::Set(transition), enclave, timeout),
    };
    let domain = apc_rl::ros::domain_from_env()?.unwrap_or(0);
    let enclave = apc_rl::ros::security::SecuritySettings::from_env()
        .resolve(enclave.as_deref())
        .map_err(anyhow::Error::msg)?;
    let wait = std::time::Duration::from_secs_f64(timeout.max(0.1));
    let line = crate::runtime()?.block_on(call(domain, enclave.as_ref(), &node, &ask, wait))?;
    println!("{line}");
    Ok(())
}
