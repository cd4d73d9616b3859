//! rosbag2 reading, writing, alignment and pretraining, against bags written by the `rosbags`
//! Python library (the bridge's virtual environment; `make test` creates it) and by apc_rl.

use apc_rl::bag::dataset::{DatasetError, align};
use apc_rl::bag::metadata::offered_qos_v8;
use apc_rl::bag::writer::BagWriter;
use apc_rl::bag::{Bag, BagError, cdr};
use apc_rl::config::Config;
use apc_rl::msgs::{Header, Odometry, StepFeedback, Time, TwistStamped};
use std::path::Path;
use std::process::Command;

mod common;
use common::{apc, root, succeeded};

fn python(script: &str) -> String {
    let py = root().join(".venv/bin/python");
    assert!(
        py.exists(),
        "run `make venv` first ({} missing)",
        py.display()
    );
    let out = Command::new(py).arg("-c").arg(script).output().unwrap();
    succeeded(&out);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn pointmaze_config() -> Config {
    Config::load(root().join("config/pointmaze.yaml")).unwrap()
}

#[test]
fn a_shipped_mcap_bag_reads_decodes_and_reencodes_byte_for_byte() {
    let bag = Bag::open(root().join("bags/pointmaze_top_left")).unwrap();
    assert_eq!(bag.metadata.version, 8);
    assert_eq!(bag.metadata.storage, "mcap");
    let read = bag.read(&[]).unwrap();
    assert!(read.problems.is_empty(), "{:?}", read.problems);
    assert_eq!(read.messages.len() as u64, bag.metadata.message_count);
    for t in &bag.metadata.topics {
        let n = read.messages.iter().filter(|m| m.topic == t.name).count() as u64;
        assert_eq!(n, t.count, "{}", t.name);
    }
    for m in &read.messages {
        let again = match m.topic.as_str() {
            "/odom" => cdr::encode(&cdr::decode::<Odometry>(&m.data).unwrap()),
            "/cmd_vel" => cdr::encode(&cdr::decode::<TwistStamped>(&m.data).unwrap()),
            "/apc/step" => cdr::encode(&cdr::decode::<StepFeedback>(&m.data).unwrap()),
            other => panic!("unexpected topic {other}"),
        }
        .unwrap();
        assert_eq!(again, m.data, "{} at {}", m.topic, m.log_time);
    }
    // The demonstrations align: every command has its observation 1 us before it.
    let d = align(&bag, &pointmaze_config(), 50_000_000).unwrap();
    assert_eq!(d.commands, bag.topic("/cmd_vel").unwrap().count as usize);
    assert_eq!(d.demos.len(), d.commands, "{}", d.report());
    assert_eq!(d.episodes, 100);
}

#[test]
fn a_sqlite3_bag_from_rosbags_reads_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db3bag");
    let out = python(&format!(
        r#"
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
ts = get_typestore(Stores.ROS2_JAZZY)
Odometry = ts.types['nav_msgs/msg/Odometry']
TwistStamped = ts.types['geometry_msgs/msg/TwistStamped']
Header = ts.types['std_msgs/msg/Header']; Time = ts.types['builtin_interfaces/msg/Time']
P = ts.types['geometry_msgs/msg/Pose']; Pt = ts.types['geometry_msgs/msg/Point']
Q = ts.types['geometry_msgs/msg/Quaternion']; V = ts.types['geometry_msgs/msg/Vector3']
PC = ts.types['geometry_msgs/msg/PoseWithCovariance']; TC = ts.types['geometry_msgs/msg/TwistWithCovariance']
T = ts.types['geometry_msgs/msg/Twist']
import numpy as np
with Writer('{path}', version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
    co = w.add_connection('/odom', Odometry.__msgtype__, typestore=ts)
    cc = w.add_connection('/cmd_vel', TwistStamped.__msgtype__, typestore=ts)
    for i in range(5):
        h = Header(stamp=Time(sec=1, nanosec=i * 1000), frame_id='map')
        o = Odometry(header=h, child_frame_id='base',
            pose=PC(pose=P(position=Pt(x=0.1 * i, y=-0.2, z=0.0), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)), covariance=np.arange(36, dtype=np.float64)),
            twist=TC(twist=T(linear=V(x=1.0, y=2.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.5)), covariance=np.zeros(36)))
        w.write(co, 1_000_000_000 + i * 10_000_000, ts.serialize_cdr(o, Odometry.__msgtype__))
        c = TwistStamped(header=h, twist=T(linear=V(x=0.5, y=-0.5, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)))
        w.write(cc, 1_000_000_001 + i * 10_000_000, ts.serialize_cdr(c, TwistStamped.__msgtype__))
print('ok')
"#,
        path = path.display()
    ));
    assert_eq!(out.trim(), "ok");
    let bag = Bag::open(&path).unwrap();
    assert_eq!(bag.metadata.storage, "sqlite3");
    let read = bag.read(&["/odom"]).unwrap();
    assert_eq!(read.messages.len(), 5);
    for (i, m) in read.messages.iter().enumerate() {
        let o: Odometry = cdr::decode(&m.data).unwrap();
        assert_eq!(o.header.stamp.nanosec, i as u32 * 1000);
        assert!((o.pose.pose.position.x - 0.1 * i as f64).abs() < 1e-12);
        assert_eq!(o.pose.covariance.0[35], 35.0);
        assert_eq!(cdr::encode(&o).unwrap(), m.data);
    }
    let d = align(&bag, &pointmaze_config(), 1_000_000).unwrap();
    assert_eq!(d.demos.len(), 5);
    let (obs, act) = d.demos.gather(&[2]);
    assert_eq!(obs, vec![0.2, -0.2, 1.0, 2.0]);
    assert_eq!(act, vec![0.5, -0.5]);
}

