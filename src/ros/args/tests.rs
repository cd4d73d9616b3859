//! The `--ros-args` parser's tests: every rule ROS 2 defines that the node takes, and the named errors.

use super::*;

fn args(s: &str) -> Vec<String> {
    s.split_whitespace().map(String::from).collect()
}

fn maze() -> Config {
    Config::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/pointmaze.yaml"
    ))
    .unwrap()
}

#[test]
fn ros_args_blocks_are_split_out_as_rcl_does() {
    let (plain, ros) = split(args(
        "apc run --ros-args -r __ns:=/r1 -- --config c.yaml --ros-args -p apc.eta:=0.5",
    ));
    assert_eq!(plain, args("apc run --config c.yaml"));
    assert_eq!(ros, args("-r __ns:=/r1 -p apc.eta:=0.5"));
}

#[test]
fn name_namespace_remaps_and_parameters_apply_to_the_config() {
    let ros = RosArgs::parse(&args(
        "-r __ns:=/robot1 -r __node:=learner -r cmd_vel:=/base/cmd_vel -r other:odom:=x \
         -p apc.eta:=0.5 --param node.watchdog_timeout_ms:=250 --log-level DEBUG",
    ))
    .unwrap();
    let mut c = maze();
    let log = ros.apply(&mut c).unwrap();
    assert_eq!(c.node.fully_qualified_name(), "/robot1/learner");
    assert_eq!(c.apc.eta, 0.5);
    assert_eq!(c.node.watchdog_timeout_ms, 250);
    assert_eq!(
        c.node.remap.len(),
        1,
        "the rule for node `other` is not ours"
    );
    let env = c.node.environment_namespace(&c.node.environments[0]);
    assert_eq!(c.node.topic_name(&env, "cmd_vel"), "/base/cmd_vel");
    assert_eq!(c.node.topic_name(&env, "odom"), "/robot1/odom");
    assert!(
        log.iter().any(|l| l.contains("apc.eta = 0.5 (-p)")),
        "{log:?}"
    );
    assert_eq!(ros.log_filter("learner").as_deref(), Some("debug"));
    let mut c = maze();
    RosArgs::parse(&args("-p use_sim_time:=true"))
        .unwrap()
        .apply(&mut c)
        .unwrap();
    assert!(c.node.use_sim_time);
}

#[test]
fn a_params_file_applies_its_sections_for_this_node_and_p_wins() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("params.yaml");
    std::fs::write(
        &file,
        "/**:\n  ros__parameters:\n    apc:\n      eta: 0.25\n    node.rate_hz: 30.0\n\
         /robot1/apc:\n  ros__parameters:\n    node:\n      watchdog_timeout_ms: 300\n\
         /other:\n  ros__parameters:\n    apc: {eta: 9.0}\n",
    )
    .unwrap();
    let ros = RosArgs::parse(&[
        "--params-file".into(),
        file.display().to_string(),
        "-r".into(),
        "__ns:=robot1".into(),
        "-p".into(),
        "node.rate_hz:=40".into(),
    ])
    .unwrap();
    let mut c = maze();
    ros.apply(&mut c).unwrap();
    assert_eq!(c.node.namespace, "/robot1");
    assert_eq!(c.apc.eta, 0.25);
    assert_eq!(c.node.watchdog_timeout_ms, 300);
    assert_eq!(c.node.rate_hz, 40.0, "-p after the file wins");
}

#[test]
fn bad_arguments_and_parameters_are_named_errors_and_leave_the_config_alone() {
    for (line, needle) in [
        ("--frobnicate", "unknown ROS argument `--frobnicate`"),
        ("-r odom", "expected from:=to"),
        ("-r __bogus:=x", "unknown special name `__bogus`"),
        ("-p apc.eta", "expected name:=value"),
        ("-p", "-p needs name:=value"),
        ("--log-level loud", "--log-level loud"),
        ("--enclave", "needs an enclave"),
        ("--enclave apc", "absolute"),
    ] {
        let err = RosArgs::parse(&args(line)).unwrap_err().to_string();
        assert!(err.contains(needle), "{line}: {err}");
    }
    let original = maze();
    for (line, needle) in [
        (
            "-p apc.etaa:=0.5",
            "parameter `apc.etaa`: the config has no `etaa`",
        ),
        ("-p apc.eta:=-1", "apc.eta"),
        ("-p apc.eta:=fast", "apc.eta"),
        ("-p node:=1", "is a section"),
        ("-p use_sim_time:=maybe", "node.use_sim_time"),
        ("-r __ns:=/9robot", "node.namespace"),
        ("-r odom:=/a//b", "node.remap"),
    ] {
        let mut c = original.clone();
        let err = RosArgs::parse(&args(line))
            .unwrap()
            .apply(&mut c)
            .unwrap_err()
            .to_string();
        assert!(err.contains(needle), "{line}: {err}");
        assert_eq!(c, original, "{line}: the config changed on error");
    }
    let missing = RosArgs::parse(&args("--params-file /nonexistent/p.yaml")).unwrap();
    let err = missing.apply(&mut maze()).unwrap_err().to_string();
    assert!(err.contains("/nonexistent/p.yaml"), "{err}");
}
