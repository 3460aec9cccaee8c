//! Policies: spec parsing, a short run of each, and the coverage ordering that makes the
//! metrics meaningful (frontier > random).

use vxs_trainer::episode::run_episode;
use vxs_trainer::policy::PolicyError;
use vxs_trainer::render::render_png;
use vxs_trainer::sim::{BuiltinEnv, Env, EnvConfig};
use vxs_trainer::trained::policy_from_spec;

fn env(b: BuiltinEnv, steps: usize) -> Env {
    let map = std::sync::Arc::new(b.load_map().unwrap());
    Env::from_map(
        map,
        EnvConfig {
            max_steps: steps,
            ..EnvConfig::default()
        },
    )
    .unwrap()
}

#[test]
fn unknown_policy_is_a_clear_error() {
    let e = policy_from_spec("teleport").err().expect("unknown spec");
    assert!(matches!(e, PolicyError::Unknown(_)));
    assert!(e.to_string().contains("teleport") && e.to_string().contains("frontier"));
    for ok in ["random", "wall", "frontier"] {
        assert_eq!(policy_from_spec(ok).unwrap().name(), ok);
    }
}

#[test]
fn frontier_explores_more_than_random_walk_on_simple() {
    let mut e = env(BuiltinEnv::Simple, 300);
    let mut cov = |spec: &str| -> f64 {
        let mut p = policy_from_spec(spec).unwrap();
        (0..2)
            .map(|s| run_episode(&mut e, p.as_mut(), s).unwrap().0.coverage)
            .sum::<f64>()
            / 2.0
    };
    let (f, r) = (cov("frontier"), cov("random"));
    assert!(f > r + 0.05, "frontier {f} vs random {r}");
}

#[test]
fn episode_trace_renders_to_a_png() {
    let mut e = env(BuiltinEnv::Maze, 50);
    let mut p = policy_from_spec("wall").unwrap();
    let (m, t) = run_episode(&mut e, p.as_mut(), 1).unwrap();
    assert_eq!(t.path.len(), m.steps + 1);
    let counts: Vec<u32> = e.explored().explored().iter().map(|x| *x as u32).collect();
    let path = std::env::temp_dir().join(format!("vxs-render-{}.png", std::process::id()));
    render_png(&path, e.map(), e.explored(), &counts, 1, &[t]).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let bad = render_png(
        std::path::Path::new("/nonexistent-dir/x.png"),
        e.map(),
        e.explored(),
        &counts,
        1,
        &[],
    );
    assert!(bad
        .unwrap_err()
        .to_string()
        .contains("/nonexistent-dir/x.png"));
}
