//! The `vxs` command line (clap derive). The binary only parses and calls [`run`].

pub mod bench;
pub mod compare;
pub mod eval;
pub mod experiment;
pub mod imagination;
pub mod render;
pub mod train;
pub mod world_model;

use std::path::PathBuf;
use std::sync::Arc;

use clap::{Args, Parser, Subcommand};

use crate::policy::PolicyError;
use crate::render::RenderError;
use crate::sim::{
    BuiltinEnv, Env, EnvConfig, EnvError, MapError, ObstacleConfig, OccupancyMap, World,
    WorldError, START_CLEARANCE,
};

/// DREAMer-VXS: LiDAR exploration simulator, world-model agent and baselines.
#[derive(Debug, Parser)]
#[command(name = "vxs", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a policy for N episodes; print a metrics table, write metrics.json and
    /// trajectories.png.
    ///
    /// Example: vxs eval --env complex --policy frontier --episodes 10 --out runs/frontier
    Eval(eval::EvalArgs),
    /// Run one episode and draw it to a PNG.
    ///
    /// Example: vxs render --env maze --policy wall --seed 3 --out maze.png
    Render(render::RenderArgs),
    /// One table (return, coverage, collision rate with 95% CIs) from several `eval` outputs.
    ///
    /// Example: vxs compare agent=runs/main/eval-agent random=runs/main/eval-random
    Compare(compare::CompareArgs),
    /// Train the DREAMer-VXS agent (paper Algorithm 1): checkpoint/, log.jsonl, curves.png.
    ///
    /// Example: vxs train --env simple --preset quick --seed 0 --out runs/quick
    Train(train::TrainArgs),
    /// Imagined vs real return over H-step windows of real episodes (imagination quality).
    ///
    /// Example: vxs imagination --checkpoint runs/main/train/best --env simple --out runs/imag
    Imagination(imagination::ImaginationArgs),
    /// Train and evaluate every agent of the paper's experiments (suites main, ablation,
    /// robustness, efficiency) and write their tables as markdown and JSON; resumable.
    ///
    /// Example: vxs experiment --suite main --budget 30000 --seeds 3 --out runs/exp
    Experiment(experiment::ExperimentArgs),
    /// Train or evaluate the world model alone (data from a classical policy).
    ///
    /// Example: vxs world-model train --env complex --policy random --steps 20000 --out runs/wm
    WorldModel(world_model::WorldModelArgs),
    /// Measure training throughput (world-model and behaviour updates, fast vs plain ops).
    ///
    /// Example: vxs bench train --preset paper --reps 2
    Bench(bench::BenchArgs),
    /// Regenerate the built-in map files (developers only).
    #[command(hide = true)]
    MakeMaps {
        /// Output directory.
        #[arg(long, default_value = "trainer/maps")]
        out: PathBuf,
    },
}

/// Which world and which perturbations (shared by `eval` and `render`).
#[derive(Debug, Clone, Args)]
pub struct EnvArgs {
    /// Built-in environment: simple, complex, maze or dynamic.
    #[arg(long, conflicts_with = "map", default_value = "simple")]
    pub env: BuiltinEnv,
    /// A ROS map_server YAML file to use instead of a built-in map.
    #[arg(long, value_name = "FILE.yaml")]
    pub map: Option<PathBuf>,
    /// Episode length limit (steps of 0.1 s).
    #[arg(long, default_value_t = 1000)]
    pub max_steps: usize,
    /// Std (m) of Gaussian noise on each LiDAR range.
    #[arg(long, default_value_t = 0.0)]
    pub sensor_noise: f64,
    /// Std of Gaussian noise on the commanded v (m/s) and w (rad/s).
    #[arg(long, default_value_t = 0.0)]
    pub actuator_noise: f64,
    /// Fraction of beams masked to "no return" each step (0..1).
    #[arg(long, default_value_t = 0.0)]
    pub occlusion: f64,
    /// Number of moving obstacles (default: 6 on dynamic, 0 elsewhere).
    #[arg(long)]
    pub obstacles: Option<usize>,
    /// Odometry drift: relative error of the odometry's distance and turn (e.g. 0.03).
    #[arg(long, default_value_t = 0.0)]
    pub odom_drift: f64,
}

