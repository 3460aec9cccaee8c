//! Policies that run trained checkpoints: the DREAMer-VXS actor ([`LearnedPolicy`]) and the
//! SAC / TD3 actors ([`BaselinePolicy`]), in candle; and [`policy_from_spec`], which builds
//! any policy `--policy` can name (these, the classical explorers of [`crate::policy`] and
//! exported model files).

pub mod baseline;
pub mod learned;

pub use baseline::BaselinePolicy;
pub use learned::{LearnedPolicy, StepTrace};

use crate::policy::{
    FrontierExplorer, MapFollower, Policy, PolicyError, RandomWalk, RuntimePolicy, WallFollower,
};

/// Parses `--policy`: `random`, `wall`, `frontier`, `map-follower` (scripted, steers by
/// the robot map's frontier feature), `field-follower` (the same with the potential-field
/// steering, `Steering::Field`), `checkpoint:DIR` (a trained actor, run
/// deterministically in candle), `runtime:FILE` (an exported model file run by vxs-runtime).
pub fn policy_from_spec(spec: &str) -> Result<Box<dyn Policy>, PolicyError> {
    let (kind, arg) = spec.split_once(':').unwrap_or((spec, ""));
    match kind {
        "random" => Ok(Box::new(RandomWalk::default())),
        "wall" => Ok(Box::new(WallFollower::default())),
        "frontier" => Ok(Box::new(FrontierExplorer::default())),
        "map-follower" => Ok(Box::new(MapFollower::default())),
        "field-follower" => Ok(Box::new(MapFollower::new(
            crate::policy::map_follower::Steering::Field,
        ))),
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
