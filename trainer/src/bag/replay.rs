//! An exported model run on a recorded bag: one step per LaserScan with the odometry
//! recorded before it ([`replay_bag`]), and the map the robot's mapper builds from those
//! scans and poses ([`build_map`]). `vxs replay` writes them to files.

use vxs_ros::convert;
use vxs_runtime::mapper::{Mapper, MEM_BYTES};
use vxs_runtime::Pose2;

use super::Bag;
use crate::policy::RuntimePolicy;
use crate::sim::Pose;

/// One step of a replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayStep {
    /// The scan's header stamp (s).
    pub time: f64,
    /// Index of the scan in [`Bag::scans`].
    pub scan: usize,
    /// The pose the step used (the latest valid odometry logged before the scan).
    pub pose: Option<Pose2>,
    /// The command.
    pub action: vxs_runtime::Action,
}

/// What a replay did.
#[derive(Debug, Clone, Default)]
pub struct Replay {
    /// One per stepped scan, in order.
    pub steps: Vec<ReplayStep>,
    /// Scans not stepped, with the reason (index in [`Bag::scans`], message).
    pub skipped: Vec<(usize, String)>,
    /// Odometry messages whose pose was unusable (index in [`Bag::odoms`], message).
    pub bad_odoms: Vec<(usize, String)>,
}

fn as_sim(p: &Pose2) -> Pose {
    Pose {
        x: f64::from(p.x),
        y: f64::from(p.y),
        theta: f64::from(p.yaw),
    }
}

/// Runs `policy` over the bag's scans: each with the latest valid odometry whose log time
/// is not after the scan's (`None` before the first, or in a bag without odometry).
/// A model that reads the map skips scans before the first pose; a scan the runtime
/// refuses (no ranges, bad angles) is skipped. `min_period_s` skips scans that come less
/// than that long (by header stamp) after the previous stepped one.
pub fn replay_bag(
    bag: &Bag,
    policy: &mut RuntimePolicy,
    laser_yaw: f32,
    min_period_s: f64,
) -> Replay {
    let needs_pose = policy.arch().inputs.needs_pose();
    let mut out = Replay::default();
    let mut next_odom = 0;
    let mut pose: Option<Pose2> = None;
    let mut last_time: Option<f64> = None;
    for (i, s) in bag.scans.iter().enumerate() {
        while let Some(o) = bag
            .odoms
            .get(next_odom)
            .filter(|o| o.log_time <= s.log_time)
        {
            match convert::pose(&o.msg) {
                Ok(p) => pose = Some(p),
                Err(e) => out.bad_odoms.push((next_odom, e.to_string())),
            }
            next_odom += 1;
        }
        let time = s.msg.header.stamp.seconds();
        if let Some(t) = last_time {
            if time - t < min_period_s {
                out.skipped
                    .push((i, format!("{:.3} s after the last step", time - t)));
                continue;
            }
        }
        if needs_pose && pose.is_none() {
            out.skipped.push((
                i,
                "before the first odometry (the model reads the map)".into(),
            ));
            continue;
        }
        let scan = match convert::laser_scan(&s.msg, laser_yaw) {
            Ok(scan) => scan,
            Err(e) => {
                out.skipped.push((i, e.to_string()));
                continue;
            }
        };
        let sim_pose = pose.as_ref().map(as_sim);
        match policy.step_laser(&scan, sim_pose.as_ref()) {
            Ok(action) => {
                last_time = Some(time);
                out.steps.push(ReplayStep {
                    time,
                    scan: i,
                    pose,
                    action,
                });
            }
            Err(e) => out.skipped.push((i, e.to_string())),
        }
    }
    out
}

/// The runtime's mapper fed with the stepped scans (resampled to the model's beams) at
/// their poses, as a map-reading model's own mapper is.
pub fn build_map(
    bag: &Bag,
    r: &Replay,
    beams: usize,
    max_range: f32,
    laser_yaw: f32,
) -> Option<Mapper<Vec<u8>>> {
    let mut map = Mapper::new(vec![0u8; MEM_BYTES]).ok()?;
    let mut bins = vec![0.0f32; beams.max(1)];
    let mut any = false;
    for st in &r.steps {
        let (Some(pose), Some(s)) = (st.pose, bag.scans.get(st.scan)) else {
            continue;
        };
        let Ok(scan) = convert::laser_scan(&s.msg, laser_yaw) else {
            continue;
        };
        if scan.resample(&mut bins).is_ok() {
            map.update(&bins, pose, max_range);
            any = true;
        }
    }
    any.then_some(map)
}
