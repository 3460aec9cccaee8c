//! What every learned policy shares: the network input built from a scan (and, for a model
//! that reads the map, the robot map's features) and the robot command for a normalised
//! action (docs/tensor-names.md, "one policy step"). The policies that run trained
//! checkpoints are in [`crate::trained`].

use crate::sim::{Pose, RobotMap};
use crate::wm::push_observation;
use vxs_runtime::Arch;

/// The network input for `scan` (metres): the preprocessed scan and, for a model that reads
/// the map, the features of `map` after adding the scan at `odom`.
pub fn observation(
    arch: &Arch,
    map: &mut Option<RobotMap>,
    scan: &[f32],
    odom: Option<&Pose>,
) -> candle_core::Result<Vec<f32>> {
    let beams = arch.beams as usize;
    if scan.len() != beams {
        candle_core::bail!("scan has {} beams, the model needs {beams}", scan.len());
    }
    let mut o = Vec::with_capacity(arch.obs_len());
    match map {
        Some(m) => {
            let Some(pose) = odom else {
                candle_core::bail!(
                    "the model reads the robot's map: the step needs the odometry pose"
                );
            };
            let Ok(s) = <&crate::sim::Scan>::try_from(scan) else {
                candle_core::bail!(
                    "scan has {} beams, the mapper needs {}",
                    scan.len(),
                    crate::sim::NUM_BEAMS
                );
            };
            m.observe(s, pose);
            push_observation(&mut o, arch, scan, m.features());
        }
        None => push_observation(&mut o, arch, scan, &[]),
    }
    Ok(o)
}

/// A robot map for `arch` when its inputs include the map.
pub fn robot_map_for(arch: &Arch) -> Option<RobotMap> {
    arch.inputs.needs_pose().then(RobotMap::new)
}

/// The robot command `[v, w]` for a normalised action (docs/tensor-names.md).
pub fn command(a: &[f32], arch: &Arch) -> [f32; 2] {
    let a0 = a.first().copied().unwrap_or(0.0);
    let a1 = a.get(1).copied().unwrap_or(0.0);
    [(a0 + 1.0) * 0.5 * arch.v_max, a1 * arch.w_max]
}
