//! Random walk: cruise with a wandering turn rate; when the front is closer than 1 m (or
//! anything is within 0.5 m in the corridor the robot sweeps), turn in place towards the
//! more open side for a random while.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{min_range, too_close_ahead, Policy, PolicyContext, PolicyError};
use crate::sim::Scan;

/// The random-walk baseline.
#[derive(Debug, Clone)]
pub struct RandomWalk {
    rng: ChaCha8Rng,
    turn_left: Option<bool>,
    turn_steps: u32,
    wander: f32,
    wander_steps: u32,
}

impl Default for RandomWalk {
    fn default() -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(0),
            turn_left: None,
            turn_steps: 0,
            wander: 0.0,
            wander_steps: 0,
        }
    }
}

impl Policy for RandomWalk {
    fn name(&self) -> String {
        "random".into()
    }
    fn reset(&mut self, seed: u64) {
        *self = Self {
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x7261_6e64),
            ..Self::default()
        };
    }
    fn act(&mut self, obs: &Scan, _ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        // Something in the swept corridor within 0.5 m counts as an obstacle ahead, even
        // outside the +-30 degree cone (a corner or speckle beside the heading).
        let front = if too_close_ahead(obs) {
            0.0
        } else {
            min_range(obs, -30, 30)
        };
        if self.turn_steps > 0 {
            self.turn_steps -= 1;
            let left = self.turn_left.unwrap_or(true);
            // Keep turning until the random time is up and the way ahead is clear.
            if self.turn_steps > 0 || front < 1.0 {
                self.turn_steps = self.turn_steps.max(1);
                return Ok([0.0, if left { 1.0 } else { -1.0 }]);
            }
        }
        if front < 1.0 {
            let left_space: f32 = (30..150).map(|d| obs[d]).sum();
            let right_space: f32 = (210..330).map(|d| obs[d]).sum();
            self.turn_left = Some(left_space >= right_space);
            self.turn_steps = self.rng.random_range(5..25);
            return Ok([0.0, if left_space >= right_space { 1.0 } else { -1.0 }]);
        }
        if self.wander_steps == 0 {
            self.wander = self.rng.random_range(-0.5..0.5);
            self.wander_steps = self.rng.random_range(5..30);
        }
        self.wander_steps -= 1;
        Ok([0.4, self.wander])
    }
}
