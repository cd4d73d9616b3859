//! The `apc` binary as a user meets it.

use std::process::Command;

fn apc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_apc"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

#[test]
fn check_accepts_the_shipped_configs_and_names_the_bad_key_of_a_broken_one() {
    let ok = apc()
        .args([
            "check",
            "config/pointmaze.yaml",
            "config/franka_kitchen.yaml",
            "config/car_racing.yaml",
        ])
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&ok.stdout).matches(": ok").count(),
        3
    );

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.yaml");
    let text = std::fs::read_to_string("config/pointmaze.yaml")
        .unwrap()
        .replace("tau: 0.01", "tau: 7");
    std::fs::write(&bad, text).unwrap();
    let out = apc().arg("check").arg(&bad).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("sac.tau") && err.contains("bad.yaml"), "{err}");
}

#[test]
fn sim_trains_and_writes_a_loadable_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = apc()
        .args([
            "sim", "--steps", "400", "--hidden", "16", "--method", "apc", "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("trained 400 steps"), "{stdout}");
    let csv = std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "episode,end_step,length,return,success,chosen_prior_free,chosen_aligned"
    );
    let rows: Vec<&str> = lines.collect();
    assert!(!rows.is_empty());
    let last_step: u64 = rows
        .last()
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(last_step, 400);

    // The resolved config reproduces the run's settings and its checkpoint is whole.
    let config = apc_rl::config::Config::load(dir.path().join("config.yaml")).unwrap();
    assert_eq!(config.sac.actor_hidden, vec![16]);
    let bytes = std::fs::read(dir.path().join("agent.ckpt")).unwrap();
    assert!(bytes.starts_with(b"APCCKPT1"));
}

#[test]
fn an_unknown_method_is_refused_by_name() {
    let out = apc()
        .args(["sim", "--steps", "10", "--method", "dqn"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("dqn"));
}

#[test]
fn run_explains_itself_and_refuses_a_config_that_cannot_work() {
    let help = apc().args(["run", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&help.stdout);
    for flag in [
        "--config",
        "--resume",
        "--checkpoint-dir",
        "--steps",
        "--episodes-csv",
    ] {
        assert!(text.contains(flag), "{flag} missing from:\n{text}");
    }
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.yaml");
    let shipped = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/pointmaze.yaml"),
    )
    .unwrap();
    // Lock-step with an unstamped command: the node could not say which step it answers.
    std::fs::write(&bad, shipped.replace("type: twist_stamped", "type: twist")).unwrap();
    let out = apc()
        .args(["run", "--config", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("node.command.type"), "{err}");
}
