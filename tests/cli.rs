//! The `apc` binary as a user meets it.

mod common;
use common::{apc, succeeded};

#[test]
fn check_accepts_the_shipped_configs_and_names_the_bad_key_of_a_broken_one() {
    let ok = apc()
        .args([
            "check",
            "config/pointmaze.yaml",
            "config/franka_kitchen.yaml",
            "config/car_racing.yaml",
            "config/paper/pointmaze.yaml",
            "config/paper/franka_kitchen.yaml",
            "config/paper/car_racing.yaml",
        ])
        .output()
        .unwrap();
    succeeded(&ok);
    assert_eq!(
        String::from_utf8_lossy(&ok.stdout).matches(": ok").count(),
        6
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
    assert!(
        err.contains("(0, 1]") && err.contains("got 7"),
        "the declared range: {err}"
    );
}

#[test]
fn check_keys_prints_the_key_reference_with_each_config_s_values() {
    let out = apc()
        .args([
            "check",
            "--keys",
            "config/pointmaze.yaml",
            "config/car_racing.yaml",
        ])
        .output()
        .unwrap();
    succeeded(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    let row = |key: &str| {
        text.lines()
            .find(|l| l.starts_with(&format!("| `{key}` |")))
            .unwrap_or_else(|| panic!("no row for {key}:\n{text}"))
            .to_string()
    };
    assert!(
        row("sac.tau").contains("| 0.01 | 0.005 (car_racing) | (0, 1] |"),
        "{}",
        row("sac.tau")
    );
    assert!(row("task.obs_dim").contains("| required | 4 (pointmaze); 16 (car_racing) |"));
    assert!(
        row("apc.eta").contains("Settable at run time"),
        "{}",
        row("apc.eta")
    );
    assert!(!row("sac.gamma").contains("Settable"));
    assert_eq!(
        text.lines().filter(|l| l.starts_with("| `")).count(),
        apc_rl::config::keys::KEYS.len()
    );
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
    succeeded(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("trained 400 steps"), "{stdout}");
    // The node's episodes.csv format, read by its header.
    let csv = std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap();
    assert_eq!(
        csv.lines().next().unwrap(),
        apc_rl::ros::run_logs::EPISODES_HEADER
    );
    let rows = apc_rl::ros::run_logs::read_episodes(&dir.path().join("episodes.csv")).unwrap();
    assert!(!rows.is_empty());
    assert!(rows.iter().all(|r| r.env == "sim"));
    let last = rows.last().unwrap();
    assert_eq!(last.end_step, 400);
    let chosen: u64 = rows
        .iter()
        .flat_map(|r| r.chosen_per_actor.split(';'))
        .map(|c| c.parse::<u64>().unwrap())
        .sum();
    assert!(
        rows.iter()
            .all(|r| r.chosen_per_actor.split(';').count() == 2)
    );
    assert_eq!(chosen, rows.iter().map(|r| r.length).sum::<u64>());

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

#[test]
fn learn_explains_itself_and_refuses_what_cannot_work() {
    let help = apc().args(["learn", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&help.stdout);
    for flag in [
        "--config",
        "--checkpoint-dir",
        "--resume",
        "--steps",
        "--summary",
        "--enclave",
    ] {
        assert!(text.contains(flag), "{flag} missing from:\n{text}");
    }
    let dir = tempfile::tempdir().unwrap();
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/pointmaze.yaml");
    // --resume from a folder without a checkpoint, and a robot's --resume in remote mode.
    let out = apc()
        .args(["learn", "--config", config.to_str().unwrap()])
        .args(["--checkpoint-dir", dir.path().to_str().unwrap()])
        .args(["--resume", dir.path().join("none").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--resume") && err.contains("no checkpoint"),
        "{err}"
    );
    let out = apc()
        .env("ROS_DOMAIN_ID", "199")
        .args([
            "run",
            "--config",
            config.to_str().unwrap(),
            "--learner",
            "remote",
        ])
        .args(["--resume", dir.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--resume") && err.contains("apc learn"),
        "{err}"
    );
}

/// A small config for the benchmark commands (the paper's sizes would take minutes).
fn small_bench_config(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string("config/franka_kitchen.yaml")
        .unwrap()
        .replace("actor_hidden: [512, 256]", "actor_hidden: [16]")
        .replace("critic_hidden: [512, 256]", "critic_hidden: [16]")
        .replace("batch_size: 256", "batch_size: 8")
        .replace("couplings: 10", "couplings: 2");
    let path = dir.join("small.yaml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn bench_compare_puts_each_figure_beside_the_reference_it_ran() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_bench_config(dir.path());
    // A stand-in for the PyTorch reference: the figures it prints are known.
    let fake = dir.path().join("python");
    std::fs::write(
        &fake,
        "#!/bin/sh\necho 'starting'\necho '{\"torch\": \"test\", \"threads\": 2, \"apc_steps_per_s\": {\"1\": 100.0, \"2\": 50.0, \"5\": 20.0}, \"flow_steps_per_s\": 10.0, \"act_us\": {\"median\": 900.0, \"p99\": 1000.0}}'\n",
    )
    .unwrap();
    let mut perms = std::fs::metadata(&fake).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&fake, perms).unwrap();
    let table = dir.path().join("table.md");
    let out = apc()
        .args([
            "bench",
            "compare",
            "--steps",
            "5",
            "--warmup",
            "30",
            "--flow-steps",
            "3",
        ])
        .arg("--config")
        .arg(&config)
        .arg("--torch-python")
        .arg(&fake)
        .arg("--out")
        .arg(&table)
        .output()
        .unwrap();
    succeeded(&out);
    let text = std::fs::read_to_string(&table).unwrap();
    assert_eq!(text, String::from_utf8_lossy(&out.stdout));
    assert!(
        text.contains("reference torch test with 2 threads"),
        "{text}"
    );
    let row = |name: &str| -> Vec<String> {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap_or_else(|| panic!("no row {name} in\n{text}"));
        line.split('|').map(|c| c.trim().to_string()).collect()
    };
    // | figure | apc_rl | reference | ratio | target |
    let two = row("APC env steps/s, 2 actors");
    assert_eq!(two[3], "50.0 (PyTorch)");
    let ours: f64 = two[2].parse().unwrap();
    let ratio: f64 = two[4].parse().unwrap();
    assert!((ratio - ours / 50.0).abs() < 0.01, "{two:?}");
    assert_eq!(two[5], ">= 1.5");
    let cost = row("5-actor step cost / (5 x 1-actor step cost)");
    assert_eq!(cost[3], "1.00 (PyTorch)"); // 100 / 20 / 5
    let flow = row("flow pretraining optimiser steps/s");
    assert_eq!(flow[3], "10.0 (PyTorch)");
    let replay = row("replay memory, 2 actors, 100k steps (MB)");
    let replay_ratio: f64 = replay[4].parse().unwrap();
    assert!(replay_ratio > 1.0 && replay_ratio <= 1.1, "{replay:?}");
}

#[test]
fn bench_compare_names_a_reference_that_fails() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_bench_config(dir.path());
    let out = apc()
        .args(["bench", "compare", "--torch-python", "/nonexistent/python"])
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/python"), "{err}");
}

/// `apc bench dds` on the small config, unpaced, episodes of 10, learning from step 5, with
/// `args`, in domain 180 + (pid + `offset`) % 40; its output (it must succeed).
fn bench_dds(offset: u32, args: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let config = small_bench_config(dir.path());
    let domain = 180 + ((std::process::id() + offset) % 40) as u16;
    let out = apc()
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["bench", "dds", "--rate", "0", "--episode-len", "10"])
        .args(["--learning-starts", "5"])
        .args(args)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    succeeded(&out)
}

#[test]
fn bench_fleet_delivers_every_snapshot_and_prints_each_encoding_beside_its_floor() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_bench_config(dir.path());
    // Another domain than the bench dds and node tests', which may run beside this one.
    let domain = 180 + ((std::process::id() + 20) % 40) as u16;
    let out = apc()
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["bench", "fleet", "--actors", "2", "--snapshots", "3"])
        .args(["--period-ms", "100", "--chunk-kib", "1"])
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    let text = succeeded(&out);
    for encoding in ["f32", "bf16"] {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("snapshot {encoding}:")))
            .unwrap_or_else(|| panic!("no {encoding} line in {text}"));
        // Chunks of 1 KiB: a snapshot of several, every one held, timed beside the reference.
        assert!(
            line.contains("0 of 3 never held")
                && line.contains("reference 100 ms")
                && line.contains("without DDS"),
            "{line}"
        );
        let chunks: usize = line
            .split(" chunks")
            .next()
            .and_then(|l| l.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{line}"));
        assert!(chunks > 1, "{line}");
    }
}

#[test]
fn bench_learner_feeds_one_learner_from_each_number_of_robots_and_splits_its_intake() {
    let dir = tempfile::tempdir().unwrap();
    let config = common::small_config(
        "config/pointmaze.yaml",
        dir.path(),
        &[("learning_starts: 30", "learning_starts: 20")],
    );
    // Another domain than the other bench tests', which may run beside this one.
    let domain = 180 + ((std::process::id() + 30) % 40) as u16;
    let out = apc()
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["bench", "learner", "--robots", "1,2", "--seconds", "2"])
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    let text = succeeded(&out);
    for (n, parts) in [(1, 1), (2, 2)] {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{n} robot(s): the learner stored ")))
            .unwrap_or_else(|| panic!("no line for {n} robot(s) in {text}"));
        let rate: f64 = line
            .split("stored ")
            .nth(1)
            .and_then(|l| l.split(' ').next())
            .and_then(|r| r.parse().ok())
            .unwrap_or_else(|| panic!("{line}"));
        assert!(rate > 0.0, "{line}");
        // One figure per robot, each of them storing.
        let split = line
            .rsplit_once(" (")
            .and_then(|(_, l)| l.split(';').next())
            .unwrap();
        let each: Vec<f64> = split.split(" + ").map(|x| x.parse().unwrap()).collect();
        assert_eq!(each.len(), parts, "{line}");
        assert!(each.iter().all(|&x| x > 0.0), "{line}");
    }
}

