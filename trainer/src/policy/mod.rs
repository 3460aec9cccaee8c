//! Policies: anything that maps a scan (plus, for classical planners, privileged state) to
//! an action `[v, w]`. Object safe, so the CLI holds a `Box<dyn Policy>`.
//! Policies that run trained checkpoints, and `policy_from_spec`, are in [`crate::trained`].

pub mod frontier;
pub mod learned;
pub mod map_follower;
pub mod random_walk;
pub mod runtime;
pub mod wall_follower;

pub use frontier::FrontierExplorer;
pub use map_follower::MapFollower;
pub use random_walk::RandomWalk;
pub use runtime::RuntimePolicy;
pub use wall_follower::WallFollower;

use crate::sim::{Circle, Env, ExploredGrid, Pose, RobotConfig, Scan, World};

/// What a policy may look at besides the scan. Learned policies use only the scan and the
/// odometry pose; the classical planners use the privileged pose, explored grid and map.
#[derive(Debug, Clone, Copy)]
pub struct PolicyContext<'a> {
    /// True robot pose.
    pub pose: Pose,
    /// The odometry pose (odom frame, with the env's drift): what a robot knows of its
    /// motion, and what learned policies that read the map use.
    pub odom: Pose,
    /// Explored cells so far.
    pub explored: &'a ExploredGrid,
    /// The map and its precomputed clearance field.
    pub world: &'a World,
    /// Moving obstacles (disks) right now.
    pub obstacles: &'a [Circle],
    /// Robot limits.
    pub robot: RobotConfig,
    /// Steps taken in the episode.
    pub step: usize,
}

impl<'a> PolicyContext<'a> {
    /// The context of an env's current state.
    pub fn from_env(env: &'a Env) -> Self {
        Self {
            pose: env.pose(),
            odom: env.info().odom,
            explored: env.explored(),
            world: env.world(),
            obstacles: env.obstacles(),
            robot: env.config().robot,
            step: env.info().step,
        }
    }
}

/// Why a policy could not be built or could not act.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// `--policy` names nothing we know.
    #[error(
        "unknown policy '{0}' (expected random, wall, frontier, map-follower, checkpoint:DIR or runtime:FILE)"
    )]
    Unknown(String),
    /// The policy failed (e.g. a model error in a learned policy).
    #[error("policy failed: {0}")]
    Failed(String),
}

/// A controller. `reset` starts an episode; `act` is called once per step.
pub trait Policy: Send {
    /// Short name for tables and file names.
    fn name(&self) -> String;
    /// Starts an episode (seed for any randomness the policy has).
    fn reset(&mut self, seed: u64);
    /// The action `[v, w]` for the current scan.
    fn act(&mut self, obs: &Scan, ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError>;
    /// The step from which the policy has had nothing left to do in this episode (frontier
    /// exploration: no reachable frontier), if it has come to that. `None` for most policies.
    fn finished_at(&self) -> Option<usize> {
        None
    }
}

/// Smallest range over beams `from..=to` degrees (wrapping, e.g. `-30..=30`).
pub fn min_range(obs: &Scan, from: i32, to: i32) -> f32 {
    (from..=to)
        .map(|d| obs[d.rem_euclid(360) as usize])
        .fold(f32::INFINITY, f32::min)
}

/// How far (m) a disk of radius `radius` can drive straight ahead before it touches a
/// return of the front half of the scan (|bearing| < 90 degrees); infinite when nothing is
/// in the corridor it sweeps. Obstacles beside the corridor, such as speckle or the wall the
/// robot drives along, do not count.
pub fn free_ahead(obs: &Scan, radius: f64) -> f64 {
    free_towards(obs, radius, 0)
}

/// [`free_ahead`] for driving towards bearing `heading` (whole degrees, CCW from the
/// robot's heading) instead of straight ahead.
pub fn free_towards(obs: &Scan, radius: f64, heading: i32) -> f64 {
    let mut best = f64::INFINITY;
    for d in -89i32..=89 {
        let r = obs[(heading + d).rem_euclid(360) as usize] as f64;
        if r >= crate::sim::MAX_RANGE as f64 {
            continue;
        }
        let b = (d as f64).to_radians();
        let lat = r * b.sin();
        if lat.abs() < radius {
            best = best.min(r * b.cos() - (radius * radius - lat * lat).sqrt());
        }
    }
    best.max(0.0)
}

/// The proximity rule of the random walk and the wall follower: is there a return closer
/// than 0.5 m of straight driving (robot radius 0.3 m plus 0.02 m)?
pub fn too_close_ahead(obs: &Scan) -> bool {
    free_ahead(obs, 0.32) < 0.5 - 0.32
}