impl EnvArgs {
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
    pub fn build(&self) -> Result<Env, CliError> {
        let map = match &self.map {
            Some(p) => OccupancyMap::load(p)?,
            None => self.env.load_map()?,
        };
        let count = self.obstacles.unwrap_or(if self.map.is_some() {
            0
        } else {
            self.env.obstacles()
        });
        let cfg = EnvConfig {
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
        };
        let world = World::new(Arc::new(map), START_CLEARANCE)?;
        Ok(Env::new(Arc::new(world), cfg)?)
    }
}

/// Anything a subcommand can fail with.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Map loading.
    #[error(transparent)]
    Map(#[from] MapError),
    /// Map unusable for the robot.
    #[error(transparent)]
    World(#[from] WorldError),
    /// Environment.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// Policy.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// Picture.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// World-model training or evaluation.
    #[error(transparent)]
    WorldModel(Box<world_model::WmCliError>),
    /// `vxs experiment`: a bad flag, a run or evaluation directory that does not match the
    /// request, a failed run.
    #[error("experiment: {0}")]
    Experiment(String),
    /// A benchmark failed.
    #[error("bench: {0}")]
    Bench(String),
    /// Output files.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// The text of the `--config` overlay file, if one was given.
pub fn read_overlay(config: Option<&std::path::Path>) -> Result<Option<String>, CliError> {
    config
        .map(|p| {
            std::fs::read_to_string(p).map_err(|source| CliError::Io {
                path: p.to_path_buf(),
                source,
            })
        })
        .transpose()
}

/// The preset `preset` with the TOML file `config` (if any) overlaid on it.
pub fn resolve_config(
    preset: &str,
    config: Option<&std::path::Path>,
) -> Result<crate::config::Config, CliError> {
    let text = read_overlay(config)?;
    let overlays: Vec<(&str, &str)> = text.iter().map(|t| ("--config", t.as_str())).collect();
    crate::config::Config::resolve(preset, &overlays)
        .map_err(|e| world_model::WmCliError::from(e).into())
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Eval(a) => eval::run(&a),
        Command::Render(a) => render::run(&a),
        Command::Train(a) => train::run(&a),
        Command::Compare(a) => compare::run(&a),
        Command::Experiment(a) => experiment::run(&a),
        Command::WorldModel(a) => world_model::run(&a),
        Command::Imagination(a) => imagination::run(&a),
        Command::Bench(a) => bench::run(&a),
        Command::MakeMaps { out } => make_maps(&out),
    }
}

fn make_maps(out: &std::path::Path) -> Result<(), CliError> {
    use crate::sim::map::{encode_pgm, encode_yaml};
    use crate::sim::mapgen;
    let io = |path: PathBuf| move |source| CliError::Io { path, source };
    std::fs::create_dir_all(out).map_err(io(out.to_path_buf()))?;
    for (name, map) in [
        ("simple", mapgen::simple()),
        ("complex", mapgen::complex()),
        ("maze", mapgen::maze()),
    ] {
        let pgm = out.join(format!("{name}.pgm"));
        std::fs::write(&pgm, encode_pgm(&map)).map_err(io(pgm.clone()))?;
        let yaml = out.join(format!("{name}.yaml"));
        let text = encode_yaml(&format!("{name}.pgm"), &map);
        std::fs::write(&yaml, &text).map_err(io(yaml.clone()))?;
        if name == "complex" {
            let dy = out.join("dynamic.yaml");
            std::fs::write(&dy, &text).map_err(io(dy.clone()))?;
        }
        println!(
            "{}: {}x{} cells, {:.1} m^2 free",
            pgm.display(),
            map.width(),
            map.height(),
            map.free_area()
        );
    }
    Ok(())
}
