//! Joint command limits: each joint's position range, velocity and acceleration, from the URDF
//! and an optional ros2_control-style `joint_limits` YAML (the stricter of the two wins), and
//! the per-environment limiter that cuts a joint-velocity command before it is published and
//! stored, so the robot never gets, and the learner never records, a command beyond them.
//!
//! The cuts follow ros2_control's simple joint limiter, in its order: velocity, then
//! acceleration (the change from the previous command per control period `dt`), then position:
//! a command that would carry a joint past a limit within the next `dt` is cut so that it
//! reaches the limit, not crosses it, and a joint already past one may only move back. Position
//! wins over acceleration: stopping at the limit is safer than an overshoot.
//!
//! The YAML is ros2_control's `joint_limits` layout (`joint_limits: {<joint>: {has_..._limits,
//! max_...}}`, optionally under `<node>: {ros__parameters: ...}`). Position, velocity,
//! acceleration and deceleration limits are enforced; jerk, effort and soft limits are read and
//! reported as not enforced (a velocity command has no effort, and jerk needs two commands of
//! history that the learner's stored action cannot honour).

use crate::robot::Robot;
use serde::Deserialize;
use std::collections::BTreeMap;

/// One joint's limits as ros2_control writes them (every key optional).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Ros2ControlLimits {
    has_position_limits: Option<bool>,
    min_position: Option<f64>,
    max_position: Option<f64>,
    has_velocity_limits: Option<bool>,
    max_velocity: Option<f64>,
    has_acceleration_limits: Option<bool>,
    max_acceleration: Option<f64>,
    has_deceleration_limits: Option<bool>,
    max_deceleration: Option<f64>,
    has_jerk_limits: Option<bool>,
    max_jerk: Option<f64>,
    has_effort_limits: Option<bool>,
    max_effort: Option<f64>,
    angle_wraparound: Option<bool>,
    has_soft_limits: Option<bool>,
    k_position: Option<f64>,
    k_velocity: Option<f64>,
    soft_lower_limit: Option<f64>,
    soft_upper_limit: Option<f64>,
}

/// The limits the limiter enforces on one joint.
#[derive(Clone, Debug, PartialEq)]
pub struct JointLimit {
    /// The joint.
    pub name: String,
    /// Position range `[lower, upper]`, `None` for none (continuous joints).
    pub position: Option<(f64, f64)>,
    /// |velocity|.
    pub velocity: f64,
    /// |change of velocity| per second while speeding up.
    pub acceleration: Option<f64>,
    /// |change of velocity| per second while slowing down (the acceleration limit when unset).
    pub deceleration: Option<f64>,
}

