//! Features as data: the three presets give their hand-written features' observations value
//! for value, a custom YAML list parses and resolves, and every bad term or message is a named
//! error.

use super::*;
use crate::config::node::{FeaturesConfig, InputConfig, Topics};
use crate::features::car::CarFeatures;
use crate::features::kitchen::{KitchenFeatures, OBJECT_JOINTS};
use crate::msgs::{Path, PoseStamped};
use crate::task_features::expand;
use nalgebra::Vector2;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

fn rng() -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(7)
}

fn preset(f: &FeaturesConfig, robot: Option<&[String]>) -> (FeatureSpec, Vec<InputConfig>) {
    let (inputs, terms) = expand(f, &Topics::default());
    let infos: Vec<_> = inputs.iter().map(InputConfig::info).collect();
    (FeatureSpec::resolve(&infos, &terms, robot).unwrap(), inputs)
}

fn random_odom(r: &mut impl Rng) -> Odometry {
    let mut o = Odometry::default();
    let (p, t) = (&mut o.pose.pose, &mut o.twist.twist);
    p.position.x = r.random_range(-5.0..5.0);
    p.position.y = r.random_range(-5.0..5.0);
    p.position.z = r.random_range(-1.0..1.0);
    let yaw: f64 = r.random_range(-3.0..3.0);
    p.orientation.z = (yaw / 2.0).sin();
    p.orientation.w = (yaw / 2.0).cos();
    t.linear.x = r.random_range(-2.0..2.0);
    t.linear.y = r.random_range(-2.0..2.0);
    t.linear.z = r.random_range(-2.0..2.0);
    t.angular.x = r.random_range(-2.0..2.0);
    t.angular.y = r.random_range(-2.0..2.0);
    t.angular.z = r.random_range(-2.0..2.0);
    o
}

