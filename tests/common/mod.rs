//! Helpers shared by the tests that start real processes.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output};
use std::time::{Duration, Instant};

/// A child process that is killed when the test ends, passed or failed.
pub struct Guard(pub Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl std::ops::Deref for Guard {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Guard {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

/// The `apc` binary, run from the repository root.
pub fn apc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_apc"));
    c.current_dir(root());
    c
}

/// `python -m apc_bridge --transport cyclonedds sim --task TASK` on DDS domain `domain`, from the
/// repository root, in lock-step; the caller adds the rest.
pub fn bridge_sim(task: &str, domain: u16) -> Command {
    bridge_sim_on(task, domain, "cyclonedds")
}

/// The bridge on the given transport: `cyclonedds`, or `rclpy` (PyPI's rclpy on Fast DDS in the
/// venv, with apc_rl's interfaces built into it by `make ros`).
#[allow(dead_code)] // not every test binary that includes `common` uses it
pub fn bridge_sim_on(task: &str, domain: u16, transport: &str) -> Command {
    let mut c = Command::new(python());
    c.current_dir(root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args([
            "-m",
            "apc_bridge",
            "--transport",
            transport,
            "sim",
            "--task",
            task,
        ])
        .arg("--lockstep");
    c
}

/// Asserts that a finished command succeeded (showing its output if not); its stdout.
pub fn succeeded(out: &Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// The repository root.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The bridge's virtual environment's Python.
pub fn python() -> PathBuf {
    let py = root().join(".venv/bin/python");
    assert!(
        py.exists(),
        "{} is missing: run `make venv` (make test does) before cargo test",
        py.display()
    );
    py
}

/// A shipped config with small networks and a short warm-up, written into `dir`.
pub fn small_config(shipped: &str, dir: &Path, extra: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(root().join(shipped))
        .unwrap()
        .replace("actor_hidden: [512, 256]", "actor_hidden: [16, 16]")
        .replace("critic_hidden: [512, 256]", "critic_hidden: [16, 16]")
        .replace("learning_starts: 1000", "learning_starts: 30")
        .replace("batch_size: 256", "batch_size: 8");
    for (from, to) in extra {
        text = text.replace(from, to);
    }
    let path = dir.join("config.yaml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Waits for `child` to exit; kills it and fails the test after `limit`.
pub fn wait(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("{what} did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