fn header(ns: i64) -> Header {
    Header {
        stamp: Time::from_nanos(ns),
        frame_id: String::new(),
    }
}

fn odom(ns: i64, x: f64) -> Vec<u8> {
    let mut o = Odometry {
        header: header(ns),
        ..Default::default()
    };
    o.pose.pose.position.x = x;
    cdr::encode(&o).unwrap()
}

fn command(ns: i64, a: [f64; 2]) -> Vec<u8> {
    let mut c = TwistStamped {
        header: header(ns),
        ..Default::default()
    };
    c.twist.linear.x = a[0];
    c.twist.linear.y = a[1];
    cdr::encode(&c).unwrap()
}

fn step(ns: i64, step: u32) -> Vec<u8> {
    cdr::encode(&StepFeedback {
        header: header(ns),
        step,
        ..Default::default()
    })
    .unwrap()
}

fn new_bag(dir: &Path) -> BagWriter {
    let mut w = BagWriter::create(dir).unwrap();
    let qos = offered_qos_v8(true, false, 10);
    w.add_topic("/odom", "nav_msgs/msg/Odometry", &qos).unwrap();
    w.add_topic("/cmd_vel", "geometry_msgs/msg/TwistStamped", &qos)
        .unwrap();
    w.add_topic("/apc/step", "apc_rl/msg/StepFeedback", &qos)
        .unwrap();
    w
}

