//! `apc launch FILE`: start a described set of processes (simulator bridges, the node, a
//! recorder), prefix their output with their names, and stop them all cleanly (SIGINT, then
//! SIGKILL after a grace period) on Ctrl-C, when one fails, or when one marked `until_exit`
//! finishes. This is what lets the demo run without a ROS install; with ROS 2, `launch/` has
//! the equivalent ROS 2 launch file.

use anyhow::{Context, Result, bail};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};

/// One process of a launch file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// Name used in logs.
    pub name: String,
    /// Program and arguments.
    pub cmd: Vec<String>,
    /// Extra environment variables.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Working directory (default: the current one).
    #[serde(default)]
    pub cwd: Option<PathBuf>,
    /// Seconds to wait before starting it.
    #[serde(default)]
    pub delay_s: f64,
    /// When this process exits successfully, the launch ends (the others are stopped).
    #[serde(default)]
    pub until_exit: bool,
}

/// A launch file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// Environment for every process.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Seconds between SIGINT and SIGKILL when stopping.
    #[serde(default = "grace")]
    pub grace_s: f64,
    /// The processes, started in order.
    pub processes: Vec<ProcessSpec>,
}

fn grace() -> f64 {
    5.0
}

impl LaunchFile {
    /// Reads and checks a launch file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let f: LaunchFile = serde_yaml::from_str(&text)
            .with_context(|| format!("{}: not a launch file", path.display()))?;
        f.check().with_context(|| path.display().to_string())?;
        Ok(f)
    }

    fn check(&self) -> Result<()> {
        if self.processes.is_empty() {
            bail!("`processes` is empty");
        }
        for (i, p) in self.processes.iter().enumerate() {
            if p.cmd.is_empty() {
                bail!("processes[{i}] ({}): `cmd` is empty", p.name);
            }
            if !(p.delay_s.is_finite() && p.delay_s >= 0.0) {
                bail!("processes[{i}] ({}): `delay_s` must be >= 0", p.name);
            }
        }
        Ok(())
    }
}

/// How a launch ended.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchOutcome {
    /// `(name, exit code)` of every process (None: killed by a signal).
    pub exits: Vec<(String, Option<i32>)>,
    /// Why it ended.
    pub reason: String,
}

/// Sends SIGINT (Ctrl-C: a ROS 2 node's clean shutdown) to process `pid`.
pub fn interrupt_pid(pid: u32) {
    // SAFETY: kill(2) with a pid and a valid signal number has no memory effects.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGINT);
    }
}

