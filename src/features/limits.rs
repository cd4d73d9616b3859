//! Speed and acceleration limits of planar (Twist) commands, applied to the action before it
//! is published and stored, so the robot never gets, and the learner never records, a command
//! beyond them. Per environment: the acceleration limit needs the previous command, which is
//! zero after any zero command (the robot was told to stop).
//!
//! Holonomic layouts limit the linear speed as a vector (its norm) and its change per tick;
//! steer-throttle layouts limit `linear.x` and `angular.z` each. The control period is
//! `1 / node.rate_hz` (in lock-step set `rate_hz` to the simulator's step rate).

use super::command::PlanarLayout;
use serde::{Deserialize, Serialize};

/// `node.command.limits`: each `null` (none) or a positive bound.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanarLimits {
    /// |linear velocity| in m/s.
    pub linear: Option<f64>,
    /// |angular.z| in rad/s.
    pub angular: Option<f64>,
    /// |change of linear velocity| in m/s^2.
    pub linear_accel: Option<f64>,
    /// |change of angular.z| in rad/s^2.
    pub angular_accel: Option<f64>,
}

impl PlanarLimits {
    /// Whether any limit is set.
    pub fn any(&self) -> bool {
        self.linear.is_some()
            || self.angular.is_some()
            || self.linear_accel.is_some()
            || self.angular_accel.is_some()
    }

    /// `(key, value)` of each limit that is set, for validation.
    pub fn values(&self) -> [(&'static str, Option<f64>); 4] {
        [
            ("node.command.limits.linear", self.linear),
            ("node.command.limits.angular", self.angular),
            ("node.command.limits.linear_accel", self.linear_accel),
            ("node.command.limits.angular_accel", self.angular_accel),
        ]
    }
}

/// Which limits cut one command.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Hits {
    /// A speed limit.
    pub speed: bool,
    /// An acceleration limit.
    pub accel: bool,
}

/// One environment's limiter.
#[derive(Clone, Debug)]
pub struct Limiter {
    limits: PlanarLimits,
    layout: PlanarLayout,
    dt: f64,
    /// (linear.x, linear.y, angular.z) of the last command.
    last: [f64; 3],
}

impl Limiter {
    /// A limiter for commands every `dt` seconds, starting from rest.
    pub fn new(limits: PlanarLimits, layout: PlanarLayout, dt: f64) -> Self {
        Self {
            limits,
            layout,
            dt,
            last: [0.0; 3],
        }
    }

    /// The robot was sent the zero command.
    pub fn stopped(&mut self) {
        self.last = [0.0; 3];
    }

    /// Limits `action` (2 values in `layout`'s order) in place; what was cut.
    pub fn apply(&mut self, action: &mut [f64]) -> Hits {
        let mut hits = Hits::default();
        let (mut lin, mut ang) = match self.layout {
            PlanarLayout::Holonomic => ([action[0], action[1]], 0.0),
            PlanarLayout::SteerThrottle => ([action[1], 0.0], action[0]),
        };
        if let Some(max) = self.limits.linear {
            let n = lin[0].hypot(lin[1]);
            if n > max {
                lin = [lin[0] * max / n, lin[1] * max / n];
                hits.speed = true;
            }
        }
        if let Some(max) = self.limits.angular
            && ang.abs() > max
        {
            ang = ang.clamp(-max, max);
            hits.speed = true;
        }
        if let Some(a) = self.limits.linear_accel {
            let step = a * self.dt;
            let d = [lin[0] - self.last[0], lin[1] - self.last[1]];
            let n = d[0].hypot(d[1]);
            if n > step {
                lin = [
                    self.last[0] + d[0] * step / n,
                    self.last[1] + d[1] * step / n,
                ];
                hits.accel = true;
            }
        }
        if let Some(a) = self.limits.angular_accel {
            let step = a * self.dt;
            let d = ang - self.last[2];
            if d.abs() > step {
                ang = self.last[2] + d.clamp(-step, step);
                hits.accel = true;
            }
        }
        self.last = [lin[0], lin[1], ang];
        match self.layout {
            PlanarLayout::Holonomic => {
                action[0] = lin[0];
                action[1] = lin[1];
            }
            PlanarLayout::SteerThrottle => {
                action[0] = ang;
                action[1] = lin[0];
            }
        }
        hits
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> PlanarLimits {
        PlanarLimits {
            linear: Some(0.5),
            angular: Some(1.0),
            linear_accel: Some(2.0),
            angular_accel: Some(4.0),
        }
    }

    #[test]
    fn speed_is_cut_to_the_limit_keeping_the_direction() {
        let mut l = Limiter::new(
            PlanarLimits {
                linear: Some(0.5),
                ..Default::default()
            },
            PlanarLayout::Holonomic,
            0.05,
        );
        let mut a = [0.6, 0.8];
        assert_eq!(
            l.apply(&mut a),
            Hits {
                speed: true,
                accel: false
            }
        );
        assert!((a[0] - 0.3).abs() < 1e-12 && (a[1] - 0.4).abs() < 1e-12);
        let mut inside = [0.1, -0.2];
        assert_eq!(l.apply(&mut inside), Hits::default());
        assert_eq!(inside, [0.1, -0.2]);
    }

    #[test]
    fn acceleration_ramps_from_rest_and_after_a_stop_never_jumps() {
        // 2 m/s^2 at 20 Hz: at most 0.1 m/s more per tick
        let mut l = Limiter::new(limits(), PlanarLayout::SteerThrottle, 0.05);
        let mut speeds = Vec::new();
        for _ in 0..7 {
            let mut a = [0.0, 1.0]; // full throttle
            l.apply(&mut a);
            speeds.push(a[1]);
        }
        let want = [0.1, 0.2, 0.3, 0.4, 0.5, 0.5, 0.5];
        for (s, w) in speeds.iter().zip(want) {
            assert!((s - w).abs() < 1e-9, "{speeds:?}");
        }
        // -v to +v in one tick is cut to one tick's change
        let mut back = [0.0, -1.0];
        assert!(l.apply(&mut back).accel);
        assert!((back[1] - 0.4).abs() < 1e-9, "{back:?}");
        // steering: 4 rad/s^2 -> 0.2 rad/s per tick, and 1 rad/s at most
        let mut steer = [3.0, 0.4];
        let h = l.apply(&mut steer);
        assert!(
            h.speed && h.accel && (steer[0] - 0.2).abs() < 1e-9,
            "{steer:?}"
        );
        l.stopped();
        let mut again = [0.0, 1.0];
        l.apply(&mut again);
        assert!(
            (again[1] - 0.1).abs() < 1e-9,
            "after a stop it ramps from rest"
        );
    }
}