fn random_states(r: &mut impl Rng, names: &[String]) -> JointState {
    let mut names = names.to_vec();
    names.shuffle(r);
    JointState {
        position: names.iter().map(|_| r.random_range(-2.0..2.0)).collect(),
        velocity: names.iter().map(|_| r.random_range(-2.0..2.0)).collect(),
        effort: names.iter().map(|_| r.random_range(-2.0..2.0)).collect(),
        name: names,
        ..Default::default()
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn the_pointmaze_preset_is_the_hand_written_features_value_for_value() {
    let (spec, inputs) = preset(&FeaturesConfig::Pointmaze, None);
    assert_eq!(spec.dim(), 4);
    assert_eq!(inputs[0].kind, InputType::Odometry);
    let mut r = rng();
    for _ in 0..200 {
        let o = random_odom(&mut r);
        let got = spec
            .observation(&["/odom"], &[Some(InputRef::Odometry(&o))])
            .unwrap();
        let want = crate::features::pointmaze::observation("/odom", &o).unwrap();
        assert_eq!(bits(&got), bits(&want));
    }
}

#[test]
fn the_kitchen_preset_is_the_hand_written_features_value_for_value() {
    let robot: Vec<String> = (1..=9).map(|i| format!("robot:panda0_joint{i}")).collect();
    let (spec, inputs) = preset(
        &FeaturesConfig::FrankaKitchen {
            object_joints: vec![],
        },
        Some(&robot),
    );
    let reference = KitchenFeatures {
        robot_joints: robot.clone(),
        object_joints: OBJECT_JOINTS.iter().map(|s| s.to_string()).collect(),
    };
    assert_eq!(spec.dim(), 59);
    assert_eq!(spec.dim(), reference.dim());
    assert_eq!(inputs.len(), 3);
    let mut r = rng();
    let topics = ["/joint_states", "/object_states", "/kettle/odom"];
    for _ in 0..200 {
        let j = random_states(&mut r, &robot);
        let o = random_states(&mut r, &reference.object_joints);
        let k = random_odom(&mut r);
        let got = spec
            .observation(
                &topics,
                &[
                    Some(InputRef::JointState(&j)),
                    Some(InputRef::JointState(&o)),
                    Some(InputRef::Odometry(&k)),
                ],
            )
            .unwrap();
        let want = reference
            .observation((topics[0], &j), (topics[1], &o), (topics[2], &k))
            .unwrap();
        assert_eq!(bits(&got), bits(&want));
    }
}

fn random_track(r: &mut impl Rng) -> Track {
    let n = 60;
    let radius = r.random_range(30.0..60.0);
    let path = Path {
        poses: (0..n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                let mut p = PoseStamped::default();
                p.pose.position.x = radius * a.cos();
                p.pose.position.y = radius * a.sin();
                p
            })
            .collect(),
        ..Default::default()
    };
    Track::from_path("/track", &path).unwrap()
}

#[test]
fn the_car_racing_preset_is_the_hand_written_features_value_for_value() {
    let car = FeaturesConfig::CarRacing {
        half_width: 6.667,
        lookahead: 5,
        stride: 2,
    };
    let (spec, inputs) = preset(&car, None);
    assert!(inputs[1].latched && inputs[1].kind == InputType::Path);
    let reference = CarFeatures {
        half_width: 6.667,
        lookahead: 5,
        stride: 2,
    };
    assert_eq!(spec.dim(), reference.dim());
    let mut r = rng();
    for _ in 0..100 {
        let track = random_track(&mut r);
        let mut o = random_odom(&mut r);
        let p = track.points[r.random_range(0..track.points.len())] + Vector2::new(1.0, -0.5);
        o.pose.pose.position.x = p.x;
        o.pose.pose.position.y = p.y;
        let got = spec
            .observation(
                &["/odom", "/track"],
                &[Some(InputRef::Odometry(&o)), Some(InputRef::Track(&track))],
            )
            .unwrap();
        let want = reference.observation("/odom", &o, &track).unwrap();
        assert_eq!(bits(&got), bits(&want));
    }
}

const ARM: &str = "
kind: custom
inputs:
  - {name: arm, topic: {name: joint_states}, type: joint_state}
  - {name: base, topic: {name: odom}, type: odometry}
observation:
  - joints: {input: arm, field: position, names: [j1, j2, j3]}
  - joints: {input: arm, field: velocity, names: [j3, j1], others: ignore, normalize: {std: [2.0]}}
  - odometry: {input: base, fields: [twist.twist.angular.z], normalize: {mean: [1.0], std: [0.5]}}
";

fn arm() -> FeatureSpec {
    let f: FeaturesConfig = serde_yaml::from_str(ARM).unwrap();
    let (inputs, terms) = expand(&f, &Topics::default());
    let infos: Vec<_> = inputs.iter().map(InputConfig::info).collect();
    FeatureSpec::resolve(&infos, &terms, None).unwrap()
}

fn arm_states() -> JointState {
    JointState {
        name: vec!["j2".into(), "j3".into(), "j1".into()],
        position: vec![0.2, 0.3, 0.1],
        velocity: vec![-2.0, -3.0, -1.0],
        ..Default::default()
    }
}

#[test]
fn a_custom_arm_reads_joints_by_name_in_its_order_and_normalises() {
    let spec = arm();
    assert_eq!(spec.dim(), 6);
    let mut base = Odometry::default();
    base.twist.twist.angular.z = 2.0;
    let js = arm_states();
    let obs = spec
        .observation(
            &["/joint_states", "/odom"],
            &[
                Some(InputRef::JointState(&js)),
                Some(InputRef::Odometry(&base)),
            ],
        )
        .unwrap();
    assert_eq!(obs, vec![0.1, 0.2, 0.3, -1.5, -0.5, 2.0]);
}

#[test]
fn every_bad_message_is_a_named_error() {
    let spec = arm();
    let base = Odometry::default();
    let topics = ["/arm/joint_states", "/odom"];
    let with = |js: &JointState| {
        spec.observation(
            &topics,
            &[
                Some(InputRef::JointState(js)),
                Some(InputRef::Odometry(&base)),
            ],
        )
        .unwrap_err()
    };
    let mut js = arm_states();
    js.name.push("j4".into());
    js.position.push(0.0);
    js.velocity.push(0.0);
    let e = with(&js);
    assert_eq!(e.kind(), "unknown_joint");
    assert!(e.to_string().contains("/arm/joint_states") && e.to_string().contains("j4"));
    let mut js = arm_states();
    js.name[0] = "other".into();
    assert_eq!(with(&js).kind(), "unknown_joint");
    let mut js = arm_states();
    js.position.pop();
    let e = with(&js);
    assert_eq!(e.kind(), "wrong_length");
    assert!(
        e.to_string().contains("position has 2 values, expected 3"),
        "{e}"
    );
    let mut js = arm_states();
    js.position[2] = f64::NAN;
    let e = with(&js);
    assert!(
        e.to_string().contains("position of j1 is not finite"),
        "{e}"
    );
    let mut bad = Odometry::default();
    bad.twist.twist.angular.z = f64::INFINITY;
    let js = arm_states();
    let e = spec
        .observation(
            &topics,
            &[
                Some(InputRef::JointState(&js)),
                Some(InputRef::Odometry(&bad)),
            ],
        )
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("/odom: twist.twist.angular.z is not finite"),
        "{e}"
    );
    let e = spec
        .observation(&topics, &[Some(InputRef::JointState(&js)), None])
        .unwrap_err();
    assert!(e.to_string().contains("/odom: no message yet"), "{e}");
}

