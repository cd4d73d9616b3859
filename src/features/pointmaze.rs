//! PointMaze: the point mass's (x, y, vx, vy) from its odometry.
//!
//! The point mass does not rotate, so the twist (body frame in ROS's convention) is the odom
//! frame's velocity.

use super::{FeatureError, check_finite};
use crate::msgs::Odometry;

pub const OBS_DIM: usize = 4;

/// # Shapes
/// returns `[4]`: x, y, vx, vy
pub fn observation(topic: &str, odom: &Odometry) -> Result<[f64; OBS_DIM], FeatureError> {
    let obs = [
        odom.pose.pose.position.x,
        odom.pose.pose.position.y,
        odom.twist.twist.linear.x,
        odom.twist.twist.linear.y,
    ];
    check_finite(
        topic,
        &[
            "pose.position.x",
            "pose.position.y",
            "twist.linear.x",
            "twist.linear.y",
        ],
        &obs,
    )?;
    Ok(obs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observation_is_position_then_velocity() {
        let mut odom = Odometry::default();
        odom.pose.pose.position.x = 1.5;
        odom.pose.pose.position.y = -2.0;
        odom.pose.pose.position.z = 9.0; // ignored: the maze is planar
        odom.twist.twist.linear.x = 0.25;
        odom.twist.twist.linear.y = -0.75;
        assert_eq!(
            observation("/odom", &odom).unwrap(),
            [1.5, -2.0, 0.25, -0.75]
        );
    }

    #[test]
    fn a_nan_position_is_named() {
        let mut odom = Odometry::default();
        odom.pose.pose.position.y = f64::NAN;
        let err = observation("/odom", &odom).unwrap_err();
        assert!(
            err.to_string()
                .contains("/odom: pose.position.y is not finite"),
            "{err}"
        );
    }
}
