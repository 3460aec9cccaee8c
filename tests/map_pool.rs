//! Generated floor plans and training on a pool of maps: generation is reproducible and
//! varied, every map is connected at the robot radius with doors of 0.8-2.0 m and runs in the
//! simulator; `make-maps --generated` files reload with the same cells; a pool draws each
//! episode's map from its seed, a one-map pool is exactly the single-map environment, the
//! built-in maps are held out, and `vxs train` / `--resume` run on a pool.

use std::path::PathBuf;
use std::sync::Arc;

use clap::Parser;
use vxs_trainer::cli::{run, Cli};
use vxs_trainer::sim::floorplan::{self, measure_door, robot_regions, FloorplanConfig};
use vxs_trainer::sim::map::{encode_pgm, encode_yaml};
use vxs_trainer::sim::pool::{map_hash, same_as_builtin};
use vxs_trainer::sim::{
    episode_seed, BuiltinEnv, Env, EnvConfig, FloorplanKind, MapPool, OccupancyMap, PoolSpec,
    VecEnv, World, START_CLEARANCE,
};

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-pool-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn cli(argv: &[&str]) -> Result<(), String> {
    let argv = std::iter::once("vxs").chain(argv.iter().copied());
    run(Cli::try_parse_from(argv).map_err(|e| e.to_string())?).map_err(|e| e.to_string())
}

fn world(map: OccupancyMap) -> Arc<World> {
    Arc::new(World::new(Arc::new(map), START_CLEARANCE).unwrap())
}

#[test]
fn the_same_seed_and_index_give_the_same_cells_and_others_differ() {
    for i in 0..4 {
        let a = floorplan::generate(11, i);
        let b = floorplan::generate(11, i);
        assert_eq!((a.width(), a.height()), (b.width(), b.height()));
        assert_eq!(a.cells(), b.cells(), "map {i} is not reproducible");
        assert_eq!(a.name(), format!("gen-{i:04}"));
        let other = floorplan::generate(12, i);
        assert_ne!(map_hash(&a), map_hash(&other), "seeds 11 and 12, map {i}");
        let next = floorplan::generate(11, i + 4);
        assert_ne!(map_hash(&a), map_hash(&next), "maps {i} and {}", i + 4);
    }
}

#[test]
fn a_box_that_fills_its_room_to_rounding_is_skipped_not_a_panic() {
    // Map 112 of seed 0 draws a box whose size check passes in exact arithmetic while the
    // placement range left over is empty by one rounding step.
    let m = floorplan::generate(0, 112);
    assert_eq!(m.name(), "gen-0112");
    assert!(!robot_regions(&m, 0.2).is_empty());
}

#[test]
fn fifty_generated_maps_are_connected_have_doors_in_range_and_run() {
    let cfg = FloorplanConfig::default();
    let mut kinds = std::collections::HashSet::new();
    let mut free = vec![];
    for i in 0..50 {
        let p = cfg.generate(5, i);
        let m = &p.map;
        kinds.insert(p.kind);
        let (w, h) = (
            m.width() as f64 * m.resolution(),
            m.height() as f64 * m.resolution(),
        );
        assert!(
            (14.9..=40.1).contains(&w) && (14.9..=40.1).contains(&h),
            "map {i}: {w} x {h} m"
        );
        let regions = robot_regions(m, floorplan::ROBOT_RADIUS);
        assert_eq!(
            regions.len(),
            1,
            "map {i} ({:?}): the robot's free space is split: {regions:?}",
            p.kind
        );
        if p.kind != FloorplanKind::Maze {
            assert!(p.rooms >= 1, "map {i} has no rooms");
        }
        if p.kind != FloorplanKind::Hall || p.rooms > 1 {
            assert!(!p.doors.is_empty(), "map {i} ({:?}) has no doors", p.kind);
        }
        for d in &p.doors {
            let got = measure_door(m, d);
            assert!(
                (0.8 - 1e-6..=2.0 + 1e-6).contains(&got),
                "map {i} ({:?}): door {d:?} is {got} m wide",
                p.kind
            );
            assert!(
                (got - d.width).abs() < 1e-6,
                "map {i}: door {d:?} measures {got}"
            );
        }
        free.push(m.free_area());
        let world = world(m.clone());
        assert!(!world.start_cells().is_empty());
        let mut env = Env::new(
            world,
            EnvConfig {
                max_steps: 20,
                ..EnvConfig::default()
            },
        )
        .unwrap();
        let obs = env.reset(i as u64).unwrap();
        assert!(obs.iter().all(|r| r.is_finite() && *r >= 0.0));
        assert!(env.info().coverage > 0.0);
        for _ in 0..20 {
            let s = env.step([0.2, 0.3]).unwrap();
            if s.terminated || s.truncated {
                break;
            }
        }
    }
    assert_eq!(kinds.len(), 4, "all four kinds appear: {kinds:?}");
    let (lo, hi) = free
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), f| (a.min(*f), b.max(*f)));
    assert!(lo > 100.0 && hi < 1600.0, "free area {lo}..{hi} m^2");
}

