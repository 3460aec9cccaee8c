//! Policies: anything that maps a scan (plus, for classical planners, privileged state) to
//! an action `[v, w]`. Object safe, so the CLI holds a `Box<dyn Policy>`.

pub mod baseline;
pub mod frontier;
pub mod learned;
pub mod map_follower;
pub mod random_walk;
pub mod runtime;
pub mod wall_follower;

pub use frontier::FrontierExplorer;
pub use learned::LearnedPolicy;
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
}

/// Parses `--policy`: `random`, `wall`, `frontier`, `map-follower` (scripted, steers by
/// the robot map's frontier feature), `checkpoint:DIR` (a trained actor, run
/// deterministically in candle), `runtime:FILE` (an exported model file run by vxs-runtime).
pub fn policy_from_spec(spec: &str) -> Result<Box<dyn Policy>, PolicyError> {
    let (kind, arg) = spec.split_once(':').unwrap_or((spec, ""));
    match kind {
        "random" => Ok(Box::new(RandomWalk::default())),
        "wall" => Ok(Box::new(WallFollower::default())),
        "frontier" => Ok(Box::new(FrontierExplorer::default())),
        "map-follower" => Ok(Box::new(MapFollower::default())),
        "checkpoint" if !arg.is_empty() => {
            let dir = std::path::Path::new(arg);
            if crate::baselines::detect(dir).is_some() {
                return baseline::load_policy(dir);
            }
            Ok(Box::new(LearnedPolicy::load(dir)?))
        }
        "runtime" if !arg.is_empty() => {
            Ok(Box::new(RuntimePolicy::load(std::path::Path::new(arg))?))
        }
        _ => Err(PolicyError::Unknown(spec.to_string())),
    }
}

/// Smallest range over beams `from..=to` degrees (wrapping, e.g. `-30..=30`).
pub fn min_range(obs: &Scan, from: i32, to: i32) -> f32 {
    (from..=to)
        .map(|d| obs[d.rem_euclid(360) as usize])
        .fold(f32::INFINITY, f32::min)
}
