//! Which world an episode runs in ([`EnvSpec`]: a built-in map or a map file, plus the
//! perturbations) and one episode of a policy in it ([`run_episode`]). The library's way to
//! evaluate a policy; `vxs eval`, `vxs render` and the exporter's comparisons are built on it.

use std::path::PathBuf;
use std::sync::Arc;

use crate::metrics::{EpisodeMetrics, EpisodeRecorder};
use crate::policy::{Policy, PolicyContext, PolicyError};
use crate::render::EpisodeTrace;
use crate::sim::{
    BuiltinEnv, Env, EnvConfig, EnvError, MapError, MapHygiene, ObstacleConfig, OccupancyMap,
    World, WorldError, START_CLEARANCE,
};

/// Why an environment could not be built or an episode could not be run.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    /// The map could not be loaded.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The map is unusable for the robot.
    #[error(transparent)]
    World(#[from] WorldError),
    /// The environment refused its settings or a step.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The policy failed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
}

/// Which world and which perturbations: the settings behind `vxs eval --env/--map ...`.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSpec {
    /// Built-in environment (unused when `map` is set).
    pub env: BuiltinEnv,
    /// A ROS map_server YAML file to use instead of the built-in map.
    pub map: Option<PathBuf>,
    /// Episode length limit (steps of 0.1 s).
    pub max_steps: usize,
    /// Std (m) of Gaussian noise on each LiDAR range.
    pub sensor_noise: f64,
    /// Std of Gaussian noise on the commanded v (m/s) and w (rad/s).
    pub actuator_noise: f64,
    /// Fraction of beams masked to "no return" each step (0..1).
    pub occlusion: f64,
    /// Number of moving obstacles (`None`: the built-in env's, 0 on a map file).
    pub obstacles: Option<usize>,
    /// Odometry drift: relative error of the odometry's distance and turn.
    pub odom_drift: f64,
}

impl Default for EnvSpec {
    /// `simple`, 1000 steps, no perturbation (the `vxs eval` defaults).
    fn default() -> Self {
        Self::builtin(BuiltinEnv::Simple, 1000)
    }
}

impl EnvSpec {
    /// A built-in env with no perturbation, as `vxs eval --env ENV --max-steps STEPS` with
    /// no other flags builds it.
    pub fn builtin(env: BuiltinEnv, max_steps: usize) -> Self {
        Self {
            env,
            map: None,
            max_steps,
            sensor_noise: 0.0,
            actuator_noise: 0.0,
            occlusion: 0.0,
            obstacles: None,
            odom_drift: 0.0,
        }
    }

    /// Short label of the world (`complex` or the map file).
    pub fn label(&self) -> String {
        match &self.map {
            Some(p) => p.display().to_string(),
            None => self.env.name().to_string(),
        }
    }

    /// Loads the map and builds one environment.
    pub fn build(&self) -> Result<Env, EpisodeError> {
        self.build_with(&MapHygiene::default())
    }

    /// [`EnvSpec::build`] with map hygiene applied to a map file (built-in maps are used as
    /// they are).
    pub fn build_with(&self, hygiene: &MapHygiene) -> Result<Env, EpisodeError> {
        let map = match &self.map {
            Some(p) => OccupancyMap::load_with(p, hygiene)?,
            None => self.env.load_map()?,
        };
        let cfg = self.env_config();
        let world = World::new(Arc::new(map), START_CLEARANCE)?;
        Ok(Env::new(Arc::new(world), cfg)?)
    }

    /// The episode settings of this spec (obstacles: `obstacles`, else the built-in env's,
    /// else none).
    pub fn env_config(&self) -> EnvConfig {
        let count = self.obstacles.unwrap_or(if self.map.is_some() {
            0
        } else {
            self.env.obstacles()
        });
        EnvConfig {
            max_steps: self.max_steps,
            sensor_noise: self.sensor_noise,
            actuator_noise: self.actuator_noise,
            occlusion: self.occlusion,
            odom_drift: self.odom_drift,
            obstacles: ObstacleConfig {
                count,
                ..ObstacleConfig::default()
            },
            ..EnvConfig::default()
        }
    }
}

/// Runs one episode of `policy` in `env` from `seed`: its metrics and what to draw of it.
pub fn run_episode(
    env: &mut Env,
    policy: &mut dyn Policy,
    seed: u64,
) -> Result<(EpisodeMetrics, EpisodeTrace), EpisodeError> {
    let mut obs = env.reset(seed)?;
    policy.reset(seed);
    let mut rec = EpisodeRecorder::default();
    rec.start(env);
    let mut trace = EpisodeTrace::default();
    trace.path.push([env.pose().x, env.pose().y]);
    loop {
        let a = policy.act(&obs, &PolicyContext::from_env(env))?;
        let s = env.step(a)?;
        rec.record(&s);
        trace.path.push([s.info.pose.x, s.info.pose.y]);
        obs = s.obs;
        if s.terminated || s.truncated {
            trace.collision = s.info.collision;
            trace.finished_at = policy.finished_at();
            trace.obstacles = env.obstacles().to_vec();
            return Ok((rec.metrics(), trace));
        }
    }
}
