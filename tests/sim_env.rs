//! Environment semantics: collision boundary, reward terms, determinism, errors, VecEnv.

use std::sync::Arc;

use vxs_sim::{
    episode_seed, BuiltinEnv, Env, EnvConfig, EnvError, ObstacleConfig, OccupancyMap, Pose,
    RewardTerms, RobotConfig, VecEnv, World,
};

/// 4 x 4 m room at 0.25 m cells (binary-exact edges); walls one cell thick.
fn coarse_room() -> OccupancyMap {
    let n = 16;
    let mut cells = vec![false; n * n];
    for iy in 0..n {
        for ix in 0..n {
            cells[iy * n + ix] = ix < 1 || iy < 1 || ix >= n - 1 || iy >= n - 1;
        }
    }
    OccupancyMap::from_cells("coarse", n, n, 0.25, [0.0, 0.0], cells).unwrap()
}

#[test]
fn collision_exactly_at_the_boundary() {
    let m = coarse_room();
    // The wall cell column ix = 0 ends at x = 0.25; a 0.25 m disk at x = 0.5 touches it.
    assert!(!m.disk_collides(0.5, 2.0, 0.25));
    assert!(m.disk_collides(0.5 - 1e-9, 2.0, 0.25));
    // Corner: a lone blocked cell [2.0, 2.25]^2; from (1.75, 1.75) its corner is
    // sqrt(0.125) = 0.353553 m away.
    let mut cells = m.cells().to_vec();
    cells[8 * 16 + 8] = true;
    let m = OccupancyMap::from_cells("pillar", 16, 16, 0.25, [0.0, 0.0], cells).unwrap();
    assert!(!m.disk_collides(1.75, 1.75, 0.353));
    assert!(m.disk_collides(1.75, 1.75, 0.354));
}

#[test]
fn driving_into_a_wall_terminates_with_the_collision_penalty() {
    let cfg = EnvConfig {
        robot: RobotConfig {
            radius: 0.25,
            ..RobotConfig::default()
        },
        ..EnvConfig::default()
    };
    let mut env = Env::from_map(Arc::new(coarse_room()), cfg).unwrap();
    env.reset(0).unwrap();
    // Facing the east wall (inner face x = 3.75), 0.25 + 0.04 m away: one step at 0.5 m/s
    // moves 0.05 m and overlaps.
    env.set_pose(Pose {
        x: 3.75 - 0.29,
        y: 2.0,
        theta: 0.0,
    });
    let s = env.step([0.5, 0.0]).unwrap();
    assert!(s.terminated && !s.truncated && s.info.collision);
    assert_eq!(s.info.terms.collision, -50.0);
    assert!((s.reward as f64 - s.info.terms.total()).abs() < 1e-4);
    assert_eq!(env.step([0.0, 0.0]), Err(EnvError::EpisodeOver));
}

#[test]
fn reward_terms_on_a_constructed_case() {
    let t = RewardTerms::new(0.5, false, 0.25);
    assert_eq!(t.explore, 5.0);
    assert_eq!(t.collision, 0.0);
    assert_eq!(t.proximity, -2.5);
    assert_eq!(t.time, -0.01);
    assert!((t.total() - 2.49).abs() < 1e-12);
    let t = RewardTerms::new(0.0, true, 0.5);
    assert_eq!(t.proximity, 0.0, "no proximity penalty at exactly 0.5 m");
    assert!((t.total() + 50.01).abs() < 1e-12);
}

#[test]
fn first_scan_earns_nothing_and_later_area_is_rewarded() {
    let map = BuiltinEnv::Complex.load_map().unwrap();
    let mut env = Env::from_map(Arc::new(map), EnvConfig::default()).unwrap();
    env.reset(7).unwrap();
    let first = env.info().explored_m2;
    assert!(first > 1.0, "the first scan sees something: {first}");
    assert_eq!(env.info().d_area, 0.0);
    // Standing still reveals nothing new: only the time penalty (start clearance >= 0.5 m).
    let s = env.step([0.0, 0.0]).unwrap();
    assert_eq!(s.info.d_area, 0.0);
    assert_eq!(s.reward, -0.01f32);
    // Driving reveals new area and is paid 10 per m^2.
    let mut total_new = 0.0;
    for _ in 0..20 {
        let s = env.step([0.5, 0.3]).unwrap();
        assert!((s.info.terms.explore - 10.0 * s.info.d_area).abs() < 1e-12);
        assert!((s.reward as f64 - s.info.terms.total()).abs() < 1e-4);
        total_new += s.info.d_area;
        if s.terminated {
            break;
        }
    }
    assert!(total_new > 0.0);
    assert!((env.info().explored_m2 - first - total_new).abs() < 1e-6);
}

