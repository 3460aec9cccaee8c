//! From ROS messages to the runtime's inputs: a LaserScan as [`vxs_runtime::LaserScan`],
//! an Odometry as [`vxs_runtime::Pose2`].

use crate::msg::{LaserScanMsg, Odometry, Quaternion};
use vxs_runtime::{LaserScan, Pose2};

/// Why a message cannot be a policy input.
#[derive(Clone, Debug, PartialEq)]
pub enum ConvertError {
    /// The scan has no ranges.
    EmptyScan,
    /// `angle_min` or `angle_increment` is not finite, or the increment is zero.
    BadAngles {
        /// `angle_min` (after the laser yaw).
        angle_min: f32,
        /// `angle_increment`.
        angle_increment: f32,
    },
    /// The odometry position or orientation is not finite, or the quaternion is zero.
    BadPose,
}

impl std::fmt::Display for ConvertError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ConvertError::EmptyScan => f.write_str("LaserScan has no ranges"),
            ConvertError::BadAngles {
                angle_min,
                angle_increment,
            } => write!(
                f,
                "LaserScan angles unusable: angle_min {angle_min}, angle_increment \
                 {angle_increment} (both must be finite, the increment non-zero)"
            ),
            ConvertError::BadPose => f.write_str(
                "Odometry pose unusable: position or orientation not finite, or a zero quaternion",
            ),
        }
    }
}

impl std::error::Error for ConvertError {}

/// The scan as the runtime reads it, with the laser mounted `laser_yaw` radians
/// counter-clockwise from the robot's heading (beam angles are turned by it; the laser's
/// offset from the robot's centre is not modelled). Ranges are passed as they are: NaN and
/// infinities follow REP 117 in [`LaserScan::resample`].
pub fn laser_scan(msg: &LaserScanMsg, laser_yaw: f32) -> Result<LaserScan<'_>, ConvertError> {
    if msg.ranges.is_empty() {
        return Err(ConvertError::EmptyScan);
    }
    let angle_min = msg.angle_min + laser_yaw;
    if !angle_min.is_finite() || !msg.angle_increment.is_finite() || msg.angle_increment == 0.0 {
        return Err(ConvertError::BadAngles {
            angle_min,
            angle_increment: msg.angle_increment,
        });
    }
    Ok(LaserScan {
        angle_min,
        angle_increment: msg.angle_increment,
        ranges: &msg.ranges,
        range_min: msg.range_min,
        range_max: msg.range_max,
    })
}

/// Yaw (rotation about +z, radians in `(-pi, pi]`) of a quaternion, which need not be
/// normalised. `None` when it is zero or not finite.
pub fn yaw(q: &Quaternion) -> Option<f64> {
    let n = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
    if !n.is_finite() || n == 0.0 {
        return None;
    }
    let siny = 2.0 * (q.w * q.z + q.x * q.y);
    let cosy = q.w * q.w + q.x * q.x - q.y * q.y - q.z * q.z;
    Some(siny.atan2(cosy))
}

/// The robot's odometry pose (odom frame, REP 105) as the runtime's: x, y and yaw.
pub fn pose(msg: &Odometry) -> Result<Pose2, ConvertError> {
    let p = msg.pose.pose.position;
    let yaw = yaw(&msg.pose.pose.orientation).ok_or(ConvertError::BadPose)?;
    if !p.x.is_finite() || !p.y.is_finite() {
        return Err(ConvertError::BadPose);
    }
    Ok(Pose2 {
        x: p.x as f32,
        y: p.y as f32,
        yaw: yaw as f32,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_of_quaternions() {
        for &a in &[0.0, 0.5, -1.2, 3.0, -3.0] {
            let y = yaw(&Quaternion::from_yaw(a)).unwrap();
            assert!((y - a).abs() < 1e-12, "{a} -> {y}");
        }
        // Not normalised: same yaw.
        let mut q = Quaternion::from_yaw(0.7);
        q.z *= 3.0;
        q.w *= 3.0;
        assert!((yaw(&q).unwrap() - 0.7).abs() < 1e-12);
        let zero = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert_eq!(yaw(&zero), None);
        let nan = Quaternion {
            w: f64::NAN,
            ..Quaternion::default()
        };
        assert_eq!(yaw(&nan), None);
    }

    #[test]
    fn pose_of_odometry() {
        let mut o = Odometry::default();
        o.pose.pose.position.x = 2.0;
        o.pose.pose.position.y = -1.0;
        o.pose.pose.orientation = Quaternion::from_yaw(1.0);
        let p = pose(&o).unwrap();
        assert_eq!((p.x, p.y), (2.0, -1.0));
        assert!((p.yaw - 1.0).abs() < 1e-6);
        o.pose.pose.position.y = f64::INFINITY;
        assert_eq!(pose(&o), Err(ConvertError::BadPose));
    }

    #[test]
    fn scan_checks_and_yaw() {
        let mut m = LaserScanMsg {
            angle_min: -1.0,
            angle_increment: 0.5,
            ranges: vec![1.0, f32::NAN],
            range_max: 10.0,
            ..LaserScanMsg::default()
        };
        let s = laser_scan(&m, 0.25).unwrap();
        assert_eq!(s.angle_min, -0.75);
        assert_eq!(s.ranges.len(), 2);
        assert_eq!(s.range_max, 10.0);
        m.angle_increment = 0.0;
        assert!(matches!(
            laser_scan(&m, 0.0),
            Err(ConvertError::BadAngles { .. })
        ));
        m.angle_increment = f32::NAN;
        assert!(laser_scan(&m, 0.0).is_err());
        m.angle_increment = 0.5;
        m.angle_min = f32::INFINITY;
        assert!(laser_scan(&m, 0.0).is_err());
        m.angle_min = 0.0;
        m.ranges.clear();
        assert_eq!(laser_scan(&m, 0.0).unwrap_err(), ConvertError::EmptyScan);
    }
}
