//! vxs-ros: the ROS 2 messages a DREAMer-VXS policy reads (`sensor_msgs/msg/LaserScan`,
//! `nav_msgs/msg/Odometry`) and writes (`geometry_msgs/msg/Twist`), shared by the ROS 2
//! node (`vxs-node`) and bag replay (`vxs replay --mcap`).
//!
//! - [`msg`]: the message types, serde-serialisable in CDR wire order (what a DDS library
//!   such as ros2-client sends);
//! - [`cdr`]: a bounds-checked decoder (and encoder) of those messages' CDR bytes, as a
//!   ROS 2 bag stores them;
//! - [`convert`]: messages to the runtime's [`vxs_runtime::LaserScan`] and
//!   [`vxs_runtime::Pose2`].
//!
//! The runtime itself stays `no_std` and free of ROS types.
#![deny(missing_docs)]

pub mod cdr;
pub mod convert;
pub mod msg;

pub use cdr::CdrError;
pub use convert::ConvertError;
pub use msg::{LaserScanMsg, Odometry, Twist};
