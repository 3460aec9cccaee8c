//! The ROS 2 messages a policy reads and writes, field for field as their `.msg` files
//! define them (the serde field order is the CDR wire order, so a DDS library that
//! serialises with serde, such as ros2-client, sends and receives them as ROS does).

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// The time in seconds.
    pub fn seconds(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Time of the measurement.
    pub stamp: Time,
    /// Coordinate frame of the data.
    pub frame_id: String,
}

/// `sensor_msgs/msg/LaserScan` (REP 117: `+inf` no return, `-inf` too close, NaN invalid).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LaserScanMsg {
    /// Stamp of the first beam and the laser's frame.
    pub header: Header,
    /// Angle of the first range (rad).
    pub angle_min: f32,
    /// Angle of the last range (rad).
    pub angle_max: f32,
    /// Angle between ranges (rad).
    pub angle_increment: f32,
    /// Time between ranges (s).
    pub time_increment: f32,
    /// Time between scans (s).
    pub scan_time: f32,
    /// Smallest valid range (m).
    pub range_min: f32,
    /// Largest valid range (m).
    pub range_max: f32,
    /// Ranges (m).
    pub ranges: Vec<f32>,
    /// Intensities (device units; may be empty).
    pub intensities: Vec<f32>,
}

/// `geometry_msgs/msg/Point`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity rotation (as ROS's default, `w = 1`).
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// The rotation by `yaw` radians about +z.
    pub fn from_yaw(yaw: f64) -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: (yaw / 2.0).sin(),
            w: (yaw / 2.0).cos(),
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position (m).
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// A row-major 6x6 covariance (`float64[36]` on the wire: 36 values, no length).
pub type Covariance = [[f64; 6]; 6];

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Its covariance (x, y, z, rotation about x, y, z).
    pub covariance: Covariance,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Twist`: what a policy publishes on `/cmd_vel`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity (m/s); a policy sets `x` only.
    pub linear: Vector3,
    /// Angular velocity (rad/s); a policy sets `z` only.
    pub angular: Vector3,
}

impl Twist {
    /// The command `v` m/s forward, `w` rad/s counter-clockwise.
    pub fn planar(v: f32, w: f32) -> Self {
        Twist {
            linear: Vector3 {
                x: f64::from(v),
                ..Vector3::default()
            },
            angular: Vector3 {
                z: f64::from(w),
                ..Vector3::default()
            },
        }
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance.
    pub covariance: Covariance,
}

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and the odometry frame (`odom`).
    pub header: Header,
    /// The robot's frame (`base_link`).
    pub child_frame_id: String,
    /// The robot's pose in the odometry frame.
    pub pose: PoseWithCovariance,
    /// The robot's velocity in its own frame.
    pub twist: TwistWithCovariance,
}

/// DDS and ROS names of one message type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TypeName {
    /// ROS package (`sensor_msgs`).
    pub package: &'static str,
    /// Type within the package (`LaserScan`).
    pub name: &'static str,
}

impl TypeName {
    /// The ROS name, `sensor_msgs/msg/LaserScan` (as MCAP schemas and `ros2 topic` show it).
    pub fn ros(&self) -> String {
        format!("{}/msg/{}", self.package, self.name)
    }

    /// The DDS type name, `sensor_msgs::msg::dds_::LaserScan_`.
    pub fn dds(&self) -> String {
        format!("{}::msg::dds_::{}_", self.package, self.name)
    }
}

/// `sensor_msgs/msg/LaserScan`.
pub const LASER_SCAN: TypeName = TypeName {
    package: "sensor_msgs",
    name: "LaserScan",
};
/// `nav_msgs/msg/Odometry`.
pub const ODOMETRY: TypeName = TypeName {
    package: "nav_msgs",
    name: "Odometry",
};
/// `geometry_msgs/msg/Twist`.
pub const TWIST: TypeName = TypeName {
    package: "geometry_msgs",
    name: "Twist",
};
