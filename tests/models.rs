//! The policies shipped in `models/` load, validate and still explore: a format or kernel
//! change that broke a committed model file would fail here, not on a user's robot.

use std::path::Path;
use vxs_trainer::cli::eval::run_episode;
use vxs_trainer::cli::EnvArgs;
use vxs_trainer::policy::{policy_from_spec, Policy, RuntimePolicy};
use vxs_trainer::sim::{BuiltinEnv, Env};

/// Simple as `vxs eval --env simple --max-steps STEPS` builds it.
fn simple(steps: usize) -> Env {
    EnvArgs {
        env: BuiltinEnv::Simple,
        map: None,
        max_steps: steps,
        sensor_noise: 0.0,
        actuator_noise: 0.0,
        occlusion: 0.0,
        obstacles: None,
    }
    .build()
    .unwrap()
}

#[test]
fn shipped_simple_policy_explores_more_than_random_walk() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/simple-quick-int8.vxs");
    let mut agent = RuntimePolicy::load(&path).expect("the shipped model file loads");
    let mut random = policy_from_spec("random").unwrap();
    let mut e = simple(300);
    // The README's test seeds; 300 of the 1000 steps keep a debug build quick.
    let seeds = [100_000u64, 100_001];
    let mut cov = |p: &mut dyn Policy| -> (f64, bool) {
        let runs: Vec<_> = seeds
            .iter()
            .map(|&s| run_episode(&mut e, p, s).unwrap().0)
            .collect();
        let c = runs.iter().map(|m| m.coverage).sum::<f64>() / runs.len() as f64;
        (c, runs.iter().any(|m| m.collision))
    };
    let (ca, crash) = cov(&mut agent);
    let (cr, _) = cov(random.as_mut());
    assert!(!crash, "the shipped policy collided");
    assert!(
        ca > cr + 0.05,
        "shipped policy coverage {ca} vs random walk {cr}"
    );
}
