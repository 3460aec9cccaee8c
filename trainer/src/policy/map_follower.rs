//! A scripted explorer that sees only what a learned policy with the map input sees: the
//! scan and the robot's own map, built from the scan and the odometry pose by the runtime's
//! mapper (`docs/mapper.md`). It heads for the frontier feature's bearing, or the open
//! heading nearest to it when the straight lane there is blocked, and slows down when
//! turning or close to obstacles. No learning: it checks that the map channels carry what an explorer needs.

use super::{Policy, PolicyContext, PolicyError};
use crate::sim::{RobotMap, Scan};

/// Steers by the robot map's frontier bearing.
#[derive(Debug, Clone, Default)]
pub struct MapFollower {
    map: RobotMap,
}

/// Half-width (m) of the lane the robot sweeps when driving straight: the collision
/// shield's (the robot's radius plus a margin).
const LANE: f32 = vxs_runtime::shield::LANE;
/// Free length (m) of the lane ahead below which the follower does not drive forward.
const STOP: f32 = 0.45;
/// Free length (m) of the lane at which it drives at full speed.
const CLEAR: f32 = 1.5;
/// Free length (m) a heading's lane needs to be chosen.
const OPEN: f32 = 1.0;

/// Free length of the straight lane at `heading` (degrees from the robot's heading): the
/// nearest return inside `|y| < LANE`, `x > 0` of that lane. `pts` are the returns in the
/// robot frame.
fn lane_free(pts: &[(f32, f32)], heading: f32) -> f32 {
    let (s, c) = heading.to_radians().sin_cos();
    let mut free = f32::INFINITY;
    for &(px, py) in pts {
        let (x, y) = (px * c + py * s, py * c - px * s);
        if x > 0.0 && y.abs() < LANE {
            free = free.min(x);
        }
    }
    free
}

/// `a` wrapped into (-180, 180] degrees.
fn wrap_deg(a: f32) -> f32 {
    let r = a.rem_euclid(360.0);
    if r > 180.0 {
        r - 360.0
    } else {
        r
    }
}

/// The follower's command `[v, w]` for a scan (ranges in metres, beam `i` at
/// `i * 360 / len` degrees CCW) and the frontier bearing (radians; `None`: nothing reachable
/// left, or no map yet). The one place the follower's steering lives: [`MapFollower`] calls
/// it with the mapper's bearing, [`command_from_observation`] with the bearing read back
/// from the network's input.
pub fn command(scan: &[f32], bearing: Option<f32>) -> [f32; 2] {
    let Some(bearing) = bearing else {
        // Nothing reachable left to explore (or no map yet): turn on the spot.
        return [0.0, 0.5];
    };
    let step = 360.0 / scan.len().max(1) as f32;
    // The open heading (every 5 degrees) closest to the frontier's bearing; the bearing
    // itself when its lane is open, so the path's aim point is followed where it can be.
    let pts: Vec<(f32, f32)> = scan
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            let (s, c) = (i as f32 * step).to_radians().sin_cos();
            (r * c, r * s)
        })
        .collect();
    let b = bearing.to_degrees();
    let mut best: Option<f32> = None;
    for k in 0..72 {
        let h = k as f32 * 5.0;
        if lane_free(&pts, h) >= OPEN {
            let d = wrap_deg(h - b).abs();
            if best.is_none_or(|x| d < wrap_deg(x - b).abs()) {
                best = Some(h);
            }
        }
    }
    let target = match best {
        Some(h) if lane_free(&pts, b) < OPEN => wrap_deg(h),
        _ => wrap_deg(b),
    };
    let t = target.to_radians();
    let w = (1.5 * t).clamp(-1.0, 1.0);
    let ahead = lane_free(&pts, 0.0);
    if ahead < STOP {
        return [0.0, if t >= 0.0 { 1.0 } else { -1.0 }];
    }
    // Drive forward only when roughly facing the target; slower as the lane shortens.
    let facing = t.cos().max(0.0).powi(4);
    let speed = ((ahead - STOP) / (CLEAR - STOP)).clamp(0.2, 1.0);
    [0.5 * facing * speed, w]
}