fn resolve_err(yaml: &str) -> String {
    let f: FeaturesConfig = serde_yaml::from_str(yaml).unwrap();
    let (inputs, terms) = expand(&f, &Topics::default());
    let infos: Vec<_> = inputs.iter().map(InputConfig::info).collect();
    FeatureSpec::resolve(&infos, &terms, None).unwrap_err()
}

#[test]
fn every_bad_term_is_a_named_error() {
    let head = "kind: custom\ninputs:\n  - {name: arm, topic: {name: js}, type: joint_state}\n  - {name: base, topic: {name: odom}, type: odometry}\nobservation:\n";
    for (term, wanted) in [
        (
            "  - joints: {input: hand, field: position, names: [a]}",
            "no input named \"hand\"",
        ),
        (
            "  - odometry: {input: arm, fields: [twist.twist.linear.x]}",
            "input \"arm\" is JointState",
        ),
        (
            "  - odometry: {input: base, fields: [pose.x]}",
            "Odometry has no field \"pose.x\"",
        ),
        (
            "  - joints: {input: arm, field: position, names: urdf}",
            "needs the robot description",
        ),
        (
            "  - joints: {input: arm, field: position, names: robot}",
            "not \"robot\"",
        ),
        (
            "  - joints: {input: arm, field: position, names: [a, a]}",
            "\"a\" is listed twice",
        ),
        (
            "  - joints: {input: arm, field: position, names: [a, b], normalize: {std: [1, 2, 3]}}",
            "normalize.std has 3 values for 2",
        ),
        (
            "  - odometry: {input: base, fields: [twist.twist.linear.x], normalize: {std: [0]}}",
            "finite and positive",
        ),
    ] {
        let e = resolve_err(&format!("{head}{term}\n"));
        assert!(e.contains(wanted), "{term}: {e}");
        assert!(e.contains("observation term 0"), "{e}");
    }
    let twice = "kind: custom\ninputs:\n  - {name: a, topic: {name: x}, type: odometry}\n  - {name: a, topic: {name: y}, type: odometry}\nobservation:\n  - odometry: {input: a, fields: [twist.twist.linear.x]}\n";
    assert!(resolve_err(twice).contains("named twice"));
    let none =
        "kind: custom\ninputs:\n  - {name: a, topic: {name: x}, type: odometry}\nobservation: []\n";
    assert!(resolve_err(none).contains("no terms"));
    // Unknown keys are refused by the parser, naming the key.
    let typo = "kind: custom\ninputs: []\nobservation:\n  - odometry: {input: a, feilds: [x]}\n";
    let e = serde_yaml::from_str::<FeaturesConfig>(typo)
        .unwrap_err()
        .to_string();
    assert!(e.contains("feilds"), "{e}");
}
