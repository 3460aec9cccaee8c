//! vxs-node: a ROS 2 node that runs a DREAMer-VXS policy (`vxs-node --model FILE.vxs`).
//!
//! The binary does the DDS part (ros2-client): it subscribes `sensor_msgs/msg/LaserScan`
//! and, for models that read the map, `nav_msgs/msg/Odometry`, and publishes
//! `geometry_msgs/msg/Twist`. Everything it decides lives here, in [`Controller`], which
//! is driven by plain calls with explicit times so it is tested without DDS:
//!
//! - [`Controller::on_scan`] / [`Controller::on_odom`] keep the latest valid message (a
//!   malformed one is an error the caller logs; it changes nothing);
//! - [`Controller::tick`] steps the policy on the latest scan at most once per
//!   `1 / rate` seconds (a scan that arrives early waits for its slot, so scans at the
//!   control rate are all stepped), and publishes a zero Twist (at the same rate) while no
//!   valid scan, or for a map-reading model no valid odometry, arrived for `watchdog`
//!   seconds.
#![deny(missing_docs)]

use vxs_ros::convert::{self, ConvertError};
use vxs_ros::msg::{LaserScanMsg, Odometry, Twist};
use vxs_runtime::{Action, Policy, Pose2};

/// Timing and mounting of the node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// Largest command rate (Hz), > 0.
    pub rate_hz: f64,
    /// Seconds without a valid scan (or pose, when the model needs one) before the node
    /// publishes zero Twists, > 0.
    pub watchdog_s: f64,
    /// Yaw of the laser on the robot (rad, counter-clockwise from the heading).
    pub laser_yaw: f32,
}

impl Config {
    /// Checks the values a user gave.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(format!("--rate must be > 0 Hz (got {})", self.rate_hz));
        }
        if !(self.watchdog_s.is_finite() && self.watchdog_s > 0.0) {
            return Err(format!(
                "--watchdog-s must be > 0 s (got {})",
                self.watchdog_s
            ));
        }
        if !self.laser_yaw.is_finite() {
            return Err(format!(
                "--laser-yaw must be finite (got {})",
                self.laser_yaw
            ));
        }
        Ok(())
    }
}

/// Why the watchdog holds the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stale {
    /// No valid LaserScan for the watchdog time.
    Scan,
    /// The model reads the map and no valid Odometry arrived for the watchdog time.
    Odometry,
}

impl std::fmt::Display for Stale {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Stale::Scan => "no LaserScan",
            Stale::Odometry => "no Odometry (the model reads the map and needs the pose)",
        })
    }
}

/// What [`Controller::tick`] asks the node to do.
#[derive(Clone, Debug, PartialEq)]
pub enum Tick {
    /// Nothing to publish now.
    Idle,
    /// Publish this command (the policy's step on the latest scan).
    Drive {
        /// The command.
        twist: Twist,
        /// The runtime's action it came from.
        action: Action,
    },
    /// Publish a zero Twist: the watchdog holds the robot. `started` is true on the first
    /// tick of a hold (log it once).
    Stop {
        /// Why.
        reason: Stale,
        /// First tick of this hold.
        started: bool,
    },
    /// The step failed (the runtime refused the input); nothing is published.
    Failed(String),
}

/// The node's decisions: the policy, the latest inputs, the rate limit and the watchdog.
pub struct Controller<'p> {
    policy: Policy<'p>,
    needs_pose: bool,
    cfg: Config,
    scan: Option<LaserScanMsg>,
    fresh: bool,
    last_scan: f64,
    pose: Option<Pose2>,
    last_pose: f64,
    next_due: f64,
    holding: Option<Stale>,
}

impl<'p> Controller<'p> {
    /// A controller started at time `now` (seconds on any monotonic clock); the watchdog
    /// counts from there until the first scan.
    pub fn new(policy: Policy<'p>, cfg: Config, now: f64) -> Self {
        let needs_pose = policy.model().arch().inputs.needs_pose();
        Controller {
            policy,
            needs_pose,
            cfg,
            scan: None,
            fresh: false,
            last_scan: now,
            pose: None,
            last_pose: now,
            next_due: now,
            holding: None,
        }
    }

    /// Whether the model reads the map (and so needs odometry).
    pub fn needs_pose(&self) -> bool {
        self.needs_pose
    }

    /// A LaserScan received at `now`. An unusable one (no ranges, bad angles) is an error
    /// and is not kept; it does not feed the watchdog.
    pub fn on_scan(&mut self, now: f64, msg: LaserScanMsg) -> Result<(), ConvertError> {
        convert::laser_scan(&msg, self.cfg.laser_yaw)?;
        self.scan = Some(msg);
        self.fresh = true;
        self.last_scan = now;
        Ok(())
    }

    /// An Odometry received at `now`. An unusable pose is an error and is not kept.
    pub fn on_odom(&mut self, now: f64, msg: &Odometry) -> Result<(), ConvertError> {
        self.pose = Some(convert::pose(msg)?);
        self.last_pose = now;
        Ok(())
    }

    fn stale(&self, now: f64) -> Option<Stale> {
        // `last_pose` starts at the controller's start, so a missing first pose counts as
        // stale only once the watchdog time has passed; before that the node waits.
        if now - self.last_scan > self.cfg.watchdog_s {
            Some(Stale::Scan)
        } else if self.needs_pose && now - self.last_pose > self.cfg.watchdog_s {
            Some(Stale::Odometry)
        } else {
            None
        }
    }

    /// What to publish at time `now`; call it often (every few milliseconds).
    pub fn tick(&mut self, now: f64) -> Tick {
        if now < self.next_due {
            return Tick::Idle;
        }
        if let Some(reason) = self.stale(now) {
            self.fresh = false;
            self.next_due = now + 1.0 / self.cfg.rate_hz;
            let started = self.holding != Some(reason);
            self.holding = Some(reason);
            return Tick::Stop { reason, started };
        }
        if !self.fresh {
            return Tick::Idle;
        }
        if self.needs_pose && self.pose.is_none() {
            // Waiting for the first odometry (the watchdog stops the robot if it never comes).
            return Tick::Idle;
        }
        let Some(msg) = self.scan.as_ref() else {
            return Tick::Idle;
        };
        self.fresh = false;
        self.holding = None;
        self.next_due = now + 1.0 / self.cfg.rate_hz;
        let stepped = convert::laser_scan(msg, self.cfg.laser_yaw)
            .map_err(|e| e.to_string())
            .and_then(|scan| {
                self.policy
                    .step_laser(&scan, self.pose.as_ref())
                    .map_err(|e| e.to_string())
            });
        match stepped {
            Ok(action) => Tick::Drive {
                twist: Twist::planar(action.v, action.w),
                action,
            },
            Err(e) => Tick::Failed(e),
        }
    }

    /// Whether the watchdog holds the robot now.
    pub fn holding(&self) -> Option<Stale> {
        self.holding
    }
}