/// The frontier bearing (radians CCW from the heading) encoded in the map input's frontier
/// channel (one value per beam, a Gaussian bump around the bearing; all zero without a
/// reachable frontier): the peak of the parabola through the logarithms of the largest
/// value and its two neighbours, which is exact for a Gaussian.
pub fn frontier_bearing(frontier: &[f32]) -> Option<f32> {
    let n = frontier.len();
    let (i, &peak) = frontier
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if !peak.is_finite() || peak <= 0.0 {
        return None;
    }
    let step = std::f32::consts::TAU / n as f32;
    let at = |k: usize| frontier[k % n].max(f32::MIN_POSITIVE).ln();
    let (l, c, r) = (at(i + n - 1), at(i), at(i + 1));
    let curv = l - 2.0 * c + r;
    let offset = if curv < 0.0 {
        (0.5 * (l - r) / curv).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    Some((i as f32 + offset) * step)
}

/// The follower's command for one network input of a map model (`[scan; unknown;
/// frontier]`, the scan normalised by `max_range`; `docs/mapper.md`): what the follower
/// would do seeing exactly what the learned policy sees. The agent's imitation term
/// (`agent.imitation`) uses it as the target on replayed observations. Inputs of another
/// length (not three channels) get the turn-on-the-spot command.
pub fn command_from_observation(obs: &[f32], max_range: f32) -> [f32; 2] {
    if obs.is_empty() || !obs.len().is_multiple_of(3) {
        return command(&[], None);
    }
    let beams = obs.len() / 3;
    let scan: Vec<f32> = obs[..beams].iter().map(|&x| x * max_range).collect();
    command(&scan, frontier_bearing(&obs[2 * beams..]))
}

impl Policy for MapFollower {
    fn name(&self) -> String {
        "map-follower".into()
    }

    fn reset(&mut self, _seed: u64) {
        self.map.reset();
    }

    fn act(&mut self, obs: &Scan, ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        let frontier = self.map.observe(obs, &ctx.odom);
        Ok(command(obs, frontier.map(|f| f.bearing)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bearing_is_read_back_from_the_frontier_channel() {
        for &(n, bearing) in &[(360usize, 0.3f32), (360, 6.1), (360, 0.0), (720, 3.3)] {
            let mut frontier = vec![0.0; n];
            let k = 1.0 / (2.0 * vxs_runtime::mapper::FRONTIER_SIGMA.powi(2));
            for (i, v) in frontier.iter_mut().enumerate() {
                let a = i as f32 * std::f32::consts::TAU / n as f32;
                let d = libm_remainder(a - bearing);
                *v = 0.4 * (-d * d * k).exp();
            }
            let got = frontier_bearing(&frontier).unwrap();
            let err = libm_remainder(got - bearing).abs();
            assert!(err < 1e-3, "n {n} bearing {bearing}: read {got}");
        }
        assert_eq!(frontier_bearing(&[0.0; 360]), None);
        assert_eq!(frontier_bearing(&[]), None);
    }

    fn libm_remainder(a: f32) -> f32 {
        let t = std::f32::consts::TAU;
        a - t * (a / t).round()
    }

    #[test]
    fn the_observation_command_equals_the_follower_on_the_same_inputs() {
        // A corridor along x: walls 0.8 m to either side, open ahead.
        let n = 360;
        let scan: Vec<f32> = (0..n)
            .map(|i| {
                let s = (i as f32).to_radians().sin().abs();
                if s > 1e-3 {
                    (0.8 / s).min(5.0)
                } else {
                    5.0
                }
            })
            .collect();
        let bearing = 0.2f32;
        let mut obs: Vec<f32> = scan.iter().map(|r| r / 5.0).collect();
        obs.extend(std::iter::repeat_n(0.0, n));
        let k = 1.0 / (2.0 * vxs_runtime::mapper::FRONTIER_SIGMA.powi(2));
        obs.extend((0..n).map(|i| {
            let d = libm_remainder((i as f32).to_radians() - bearing);
            0.5 * (-d * d * k).exp()
        }));
        let direct = command(&scan, Some(bearing));
        let read = command_from_observation(&obs, 5.0);
        assert!((direct[0] - read[0]).abs() < 1e-3 && (direct[1] - read[1]).abs() < 1e-3);
        assert!(
            direct[0] > 0.1,
            "drives forward down an open corridor: {direct:?}"
        );
        // No frontier in the input: turn on the spot.
        obs[2 * n..].fill(0.0);
        assert_eq!(command_from_observation(&obs, 5.0), [0.0, 0.5]);
        assert_eq!(command_from_observation(&obs[..10], 5.0), [0.0, 0.5]);
    }
}
