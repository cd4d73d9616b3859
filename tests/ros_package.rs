//! The repository as a ROS 2 package in a workspace: `colcon build` (colcon from PyPI, the
//! venv's ROS 2 Jazzy wheels as the underlay) builds it, and with the workspace's setup sourced
//! rclpy imports apc_rl's messages from the workspace's install space. The node's cargo build
//! inside colcon is left out (`-DAPC_RL_BUILD_NODE=OFF`): it is the same `cargo build` the other
//! tests run. Needs the venv (`make venv`, which `make test` runs first).

use std::process::Command;

mod common;
use common::root;

#[test]
fn colcon_builds_the_package_and_rclpy_imports_its_messages_from_the_workspace() {
    let venv = root().join(".venv");
    let ws = tempfile::tempdir().unwrap();
    std::fs::create_dir(ws.path().join("src")).unwrap();
    std::os::unix::fs::symlink(root(), ws.path().join("src/apc_rl")).unwrap();
    let path = format!(
        "{}:{}",
        venv.join("bin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let build = Command::new(venv.join("bin/colcon"))
        .current_dir(ws.path())
        .env("PATH", &path)
        .env("AMENT_PREFIX_PATH", &venv)
        .env("CMAKE_PREFIX_PATH", &venv)
        .args(["build", "--packages-select", "apc_rl", "--cmake-args"])
        .args(["-DAPC_RL_BUILD_NODE=OFF", "-DBUILD_TESTING=OFF"])
        .arg(format!(
            "-DPython3_EXECUTABLE={}",
            venv.join("bin/python").display()
        ))
        .output()
        .unwrap();
    assert!(
        build.status.success(),
        "colcon build failed:\n{}\n{}",
        String::from_utf8_lossy(&build.stdout),
        String::from_utf8_lossy(&build.stderr)
    );
    let install = ws.path().join("install/apc_rl");
    assert!(install.join("share/apc_rl/package.xml").exists());
    assert!(install.join("share/apc_rl/msg/StepFeedback.msg").exists());
    let import = Command::new("bash")
        .current_dir(ws.path())
        .env("PATH", &path)
        .arg("-c")
        .arg(format!(
            "source install/setup.bash && {} -c 'import apc_rl.msg as m; print(m.__file__); m.TrainingStatus()'",
            venv.join("bin/python").display()
        ))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&import.stdout);
    assert!(
        import.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&import.stderr)
    );
    // from the workspace, not from the venv's own copy (make ros)
    assert!(
        out.contains(&install.display().to_string()),
        "imported from {out}"
    );
}