/// The connectivity check can fail: two rooms behind a solid wall, or joined by a door the
/// robot does not fit through, are two regions; a 0.8 m door makes one.
#[test]
fn robot_regions_sees_sealed_rooms_and_doors_too_narrow() {
    let res = 0.05;
    let (w, h) = (200usize, 100usize);
    let room = |door: f64| {
        let mut cells = vec![true; w * h];
        for iy in 5..h - 5 {
            for ix in 5..w - 5 {
                cells[iy * w + ix] = false;
            }
        }
        // A wall 0.2 m thick at x = 5 m, with a door of `door` m centred at y = 2.5 m.
        let half = (door / res / 2.0).round() as usize;
        for iy in 0..h {
            for ix in 98..102 {
                let in_door = iy + half >= 50 && iy < 50 + half;
                cells[iy * w + ix] = !in_door || door == 0.0;
            }
        }
        OccupancyMap::from_cells("two", w, h, res, [0.0, 0.0], cells).unwrap()
    };
    assert_eq!(robot_regions(&room(0.0), 0.3).len(), 2);
    assert_eq!(robot_regions(&room(0.5), 0.3).len(), 2);
    assert_eq!(robot_regions(&room(0.8), 0.3).len(), 1);
}

#[test]
fn make_maps_generated_files_reload_with_the_same_cells() {
    let d = tmpdir("make");
    let out = d.display().to_string();
    cli(&[
        "make-maps",
        "--generated",
        "3",
        "--seed",
        "5",
        "--out",
        &out,
    ])
    .unwrap();
    for i in 0..3 {
        let yaml = d.join(format!("gen-{i:04}.yaml"));
        let loaded = OccupancyMap::load(&yaml).unwrap();
        let made = floorplan::generate(5, i);
        assert_eq!(
            (loaded.width(), loaded.height()),
            (made.width(), made.height())
        );
        assert_eq!(loaded.cells(), made.cells(), "{}", yaml.display());
        assert_eq!(loaded.resolution(), 0.05);
    }
    // `vxs eval --map` runs on them, and a pool of the directory holds the same maps.
    let map = d.join("gen-0001.yaml").display().to_string();
    cli(&[
        "eval",
        "--map",
        &map,
        "--policy",
        "frontier",
        "--episodes",
        "1",
        "--max-steps",
        "30",
    ])
    .unwrap();
    let spec = PoolSpec {
        maps: vec![d.clone()],
        ..PoolSpec::default()
    };
    let pool = spec.build().unwrap();
    let gen = PoolSpec {
        generated: 3,
        map_seed: 5,
        ..PoolSpec::default()
    }
    .build()
    .unwrap();
    let names = |p: &MapPool| -> Vec<(String, String)> {
        p.maps()
            .iter()
            .map(|m| (m.name.clone(), m.hash.clone()))
            .collect()
    };
    assert_eq!(names(&pool), names(&gen));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_same_episode_seed_gives_the_same_map_and_first_scan() {
    let pool = PoolSpec {
        generated: 6,
        map_seed: 2,
        dynamic_fraction: 0.0,
        ..PoolSpec::default()
    }
    .build()
    .unwrap();
    assert_eq!(pool.len(), 6);
    let cfg = EnvConfig::default();
    let mut a = Env::new(pool.world(0).clone(), cfg).unwrap();
    let mut b = Env::new(pool.world(3).clone(), cfg).unwrap();
    let mut seen = std::collections::HashSet::new();
    for s in 0..24u64 {
        pool.prepare(&mut a, &cfg, s);
        let oa = a.reset(s).unwrap();
        // b comes from elsewhere (another map, another episode) and still matches.
        pool.prepare(&mut b, &cfg, s + 1000);
        b.reset(s + 1000).unwrap();
        pool.prepare(&mut b, &cfg, s);
        let ob = b.reset(s).unwrap();
        assert_eq!(oa, ob, "seed {s}");
        assert!(Arc::ptr_eq(a.world(), b.world()));
        assert_eq!(a.pose(), b.pose());
        assert_eq!(a.explored().width(), a.world().new_explored().width());
        seen.insert(pool.pick(s));
    }
    assert!(seen.len() >= 4, "24 seeds used only maps {seen:?}");
    // Two vector envs with the same seed run the same maps and episodes.
    let run = || {
        let mut v = VecEnv::from_pool(
            pool.clone(),
            EnvConfig {
                max_steps: 25,
                ..cfg
            },
            3,
        )
        .unwrap();
        let mut obs = v.reset(7).unwrap().to_vec();
        for _ in 0..80 {
            obs.extend_from_slice(&v.step(&[[0.3, 0.4]; 3]).unwrap().obs);
        }
        obs
    };
    assert_eq!(run(), run());
}

/// The pre-pool behaviour, written out: env `i`'s `k`-th episode resets with
/// `episode_seed(seed, i, k)` on the one world.
#[test]
fn a_one_map_pool_reproduces_the_single_map_vec_env() {
    let map = BuiltinEnv::Complex.load_map().unwrap();
    let w = world(map);
    let cfg = EnvConfig {
        max_steps: 40,
        actuator_noise: 0.05,
        sensor_noise: 0.01,
        ..EnvConfig::default()
    };
    let n = 3;
    let mut plain: Vec<Env> = (0..n).map(|_| Env::new(w.clone(), cfg).unwrap()).collect();
    let mut episodes = vec![0u64; n];
    let seed = 21;
    let mut expect: Vec<[f32; 360]> = plain
        .iter_mut()
        .enumerate()
        .map(|(i, e)| e.reset(episode_seed(seed, i, 0)).unwrap())
        .collect();
    // A pool built from the map file (another World, same cells) and VecEnv::new.
    let dir = tmpdir("one");
    std::fs::create_dir_all(&dir).unwrap();
    let m = BuiltinEnv::Complex.load_map().unwrap();
    std::fs::write(dir.join("c.pgm"), encode_pgm(&m)).unwrap();
    std::fs::write(dir.join("c.yaml"), encode_yaml("c.pgm", &m)).unwrap();
    let file_pool = PoolSpec {
        maps: vec![dir.join("c.yaml")],
        dynamic_fraction: 0.0,
        hold_out_builtin: false,
        ..PoolSpec::default()
    }
    .build()
    .unwrap();
    let mut venvs = [
        VecEnv::new(w.clone(), cfg, n).unwrap(),
        VecEnv::from_pool(MapPool::single(w.clone()), cfg, n).unwrap(),
        VecEnv::from_pool(file_pool, cfg, n).unwrap(),
    ];
    for v in venvs.iter_mut() {
        assert_eq!(v.reset(seed).unwrap(), &expect[..]);
    }
    let mut ends = 0;
    for t in 0..300 {
        let acts: Vec<[f32; 2]> = (0..n)
            .map(|i| [0.5, ((t + i) as f32 * 0.37).sin()])
            .collect();
        let mut rewards = vec![];
        for (i, e) in plain.iter_mut().enumerate() {
            let s = e.step(acts[i]).unwrap();
            rewards.push(s.reward);
            expect[i] = s.obs;
            if s.terminated || s.truncated {
                ends += 1;
                episodes[i] += 1;
                expect[i] = e.reset(episode_seed(seed, i, episodes[i])).unwrap();
            }
        }
        for (k, v) in venvs.iter_mut().enumerate() {
            let s = v.step(&acts).unwrap();
            assert_eq!(s.obs, expect, "venv {k}, step {t}");
            assert_eq!(s.reward, rewards, "venv {k}, step {t}");
        }
    }
    assert!(ends >= n * 5, "auto-resets were exercised ({ends})");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_fraction_of_pool_episodes_get_moving_obstacles() {
    let pool = PoolSpec {
        generated: 2,
        map_seed: 1,
        dynamic_fraction: 0.25,
        ..PoolSpec::default()
    }
    .build()
    .unwrap();
    let cfg = EnvConfig::default();
    let mut env = Env::new(pool.world(0).clone(), cfg).unwrap();
    let mut dynamic = 0;
    for s in 0..200u64 {
        pool.prepare(&mut env, &cfg, s);
        env.reset(s).unwrap();
        let want = if pool.is_dynamic(s) { 6 } else { 0 };
        assert_eq!(env.obstacles().len(), want, "seed {s}");
        dynamic += (want > 0) as usize;
    }
    assert!((30..=70).contains(&dynamic), "{dynamic} of 200 dynamic");
    let none = MapPool::single(pool.world(0).clone());
    assert!((0..200).all(|s| !none.is_dynamic(s)));
}

#[test]
fn the_built_in_maps_are_held_out() {
    let d = tmpdir("holdout");
    std::fs::create_dir_all(&d).unwrap();
    let mut maps = vec![];
    for b in BuiltinEnv::ALL {
        maps.push((b.name().to_string(), b.load_map().unwrap()));
    }
    maps.push(("mine".into(), floorplan::generate(0, 1)));
    for (name, m) in &maps {
        std::fs::write(d.join(format!("{name}.pgm")), encode_pgm(m)).unwrap();
        std::fs::write(
            d.join(format!("{name}.yaml")),
            encode_yaml(&format!("{name}.pgm"), m),
        )
        .unwrap();
    }
    for (name, m) in &maps[..4] {
        assert!(same_as_builtin(m).is_some(), "{name}");
    }
    assert!(same_as_builtin(&maps[4].1).is_none());
    let spec = PoolSpec {
        maps: vec![d.clone()],
        ..PoolSpec::default()
    };
    let pool = spec.build().unwrap();
    assert_eq!(pool.len(), 1, "only the generated map stays");
    assert_eq!(pool.maps()[0].name, "mine");
    assert_eq!(pool.dropped().len(), 4, "{:?}", pool.dropped());
    let kept = PoolSpec {
        hold_out_builtin: false,
        ..spec.clone()
    }
    .build()
    .unwrap();
    assert_eq!(kept.len(), 5);
    let only = PoolSpec {
        maps: vec![d.join("complex.yaml"), d.join("maze.yaml")],
        ..spec
    };
    let err = only.build().unwrap_err().to_string();
    assert!(err.contains("held out"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn vxs_train_runs_on_a_generated_pool_and_resumes_on_it() {
    let d = tmpdir("train");
    let out = d.display().to_string();
    std::fs::create_dir_all(&d).unwrap();
    let overlay = d.join("eval.toml");
    std::fs::write(&overlay, "[agent]\neval_every = 64\neval_episodes = 2\n").unwrap();
    let overlay = overlay.display().to_string();
    let base = [
        "train",
        "--preset",
        "debug",
        "--seed",
        "2",
        "--max-steps",
        "50",
        "--config",
        &overlay,
        "--out",
        &out,
    ];
    let train = |extra: &[&str]| -> Result<(), String> {
        let mut argv = base.to_vec();
        argv.extend_from_slice(extra);
        cli(&argv)
    };
    train(&["--generated", "4", "--map-seed", "3", "--steps", "128"]).unwrap();
    let maps: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("train_maps.json")).unwrap()).unwrap();
    let list = maps["maps"].as_array().unwrap();
    assert_eq!(list.len(), 4, "{maps}");
    for (i, m) in list.iter().enumerate() {
        assert_eq!(m["name"], format!("gen-{i:04}"));
        let want = map_hash(&floorplan::generate(3, i));
        assert_eq!(m["hash"], want.as_str());
    }
    assert_eq!(maps["pool"]["generated"], 4);
    assert!(d.join("pool.json").exists());
    let log = std::fs::read_to_string(d.join("log.jsonl")).unwrap();
    assert!(
        log.contains("\"kind\":\"eval\""),
        "evaluations ran on the pool"
    );

    // Resume without the flags: the saved pool; with other flags: refused.
    let err = train(&["--resume", "--generated", "5", "--map-seed", "3"]).unwrap_err();
    assert!(err.contains("map pool"), "{err}");
    train(&["--resume", "--steps", "192"]).unwrap();
    let ck =
        vxs_trainer::agent::AgentTrainer::resume(&d.join("checkpoint"), &candle_core::Device::Cpu)
            .unwrap();
    assert!(ck.wm.counters.env_steps >= 192, "{:?}", ck.wm.counters);
    train(&[
        "--resume",
        "--generated",
        "4",
        "--map-seed",
        "3",
        "--steps",
        "224",
    ])
    .unwrap();
    let log = std::fs::read_to_string(d.join("log.jsonl")).unwrap();
    assert_eq!(log.matches("\"kind\":\"resume\"").count(), 2);
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("train_maps.json")).unwrap()).unwrap();
    assert_eq!(again["maps"], maps["maps"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn sac_trains_on_a_pool_and_eval_reports_per_map() {
    let d = tmpdir("sac");
    let out = d.join("run").display().to_string();
    cli(&[
        "train",
        "--agent",
        "sac",
        "--preset",
        "debug",
        "--generated",
        "2",
        "--max-steps",
        "40",
        "--steps",
        "140",
        "--out",
        &out,
    ])
    .unwrap();
    let maps = std::fs::read_to_string(d.join("run/train_maps.json")).unwrap();
    assert!(maps.contains("gen-0001"), "{maps}");
    let log = std::fs::read_to_string(d.join("run/log.jsonl")).unwrap();
    assert!(log.contains("\"kind\":\"eval\""), "{log}");
    let ev = d.join("eval").display().to_string();
    cli(&[
        "eval",
        "--generated",
        "3",
        "--map-seed",
        "1",
        "--policy",
        "random",
        "--episodes",
        "6",
        "--max-steps",
        "30",
        "--out",
        &ev,
    ])
    .unwrap();
    let per: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("eval/per_map.json")).unwrap())
            .unwrap();
    let total: usize = per
        .as_object()
        .unwrap()
        .values()
        .map(|s| s["episodes"].as_array().unwrap().len())
        .sum();
    assert_eq!(total, 6);
    let _ = std::fs::remove_dir_all(&d);
}
