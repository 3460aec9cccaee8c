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

impl Policy for MapFollower {
    fn name(&self) -> String {
        "map-follower".into()
    }

    fn reset(&mut self, _seed: u64) {
        self.map.reset();
    }

    fn act(&mut self, obs: &Scan, ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        let frontier = self.map.observe(obs, &ctx.odom);
        let Some(f) = frontier else {
            // Nothing reachable left to explore (or no map yet): turn on the spot.
            return Ok([0.0, 0.5]);
        };
        // The open heading (every 5 degrees) closest to the frontier's bearing; the bearing
        // itself when its lane is open, so the path's aim point is followed where it can be.
        let pts: Vec<(f32, f32)> = obs
            .iter()
            .enumerate()
            .map(|(i, &r)| {
                let (s, c) = (i as f32).to_radians().sin_cos();
                (r * c, r * s)
            })
            .collect();
        let b = f.bearing.to_degrees();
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
            return Ok([0.0, if t >= 0.0 { 1.0 } else { -1.0 }]);
        }
        // Drive forward only when roughly facing the target; slower as the lane shortens.
        let facing = t.cos().max(0.0).powi(4);
        let speed = ((ahead - STOP) / (CLEAR - STOP)).clamp(0.2, 1.0);
        Ok([0.5 * facing * speed, w])
    }
}
