//! The per-step reward (docs/design.md §2, the paper's r_ext):
//! `r = 10 dA - 50 [collision] - 5 (1 - d_min / 0.5) [d_min < 0.5] - 0.01`.

/// Weight on newly explored area (per m^2).
pub const AREA_WEIGHT: f64 = 10.0;
/// Penalty for a collision.
pub const COLLISION_PENALTY: f64 = 50.0;
/// Scale of the proximity penalty.
pub const PROXIMITY_WEIGHT: f64 = 5.0;
/// Distance (m, smallest LiDAR range) below which the proximity penalty applies.
pub const PROXIMITY_DIST: f64 = 0.5;
/// Cost per step.
pub const TIME_PENALTY: f64 = 0.01;

/// The reward's terms, signed as they enter the sum.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct RewardTerms {
    /// `10 dA`.
    pub explore: f64,
    /// `-50` on collision, else 0.
    pub collision: f64,
    /// `-5 (1 - d_min/0.5)` when `d_min < 0.5`, else 0.
    pub proximity: f64,
    /// `-0.01`.
    pub time: f64,
}

impl RewardTerms {
    /// Terms for newly explored area `d_area` (m^2), a collision flag and `d_min` (m).
    pub fn new(d_area: f64, collision: bool, d_min: f64) -> Self {
        Self {
            explore: AREA_WEIGHT * d_area,
            collision: if collision { -COLLISION_PENALTY } else { 0.0 },
            proximity: if d_min < PROXIMITY_DIST {
                -PROXIMITY_WEIGHT * (1.0 - d_min / PROXIMITY_DIST)
            } else {
                0.0
            },
            time: -TIME_PENALTY,
        }
    }
    /// The reward.
    pub fn total(&self) -> f64 {
        self.explore + self.collision + self.proximity + self.time
    }
}