/// The limits of every joint of `robot` (in its order): the URDF's, made stricter by the
/// `joint_limits` YAML `text` (from `file`) when given. Errors name the file, joint and key.
/// The second value lists the limits the YAML sets that are not enforced.
pub fn joint_limits(
    robot: &Robot,
    yaml: Option<(&str, &str)>,
) -> Result<(Vec<JointLimit>, Vec<String>), String> {
    let mut limits: Vec<JointLimit> = robot
        .joints
        .iter()
        .map(|j| JointLimit {
            name: j.name.clone(),
            position: j.has_position_limits.then_some((j.lower, j.upper)),
            velocity: j.velocity_limit,
            acceleration: None,
            deceleration: None,
        })
        .collect();
    let mut ignored = Vec::new();
    let Some((file, text)) = yaml else {
        return Ok((limits, ignored));
    };
    let value: serde_yaml::Value =
        serde_yaml::from_str(text).map_err(|e| format!("{file}: {e}"))?;
    // `joint_limits:` at the top, or under `<node>: {ros__parameters: ...}`.
    let section = value.get("joint_limits").cloned().or_else(|| {
        value.as_mapping().and_then(|m| {
            m.values()
                .find_map(|v| v.get("ros__parameters")?.get("joint_limits").cloned())
        })
    });
    let Some(section) = section else {
        return Err(format!(
            "{file}: no `joint_limits:` section (at the top or under <node>.ros__parameters)"
        ));
    };
    let by_joint: BTreeMap<String, Ros2ControlLimits> =
        serde_yaml::from_value(section).map_err(|e| format!("{file}: joint_limits: {e}"))?;
    for (joint, l) in by_joint {
        let Some(limit) = limits.iter_mut().find(|x| x.name == joint) else {
            return Err(format!(
                "{file}: joint_limits.{joint}: not a joint of the robot (its joints: {})",
                robot.joint_names().join(", ")
            ));
        };
        let key = |k: &str| format!("{file}: joint_limits.{joint}.{k}");
        let positive = |k: &str, v: Option<f64>| -> Result<f64, String> {
            match v {
                Some(x) if x.is_finite() && x > 0.0 => Ok(x),
                Some(x) => Err(format!("{} must be a finite number > 0, got {x}", key(k))),
                None => Err(format!("{} is missing (has_ is true)", key(k))),
            }
        };
        if l.has_position_limits == Some(true) {
            let (lo, hi) = match (l.min_position, l.max_position) {
                (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && lo < hi => (lo, hi),
                (lo, hi) => {
                    return Err(format!(
                        "{}: min_position and max_position must be finite with min < max, got {lo:?} and {hi:?}",
                        key("has_position_limits")
                    ));
                }
            };
            limit.position = Some(match limit.position {
                Some((a, b)) => (a.max(lo), b.min(hi)),
                None => (lo, hi),
            });
            if let Some((a, b)) = limit.position
                && a >= b
            {
                return Err(format!(
                    "{}: [{lo}, {hi}] and the URDF's range do not overlap",
                    key("min_position")
                ));
            }
        }
        if l.has_velocity_limits == Some(true) {
            limit.velocity = limit
                .velocity
                .min(positive("max_velocity", l.max_velocity)?);
        }
        if l.has_acceleration_limits == Some(true) {
            limit.acceleration = Some(positive("max_acceleration", l.max_acceleration)?);
        }
        if l.has_deceleration_limits == Some(true) {
            limit.deceleration = Some(positive("max_deceleration", l.max_deceleration)?);
        }
        for (name, on) in [
            ("jerk", l.has_jerk_limits),
            ("effort", l.has_effort_limits),
            ("soft", l.has_soft_limits),
        ] {
            if on == Some(true) {
                ignored.push(format!("{joint}: {name} limits"));
            }
        }
        let _ = (
            l.max_jerk,
            l.max_effort,
            l.angle_wraparound,
            l.k_position,
            l.k_velocity,
            l.soft_lower_limit,
            l.soft_upper_limit,
        );
    }
    Ok((limits, ignored))
}

/// Which limits cut one command.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct JointHits {
    /// A velocity limit.
    pub velocity: bool,
    /// An acceleration or deceleration limit.
    pub acceleration: bool,
    /// A position limit.
    pub position: bool,
}

impl JointHits {
    /// Whether any limit cut the command.
    pub fn any(&self) -> bool {
        self.velocity || self.acceleration || self.position
    }
}

/// One environment's joint limiter.
#[derive(Clone, Debug)]
pub struct JointLimiter {
    limits: Vec<JointLimit>,
    dt: f64,
    /// The last command's velocities (zero after a zero command).
    last: Vec<f64>,
}

impl JointLimiter {
    /// A limiter for commands every `dt` seconds, starting from rest.
    pub fn new(limits: Vec<JointLimit>, dt: f64) -> Self {
        let n = limits.len();
        Self {
            limits,
            dt,
            last: vec![0.0; n],
        }
    }

