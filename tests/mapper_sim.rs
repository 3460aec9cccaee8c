//! The robot's own map (the runtime's mapper) against the simulator: its seen cells agree
//! with the simulator's explored grid on recorded trajectories, it degrades gracefully under
//! odometry drift, and a scripted policy that steers by its frontier feature alone (no
//! privileged map) leaves rooms and beats random walk on Complex.

use std::sync::Arc;
use vxs_runtime::mapper::{self, CellState, Mapper, Pose2, MEM_BYTES};
use vxs_trainer::episode::run_episode;
use vxs_trainer::policy::{Policy, PolicyContext};
use vxs_trainer::sim::{BuiltinEnv, Env, EnvConfig, Pose, MAX_RANGE};
use vxs_trainer::trained::policy_from_spec;

fn env(b: BuiltinEnv, cfg: EnvConfig) -> Env {
    Env::from_map(Arc::new(b.load_map().unwrap()), cfg).unwrap()
}

/// Drives `policy` for `steps` steps from `seed`, feeding a mapper with each scan and the
/// pose `pose_of` picks (true map-frame pose or odometry); returns the IoU of the mapper's
/// seen cells with the simulator's explored cells (both 0.1 m, map frame).
fn iou_after(e: &mut Env, policy: &mut dyn Policy, seed: u64, steps: usize, use_odom: bool) -> f64 {
    let mut m = Mapper::new(vec![0u8; MEM_BYTES]).unwrap();
    let mut feat = vec![0.0f32; 720];
    e.reset(seed).unwrap();
    policy.reset(seed);
    // The odom frame starts at the start pose; to compare in the map frame, odometry poses
    // are moved back by the start pose.
    let start = e.pose();
    let to_map = |o: &Pose| -> Pose2 {
        let (c, s) = (start.theta.cos(), start.theta.sin());
        Pose2 {
            x: (start.x + c * o.x - s * o.y) as f32,
            y: (start.y + s * o.x + c * o.y) as f32,
            yaw: (start.theta + o.theta) as f32,
        }
    };
    let pose_now = |e: &Env| -> Pose2 {
        if use_odom {
            to_map(&e.info().odom)
        } else {
            let p = e.pose();
            Pose2 {
                x: p.x as f32,
                y: p.y as f32,
                yaw: p.theta as f32,
            }
        }
    };
    mapper::observe(&mut m, e.obs(), pose_now(e), MAX_RANGE, &mut feat);
    for _ in 0..steps {
        let a = policy.act(e.obs(), &PolicyContext::from_env(e)).unwrap();
        let s = e.step(a).unwrap();
        if s.terminated || s.truncated {
            break;
        }
        mapper::observe(&mut m, e.obs(), pose_now(e), MAX_RANGE, &mut feat);
    }
    let g = e.explored();
    assert_eq!(
        g.origin(),
        [0.0, 0.0],
        "the built-in maps start at the origin"
    );
    assert!((g.cell_size() - 0.1).abs() < 1e-9);
    let (mut both, mut either) = (0usize, 0usize);
    for iy in 0..g.height() {
        for ix in 0..g.width() {
            let sim = g.explored()[iy * g.width() + ix];
            let ours = matches!(
                m.cell(ix as i32, iy as i32),
                CellState::Free | CellState::Occupied
            );
            both += usize::from(sim && ours);
            either += usize::from(sim || ours);
        }
    }
    both as f64 / either.max(1) as f64
}

#[test]
fn mapper_agrees_with_the_simulators_explored_grid_with_exact_poses() {
    // Short enough that the robot stays inside the mapper's 25.6 m window.
    for (b, spec, seed) in [
        (BuiltinEnv::Complex, "wall", 3),
        (BuiltinEnv::Complex, "random", 4),
        (BuiltinEnv::Maze, "wall", 5),
        (BuiltinEnv::Simple, "random", 6),
    ] {
        let mut e = env(b, EnvConfig::default());
        let mut p = policy_from_spec(spec).unwrap();
        let iou = iou_after(&mut e, p.as_mut(), seed, 300, false);
        assert!(iou > 0.95, "{b:?} {spec}: IoU {iou:.3}");
    }
}

#[test]
fn odometry_without_drift_is_the_true_pose_and_drift_bends_the_map() {
    let mut e = env(BuiltinEnv::Complex, EnvConfig::default());
    let mut p = policy_from_spec("wall").unwrap();
    let exact_odom = iou_after(&mut e, p.as_mut(), 3, 300, true);
    assert!(
        exact_odom > 0.95,
        "odometry without drift: IoU {exact_odom:.3}"
    );
    let mut drifting = env(
        BuiltinEnv::Complex,
        EnvConfig {
            odom_drift: 0.05,
            ..EnvConfig::default()
        },
    );
    let with_drift = iou_after(&mut drifting, p.as_mut(), 3, 300, true);
    // Drift smears the map but does not destroy it (and nothing panics).
    assert!(with_drift < exact_odom, "{with_drift} vs {exact_odom}");
    assert!(with_drift > 0.4, "5 % drift: IoU {with_drift:.3}");
    // Drift changes no other draw: the true trajectory is the same episode.
    drifting.reset(9).unwrap();
    e.reset(9).unwrap();
    assert_eq!(drifting.pose(), e.pose());
    assert_eq!(drifting.obs(), e.obs());
}

#[test]
fn env_map_features_match_a_mapper_fed_by_hand() {
    let mut e = env(
        BuiltinEnv::Complex,
        EnvConfig {
            map_features: true,
            ..EnvConfig::default()
        },
    );
    let mut m = Mapper::new(vec![0u8; MEM_BYTES]).unwrap();
    let mut feat = vec![0.0f32; 720];
    let mut p = policy_from_spec("random").unwrap();
    e.reset(11).unwrap();
    p.reset(11);
    let pose = |e: &Env| {
        let o = e.info().odom;
        Pose2 {
            x: o.x as f32,
            y: o.y as f32,
            yaw: o.theta as f32,
        }
    };
    mapper::observe(&mut m, e.obs(), pose(&e), MAX_RANGE, &mut feat);
    assert_eq!(e.features(), &feat[..]);
    for _ in 0..50 {
        let a = p.act(e.obs(), &PolicyContext::from_env(&e)).unwrap();
        if e.step(a).unwrap().terminated {
            break;
        }
        mapper::observe(&mut m, e.obs(), pose(&e), MAX_RANGE, &mut feat);
        assert_eq!(e.features(), &feat[..]);
    }
    assert!(
        feat.iter().any(|&f| f > 0.0),
        "some beam sees unexplored space"
    );
    assert!(feat.iter().all(|f| (0.0..=1.0).contains(f)));
}

#[test]
fn map_follower_leaves_rooms_and_beats_random_walk_on_complex() {
    let mut e = env(BuiltinEnv::Complex, EnvConfig::default());
    let mut cov = |spec: &str| -> (f64, usize) {
        let mut p = policy_from_spec(spec).unwrap();
        let ms: Vec<_> = (0..3)
            .map(|s| run_episode(&mut e, p.as_mut(), 700 + s).unwrap().0)
            .collect();
        let c = ms.iter().map(|m| m.coverage).sum::<f64>() / 3.0;
        (c, ms.iter().filter(|m| m.collision).count())
    };
    let (follower, crashes) = cov("map-follower");
    let (random, _) = cov("random");
    assert!(
        follower > 1.5 * random,
        "map follower {follower:.3} vs random walk {random:.3}"
    );
    assert_eq!(crashes, 0, "the follower collided");
}
