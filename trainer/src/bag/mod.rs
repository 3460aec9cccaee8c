//! ROS 2 bags in MCAP format (the rosbag2 default): the LaserScans and Odometry a policy
//! would have received, decoded by [`vxs_ros::cdr`].
//!
//! Messages are taken from the two topics asked for, whatever else the bag holds; their
//! channels must carry CDR (`message_encoding: cdr`) with the expected schema name
//! (`sensor_msgs/msg/LaserScan`, `nav_msgs/msg/Odometry`). A message whose bytes do not
//! decode is counted in [`Bag::malformed`] and skipped; a bag that cannot be read at all
//! (not MCAP, truncated chunk, CRC error) is an error. [`replay`] runs an exported model
//! over a bag's scans.

pub mod replay;

use std::path::{Path, PathBuf};

use vxs_ros::msg::{LaserScanMsg, Odometry, LASER_SCAN, ODOMETRY};
use vxs_ros::{cdr, CdrError};

/// Why a bag could not be read.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a readable MCAP file.
    #[error("{path}: not a readable MCAP file: {msg}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the MCAP reader said.
        msg: String,
    },
    /// A topic asked for carries another type or encoding.
    #[error("{path}: topic {topic} carries {found}, expected {expected} in CDR")]
    WrongType {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Schema name and message encoding found.
        found: String,
        /// Schema name expected.
        expected: String,
    },
}

/// One message with the bag's receive time.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped<T> {
    /// The bag's log time (ns since the epoch): when the recorder received it.
    pub log_time: u64,
    /// The message.
    pub msg: T,
}

/// A message that did not decode.
#[derive(Debug, Clone, PartialEq)]
pub struct Malformed {
    /// Its topic.
    pub topic: String,
    /// Its log time (ns).
    pub log_time: u64,
    /// The decoder's complaint.
    pub error: CdrError,
}

/// The scans and odometry of a bag, in log-time order.
#[derive(Debug, Clone, Default)]
pub struct Bag {
    /// LaserScans of the scan topic.
    pub scans: Vec<Stamped<LaserScanMsg>>,
    /// Odometry of the odometry topic.
    pub odoms: Vec<Stamped<Odometry>>,
    /// Messages of those topics that did not decode (skipped).
    pub malformed: Vec<Malformed>,
    /// Messages of other topics (ignored).
    pub other: usize,
}

fn check_channel(path: &Path, ch: &mcap::Channel<'_>, expected: &str) -> Result<(), BagError> {
    let schema = ch.schema.as_ref().map(|s| s.name.as_str()).unwrap_or("");
    // Older recorders name the type without the `msg/` part.
    let short = expected.replacen("/msg/", "/", 1);
    if ch.message_encoding == "cdr" && (schema == expected || schema == short) {
        return Ok(());
    }
    Err(BagError::WrongType {
        path: path.to_path_buf(),
        topic: ch.topic.clone(),
        found: format!(
            "{} ({})",
            if schema.is_empty() {
                "no schema"
            } else {
                schema
            },
            ch.message_encoding
        ),
        expected: expected.to_string(),
    })
}

/// Reads the LaserScans on `scan_topic` and the Odometry on `odom_topic` from the MCAP
/// file at `path`.
pub fn read_bag(path: &Path, scan_topic: &str, odom_topic: &str) -> Result<Bag, BagError> {
    let bytes = std::fs::read(path).map_err(|source| BagError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_bag_bytes(path, &bytes, scan_topic, odom_topic)
}

/// A decoded message kept in `out` with its log time, or, when it did not decode, recorded
/// in `malformed` (the bag is read on).
fn keep<T>(
    decoded: Result<T, CdrError>,
    topic: &str,
    log_time: u64,
    out: &mut Vec<Stamped<T>>,
    malformed: &mut Vec<Malformed>,
) {
    match decoded {
        Ok(msg) => out.push(Stamped { log_time, msg }),
        Err(error) => malformed.push(Malformed {
            topic: topic.to_string(),
            log_time,
            error,
        }),
    }
}

/// [`read_bag`] on a file already in memory (`path` only labels errors).
pub fn read_bag_bytes(
    path: &Path,
    bytes: &[u8],
    scan_topic: &str,
    odom_topic: &str,
) -> Result<Bag, BagError> {
    let mcap_err = |e: mcap::McapError| BagError::Mcap {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    let scan_type = LASER_SCAN.ros();
    let odom_type = ODOMETRY.ros();
    let mut bag = Bag::default();
    for m in mcap::MessageStream::new(bytes).map_err(mcap_err)? {
        let m = m.map_err(mcap_err)?;
        let topic = m.channel.topic.as_str();
        if topic == scan_topic {
            check_channel(path, &m.channel, &scan_type)?;
            let decoded = cdr::decode_laser_scan(&m.data);
            keep(
                decoded,
                topic,
                m.log_time,
                &mut bag.scans,
                &mut bag.malformed,
            );
        } else if topic == odom_topic {
            check_channel(path, &m.channel, &odom_type)?;
            let decoded = cdr::decode_odometry(&m.data);
            keep(
                decoded,
                topic,
                m.log_time,
                &mut bag.odoms,
                &mut bag.malformed,
            );
        } else {
            bag.other += 1;
        }
    }
    // Chunks need not be in time order; the sort is stable, so equal times keep file order.
    bag.scans.sort_by_key(|s| s.log_time);
    bag.odoms.sort_by_key(|s| s.log_time);
    Ok(bag)
}
