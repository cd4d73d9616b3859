//! Large samples between processes over real DDS (`apc bench dds-sizes`): a RustDDS writer in
//! one `apc` process, the reader another `apc` (RustDDS), Cyclone DDS or rclpy on Fast DDS from
//! the bridge's venv. Each size must arrive whole, every sample, in order, on a reliable topic:
//! the largest sizes docs/ROS.md ("Large samples") measures as delivered to each, every time
//! (4 MB, about a policy snapshot's size, to every vendor).

mod common;

use common::root;

/// A domain per test (they run in parallel on the same topic names): 200-207, beside the
/// long runs' 230-232.
fn domain(test: u16) -> u16 {
    200 + (std::process::id() % 2) as u16 * 4 + test
}

/// `apc bench dds-sizes --strict` to `peer`, `samples` samples of each of `sizes` on `domain`:
/// its stdout, once it has exited successfully (every size whole, every sample, in order).
fn bench_sizes(peer: &str, sizes: &str, samples: u32, domain: u16) -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_apc"))
        .current_dir(root())
        .args(["bench", "dds-sizes", "--strict", "--idle-s", "10"])
        .args(["--samples", &samples.to_string()])
        .args(["--peer", peer, "--sizes", sizes, "--domain"])
        .arg(domain.to_string())
        .output()
        .expect("apc runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{peer} {sizes}: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

fn sizes(peer: &str, sizes: &str, test: u16) {
    let stdout = bench_sizes(peer, sizes, 3, domain(test));
    // One row per size, each with all three samples and in order.
    let rows: Vec<&str> = stdout.lines().filter(|l| l.contains(" 3/3 ")).collect();
    assert_eq!(rows.len(), sizes.split(',').count(), "{stdout}");
    assert!(rows.iter().all(|r| r.contains(" yes ")), "{stdout}");
}

#[test]
fn rustdds_delivers_8_mb_samples_to_rustdds() {
    sizes("rustdds", "1k,1M,8M", 0);
}

#[test]
fn rustdds_delivers_4_mb_samples_to_rclpy_on_fast_dds() {
    sizes("rclpy", "1k,1M,4M", 1);
}

#[test]
fn rustdds_delivers_4_mb_samples_to_cyclone_dds_on_every_topic() {
    // A burst on each of several topics, each reader matched just before it: every sample of
    // each arrives (a Cyclone DDS reader once dropped all but the first of a burst whose first
    // heartbeat announced the whole burst: vendor/README.md).
    sizes("cyclonedds", "1k,64k,1M,4M", 2);
}

#[test]
fn a_reader_that_cannot_start_is_a_named_error() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_apc"))
        .current_dir(root())
        .args(["bench", "dds-sizes", "--strict", "--peer", "cyclonedds"])
        .args([
            "--python",
            "/nonexistent/python",
            "--sizes",
            "1k",
            "--domain",
        ])
        .arg(domain(3).to_string())
        .output()
        .expect("apc runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cyclonedds reader"), "{err}");
}

#[test]
fn a_cyclone_dds_reader_of_another_type_neither_matches_nor_stalls_a_reliable_writer() {
    // A Cyclone DDS reader of geometry_msgs/Twist on the writer's UInt8MultiArray topic: Cyclone
    // does not match the two, so that reader never acknowledges. RustDDS must not match it
    // either (vendor/README.md): a writer that counted it as a reliable reader would fill its
    // send window of 8,192 unacknowledged samples and stop delivering to the real reader.
    let domain = domain(3);
    // killed when the test ends, however it ends
    let _stranger = common::Guard(
        std::process::Command::new(root().join(".venv/bin/python"))
            .current_dir(root().join("bridge"))
            .env("ROS_DOMAIN_ID", domain.to_string())
            .args([
                "-c",
                "import time\n\
             from apc_bridge.msgs import Twist\n\
             from apc_bridge.transport import CycloneTransport\n\
             t = CycloneTransport()\n\
             t.subscribe('/apc_sizes/b100', Twist, lambda m: None)\n\
             time.sleep(120)\n",
            ])
            .spawn()
            .expect("the bridge's venv runs"),
    );
    std::thread::sleep(std::time::Duration::from_secs(3));
    let stdout = bench_sizes("rustdds", "100", 9000, domain);
    assert!(stdout.contains(" 9000/9000 "), "{stdout}");
}