#[test]
fn alignment_keeps_and_drops_exactly_the_expected_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synthetic");
    let mut w = new_bag(&path);
    let ms = 1_000_000;
    let t0 = 1_000 * ms;
    // Episode 0: steps at 0, 10, 20, 30 ms; commands 2 ms after each observation.
    w.write("/apc/step", t0, &step(t0, 0)).unwrap();
    for k in 0..4 {
        let t = t0 + k * 10 * ms;
        w.write("/odom", t, &odom(t, k as f64)).unwrap();
        let a = match k {
            1 => [f64::NAN, 0.0], // non-finite action: dropped
            2 => [1.5, 0.0],      // out of range (bound 1): dropped
            _ => [0.1 * k as f64, -0.1],
        };
        w.write("/cmd_vel", t + 2 * ms, &command(t, a)).unwrap();
    }
    // A command 80 ms after the last observation: too old at a 50 ms tolerance.
    w.write("/cmd_vel", t0 + 110 * ms, &command(t0, [0.0, 0.0]))
        .unwrap();
    // Episode 1: one good pair; a command logged before any observation of it is still paired
    // with the newest earlier one only if that is fresh (it is not: 200 ms gap).
    let t1 = t0 + 300 * ms;
    w.write("/apc/step", t1, &step(t1, 0)).unwrap();
    w.write("/cmd_vel", t1 - 1, &command(t1, [0.2, 0.2]))
        .unwrap();
    w.write("/odom", t1, &odom(t1, 9.0)).unwrap();
    w.write("/cmd_vel", t1 + ms, &command(t1, [0.3, 0.3]))
        .unwrap();
    w.finish().unwrap();

    let bag = Bag::open(&path).unwrap();
    let d = align(&bag, &pointmaze_config(), 50 * ms).unwrap();
    assert_eq!(d.commands, 7);
    assert_eq!(d.demos.len(), 3, "{}", d.report());
    assert_eq!(d.episodes, 2);
    assert_eq!(d.episode_of, vec![0, 0, 1]);
    assert_eq!(
        d.dropped.get("command: non_finite"),
        Some(&1),
        "{}",
        d.report()
    );
    assert_eq!(d.dropped.get("action: out_of_range"), Some(&1));
    assert_eq!(
        d.dropped
            .get("observation: no observation within the tolerance"),
        Some(&2)
    );
    let (obs, act) = d.demos.gather(&[0, 1, 2]);
    assert_eq!(&obs[0..4], &[0.0, 0.0, 0.0, 0.0]);
    assert_eq!(&obs[4..8], &[3.0, 0.0, 0.0, 0.0]);
    assert_eq!(&obs[8..12], &[9.0, 0.0, 0.0, 0.0]);
    assert_eq!(act, vec![0.0, -0.1, 0.3, -0.1, 0.3, 0.3]);
}

#[test]
fn bad_bags_and_configs_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    // No metadata.yaml.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let e = Bag::open(&empty).unwrap_err();
    assert!(matches!(e, BagError::MissingMetadata { .. }), "{e}");
    assert!(e.to_string().contains("metadata.yaml"));

    // A recorder killed mid-write (no finish, nothing after the last flush reaches the disk):
    // the flushed messages survive, with the metadata written at that flush.
    let killed = dir.path().join("killed");
    let mut w = new_bag(&killed);
    for k in 0..50 {
        w.write("/odom", 1_000 + k, &odom(k, 0.0)).unwrap();
    }
    w.flush().unwrap();
    for k in 50..80 {
        w.write("/odom", 1_000 + k, &odom(k, 0.0)).unwrap();
    }
    std::mem::forget(w);
    let bag = Bag::open(&killed).unwrap();
    assert_eq!(bag.metadata.message_count, 50);
    assert_eq!(bag.read(&["/odom"]).unwrap().messages.len(), 50);

    // A truncated .mcap: what precedes the damage is read, the damage is reported.
    let cut = dir.path().join("cut");
    let mut w = new_bag(&cut);
    let mut rng = apc_rl::rng::stream(3, "noise");
    for k in 0..100 {
        // Random covariances: chunks that do not compress, so half the file is half the data.
        let mut o = Odometry {
            header: header(k),
            ..Default::default()
        };
        for (c, n) in o
            .pose
            .covariance
            .0
            .iter_mut()
            .zip(apc_rl::rng::normal_vec(&mut rng, 36))
        {
            *c = f64::from(n);
        }
        w.write("/odom", 1_000 + k, &cdr::encode(&o).unwrap())
            .unwrap();
        if k % 10 == 9 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap();
    let file = cut.join("cut_0.mcap");
    let bytes = std::fs::read(&file).unwrap();
    let whole = Bag::open(&cut).unwrap().read(&["/odom"]).unwrap();
    assert_eq!(whole.messages.len(), 100);
    std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    let part = Bag::open(&cut).unwrap().read(&["/odom"]).unwrap();
    assert!(
        (10..100).contains(&part.messages.len()),
        "{} survived",
        part.messages.len()
    );
    assert!(!part.problems.is_empty());
    assert!(
        part.problems[0].contains("cut_0.mcap"),
        "{:?}",
        part.problems
    );
    std::fs::write(&file, &bytes[..5]).unwrap();
    let e = Bag::open(&cut).unwrap().read(&["/odom"]).unwrap_err();
    assert!(e.to_string().contains("cut_0.mcap"), "{e}");

    // Config topics not in the bag.
    let car = Config::load(root().join("config/car_racing.yaml")).unwrap();
    let bag = Bag::open(root().join("bags/pointmaze_top_left")).unwrap();
    let e = align(&bag, &car, 50_000_000).unwrap_err().to_string();
    assert!(e.contains("/track") && e.contains("not in the bag"), "{e}");

    // An unknown message type.
    let odd = dir.path().join("odd");
    let out = python(&format!(
        r#"
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore
ts = get_typestore(Stores.ROS2_JAZZY)
S = ts.types['std_msgs/msg/String']
with Writer('{}', version=8) as w:
    c = w.add_connection('/odom', S.__msgtype__, typestore=ts)
    w.write(c, 1, ts.serialize_cdr(S(data='hi'), S.__msgtype__))
    d = w.add_connection('/cmd_vel', S.__msgtype__, typestore=ts)
print('ok')
"#,
        odd.display()
    ));
    assert_eq!(out.trim(), "ok");
    let e = align(&Bag::open(&odd).unwrap(), &pointmaze_config(), 1)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("std_msgs/msg/String") && e.contains("/odom"),
        "{e}"
    );

    // Nothing survives alignment.
    let none = dir.path().join("none");
    let mut w = new_bag(&none);
    w.write("/cmd_vel", 5, &command(5, [0.0, 0.0])).unwrap();
    w.finish().unwrap();
    match align(&Bag::open(&none).unwrap(), &pointmaze_config(), 1) {
        Err(DatasetError::Empty { report, .. }) => {
            assert!(report.contains("1 dropped"), "{report}")
        }
        other => panic!("{other:?}"),
    }

    // An undecodable message is counted, the good ones are kept.
    let garbled = dir.path().join("garbled");
    let mut w = new_bag(&garbled);
    w.write("/odom", 10, &odom(10, 1.0)).unwrap();
    w.write("/cmd_vel", 11, &[0, 1, 0, 0, 9]).unwrap();
    w.write("/cmd_vel", 12, &command(10, [0.1, 0.1])).unwrap();
    w.finish().unwrap();
    let d = align(&Bag::open(&garbled).unwrap(), &pointmaze_config(), 1_000).unwrap();
    assert_eq!(d.demos.len(), 1);
    assert_eq!(d.bad_messages.len(), 1, "{:?}", d.bad_messages);
}

