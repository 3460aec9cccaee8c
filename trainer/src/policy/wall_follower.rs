//! Right-hand wall follower from the scan alone: keep a wall about 0.7 m on the right,
//! turn left at obstacles ahead, curve right to find a wall when there is none.

use super::{min_range, Policy, PolicyContext, PolicyError};
use crate::sim::Scan;

/// The wall-following baseline.
#[derive(Debug, Clone)]
pub struct WallFollower {
    /// Desired distance to the wall (m).
    pub distance: f32,
}

impl Default for WallFollower {
    fn default() -> Self {
        Self { distance: 0.7 }
    }
}

impl Policy for WallFollower {
    fn name(&self) -> String {
        "wall".into()
    }
    fn reset(&mut self, _seed: u64) {}
    fn act(&mut self, obs: &Scan, _ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        let front = min_range(obs, -25, 25);
        let front_right = min_range(obs, -60, -25);
        let right = min_range(obs, -110, -60);
        if front < self.distance + 0.1 || front_right < self.distance * 0.8 {
            return Ok([0.0, 1.0]);
        }
        if right > 2.0 * self.distance && front_right > 2.0 * self.distance {
            // Lost the wall: arc to the right to find it again.
            return Ok([0.3, -0.6]);
        }
        let err = self.distance - right.min(front_right * 0.9);
        let w = (2.5 * err).clamp(-1.0, 1.0);
        let v = if front < 1.5 { 0.25 } else { 0.45 };
        Ok([v, w])
    }
}
