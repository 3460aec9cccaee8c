//! The `vxs` command line (clap derive). The binary only parses and calls [`run`].

pub mod baseline;
pub mod bench;
pub mod compare;
pub mod eval;
pub mod experiment;
pub mod imagination;
pub mod render;
pub mod replay;
pub mod train;
pub mod world_model;

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::episode::{EnvSpec, EpisodeError};
use crate::policy::PolicyError;
use crate::render::RenderError;
use crate::sim::{BuiltinEnv, Env, EnvConfig, EnvError, MapError, WorldError};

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
    /// Run an exported model on a recorded ROS 2 bag (MCAP): DIR/actions.csv (time, v, w)
    /// and DIR/replay.png (the mapper's map, the recorded path, the commands).
    ///
    /// Example: vxs replay --mcap robot.mcap --policy runtime:models/complex-quick-int8.vxs --out runs/replay
    Replay(replay::ReplayArgs),
    /// Write N procedurally generated floor plans as map_server files (DIR/gen-0000.yaml +
    /// .pgm, ...), the same maps `vxs train --generated N --map-seed S` trains on. Without
    /// --generated: regenerate the built-in map files (developers only).
    ///
    /// Example: vxs make-maps --generated 16 --seed 0 --out maps/gen
    MakeMaps {
        /// Number of generated floor plans to write.
        #[arg(long, value_name = "N", requires = "out")]
        generated: Option<usize>,
        /// Seed of the generated family (as `vxs train --map-seed`).
        #[arg(long, default_value_t = 0, requires = "generated")]
        seed: u64,
        /// Output directory (required with --generated; else sim/maps).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
}

/// Which world and which perturbations (shared by `eval` and `render`); the flags of
/// [`EnvSpec`].
#[derive(Debug, Clone, Args)]
pub struct EnvArgs {
    /// Built-in environment: simple, complex, maze or dynamic.
    #[arg(long, conflicts_with = "map", default_value = "simple")]
    pub env: BuiltinEnv,
    /// A ROS map_server YAML file to use instead of a built-in map.
    #[arg(long, value_name = "FILE.yaml")]
    pub map: Option<PathBuf>,
    /// Episode length limit (steps of 0.1 s).
    #[arg(long, default_value_t = crate::sim::env::MAX_STEPS)]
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

/// Clean-up of a user's SLAM map (`--map`, `--suite real-maps`); the defaults change nothing.
/// See `docs/simulator.md`, "Maps from SLAM".
#[derive(Debug, Clone, Copy, Default, Args)]
pub struct HygieneArgs {
    /// Remove speckle: blobs of at most N occupied (or unknown) cells surrounded by free
    /// space become free (0 = off).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub despeckle: usize,
    /// What unknown (grey) cells are: obstacle (default, as map_server), free, or enclosed
    /// (free where the unknown region does not reach the image border).
    #[arg(long, value_enum, value_name = "AS", default_value_t = crate::sim::UnknownAs::Obstacle)]
    pub unknown: crate::sim::UnknownAs,
    /// Where episodes start: any cell with 0.5 m clearance (default), or largest (only in
    /// the largest region the robot disk can drive in).
    #[arg(long, value_enum, value_name = "REGION", default_value_t = crate::sim::StartRegion::Any)]
    pub start_region: crate::sim::StartRegion,
}

impl HygieneArgs {
    /// The map hygiene these flags ask for.
    pub fn hygiene(&self) -> crate::sim::MapHygiene {
        crate::sim::MapHygiene {
            despeckle: self.despeckle,
            unknown: self.unknown,
            start_region: self.start_region,
        }
    }
}

impl EnvArgs {
    /// A built-in env with no perturbation, as `vxs eval --env ENV --max-steps STEPS` with
    /// no other flags builds it.
    pub fn builtin(env: BuiltinEnv, max_steps: usize) -> Self {
        Self::from(EnvSpec::builtin(env, max_steps))
    }

    /// The library's description of the world these flags ask for.
    pub fn spec(&self) -> EnvSpec {
        EnvSpec::from(self)
    }

    /// Short label of the world (`complex` or the map file).
    pub fn label(&self) -> String {
        self.spec().label()
    }

    /// Loads the map and builds one environment.
    pub fn build(&self) -> Result<Env, CliError> {
        Ok(self.spec().build()?)
    }

    /// [`EnvArgs::build`] with map hygiene applied to a `--map` file (built-in maps are
    /// used as they are).
    pub fn build_with(&self, hygiene: &crate::sim::MapHygiene) -> Result<Env, CliError> {
        Ok(self.spec().build_with(hygiene)?)
    }

