//! The robot's own map in the simulator: the runtime's mapper and its per-beam features,
//! fed with the observed scan and the odometry pose exactly as the deployed policy feeds
//! them (one implementation: `vxs_runtime::mapper`, `docs/mapper.md`).

use super::lidar::{Scan, MAX_RANGE, NUM_BEAMS};
use super::robot::Pose;
use vxs_runtime::mapper::{self, Frontier, Mapper, Pose2};

/// A mapper that owns its memory, plus the features of the latest observation.
#[derive(Clone)]
pub struct RobotMap {
    mapper: Mapper<Vec<u8>>,
    features: Vec<f32>,
    frontier: Option<Frontier>,
}

impl std::fmt::Debug for RobotMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotMap")
            .field("window_origin", &self.mapper.window_origin())
            .finish_non_exhaustive()
    }
}

impl Default for RobotMap {
    fn default() -> Self {
        Self::new()
    }
}

impl RobotMap {
    /// An empty map.
    pub fn new() -> Self {
        let mapper = Mapper::new(vec![0u8; mapper::MEM_BYTES])
            .expect("MEM_BYTES is the size the mapper asks for");
        Self {
            mapper,
            features: vec![0.0; 2 * NUM_BEAMS],
            frontier: None,
        }
    }

    /// Forgets everything (a new episode: a new odom frame).
    pub fn reset(&mut self) {
        self.mapper.reset();
        self.features.fill(0.0);
        self.frontier = None;
    }

    /// Adds `scan` (metres) seen from `odom`, recomputes the features and returns the
    /// nearest reachable frontier the mapper found.
    pub fn observe(&mut self, scan: &Scan, odom: &Pose) -> Option<Frontier> {
        let pose = Pose2 {
            x: odom.x as f32,
            y: odom.y as f32,
            yaw: odom.theta as f32,
        };
        self.frontier =
            mapper::observe(&mut self.mapper, scan, pose, MAX_RANGE, &mut self.features);
        self.frontier
    }

    /// The nearest reachable frontier the latest observation found.
    pub fn frontier(&self) -> Option<Frontier> {
        self.frontier
    }

    /// `[unknown; frontier]` of the latest observation, `2 * NUM_BEAMS` values.
    pub fn features(&self) -> &[f32] {
        &self.features
    }

    /// The mapper (its grid, for tests and pictures).
    pub fn mapper(&self) -> &Mapper<Vec<u8>> {
        &self.mapper
    }
}