/// Stops `child` the way `apc launch` stops its processes: SIGINT, then SIGKILL once `grace`
/// has passed; returns how it exited.
pub fn stop_child(
    child: &mut std::process::Child,
    grace: Duration,
) -> Option<std::process::ExitStatus> {
    if let Ok(Some(status)) = child.try_wait() {
        return Some(status);
    }
    interrupt_pid(child.id());
    let deadline = std::time::Instant::now() + grace;
    while std::time::Instant::now() < deadline {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    child.wait().ok()
}

fn interrupt(child: &Child) {
    if let Some(pid) = child.id() {
        interrupt_pid(pid);
    }
}

/// Runs `file` until a process fails, an `until_exit` process finishes, or `shutdown`.
/// Fails (after stopping everything) when a process failed.
pub async fn launch(
    file: &LaunchFile,
    shutdown: impl Future<Output = ()>,
) -> Result<LaunchOutcome> {
    let mut children: Vec<(String, Child, bool)> = Vec::new();
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<usize>();
    let mut failure: Option<String> = None;
    tokio::pin!(shutdown);
    for (i, p) in file.processes.iter().enumerate() {
        if p.delay_s > 0.0 {
            tokio::time::sleep(Duration::from_secs_f64(p.delay_s)).await;
        }
        let mut cmd = Command::new(&p.cmd[0]);
        cmd.args(&p.cmd[1..])
            .envs(&file.env)
            .envs(&p.env)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .kill_on_drop(true);
        if let Some(dir) = &p.cwd {
            cmd.current_dir(dir);
        }
        let mut child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => {
                failure = Some(format!("{}: cannot start `{}`: {e}", p.name, p.cmd[0]));
                break;
            }
        };
        eprintln!(
            "[launch] started {} (pid {})",
            p.name,
            child.id().unwrap_or(0)
        );
        for (stream, tag) in [
            (
                child
                    .stdout
                    .take()
                    .map(|s| Box::new(s) as Box<dyn tokio::io::AsyncRead + Unpin + Send>),
                "",
            ),
            (
                child
                    .stderr
                    .take()
                    .map(|s| Box::new(s) as Box<dyn tokio::io::AsyncRead + Unpin + Send>),
                "",
            ),
        ] {
            if let Some(s) = stream {
                let name = p.name.clone();
                let done = tx.clone();
                tokio::spawn(async move {
                    let mut lines = BufReader::new(s).lines();
                    while let Ok(Some(line)) = lines.next_line().await {
                        eprintln!("[{name}]{tag} {line}");
                    }
                    let _ = done.send(i);
                });
            }
        }
        children.push((p.name.clone(), child, p.until_exit));
    }
    drop(tx);
    let mut reason = failure.clone().unwrap_or_default();
    // Watch: poll exits, wake on output-stream ends, stop on shutdown.
    if failure.is_none() {
        loop {
            let mut ended = None;
            for (name, child, until_exit) in children.iter_mut() {
                if let Ok(Some(status)) = child.try_wait() {
                    ended = Some((name.clone(), status, *until_exit));
                    break;
                }
            }
            if let Some((name, status, until_exit)) = ended {
                if !status.success() {
                    failure = Some(format!("{name} exited with {status}"));
                    reason = failure.clone().unwrap_or_default();
                    break;
                }
                if until_exit {
                    reason = format!("{name} finished");
                    break;
                }
                // A clean exit of an ordinary process: keep the others running, unless none is left.
                if children
                    .iter_mut()
                    .all(|(_, c, _)| matches!(c.try_wait(), Ok(Some(_))))
                {
                    reason = "every process finished".into();
                    break;
                }
            }
            tokio::select! {
                _ = &mut shutdown => { reason = "interrupted".into(); break; }
                _ = rx.recv() => {}
                _ = tokio::time::sleep(Duration::from_millis(100)) => {}
            }
        }
    }
    // Stop the rest: SIGINT, then SIGKILL after the grace period.
    for (_, child, _) in children.iter_mut() {
        if matches!(child.try_wait(), Ok(None)) {
            interrupt(child);
        }
    }
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(file.grace_s);
    let mut exits = Vec::new();
    for (name, mut child, _) in children {
        let status = match tokio::time::timeout_at(deadline, child.wait()).await {
            Ok(Ok(s)) => Some(s),
            _ => {
                eprintln!(
                    "[launch] {name} did not stop within {} s: killed",
                    file.grace_s
                );
                let _ = child.kill().await;
                child.wait().await.ok()
            }
        };
        exits.push((name, status.and_then(|s| s.code())));
    }
    eprintln!("[launch] done: {reason}");
    if let Some(f) = failure {
        bail!("{f}");
    }
    Ok(LaunchOutcome { exits, reason })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(yaml: &str) -> LaunchFile {
        let f: LaunchFile = serde_yaml::from_str(yaml).unwrap();
        f.check().unwrap();
        f
    }

    #[tokio::test]
    async fn an_until_exit_process_ends_the_launch_and_the_rest_are_stopped() {
        let f = file(
            "grace_s: 2\nprocesses:\n  - {name: long, cmd: [sleep, '30']}\n  - {name: short, cmd: [sh, -c, 'echo hi; exit 0'], until_exit: true}\n",
        );
        let start = std::time::Instant::now();
        let out = launch(&f, std::future::pending()).await.unwrap();
        assert_eq!(out.reason, "short finished");
        assert!(start.elapsed() < Duration::from_secs(10));
        let long = out.exits.iter().find(|(n, _)| n == "long").unwrap();
        assert_eq!(long.1, None, "sleep was stopped by a signal");
    }

    #[tokio::test]
    async fn a_failing_process_stops_everything_and_is_named() {
        let f = file(
            "processes:\n  - {name: steady, cmd: [sleep, '30']}\n  - {name: broken, cmd: [sh, -c, 'exit 3']}\n",
        );
        let err = launch(&f, std::future::pending())
            .await
            .unwrap_err()
            .to_string();
        assert!(err.contains("broken") && err.contains('3'), "{err}");
        let bad = file("processes:\n  - {name: missing, cmd: [/no/such/program]}\n");
        let err = launch(&bad, std::future::pending())
            .await
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("missing") && err.contains("cannot start"),
            "{err}"
        );
    }

    #[tokio::test]
    async fn shutdown_interrupts_every_process() {
        let f = file(
            "processes:\n  - {name: a, cmd: [sleep, '30']}\n  - {name: b, cmd: [sleep, '30']}\n",
        );
        let out = launch(&f, tokio::time::sleep(Duration::from_millis(300)))
            .await
            .unwrap();
        assert_eq!(out.reason, "interrupted");
        assert_eq!(out.exits.len(), 2);
        assert!(serde_yaml::from_str::<LaunchFile>("processes: []\nbogus: 1").is_err());
    }
}
