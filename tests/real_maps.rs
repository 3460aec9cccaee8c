//! Maps made by SLAM (sim/maps/real/): every image format map_server reads, map
//! hygiene, and frontier exploration leaving its start room.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use vxs_trainer::policy::{free_ahead, too_close_ahead, FrontierExplorer, Policy, PolicyContext};
use vxs_trainer::sim::map_image::{decode, encode_png, encode_rgba_png};
use vxs_trainer::sim::{
    Env, EnvConfig, MapHygiene, OccupancyMap, StartRegion, UnknownAs, World, START_CLEARANCE,
};

fn real(name: &str) -> PathBuf {
    Path::new(vxs_trainer::sim::builtin::REAL_MAPS_DIR).join(name)
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-real-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The depot map's YAML with `image:` pointing at `image`.
fn depot_yaml(image: &str) -> String {
    std::fs::read_to_string(real("depot.yaml"))
        .unwrap()
        .replace("depot.ppm", image)
}

fn ascii(magic: &str, w: usize, h: usize, samples: impl Iterator<Item = u8>) -> Vec<u8> {
    let mut s = format!("{magic}\n# ascii\n{w} {h}\n255\n");
    for (i, v) in samples.enumerate() {
        s.push_str(&v.to_string());
        s.push(if i % 17 == 16 { '\n' } else { ' ' });
    }
    s.into_bytes()
}

#[test]
fn every_image_format_gives_the_same_cells() {
    let reference = OccupancyMap::load(&real("depot.yaml")).unwrap();
    let bytes = std::fs::read(real("depot.ppm")).unwrap();
    let img = decode(&bytes).unwrap();
    assert_eq!(img.format, "PPM P6");
    let (w, h) = (img.width, img.height);
    let grey: Vec<u8> = img.grey.iter().map(|g| *g as u8).collect();
    let free = reference.cells().iter().filter(|b| !**b).count();
    assert!(free > 10_000 && free < w * h, "{free} free cells");

    let d = tmpdir("formats");
    let mut p5 = format!("P5\n{w} {h}\n255\n").into_bytes();
    p5.extend(&grey);
    let files: Vec<(&str, Vec<u8>)> = vec![
        ("m.pgm", p5),
        ("m2.pgm", ascii("P2", w, h, grey.iter().copied())),
        (
            "m3.ppm",
            ascii("P3", w, h, grey.iter().flat_map(|g| [*g, *g, *g])),
        ),
        ("grey.png", encode_png(w, h, &grey, 1)),
        ("grey-alpha.png", encode_png(w, h, &grey, 2)),
        ("rgb.png", encode_png(w, h, &grey, 3)),
        ("rgba.png", encode_png(w, h, &grey, 4)),
    ];
    for (name, data) in &files {
        std::fs::write(d.join(name), data).unwrap();
        let y = d.join(format!("{name}.yaml"));
        std::fs::write(&y, depot_yaml(name)).unwrap();
        let m = OccupancyMap::load(&y).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((m.width(), m.height()), (w, h), "{name}");
        assert!(m.cells() == reference.cells(), "{name}: cells differ");
    }
}

#[test]
fn colour_channels_are_averaged_and_alpha_marks_unknown_in_scale_mode() {
    let d = tmpdir("channels");
    // Four pixels: white; black; (255, 255, 0) averages 170 (unknown, though red alone
    // would be free); (255, 255, 150) averages 220 (free, though blue alone is unknown).
    let mut p6 = b"P6\n4 1\n255\n".to_vec();
    p6.extend([255, 255, 255, 0, 0, 0, 255, 255, 0, 255, 255, 150]);
    std::fs::write(d.join("c.ppm"), &p6).unwrap();
    let yaml = "image: c.ppm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
    std::fs::write(d.join("c.yaml"), yaml).unwrap();
    let m = OccupancyMap::load(&d.join("c.yaml")).unwrap();
    assert_eq!(m.cells(), &[false, true, true, false]);

    // RGBA PNG: white opaque, white transparent. Trinary ignores alpha (as Nav2); scale
    // reads the transparent pixel as unknown.
    let png = encode_rgba_png(2, 1, &[255, 255, 255, 255, 255, 255, 255, 0]);
    std::fs::write(d.join("a.png"), &png).unwrap();
    let tri = yaml.replace("c.ppm", "a.png");
    std::fs::write(d.join("a.yaml"), &tri).unwrap();
    assert_eq!(
        OccupancyMap::load(&d.join("a.yaml")).unwrap().cells(),
        &[false, false]
    );
    std::fs::write(d.join("s.yaml"), format!("{tri}mode: scale\n")).unwrap();
    assert_eq!(
        OccupancyMap::load(&d.join("s.yaml")).unwrap().cells(),
        &[false, true]
    );
}

#[test]
fn absolute_and_relative_image_paths_and_errors_name_the_file() {
    let imgs = tmpdir("abs-img");
    let yamls = tmpdir("abs-yaml");
    std::fs::copy(real("depot.ppm"), imgs.join("depot.ppm")).unwrap();
    let abs = imgs.join("depot.ppm");
    std::fs::write(yamls.join("abs.yaml"), depot_yaml(abs.to_str().unwrap())).unwrap();
    let a = OccupancyMap::load(&yamls.join("abs.yaml")).unwrap();
    std::fs::write(yamls.join("rel.yaml"), depot_yaml("../vxs-rel-missing.ppm")).unwrap();
    let b = OccupancyMap::load(&real("depot.yaml")).unwrap();
    assert!(a.cells() == b.cells());
    // A relative path is resolved next to the YAML file, and a missing one is named.
    let e = OccupancyMap::load(&yamls.join("rel.yaml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("vxs-rel-missing.ppm") && e.contains("cannot read"),
        "{e}"
    );

    // A BMP (map_server's third format through SDL, not read here) is refused by name.
    std::fs::write(imgs.join("m.bmp"), b"BM\x00\x00\x00\x00").unwrap();
    std::fs::write(
        yamls.join("bmp.yaml"),
        depot_yaml(imgs.join("m.bmp").to_str().unwrap()),
    )
    .unwrap();
    let e = OccupancyMap::load(&yamls.join("bmp.yaml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("m.bmp") && e.contains("BMP") && e.contains("PGM P2/P5, PPM P3/P6 or PNG"),
        "{e}"
    );
    let e = decode(b"GIF89a").unwrap_err();
    assert!(e.contains("unknown format"), "{e}");
}

/// 8-connected components of blocked cells: a label per cell (u32::MAX = free) and sizes.
fn components(m: &OccupancyMap) -> (Vec<u32>, Vec<usize>) {
    let (w, h) = (m.width(), m.height());
    let mut label = vec![u32::MAX; w * h];
    let mut sizes = vec![];
    for s in 0..w * h {
        if !m.cells()[s] || label[s] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let mut stack = vec![s];
        label[s] = id;
        let mut n = 0;
        while let Some(i) = stack.pop() {
            n += 1;
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if m.cells()[j] && label[j] == u32::MAX {
                        label[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
        sizes.push(n);
    }
    (label, sizes)
}

#[test]
fn speckle_removal_clears_specks_and_leaves_walls_intact() {
    let raw = OccupancyMap::load(&real("willow-full.yaml")).unwrap();
    let max = 4;
    let clean = OccupancyMap::load_with(
        &real("willow-full.yaml"),
        &MapHygiene {
            despeckle: max,
            ..MapHygiene::default()
        },
    )
    .unwrap();
    let (label, sizes) = components(&raw);
    let mut removed = 0;
    for (i, (a, b)) in raw.cells().iter().zip(clean.cells()).enumerate() {
        // Nothing becomes blocked.
        assert!(*a || !*b, "cell {i} became blocked");
        if *a && !*b {
            removed += 1;
            // Only cells of small blobs are removed ...
            assert!(
                sizes[label[i] as usize] <= max,
                "cell {i} of a large blob removed"
            );
        }
        // ... and every cell of a larger blob (walls, furniture) stays.
        if *a && sizes[label[i] as usize] > max {
            assert!(*b, "wall cell {i} removed");
        }
    }
    // The PR2's map has thousands of isolated grey specks in open space.
    assert!(removed > 1000, "{removed} speck cells removed");
    // The walls: the largest blob (the building's outline with everything outside) is
    // intact, and no small blob with only free neighbours is left.
    let (_, clean_sizes) = components(&clean);
    let big = |s: &[usize]| s.iter().filter(|n| **n > max).count();
    assert_eq!(big(&sizes), big(&clean_sizes));
    assert_eq!(
        sizes.iter().max(),
        clean_sizes.iter().max(),
        "largest blob changed"
    );
}

#[test]
fn unknown_cells_and_start_region_options() {
    let load = |h: MapHygiene| OccupancyMap::load_with(&real("willow-2010.yaml"), &h).unwrap();
    let free = |m: &OccupancyMap| m.cells().iter().filter(|b| !**b).count();
    let obstacle = load(MapHygiene::default());
    let enclosed = load(MapHygiene {
        unknown: UnknownAs::Enclosed,
        ..MapHygiene::default()
    });
    let all = load(MapHygiene {
        unknown: UnknownAs::Free,
        ..MapHygiene::default()
    });
    assert!(free(&obstacle) < free(&enclosed) && free(&enclosed) < free(&all));
    // The unknown space round the building reaches the border: it stays blocked.
    assert!(obstacle.is_blocked(0, 0) && enclosed.is_blocked(0, 0) && !all.is_blocked(0, 0));
    for (a, b) in obstacle.cells().iter().zip(enclosed.cells()) {
        assert!(*a || !*b, "a free cell became blocked");
    }

    // Largest start region: a subset of the usual start cells, and all in one region.
    let any = World::new(Arc::new(obstacle.clone()), START_CLEARANCE).unwrap();
    let largest = World::new(
        Arc::new(load(MapHygiene {
            start_region: StartRegion::Largest,
            ..MapHygiene::default()
        })),
        START_CLEARANCE,
    )
    .unwrap();
    assert!(!largest.start_cells().is_empty());
    assert!(largest.start_cells().len() <= any.start_cells().len());
    assert!(largest
        .start_cells()
        .iter()
        .all(|c| any.start_cells().binary_search(c).is_ok()));
}

#[test]
fn proximity_rule_sees_the_swept_corridor_only() {
    let mut scan = [5.0f32; 360];
    assert!(free_ahead(&scan, 0.32).is_infinite() && !too_close_ahead(&scan));
    // 0.4 m away at 45 degrees: 0.28 m to the side, inside the 0.32 m corridor.
    scan[45] = 0.4;
    assert!(too_close_ahead(&scan));
    let gap = free_ahead(&scan, 0.32);
    let lat = 0.4 * 45f64.to_radians().sin();
    let expect = 0.4 * 45f64.to_radians().cos() - (0.32f64 * 0.32 - lat * lat).sqrt();
    assert!((gap - expect).abs() < 1e-6, "{gap} vs {expect}");
    // 0.4 m away at 60 degrees is beside the corridor; behind the robot never counts.
    scan[45] = 5.0;
    scan[60] = 0.4;
    scan[180] = 0.1;
    assert!(free_ahead(&scan, 0.32).is_infinite());
}

/// Is the straight line between two points free of blocked cells (sampled every 2 cm)?
fn line_of_sight(m: &OccupancyMap, a: [f64; 2], b: [f64; 2]) -> bool {
    let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.02).ceil() as usize + 1;
    (0..=n).all(|i| {
        let t = i as f64 / n as f64;
        let (cx, cy) = m.cell_of(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
        !m.is_blocked(cx, cy)
    })
}

#[test]
fn frontier_explores_past_its_start_room_on_a_real_map() {
    let map = Arc::new(OccupancyMap::load(&real("willow-full.yaml")).unwrap());
    let world = Arc::new(World::new(map.clone(), START_CLEARANCE).unwrap());
    let cfg = EnvConfig {
        max_steps: 600,
        ..EnvConfig::default()
    };
    let mut env = Env::new(world, cfg).unwrap();
    let mut policy = FrontierExplorer::default();
    let seed = 3;
    let mut obs = env.reset(seed).unwrap();
    policy.reset(seed);
    let start = [env.pose().x, env.pose().y];
    let first = env.explored().explored_m2();
    let (mut path, mut out_of_sight, mut last) = (0.0, 0usize, start);
    loop {
        let a = policy.act(&obs, &PolicyContext::from_env(&env)).unwrap();
        let s = env.step(a).unwrap();
        assert!(!s.info.collision, "collision at step {}", s.info.step);
        let p = [s.info.pose.x, s.info.pose.y];
        path += (p[0] - last[0]).hypot(p[1] - last[1]);
        last = p;
        if !line_of_sight(&map, start, p) {
            out_of_sight += 1;
        }
        obs = s.obs;
        if s.terminated || s.truncated {
            break;
        }
    }
    let seen = env.explored().explored_m2();
    // It drives (a stalled explorer made 0.9 m in 1000 steps), spends a good part of the
    // episode where the start cannot be seen from, and sees much more than at the start.
    assert!(path > 15.0, "path {path:.1} m");
    assert!(
        out_of_sight > 100,
        "{out_of_sight} steps out of sight of the start"
    );
    assert!(
        seen > 2.0 * first,
        "explored {seen:.0} m^2, {first:.0} m^2 at the start"
    );
}

/// Runs frontier exploration for `steps` steps; returns (path length, finished_at).
fn frontier_run(map: OccupancyMap, seed: u64, steps: usize) -> (f64, Option<usize>) {
    let world = Arc::new(World::new(Arc::new(map), START_CLEARANCE).unwrap());
    let cfg = EnvConfig {
        max_steps: steps,
        ..EnvConfig::default()
    };
    let mut env = Env::new(world, cfg).unwrap();
    let mut policy = FrontierExplorer::default();
    let mut obs = env.reset(seed).unwrap();
    policy.reset(seed);
    let (mut path, mut last) = (0.0, [env.pose().x, env.pose().y]);
    loop {
        let a = policy.act(&obs, &PolicyContext::from_env(&env)).unwrap();
        let s = env.step(a).unwrap();
        assert!(!s.info.collision);
        let p = [s.info.pose.x, s.info.pose.y];
        path += (p[0] - last[0]).hypot(p[1] - last[1]);
        last = p;
        obs = s.obs;
        if s.terminated || s.truncated {
            return (path, policy.finished_at());
        }
    }
}

#[test]
fn frontier_says_when_speckle_boxes_it_in_and_largest_start_region_avoids_that() {
    // Seed 12 starts willow-full's robot on open floor ringed by single-cell grey specks
    // closer than the robot radius: no way out without a collision.
    let y = real("willow-full.yaml");
    let (path, done) = frontier_run(OccupancyMap::load(&y).unwrap(), 12, 200);
    assert!(done.is_some_and(|s| s < 50), "finished_at {done:?}");
    assert!(path < 1.0, "path {path:.2} m");
    // Starting only where the robot can drive, the same seed explores.
    let largest = MapHygiene {
        start_region: StartRegion::Largest,
        ..MapHygiene::default()
    };
    let (path, done) = frontier_run(OccupancyMap::load_with(&y, &largest).unwrap(), 12, 200);
    assert!(
        done.is_none() && path > 5.0,
        "path {path:.2} m, finished_at {done:?}"
    );
}
