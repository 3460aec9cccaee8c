//! One episode of uniformly random actions in a built-in environment, through the
//! Gymnasium-style API alone (no trainer, no neural networks).
//!
//! ```text
//! cargo run -p vxs-sim --release --example random_walk [-- ENV SEED]
//! ```
//!
//! ENV is simple, complex (default), maze or dynamic; SEED (default 0) seeds the start pose
//! and the actions.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vxs_sim::metrics::EpisodeRecorder;
use vxs_sim::{BuiltinEnv, Env, EnvConfig, ObstacleConfig, World, START_CLEARANCE};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let builtin: BuiltinEnv = args.next().as_deref().unwrap_or("complex").parse()?;
    let seed: u64 = args.next().map_or(Ok(0), |s| s.parse())?;

    // The map is shared by every robot on it (World); the Env is one robot.
    let map = Arc::new(builtin.load_map()?);
    let world = Arc::new(World::new(map, START_CLEARANCE)?);
    let cfg = EnvConfig {
        obstacles: ObstacleConfig {
            count: builtin.obstacles(),
            ..ObstacleConfig::default()
        },
        ..EnvConfig::default()
    };
    let mut env = Env::new(world, cfg)?;

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scan = env.reset(seed)?;
    println!("{}: {} beams, seed {seed}", builtin.name(), scan.len());
    let mut recorder = EpisodeRecorder::default();
    recorder.start(&env);
    let limits = cfg.robot;
    loop {
        // Action [v m/s, w rad/s]; the env clamps it to the robot's limits.
        let v = rng.random_range(0.0..=limits.v_max) as f32;
        let w = rng.random_range(-limits.w_max..=limits.w_max) as f32;
        let step = env.step([v, w])?;
        recorder.record(&step);
        if step.terminated || step.truncated {
            break;
        }
    }
    let m = recorder.metrics();
    println!(
        "{} steps, return {:.2}, coverage {:.1}% ({:.1} m^2), path {:.1} m, collision {}",
        m.steps,
        m.ret,
        100.0 * m.coverage,
        m.explored_m2,
        m.path_length_m,
        m.collision
    );
    Ok(())
}