#[test]
fn bench_dds_times_every_observation_through_a_node_in_another_process() {
    let text = bench_dds(0, &["--steps", "30", "--update-timing", "after_act"]);
    // The probe timed 30 answers (3 episodes of 10, each last observation needing none), none
    // missing or for another stamp; the node in the other process timed the same 30.
    let probe = text
        .lines()
        .find(|l| {
            l.starts_with("update_timing after_act: feedback published -> its command received")
        })
        .unwrap_or_else(|| panic!("no probe figure in\n{text}"));
    assert!(
        probe.ends_with("(30 steps) | timeouts 0, stray 0"),
        "{probe}"
    );
    let node = text
        .lines()
        .find(|l| l.trim_start().starts_with("observation -> command (node)"))
        .unwrap_or_else(|| panic!("no node figure in\n{text}"));
    assert!(node.ends_with("(30 steps)"), "{node}");
    assert!(text.contains("acting: median"), "{text}");
}

#[test]
fn bench_dds_repeats_the_timings_and_ends_with_each_repetition_s_ratio_and_their_median() {
    // Another domain than the test above's, which may run beside this one.
    let text = bench_dds(
        20,
        &[
            "--steps",
            "20",
            "--update-timing",
            "none,after_act",
            "--repeat",
            "2",
        ],
    );
    for r in 1..=2 {
        assert!(text.contains(&format!("== repetition {r} of 2")), "{text}");
    }
    // Each repetition's after_act run is compared with its own floor ...
    let ratios = ratios_after(
        &text,
        "update_timing after_act: feedback published",
        "| p99 ",
    );
    assert_eq!(ratios.len(), 2, "{text}");
    // ... and the summary lists those two ratios and their median.
    let summary = text
        .lines()
        .find(|l| l.starts_with("update_timing after_act over 2 repetitions:"))
        .unwrap_or_else(|| panic!("no summary in\n{text}"));
    assert_lists_two_and_their_median(summary, &ratios, ", ");
    assert!(summary.contains("the node's own p99"), "{summary}");
    assert!(
        text.lines()
            .any(|l| l.starts_with("update_timing none over 2 repetitions: the node's own p99")),
        "{text}"
    );
    assert_refuses_zero_repetitions("dds");
}