    /// The robot was sent the zero command.
    pub fn stopped(&mut self) {
        self.last.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Limits `velocity` (one per joint, in the robot's order) in place, given the joints'
    /// current `position` (none: the position limits cannot be applied this tick).
    pub fn apply(&mut self, velocity: &mut [f64], position: Option<&[f64]>) -> JointHits {
        let mut hits = JointHits::default();
        for (i, l) in self.limits.iter().enumerate() {
            let mut v = velocity[i];
            if v.abs() > l.velocity {
                v = v.clamp(-l.velocity, l.velocity);
                hits.velocity = true;
            }
            let last = self.last[i];
            let slowing = v.abs() < last.abs() && v * last >= 0.0;
            let limit = if slowing {
                l.deceleration.or(l.acceleration)
            } else {
                l.acceleration
            };
            if let Some(a) = limit {
                let step = a * self.dt;
                if (v - last).abs() > step {
                    v = last + (v - last).clamp(-step, step);
                    hits.acceleration = true;
                }
            }
            if let (Some((lo, hi)), Some(q)) = (l.position, position.map(|p| p[i])) {
                let (vmin, vmax) = ((lo - q) / self.dt, (hi - q) / self.dt);
                let cut = v.clamp(vmin.min(0.0), vmax.max(0.0));
                if cut != v {
                    v = cut;
                    hits.position = true;
                }
            }
            velocity[i] = v;
            self.last[i] = v;
        }
        hits
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const URDF: &str = r#"<robot name="arm">
      <link name="a"/><link name="b"/><link name="c"/><link name="d"/>
      <joint name="shoulder" type="revolute"><parent link="a"/><child link="b"/>
        <limit lower="-1.0" upper="1.0" velocity="2.0" effort="1"/></joint>
      <joint name="elbow" type="revolute"><parent link="b"/><child link="c"/>
        <limit lower="-2.0" upper="2.0" velocity="1.0" effort="1"/></joint>
      <joint name="wrist" type="continuous"><parent link="c"/><child link="d"/>
        <limit velocity="3.0" effort="1"/></joint>
    </robot>"#;

    fn robot() -> Robot {
        Robot::from_urdf_str("arm.urdf", URDF).unwrap()
    }

    const YAML: &str = "
joint_limits:
  shoulder:
    has_position_limits: true
    min_position: -0.5
    max_position: 1.5
    has_velocity_limits: true
    max_velocity: 4.0
    has_acceleration_limits: true
    max_acceleration: 10.0
  wrist:
    has_velocity_limits: true
    max_velocity: 1.5
    has_jerk_limits: true
    max_jerk: 100.0
";

    #[test]
    fn the_stricter_of_the_urdf_and_the_yaml_wins() {
        let (l, ignored) = joint_limits(&robot(), Some(("l.yaml", YAML))).unwrap();
        assert_eq!(
            l[0].position,
            Some((-0.5, 1.0)),
            "lower from YAML, upper from URDF"
        );
        assert_eq!(l[0].velocity, 2.0, "the URDF's 2 is below the YAML's 4");
        assert_eq!(l[0].acceleration, Some(10.0));
        assert_eq!((l[1].position, l[1].velocity), (Some((-2.0, 2.0)), 1.0));
        assert_eq!(
            (l[2].position, l[2].velocity),
            (None, 1.5),
            "continuous: no range"
        );
        assert_eq!(ignored, vec!["wrist: jerk limits".to_string()]);
        // The same under a node's ros__parameters.
        let nested = format!(
            "controller_manager:\n  ros__parameters:\n{}",
            YAML.lines()
                .map(|x| format!("    {x}\n"))
                .collect::<String>()
        );
        assert_eq!(
            joint_limits(&robot(), Some(("n.yaml", &nested))).unwrap().0,
            l
        );
    }

    #[test]
    fn a_bad_joint_limits_file_is_an_error_naming_joint_and_key() {
        let err = |text: &str| joint_limits(&robot(), Some(("l.yaml", text))).unwrap_err();
        let e = err("joint_limits: {knee: {has_velocity_limits: true, max_velocity: 1}}");
        assert!(
            e.contains("knee") && e.contains("shoulder, elbow, wrist"),
            "{e}"
        );
        let e = err("joint_limits: {elbow: {has_velocity_limits: true, max_velocity: -1}}");
        assert!(e.contains("joint_limits.elbow.max_velocity"), "{e}");
        let e = err("joint_limits: {elbow: {has_acceleration_limits: true}}");
        assert!(
            e.contains("max_acceleration") && e.contains("missing"),
            "{e}"
        );
        let e = err("joint_limits: {elbow: {max_velocty: 1}}");
        assert!(e.contains("max_velocty"), "{e}");
        let e = err(
            "joint_limits: {elbow: {has_position_limits: true, min_position: 3, max_position: 4}}",
        );
        assert!(e.contains("do not overlap"), "{e}");
        let e = err("limits: {}");
        assert!(e.contains("no `joint_limits:`"), "{e}");
    }

    /// A plain model of one joint's cut: velocity, acceleration, position, in that order.
    fn reference(l: &JointLimit, v: f64, last: f64, q: f64, dt: f64) -> f64 {
        let mut v = v.max(-l.velocity).min(l.velocity);
        if let Some(a) = l.acceleration {
            v = v.max(last - a * dt).min(last + a * dt);
        }
        if let Some((lo, hi)) = l.position {
            let next = q + v * dt;
            if next > hi {
                v = ((hi - q) / dt).max(0.0);
            } else if next < lo {
                v = ((lo - q) / dt).min(0.0);
            }
        }
        v
    }

    #[test]
    fn commands_never_cross_a_limit_and_match_a_plain_model() {
        let (l, _) = joint_limits(&robot(), Some(("l.yaml", YAML))).unwrap();
        let dt = 0.05;
        let mut limiter = JointLimiter::new(l.clone(), dt);
        let mut rng = crate::rng::stream(5, "limits");
        use rand::Rng;
        let mut q = [0.0, 0.0, 0.0];
        let mut last = [0.0; 3];
        for _ in 0..2000 {
            let want: Vec<f64> = (0..3).map(|_| rng.random_range(-5.0..5.0)).collect();
            let mut v = want.clone();
            let hits = limiter.apply(&mut v, Some(&q));
            for j in 0..3 {
                let r = reference(&l[j], want[j], last[j], q[j], dt);
                assert!((v[j] - r).abs() < 1e-12, "joint {j}: {} vs {r}", v[j]);
                assert!(v[j].abs() <= l[j].velocity + 1e-12);
                if let Some((lo, hi)) = l[j].position {
                    let next = q[j] + v[j] * dt;
                    assert!(
                        next <= hi + 1e-9 && next >= lo - 1e-9,
                        "joint {j} to {next}"
                    );
                }
            }
            assert_eq!(hits.any(), v != want);
            last.copy_from_slice(&v);
            for j in 0..3 {
                q[j] += v[j] * dt;
            }
        }
    }

    #[test]
    fn a_joint_at_its_limit_stops_there_and_may_only_move_back() {
        let (l, _) = joint_limits(&robot(), None).unwrap();
        let mut limiter = JointLimiter::new(l, 0.1);
        // shoulder at 0.95 of [-1, 1]: +2 rad/s for 0.1 s would reach 1.15; cut to 0.5 rad/s.
        let mut v = vec![2.0, 0.0, 0.0];
        let hits = limiter.apply(&mut v, Some(&[0.95, 0.0, 0.0]));
        assert!(hits.position && !hits.velocity);
        assert!((v[0] - 0.5).abs() < 1e-12, "{v:?}");
        // Past the limit (the robot overshot): forward is cut to zero, back is allowed.
        let mut v = vec![1.0, 0.0, 0.0];
        limiter.apply(&mut v, Some(&[1.02, 0.0, 0.0]));
        assert_eq!(v[0], 0.0);
        let mut v = vec![-1.0, 0.0, 0.0];
        assert!(!limiter.apply(&mut v, Some(&[1.02, 0.0, 0.0])).any());
        assert_eq!(v[0], -1.0);
        // No positions this tick: velocity and acceleration only.
        let mut v = vec![5.0, 0.0, 0.0];
        let hits = limiter.apply(&mut v, None);
        assert!(hits.velocity && !hits.position && v[0] == 2.0);
    }

    #[test]
    fn acceleration_ramps_from_rest_and_deceleration_has_its_own_limit() {
        let robot = robot();
        let yaml = "joint_limits: {elbow: {has_acceleration_limits: true, max_acceleration: 2.0, has_deceleration_limits: true, max_deceleration: 8.0}}";
        let (l, _) = joint_limits(&robot, Some(("l.yaml", yaml))).unwrap();
        let mut limiter = JointLimiter::new(l, 0.1);
        let mut speeds = Vec::new();
        for _ in 0..7 {
            let mut v = vec![0.0, 1.0, 0.0];
            limiter.apply(&mut v, None);
            speeds.push(v[1]);
        }
        let want = [0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0];
        assert!(
            speeds.iter().zip(want).all(|(s, w)| (s - w).abs() < 1e-9),
            "{speeds:?}"
        );
        // Slowing down: 8 rad/s^2 allows 0.8 per tick.
        let mut v = vec![0.0, 0.0, 0.0];
        assert!(limiter.apply(&mut v, None).acceleration);
        assert!((v[1] - 0.2).abs() < 1e-9, "{v:?}");
        limiter.stopped();
        let mut v = vec![0.0, 1.0, 0.0];
        limiter.apply(&mut v, None);
        assert!((v[1] - 0.2).abs() < 1e-9, "after a stop it ramps from rest");
    }
}
