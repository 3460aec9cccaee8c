//! Right-hand wall follower from the scan alone: keep a wall about 0.7 m on the right,
//! turn left at obstacles ahead (also at anything within 0.5 m in the corridor it sweeps),
//! curve right round a wall's end, and drive straight to find a wall when none has been
//! seen for a while (arcing forever in open space explores nothing).

use super::{min_range, too_close_ahead, Policy, PolicyContext, PolicyError};
use crate::sim::Scan;

/// The wall-following baseline.
#[derive(Debug, Clone)]
pub struct WallFollower {
    /// Desired distance to the wall (m).
    pub distance: f32,
    since_wall: u32,
}

/// Steps after losing the wall during which the follower arcs right to find it again.
const ARC_STEPS: u32 = 25;

impl Default for WallFollower {
    fn default() -> Self {
        Self {
            distance: 0.7,
            since_wall: ARC_STEPS,
        }
    }
}

impl Policy for WallFollower {
    fn name(&self) -> String {
        "wall".into()
    }
    fn reset(&mut self, _seed: u64) {
        self.since_wall = ARC_STEPS;
    }
    fn act(&mut self, obs: &Scan, _ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        let front = min_range(obs, -25, 25);
        let front_right = min_range(obs, -60, -25);
        let right = min_range(obs, -110, -60);
        if front < self.distance + 0.1 || front_right < self.distance * 0.8 || too_close_ahead(obs)
        {
            self.since_wall = 0;
            return Ok([0.0, 1.0]);
        }
        if right > 2.0 * self.distance && front_right > 2.0 * self.distance {
            self.since_wall = self.since_wall.saturating_add(1);
            if self.since_wall < ARC_STEPS {
                // Just lost the wall (its end): arc right to go round it.
                return Ok([0.3, -0.6]);
            }
            // No wall for a while: go straight until one comes up ahead.
            return Ok([0.45, 0.0]);
        }
        self.since_wall = 0;
        let err = self.distance - right.min(front_right * 0.9);
        let w = (2.5 * err).clamp(-1.0, 1.0);
        let v = if front < 1.5 { 0.25 } else { 0.45 };
        Ok([v, w])
    }
}