#[test]
fn bench_node_repeats_core_and_node_in_turn_and_ends_with_each_ratio_s_median() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_bench_config(dir.path());
    // Another domain than the bench dds tests', which may run beside this one.
    let domain = 180 + ((std::process::id() + 10) % 40) as u16;
    let out = apc()
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args([
            "bench", "node", "--actors", "1,2", "--steps", "10", "--warmup", "10",
        ])
        .args(["--update-priority", "auto", "--repeat", "2", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    let text = succeeded(&out);
    for r in 1..=2 {
        assert!(text.contains(&format!("== repetition {r} of 2")), "{text}");
    }
    for k in [1, 2] {
        let label = format!("{k} actor(s), node (update_timing before_act, update_priority auto)");
        // Each repetition ran the core, then the node beside it, and compared the two ...
        assert_eq!(
            text.lines()
                .filter(|l| l.starts_with(&format!("{k} actor(s), core (apc bench apc):")))
                .count(),
            2,
            "{text}"
        );
        let ratios = ratios_after(&text, &format!("{label}:"), " | ");
        assert_eq!(ratios.len(), 2, "{text}");
        assert!(ratios.iter().all(|r| r.is_finite() && *r > 0.0), "{text}");
        // ... and the summary lists the two ratios and their median.
        let summary = text
            .lines()
            .find(|l| l.starts_with(&format!("{label} over 2 repetitions:")))
            .unwrap_or_else(|| panic!("no summary for {k} actor(s) in\n{text}"));
        assert_lists_two_and_their_median(summary, &ratios, " the core's, ");
    }
    assert_refuses_zero_repetitions("node");
}

/// The ratio ("0.93x") right after `marker` on each line of `text` that starts with `prefix`.
fn ratios_after(text: &str, prefix: &str, marker: &str) -> Vec<f64> {
    text.lines()
        .filter(|l| l.starts_with(prefix))
        .map(|l| {
            let x = l.split(marker).nth(1).and_then(|r| r.split('x').next());
            x.and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("no ratio in {l}"))
        })
        .collect()
}

