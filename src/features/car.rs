//! CarRacing: the 16-D symbolic observation from odometry and the track's centre line.
//!
//! `[d_left, d_right, heading_error, v_forward, v_side, yaw_rate, x_1, y_1, ..., x_L, y_L]`
//! (the paper's App. A.3, L = 5), computed as a robot with a map would:
//! - the nearest centre-line point `c_i` and the track direction `t` from it to the next point;
//! - `e`, the car's signed offset from the centre line (positive to the left of `t`), gives the
//!   signed distances to the road edges `d_left = w - e`, `d_right = w + e` (w: half road width;
//!   both positive on the road);
//! - heading error: the car's yaw minus the direction of `t`, wrapped to [-pi, pi];
//! - velocities from the odometry's twist, which ROS gives in the body frame (x forward, y left);
//! - the next L centre-line points after `c_i` (every `stride`-th) in the car's frame.

use nalgebra::{Rotation2, UnitQuaternion, Vector2};

use super::{FeatureError, check_finite};
use crate::msgs::{Odometry, Path, Quaternion};

/// The centre line, in driving order, from the /track path.
#[derive(Debug, Clone)]
pub struct Track {
    pub points: Vec<Vector2<f64>>,
}

impl Track {
    pub fn from_path(topic: &str, path: &Path) -> Result<Self, FeatureError> {
        if path.poses.len() < 3 {
            return Err(FeatureError::Invalid {
                topic: topic.to_string(),
                reason: format!("a track needs at least 3 poses, got {}", path.poses.len()),
            });
        }
        let mut points = Vec::with_capacity(path.poses.len());
        for (i, pose) in path.poses.iter().enumerate() {
            let p = pose.pose.position;
            check_finite(
                topic,
                &[&format!("poses[{i}].x"), &format!("poses[{i}].y")],
                &[p.x, p.y],
            )?;
            points.push(Vector2::new(p.x, p.y));
        }
        Ok(Self { points })
    }

    fn nearest(&self, p: &Vector2<f64>) -> usize {
        let mut best = (0, f64::INFINITY);
        for (i, c) in self.points.iter().enumerate() {
            let d = (c - p).norm_squared();
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }

    fn point(&self, i: usize) -> Vector2<f64> {
        self.points[i % self.points.len()]
    }
}

/// Yaw of an orientation, or an error for a quaternion that is not a rotation.
pub fn yaw(topic: &str, q: &Quaternion) -> Result<f64, FeatureError> {
    check_finite(
        topic,
        &[
            "orientation.x",
            "orientation.y",
            "orientation.z",
            "orientation.w",
        ],
        &[q.x, q.y, q.z, q.w],
    )?;
    let quaternion = nalgebra::Quaternion::new(q.w, q.x, q.y, q.z);
    if quaternion.norm() < 1e-9 {
        return Err(FeatureError::Invalid {
            topic: topic.to_string(),
            reason: "orientation is the zero quaternion".into(),
        });
    }
    Ok(UnitQuaternion::from_quaternion(quaternion).euler_angles().2)
}

fn wrap(angle: f64) -> f64 {
    let a = (angle + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI);
    a - std::f64::consts::PI
}

/// How the symbolic observation is computed.
#[derive(Debug, Clone)]
pub struct CarFeatures {
    /// Half the road width in metres (CarRacing: 6.667).
    pub half_width: f64,
    /// How many look-ahead waypoints (the paper: 5).
    pub lookahead: usize,
    /// Take every `stride`-th centre-line point ahead (1: the next points, ~3.5 m apart).
    pub stride: usize,
}

impl CarFeatures {
    pub fn dim(&self) -> usize {
        6 + 2 * self.lookahead
    }

    /// # Shapes
    /// returns `[6 + 2 * lookahead]`
    pub fn observation(
        &self,
        topic: &str,
        odom: &Odometry,
        track: &Track,
    ) -> Result<Vec<f64>, FeatureError> {
        let position = Vector2::new(odom.pose.pose.position.x, odom.pose.pose.position.y);
        let twist = odom.twist.twist;
        check_finite(
            topic,
            &[
                "pose.position.x",
                "pose.position.y",
                "twist.linear.x",
                "twist.linear.y",
                "twist.angular.z",
            ],
            &[
                position.x,
                position.y,
                twist.linear.x,
                twist.linear.y,
                twist.angular.z,
            ],
        )?;
        let yaw = yaw(topic, &odom.pose.pose.orientation)?;
        let i = track.nearest(&position);
        let centre = track.point(i);
        let direction = track.point(i + 1) - centre;
        let tangent = direction.normalize();
        let offset = position - centre;
        let left_offset = tangent.x * offset.y - tangent.y * offset.x; // t x (p - c)
        let heading_error = wrap(yaw - direction.y.atan2(direction.x));
        let car_from_map = Rotation2::new(-yaw);
        let mut obs = Vec::with_capacity(self.dim());
        obs.extend_from_slice(&[
            self.half_width - left_offset,
            self.half_width + left_offset,
            heading_error,
            twist.linear.x,
            twist.linear.y,
            twist.angular.z,
        ]);
        for k in 1..=self.lookahead {
            let waypoint = car_from_map * (track.point(i + k * self.stride) - position);
            obs.extend_from_slice(&[waypoint.x, waypoint.y]);
        }
        Ok(obs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::PoseStamped;
    use std::f64::consts::FRAC_PI_2;

    fn path(points: &[(f64, f64)]) -> Path {
        let mut path = Path::default();
        for &(x, y) in points {
            let mut pose = PoseStamped::default();
            pose.pose.position.x = x;
            pose.pose.position.y = y;
            path.poses.push(pose);
        }
        path
    }

    fn odom(x: f64, y: f64, yaw: f64, forward: f64, left: f64, yaw_rate: f64) -> Odometry {
        let mut odom = Odometry::default();
        odom.pose.pose.position.x = x;
        odom.pose.pose.position.y = y;
        odom.pose.pose.orientation.z = (yaw / 2.0).sin();
        odom.pose.pose.orientation.w = (yaw / 2.0).cos();
        odom.twist.twist.linear.x = forward;
        odom.twist.twist.linear.y = left;
        odom.twist.twist.angular.z = yaw_rate;
        odom
    }

    const FEATURES: CarFeatures = CarFeatures {
        half_width: 6.0,
        lookahead: 5,
        stride: 1,
    };

    fn assert_close(got: &[f64], want: &[f64]) {
        assert_eq!(got.len(), want.len());
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() < 1e-9,
                "element {i}: got {g}, want {w}\n{got:?}"
            );
        }
    }

