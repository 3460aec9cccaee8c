//! A scripted explorer that sees only what a learned policy with the map input sees: the
//! scan and the robot's own map, built from the scan and the odometry pose by the runtime's
//! mapper (`docs/mapper.md`). It heads for the frontier feature's bearing, or the open
//! heading nearest to it when the straight lane there is blocked, and slows down when
//! turning or close to obstacles. No learning: it checks that the map channels carry what an explorer needs.

use super::{Policy, PolicyContext, PolicyError};
use crate::sim::{RobotMap, Scan};
use serde::{Deserialize, Serialize};

/// Steers by the robot map's frontier bearing.
#[derive(Debug, Clone, Default)]
pub struct MapFollower {
    map: RobotMap,
    steering: Steering,
}

impl MapFollower {
    /// A follower that turns toward the frontier the way `steering` says.
    pub fn new(steering: Steering) -> Self {
        Self {
            map: RobotMap::default(),
            steering,
        }
    }
}

/// How the follower turns toward the frontier bearing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Steering {
    /// The open 5-degree heading nearest to the bearing; on the spot, full turn, when the
    /// lane ahead is blocked. Its turn rate jumps between +1 and -1 where two open headings
    /// are about as near.
    #[default]
    Lanes,
    /// A potential field: the bearing's unit vector pushed away from every return nearer
    /// than [`FIELD_REACH`]. The turn rate is a continuous function of the scan and the
    /// bearing except with the field pointing straight behind, which makes it a target a
    /// network can fit.
    Field,
}

/// Range (m) below which a return pushes the field's heading away.
pub const FIELD_REACH: f32 = 0.8;
/// Strength of the push (per 1/m of nearness).
const FIELD_GAIN: f32 = 0.05;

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
    steer(Steering::Lanes, scan, bearing)
}

/// The follower's command `[v, w]` with the given steering (see [`command`] for the inputs).
pub fn steer(steering: Steering, scan: &[f32], bearing: Option<f32>) -> [f32; 2] {
    let Some(bearing) = bearing else {
        // Nothing reachable left to explore (or no map yet): turn on the spot.
        return [0.0, 0.5];
    };
    match steering {
        Steering::Lanes => lanes(scan, bearing),
        Steering::Field => field(scan, bearing),
    }
}

/// The robot-frame returns of a scan (beam `i` at `i * 360 / len` degrees CCW).
fn points(scan: &[f32]) -> Vec<(f32, f32)> {
    let step = 360.0 / scan.len().max(1) as f32;
    scan.iter()
        .enumerate()
        .map(|(i, &r)| {
            let (s, c) = (i as f32 * step).to_radians().sin_cos();
            (r * c, r * s)
        })
        .collect()
}

/// [`Steering::Field`].
fn field(scan: &[f32], bearing: f32) -> [f32; 2] {
    let (mut gx, mut gy) = (bearing.cos(), bearing.sin());
    let step = std::f32::consts::TAU / scan.len().max(1) as f32;
    for (i, &r) in scan.iter().enumerate() {
        if r.is_finite() && r < FIELD_REACH {
            let (s, c) = (i as f32 * step).sin_cos();
            let k = FIELD_GAIN * (1.0 / r.max(0.05) - 1.0 / FIELD_REACH);
            gx -= k * c;
            gy -= k * s;
        }
    }
    let d = gy.atan2(gx);
    let w = (1.5 * d).clamp(-1.0, 1.0);
    let ahead = lane_free(&points(scan), 0.0);
    // Forward only when roughly facing the field's heading; slower as the lane shortens,
    // stopped below STOP (continuous in the free length, unlike the lane rule's floor).
    let facing = d.cos().max(0.0).powi(4);
    let speed = ((ahead - STOP) / (CLEAR - STOP)).clamp(0.0, 1.0);
    [0.5 * facing * speed, w]
}

/// [`Steering::Lanes`].
fn lanes(scan: &[f32], bearing: f32) -> [f32; 2] {
    // The open heading (every 5 degrees) closest to the frontier's bearing; the bearing
    // itself when its lane is open, so the path's aim point is followed where it can be.
    let pts = points(scan);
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
    steer_from_observation(Steering::Lanes, obs, max_range)
}

/// [`command_from_observation`] with the given steering.
pub fn steer_from_observation(steering: Steering, obs: &[f32], max_range: f32) -> [f32; 2] {
    if obs.is_empty() || !obs.len().is_multiple_of(3) {
        return steer(steering, &[], None);
    }
    let beams = obs.len() / 3;
    let scan: Vec<f32> = obs[..beams].iter().map(|&x| x * max_range).collect();
    steer(steering, &scan, frontier_bearing(&obs[2 * beams..]))
}

impl Policy for MapFollower {
    fn name(&self) -> String {
        match self.steering {
            Steering::Lanes => "map-follower".into(),
            Steering::Field => "field-follower".into(),
        }
    }

    fn reset(&mut self, _seed: u64) {
        self.map.reset();
    }

    fn act(&mut self, obs: &Scan, ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        let frontier = self.map.observe(obs, &ctx.odom);
        Ok(steer(self.steering, obs, frontier.map(|f| f.bearing)))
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
    fn the_field_turns_smoothly_toward_the_bearing_and_away_from_near_walls() {
        let open = vec![5.0f32; 360];
        let [v, w] = steer(Steering::Field, &open, Some(0.0));
        assert!(
            v > 0.45 && w.abs() < 1e-6,
            "straight at an open bearing: {v} {w}"
        );
        assert!(steer(Steering::Field, &open, Some(0.4))[1] > 0.0);
        assert!(steer(Steering::Field, &open, Some(-0.4))[1] < 0.0);
        // A wall 0.3 m to the left pushes the heading right of a straight-ahead bearing.
        let mut left = open.clone();
        left[60..=120].fill(0.3);
        assert!(steer(Steering::Field, &left, Some(0.0))[1] < -0.05);
        // Continuous in the bearing away from straight behind (the lane rule is not: it
        // jumps between the open headings on either side).
        for scan in [&open, &left] {
            let mut prev: Option<f32> = None;
            for k in -250..=250 {
                let w = steer(Steering::Field, scan, Some(k as f32 * 0.01))[1];
                if let Some(p) = prev {
                    assert!(
                        (w - p).abs() < 0.05,
                        "jump at bearing {}: {p} -> {w}",
                        k as f32 * 0.01
                    );
                }
                prev = Some(w);
            }
        }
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