    /// The episode settings these flags give (obstacles: `--obstacles`, else the built-in
    /// env's, else none).
    pub fn env_config(&self) -> EnvConfig {
        self.spec().env_config()
    }
}

impl From<&EnvArgs> for EnvSpec {
    fn from(a: &EnvArgs) -> Self {
        Self {
            env: a.env,
            map: a.map.clone(),
            max_steps: a.max_steps,
            sensor_noise: a.sensor_noise,
            actuator_noise: a.actuator_noise,
            occlusion: a.occlusion,
            obstacles: a.obstacles,
            odom_drift: a.odom_drift,
        }
    }
}

impl From<EnvSpec> for EnvArgs {
    fn from(s: EnvSpec) -> Self {
        Self {
            env: s.env,
            map: s.map,
            max_steps: s.max_steps,
            sensor_noise: s.sensor_noise,
            actuator_noise: s.actuator_noise,
            occlusion: s.occlusion,
            obstacles: s.obstacles,
            odom_drift: s.odom_drift,
        }
    }
}

/// Training or evaluating on a pool of maps instead of one (`vxs train`, `vxs eval`).
/// `Default` is what the command line gives without these flags (no pool).
#[derive(Debug, Clone, Args)]
pub struct PoolArgs {
    /// Use a pool holding N procedurally generated floor plans (built in memory; `vxs
    /// make-maps --generated N --seed S` writes the same maps). Each episode draws its map
    /// from its seed. Replaces --env / --map.
    #[arg(long, value_name = "N", conflicts_with_all = ["env", "map"])]
    pub generated: Option<usize>,
    /// Seed of the generated floor plans.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub map_seed: u64,
    /// Add map_server maps to the pool: a directory (every *.yaml in it) or a YAML file;
    /// repeatable, mixes with --generated. Replaces --env / --map.
    #[arg(long, value_name = "DIR|FILE.yaml", conflicts_with_all = ["env", "map"])]
    pub maps: Vec<PathBuf>,
    /// Fraction of pool episodes (drawn from their seeds) with 6 moving obstacles, as on
    /// dynamic; the others have --obstacles (default 0).
    #[arg(long, value_name = "F", default_value_t = crate::sim::pool::DYNAMIC_FRACTION)]
    pub dynamic_fraction: f64,
    /// Keep maps with the same cells as a built-in map (simple, complex, maze, dynamic) in
    /// the pool; by default they are dropped with a warning so those maps stay unseen.
    #[arg(long)]
    pub include_builtin: bool,
}

impl Default for PoolArgs {
    fn default() -> Self {
        Self {
            generated: None,
            map_seed: 0,
            maps: vec![],
            dynamic_fraction: crate::sim::pool::DYNAMIC_FRACTION,
            include_builtin: false,
        }
    }
}

impl PoolArgs {
    /// The pool these flags ask for, or None when none was given (a single map). Map paths
    /// are made absolute so a resumed run finds them from anywhere.
    pub fn spec(&self) -> Option<crate::sim::PoolSpec> {
        if self.generated.unwrap_or(0) == 0 && self.maps.is_empty() {
            return None;
        }
        Some(crate::sim::PoolSpec {
            generated: self.generated.unwrap_or(0),
            map_seed: self.map_seed,
            maps: self
                .maps
                .iter()
                .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()))
                .collect(),
            dynamic_fraction: self.dynamic_fraction,
            dynamic_obstacles: crate::sim::builtin::DYNAMIC_OBSTACLES,
            hold_out_builtin: !self.include_builtin,
        })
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
    /// A map pool.
    #[error(transparent)]
    Pool(#[from] crate::sim::PoolError),
    /// Environment.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// Policy.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// Building an environment or running an episode.
    #[error(transparent)]
    Episode(#[from] EpisodeError),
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
    /// `vxs replay`: the bag, the policy or a flag.
    #[error(transparent)]
    Replay(#[from] replay::ReplayError),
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
        Command::Replay(a) => replay::run(&a),
        Command::MakeMaps {
            generated: Some(n),
            seed,
            out,
        } => {
            let out = out.ok_or_else(|| {
                CliError::Experiment("make-maps --generated needs --out DIR".into())
            })?;
            make_generated(n, seed, &out)
        }
        Command::MakeMaps {
            generated: None,
            out,
            ..
        } => make_maps(&out.unwrap_or_else(|| PathBuf::from("sim/maps"))),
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

/// `vxs make-maps --generated N --seed S --out DIR`: DIR/gen-IIII.yaml + .pgm, one line each.
fn make_generated(n: usize, seed: u64, out: &std::path::Path) -> Result<(), CliError> {
    use crate::sim::floorplan::FloorplanConfig;
    use crate::sim::map::{encode_pgm, encode_yaml};
    use rayon::prelude::*;
    let io = |path: PathBuf| move |source| CliError::Io { path, source };
    std::fs::create_dir_all(out).map_err(io(out.to_path_buf()))?;
    let t0 = std::time::Instant::now();
    let cfg = FloorplanConfig::default();
    let plans: Vec<_> = (0..n)
        .into_par_iter()
        .map(|i| cfg.generate(seed, i))
        .collect();
    let secs = t0.elapsed().as_secs_f64();
    for p in &plans {
        let m = &p.map;
        let name = m.name();
        let pgm = out.join(format!("{name}.pgm"));
        std::fs::write(&pgm, encode_pgm(m)).map_err(io(pgm.clone()))?;
        let yaml = out.join(format!("{name}.yaml"));
        std::fs::write(&yaml, encode_yaml(&format!("{name}.pgm"), m)).map_err(io(yaml.clone()))?;
        let res = m.resolution();
        println!(
            "{}: {:<8} {:.1} x {:.1} m ({}x{} cells), {:.1} m^2 free, {} rooms, {} doors, {} maze passages",
            yaml.display(),
            p.kind.name(),
            m.width() as f64 * res,
            m.height() as f64 * res,
            m.width(),
            m.height(),
            m.free_area(),
            p.rooms,
            p.doors.iter().filter(|d| !d.passage).count(),
            p.doors.iter().filter(|d| d.passage).count(),
        );
    }
    println!(
        "{n} maps (seed {seed}) generated in {secs:.2} s; train on them with --maps {} or --generated {n} --map-seed {seed}",
        out.display()
    );
    Ok(())
}