fn rollout(seed: u64) -> Vec<(Vec<f32>, f32, [f64; 3])> {
    let map = BuiltinEnv::Dynamic.load_map().unwrap();
    let cfg = EnvConfig {
        sensor_noise: 0.05,
        actuator_noise: 0.05,
        occlusion: 0.1,
        obstacles: ObstacleConfig {
            count: 6,
            ..ObstacleConfig::default()
        },
        ..EnvConfig::default()
    };
    let mut env = Env::from_map(Arc::new(map), cfg).unwrap();
    let mut out = vec![];
    let obs = env.reset(seed).unwrap();
    out.push((obs.to_vec(), 0.0, [0.0; 3]));
    for k in 0..40 {
        let s = env.step([0.4, ((k % 7) as f32 - 3.0) / 3.0]).unwrap();
        out.push((
            s.obs.to_vec(),
            s.reward,
            [s.info.pose.x, s.info.pose.y, s.info.pose.theta],
        ));
        if s.terminated || s.truncated {
            break;
        }
    }
    out
}

#[test]
fn same_seed_same_episode_bit_for_bit() {
    let a = rollout(42);
    let b = rollout(42);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!(x
            .0
            .iter()
            .zip(&y.0)
            .all(|(p, q)| p.to_bits() == q.to_bits()));
        assert_eq!(x.1.to_bits(), y.1.to_bits());
        assert_eq!(x.2, y.2);
    }
    let c = rollout(43);
    assert_ne!(a[0].0, c[0].0, "another seed gives another episode");
}

#[test]
fn bad_actions_and_call_order_are_errors_not_panics() {
    let mut env = Env::from_map(
        Arc::new(coarse_room()),
        EnvConfig {
            robot: RobotConfig {
                radius: 0.25,
                ..RobotConfig::default()
            },
            ..EnvConfig::default()
        },
    )
    .unwrap();
    assert_eq!(env.step([0.1, 0.0]), Err(EnvError::NotReset));
    env.reset(3).unwrap();
    assert!(matches!(
        env.step([f32::NAN, 0.0]),
        Err(EnvError::NonFiniteAction(..))
    ));
    assert!(matches!(
        env.step([0.0, f32::INFINITY]),
        Err(EnvError::NonFiniteAction(..))
    ));
    // Out-of-range actions are clamped.
    let s = env.step([7.0, -9.0]).unwrap();
    assert_eq!(s.info.applied, [0.5, -1.0]);
}

#[test]
fn truncation_after_max_steps() {
    let map = BuiltinEnv::Simple.load_map().unwrap();
    let cfg = EnvConfig {
        max_steps: 5,
        ..EnvConfig::default()
    };
    let mut env = Env::from_map(Arc::new(map), cfg).unwrap();
    env.reset(0).unwrap();
    for k in 1..=5 {
        let s = env.step([0.0, 0.5]).unwrap();
        assert_eq!(s.truncated, k == 5);
        assert!(!s.terminated);
    }
}

#[test]
fn vec_env_auto_resets_with_the_documented_seeds() {
    let map = Arc::new(BuiltinEnv::Simple.load_map().unwrap());
    let world = Arc::new(World::new(map, 0.5).unwrap());
    let cfg = EnvConfig {
        max_steps: 3,
        ..EnvConfig::default()
    };
    let mut v = VecEnv::new(Arc::clone(&world), cfg, 4).unwrap();
    let first = v.reset(9).unwrap().to_vec();
    let mut single = Env::new(Arc::clone(&world), cfg).unwrap();
    for (i, o) in first.iter().enumerate() {
        assert_eq!(*o, single.reset(episode_seed(9, i, 0)).unwrap());
    }
    let acts = [[0.2f32, 0.1]; 4];
    v.step(&acts).unwrap();
    v.step(&acts).unwrap();
    let s = v.step(&acts).unwrap();
    for i in 0..4 {
        assert!(s.truncated[i]);
        let m = s.finished[i].expect("episode finished");
        assert_eq!(m.steps, 3);
        assert_eq!(s.obs[i], single.reset(episode_seed(9, i, 1)).unwrap());
    }
    let s = v.step(&acts).unwrap();
    assert!(s.finished.iter().all(|f| f.is_none()));
    assert_eq!(
        v.step(&acts[..3]).unwrap_err(),
        EnvError::BatchSize {
            expected: 4,
            got: 3
        }
    );
}