/// `summary` lists `ratios` (two, rounded to two places), then `between`, then their median,
/// which is their mean (of the unrounded ratios: within the rounding).
fn assert_lists_two_and_their_median(summary: &str, ratios: &[f64], between: &str) {
    let listed = format!("{:.2}, {:.2}{between}median ", ratios[0], ratios[1]);
    assert!(
        summary.contains(&listed),
        "{summary} does not list {listed}"
    );
    let median: f64 = summary
        .split("median ")
        .nth(1)
        .and_then(|r| r.split('x').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no median in {summary}"));
    assert!(
        (median - (ratios[0] + ratios[1]) / 2.0).abs() <= 0.011,
        "{summary}"
    );
}

/// `apc bench BENCH --repeat 0` is refused, by the option's name.
fn assert_refuses_zero_repetitions(bench: &str) {
    let out = apc()
        .args(["bench", bench, "--repeat", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--repeat"));
}

#[test]
fn demo_refuses_a_temperature_that_is_not_positive_by_name() {
    for eta in ["0", "-1", "nan"] {
        let out = apc()
            .args(["demo", "--steps", "1"])
            .arg(format!("--eta={eta}"))
            .output()
            .unwrap();
        assert!(!out.status.success(), "--eta {eta} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!("--eta {eta}")) || err.contains("--eta NaN"),
            "{err}"
        );
    }
}

#[test]
fn experiment_refuses_a_method_its_suite_does_not_have_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = apc()
        .args(["experiment", "--suite", "tiny", "--methods", "sac,parrot"])
        .args(["--out", dir.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no method `parrot`") && err.contains("apc, sac"),
        "{err}"
    );
}

#[test]
fn experiment_refuses_a_goal_its_suite_does_not_have_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let run = |suite: &str, goals: &str| {
        let out = apc()
            .args(["experiment", "--suite", suite, "--goals", goals])
            .args(["--out", dir.path().to_str().unwrap()])
            .output()
            .unwrap();
        assert!(
            !out.status.success(),
            "{suite} --goals {goals} was accepted"
        );
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let err = run("aligned", "top_left,middle");
    assert!(
        err.contains("no goal `middle`") && err.contains("top_left, top_right, bottom_left"),
        "{err}"
    );
    let err = run("kitchen", "microwave");
    assert!(
        err.contains("no goal `microwave`") && err.contains("slide_cabinet, light_switch, none"),
        "{err}"
    );
    let err = run("suboptimal", "top_left");
    assert!(err.contains("one condition only"), "{err}");
    // Refused before anything is written: no empty suite folder is left behind.
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
}

#[test]
fn a_malformed_ros_domain_id_is_refused_by_name_never_read_as_domain_0() {
    for (bad, words) in [("abc", "not an integer"), ("300", "outside 0-232")] {
        for args in [
            vec!["run", "--config", "config/pointmaze.yaml", "--steps", "1"],
            vec!["demo", "--steps", "1", "--minutes", "0.1"],
        ] {
            let out = apc()
                .args(&args)
                .env("ROS_DOMAIN_ID", bad)
                .output()
                .unwrap();
            assert!(
                !out.status.success(),
                "{args:?} with ROS_DOMAIN_ID={bad} ran"
            );
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(
                err.contains("ROS_DOMAIN_ID") && err.contains(bad) && err.contains(words),
                "{args:?}: {err}"
            );
        }
    }
}

/// `apc lifecycle get|set` drives a managed `apc run` without a ROS install: its state, a
/// refused transition (non-zero, named), configure, and shutdown, which ends the node.
#[test]
fn apc_lifecycle_gets_the_state_and_takes_a_managed_node_through_its_transitions() {
    let domain = (180 + ((std::process::id() + 35) % 40) as u16).to_string();
    let mut node = common::Guard(
        apc()
            .env("ROS_DOMAIN_ID", &domain)
            .args(["run", "--config", "config/pointmaze.yaml"])
            .args(["--ros-args", "-p", "node.lifecycle:=true"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    let lifecycle = |args: &[&str]| {
        apc()
            .env("ROS_DOMAIN_ID", &domain)
            .arg("lifecycle")
            .args(args)
            .output()
            .unwrap()
    };
    assert_eq!(
        succeeded(&lifecycle(&["get", "/apc"])).trim(),
        "unconfigured [1]"
    );
    let refused = lifecycle(&["set", "/apc", "activate"]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("Transitioning failed: /apc refused 'activate'"),
        "{err}"
    );
    assert_eq!(
        succeeded(&lifecycle(&["set", "/apc", "configure"])).trim(),
        "Transitioning successful"
    );
    assert_eq!(
        succeeded(&lifecycle(&["get", "/apc"])).trim(),
        "inactive [2]"
    );
    succeeded(&lifecycle(&["set", "/apc", "shutdown"]));
    let status = common::wait(
        &mut node.0,
        std::time::Duration::from_secs(20),
        "apc run after shutdown",
    );
    assert!(status.success(), "{status}");
    // a node that is not there: named, within the timeout
    let missing = lifecycle(&["get", "/nobody", "--timeout", "1"]);
    assert!(!missing.status.success());
    assert!(
        String::from_utf8_lossy(&missing.stderr).contains("/nobody/get_state: no answer"),
        "{}",
        String::from_utf8_lossy(&missing.stderr)
    );
}