    #[test]
    fn on_a_straight_track_facing_along_it() {
        // centre line along +x, one point per metre; the car 1 m left of it at x = 3
        let points: Vec<(f64, f64)> = (0..20).map(|i| (i as f64, 0.0)).collect();
        let track = Track::from_path("/track", &path(&points)).unwrap();
        let obs = FEATURES
            .observation("/odom", &odom(3.0, 1.0, 0.0, 2.0, 0.5, 0.3), &track)
            .unwrap();
        // d_left = 6 - 1, d_right = 6 + 1, no heading error, the twist, then the points
        // x = 4..8 on the centre line seen from (3, 1) facing +x: (1, -1), (2, -1), ...
        assert_close(
            &obs,
            &[
                5.0, 7.0, 0.0, 2.0, 0.5, 0.3, 1.0, -1.0, 2.0, -1.0, 3.0, -1.0, 4.0, -1.0, 5.0, -1.0,
            ],
        );
    }

    #[test]
    fn facing_left_of_the_track_direction() {
        // the same track, the car on the right of it (y = -2) at x = 10, turned 90 degrees left
        let points: Vec<(f64, f64)> = (0..20).map(|i| (i as f64, 0.0)).collect();
        let track = Track::from_path("/track", &path(&points)).unwrap();
        let obs = FEATURES
            .observation("/odom", &odom(10.0, -2.0, FRAC_PI_2, 1.0, 0.0, 0.0), &track)
            .unwrap();
        // offset -2 (right): d_left 8, d_right 4; heading error +pi/2; a point (dx, dy) ahead in
        // the map is (dy, -dx) in a car facing +y: (11, 0) - (10, -2) = (1, 2) -> (2, -1)
        assert_close(
            &obs,
            &[
                8.0, 4.0, FRAC_PI_2, 1.0, 0.0, 0.0, 2.0, -1.0, 2.0, -2.0, 2.0, -3.0, 2.0, -4.0,
                2.0, -5.0,
            ],
        );
    }

    #[test]
    fn the_track_wraps_around_and_heading_error_wraps_to_pi() {
        // a square loop, driven counter-clockwise; the car near the last point, facing -x
        // (the track's last segment runs from (0, 10) to (0, 0): direction -y)
        let points = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)];
        let track = Track::from_path("/track", &path(&points)).unwrap();
        let obs = FEATURES
            .observation(
                "/odom",
                &odom(0.0, 10.0, std::f64::consts::PI, 0.0, 0.0, 0.0),
                &track,
            )
            .unwrap();
        // heading: pi - (-pi/2) = 3 pi / 2 -> wrapped to -pi/2; next point (0, 0): 10 m below,
        // which for a car facing -x is on its left: (0, 10)
        assert!((obs[2] + FRAC_PI_2).abs() < 1e-9, "{obs:?}");
        assert_close(&obs[6..8], &[0.0, 10.0]);
        // the 2nd look-ahead wraps past the end of the list to (10, 0)
        assert_close(&obs[8..10], &[-10.0, 10.0]);
    }

    #[test]
    fn bad_inputs_are_named() {
        let points: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, 0.0)).collect();
        let track = Track::from_path("/track", &path(&points)).unwrap();
        let mut nan = odom(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        nan.twist.twist.angular.z = f64::INFINITY;
        assert!(
            FEATURES
                .observation("/odom", &nan, &track)
                .unwrap_err()
                .to_string()
                .contains("twist.angular.z")
        );
        let mut zero = odom(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        zero.pose.pose.orientation.w = 0.0;
        assert_eq!(
            FEATURES
                .observation("/odom", &zero, &track)
                .unwrap_err()
                .kind(),
            "invalid"
        );
        assert!(Track::from_path("/track", &path(&[(0.0, 0.0)])).is_err());
    }
}