#[test]
fn bags_written_here_open_in_rosbags_with_every_message() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ours");
    let mut w = new_bag(&path);
    for k in 0..20i64 {
        w.write("/odom", 1_000 + k * 10, &odom(k, k as f64))
            .unwrap();
        w.write("/cmd_vel", 1_001 + k * 10, &command(k, [0.1, 0.2]))
            .unwrap();
        w.write("/apc/step", 1_002 + k * 10, &step(k, k as u32))
            .unwrap();
    }
    w.finish().unwrap();
    let out = python(&format!(
        r#"
import json
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
with AnyReader([Path('{}')], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
    counts = {{}}
    xs = []
    for c, t, raw in r.messages():
        m = r.deserialize(raw, c.msgtype)
        counts[c.topic] = counts.get(c.topic, 0) + 1
        if c.topic == '/odom':
            xs.append(m.pose.pose.position.x)
        if c.topic == '/apc/step':
            last_step = m.step
    print(json.dumps({{'counts': counts, 'xs': xs, 'last_step': last_step, 'types': {{c.topic: c.msgtype for c in r.connections}}}}))
"#,
        path.display()
    ));
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    for t in ["/odom", "/cmd_vel", "/apc/step"] {
        assert_eq!(v["counts"][t], 20, "{out}");
    }
    assert_eq!(v["xs"][19], 19.0);
    assert_eq!(v["last_step"], 19);
    assert_eq!(v["types"]["/apc/step"], "apc_rl/msg/StepFeedback");
}

