//! The policies shipped in `models/` load, validate and still explore: a format or kernel
//! change that broke a committed model file would fail here, not on a user's robot.

use std::path::Path;
use vxs_trainer::episode::{run_episode, EnvSpec};
use vxs_trainer::policy::{Policy, RuntimePolicy};
use vxs_trainer::sim::{BuiltinEnv, Env};
use vxs_trainer::trained::policy_from_spec;

/// A built-in env as `vxs eval --env ENV --max-steps STEPS` builds it.
fn env(which: BuiltinEnv, steps: usize) -> Env {
    EnvSpec::builtin(which, steps).build().unwrap()
}

/// Mean coverage over episodes from `seeds`, and whether any of them ended in a collision.
fn coverage(e: &mut Env, p: &mut dyn Policy, seeds: &[u64]) -> (f64, bool) {
    let runs: Vec<_> = seeds
        .iter()
        .map(|&s| run_episode(e, p, s).unwrap().0)
        .collect();
    let c = runs.iter().map(|m| m.coverage).sum::<f64>() / runs.len() as f64;
    (c, runs.iter().any(|m| m.collision))
}

#[test]
fn shipped_simple_policy_explores_more_than_random_walk() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/simple-quick-int8.vxs");
    let mut agent = RuntimePolicy::load(&path).expect("the shipped model file loads");
    let mut random = policy_from_spec("random").unwrap();
    let mut e = env(BuiltinEnv::Simple, 300);
    // The README's test seeds; 300 of the 1000 steps keep a debug build quick.
    let seeds = [100_000u64, 100_001];
    let (ca, crash) = coverage(&mut e, &mut agent, &seeds);
    let (cr, _) = coverage(&mut e, random.as_mut(), &seeds);
    assert!(!crash, "the shipped policy collided");
    assert!(
        ca > cr + 0.05,
        "shipped policy coverage {ca} vs random walk {cr}"
    );
}

/// The Complex agent is only level with random walk over 1000-step episodes
/// (models/README.md), so this checks that the file loads, does not collide and explores
/// a comparable share of the map, which a broken kernel or format would not.
#[test]
fn shipped_complex_policy_drives_without_collision() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/complex-quick-int8.vxs");
    let mut agent = RuntimePolicy::load(&path).expect("the shipped model file loads");
    let mut random = policy_from_spec("random").unwrap();
    let mut e = env(BuiltinEnv::Complex, 300);
    let seeds = [100_000u64, 100_001];
    let (ca, crash) = coverage(&mut e, &mut agent, &seeds);
    let (cr, _) = coverage(&mut e, random.as_mut(), &seeds);
    eprintln!("complex agent coverage {ca}, random walk {cr}");
    assert!(!crash, "the shipped policy collided");
    assert!(
        ca > 0.8 * cr,
        "shipped policy coverage {ca} vs random walk {cr}"
    );
}

/// The explorer (scan plus the robot's own map, trained on generated maps only) on a map
/// it never saw: over the first six test seeds of `models/README.md` it covers 0.232
/// against random walk's 0.173 with no collision, so a broken mapper, kernel or format
/// shows here.
#[test]
fn shipped_explorer_leaves_random_walk_behind_on_complex() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/explorer-int8.vxs");
    let mut agent = RuntimePolicy::load(&path).expect("the shipped model file loads");
    let mut random = policy_from_spec("random").unwrap();
    let mut e = env(BuiltinEnv::Complex, 1000);
    let seeds: Vec<u64> = (100_000..100_006).collect();
    let (ca, crash) = coverage(&mut e, &mut agent, &seeds);
    let (cr, _) = coverage(&mut e, random.as_mut(), &seeds);
    eprintln!("explorer coverage {ca}, random walk {cr}");
    assert!(!crash, "the shipped explorer collided");
    assert!(
        ca > cr + 0.03,
        "shipped explorer coverage {ca} vs random walk {cr}"
    );
}