#[test]
fn pretrain_on_a_bimodal_bag_gives_a_prior_whose_samples_show_both_modes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bimodal");
    let mut w = new_bag(&path);
    // The same state, and actions near (+0.6, +0.6) or (-0.6, -0.6), half and half.
    let mut rng = apc_rl::rng::stream(11, "bimodal");
    for k in 0..800i64 {
        let t = 1_000_000 + k * 1_000_000;
        w.write("/odom", t, &odom(t, 0.5)).unwrap();
        let n = apc_rl::rng::normal_vec(&mut rng, 2);
        let s = if k % 2 == 0 { 0.6 } else { -0.6 };
        let a = [s + 0.05 * f64::from(n[0]), s + 0.05 * f64::from(n[1])];
        w.write("/cmd_vel", t + 10, &command(t, a)).unwrap();
    }
    w.finish().unwrap();
    let config = dir.path().join("config.yaml");
    let text = std::fs::read_to_string(root().join("config/pointmaze.yaml"))
        .unwrap()
        .replace("couplings: 10", "couplings: 4")
        .replace("hidden: [256]", "hidden: [32]")
        .replace("lr: 0.0001", "lr: 0.003")
        .replace("epochs: 100", "epochs: 40")
        .replace("min_steps: 20000", "min_steps: 0");
    std::fs::write(&config, text).unwrap();
    let prior = dir.path().join("prior");
    let out = apc()
        .args(["pretrain", "--bag", path.to_str().unwrap()])
        .args(["--config", config.to_str().unwrap()])
        .args(["--out", prior.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = succeeded(&out);
    assert!(stdout.contains("800 pair(s) kept"), "{stdout}");
    assert!(stdout.contains("prior epoch   0: loss"), "{stdout}");
    assert!(stdout.contains("held-out NLL"), "{stdout}");
    assert!(prior.join("prior.yaml").exists() && prior.join("fit.csv").exists());
    // The paper's Fig. 4a in the prior's folder: samples beside the demonstrations.
    let samples = std::fs::read_to_string(prior.join("samples.csv")).unwrap();
    let of = |kind: &str, m: f64| {
        samples
            .lines()
            .filter(|l| l.starts_with(&format!("0,{kind},")))
            .filter(|l| {
                let a: Vec<f64> = l.split(',').skip(2).map(|x| x.parse().unwrap()).collect();
                (a[0] - m).abs() < 0.3 && (a[1] - m).abs() < 0.3
            })
            .count()
    };
    assert!(
        of("prior", 0.6) > 100 && of("prior", -0.6) > 100,
        "prior samples at state 0: {} near +0.6, {} near -0.6 of 500",
        of("prior", 0.6),
        of("prior", -0.6)
    );
    assert_eq!(of("demonstration", 0.6) + of("demonstration", -0.6), 200);
    if root().join(".venv/bin/python").exists() {
        assert!(prior.join("samples.png").exists(), "samples.png not drawn");
    }
    let info = std::fs::read_to_string(prior.join("prior.yaml")).unwrap();
    assert!(
        info.contains("crc32:") && info.contains("bimodal"),
        "{info}"
    );

    let out = apc()
        .args(["prior", "sample", "--prior", prior.to_str().unwrap()])
        .args(["--state", "0.5,0,0,0", "-n", "400"])
        .output()
        .unwrap();
    succeeded(&out);
    let rows: Vec<Vec<f64>> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 400);
    let near = |m: f64| {
        rows.iter()
            .filter(|r| (r[0] - m).abs() < 0.3 && (r[1] - m).abs() < 0.3)
            .count()
    };
    let (up, down) = (near(0.6), near(-0.6));
    assert!(
        up > 80 && down > 80,
        "modes: {up} near +0.6, {down} near -0.6"
    );

    // Encode: a demonstrated action is far more likely than one between the modes.
    let ll = |a: &str| -> f64 {
        let out = apc()
            .args(["prior", "encode", "--prior", prior.to_str().unwrap()])
            .args(["--state", "0.5,0,0,0", "--action", a])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        text.lines()
            .find_map(|l| l.strip_prefix("log_likelihood: "))
            .unwrap_or_else(|| panic!("{text}"))
            .parse()
            .unwrap()
    };
    assert!(ll("0.6,0.6") > ll("0,0") + 1.0);
    let bad = apc()
        .args(["prior", "encode", "--prior", prior.to_str().unwrap()])
        .args(["--state", "0.5,0", "--action", "0,0"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("takes 4"));
}
