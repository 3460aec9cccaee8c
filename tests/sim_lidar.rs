//! Ray casting against hand-computed distances.

use std::sync::Arc;

use vxs_sim::{Circle, Env, EnvConfig, OccupancyMap, Pose, World};

/// A `w x h` m map at `res` with everything blocked whose cell centre satisfies `blocked`.
fn map_from(w: f64, h: f64, res: f64, blocked: impl Fn(f64, f64) -> bool) -> OccupancyMap {
    let (nw, nh) = ((w / res).round() as usize, (h / res).round() as usize);
    let mut cells = vec![false; nw * nh];
    for iy in 0..nh {
        for ix in 0..nw {
            let (x, y) = ((ix as f64 + 0.5) * res, (iy as f64 + 0.5) * res);
            cells[iy * nw + ix] = blocked(x, y);
        }
    }
    OccupancyMap::from_cells("test", nw, nh, res, [0.0, 0.0], cells).unwrap()
}

/// 4 x 4 m with 0.5 m walls: free interior [0.5, 3.5]^2.
fn box_room() -> World {
    let m = map_from(4.0, 4.0, 0.05, |x, y| {
        !(0.5..3.5).contains(&x) || !(0.5..3.5).contains(&y)
    });
    World::new(Arc::new(m), 0.5).unwrap()
}

#[test]
fn box_room_ranges_match_hand_computed_distances() {
    let w = box_room();
    let l = w.lidar();
    let (x, y) = (1.5, 2.0);
    let deg = |d: f64| d.to_radians();
    // Walls at x = 3.5 (2.0 m ahead), x = 0.5 (1.0 m behind), y = 3.5 (1.5 m left).
    assert!((l.cast(x, y, 0.0, &[]) - 2.0).abs() < 1e-9);
    assert!((l.cast(x, y, deg(180.0), &[]) - 1.0).abs() < 1e-9);
    assert!((l.cast(x, y, deg(90.0), &[]) - 1.5).abs() < 1e-9);
    assert!((l.cast(x, y, deg(-90.0), &[]) - 1.5).abs() < 1e-9);
    // 45 deg: reaches y = 3.5 first at t = 1.5 / sin 45 = 2.12132.
    assert!((l.cast(x, y, deg(45.0), &[]) - 2.121_320_34).abs() < 1e-6);
    // Scan with heading 90 deg: beam 0 points at +y (1.5 m), beam 90 at -x (1.0 m).
    let mut out = [0.0; 360];
    l.scan(
        &Pose {
            x,
            y,
            theta: deg(90.0),
        },
        &[],
        &mut out,
    );
    assert!((out[0] - 1.5).abs() < 1e-9);
    assert!((out[90] - 1.0).abs() < 1e-9);
    assert!((out[270] - 2.0).abs() < 1e-9);
}

#[test]
fn no_return_reads_exactly_max_range() {
    let m = map_from(14.0, 14.0, 0.05, |x, y| {
        !(0.5..13.5).contains(&x) || !(0.5..13.5).contains(&y)
    });
    let w = World::new(Arc::new(m), 0.5).unwrap();
    let mut out = [0.0; 360];
    w.lidar().scan(
        &Pose {
            x: 7.0,
            y: 7.0,
            theta: 0.3,
        },
        &[],
        &mut out,
    );
    assert!(out.iter().all(|r| *r == 5.0), "{out:?}");
}

#[test]
fn slanted_wall_is_exact_to_one_cell() {
    // Staircase approximation of the line x + y = 6; the 45 deg beam from (2, 2) meets the
    // line at t = sqrt(2).
    let m = map_from(8.0, 8.0, 0.05, |x, y| x + y > 6.0 || x < 0.5 || y < 0.5);
    let w = World::new(Arc::new(m), 0.5).unwrap();
    let r = w.lidar().cast(2.0, 2.0, 45f64.to_radians(), &[]);
    assert!((r - 2f64.sqrt()).abs() <= 0.05 * 2f64.sqrt(), "{r}");
    // Beam at 20 deg meets x + y = 6 at t = 2 / (cos 20 + sin 20) = 1.55291.
    let r = w.lidar().cast(2.0, 2.0, 20f64.to_radians(), &[]);
    assert!((r - 1.552_914).abs() <= 0.05 * 2f64.sqrt(), "{r}");
}

#[test]
fn circle_obstacle_exact_intersection() {
    let m = map_from(14.0, 14.0, 0.05, |x, y| {
        !(0.5..13.5).contains(&x) || !(0.5..13.5).contains(&y)
    });
    let w = World::new(Arc::new(m), 0.5).unwrap();
    let c = [Circle {
        x: 5.0,
        y: 4.0,
        r: 0.5,
    }];
    // Head-on: 2.0 m to the centre minus the radius.
    assert!((w.lidar().cast(3.0, 4.0, 0.0, &c) - 1.5).abs() < 1e-12);
    // 10 deg: t = 2 cos10 - sqrt(4 cos^2 10 - 3.75) = 1.969616 - 0.359702 = 1.609914.
    assert!((w.lidar().cast(3.0, 4.0, 10f64.to_radians(), &c) - 1.609_914).abs() < 1e-5);
    // 20 deg misses (sin 20 * 2 = 0.684 > 0.5): the wall 5 m+ away reads no return.
    assert_eq!(w.lidar().cast(3.0, 4.0, 20f64.to_radians(), &c), 5.0);
}

#[test]
fn first_scan_of_a_convex_room_explores_all_of_it() {
    let w = Arc::new(box_room());
    let mut env = Env::new(w, EnvConfig::default()).unwrap();
    env.reset(1).unwrap();
    let c = env.explored().coverage();
    assert!(c > 0.999 && c <= 1.0 + 1e-9, "coverage {c}");
    assert_eq!(env.info().d_area, 0.0);
}

#[test]
fn fast_scan_agrees_with_the_cell_by_cell_traversal() {
    // `scan` jumps through open space; `scan_explore` walks every cell. Same ranges.
    for env in [vxs_sim::BuiltinEnv::Maze, vxs_sim::BuiltinEnv::Complex] {
        let world = Arc::new(World::new(Arc::new(env.load_map().unwrap()), 0.5).unwrap());
        let mut env = Env::new(Arc::clone(&world), EnvConfig::default()).unwrap();
        let mut ex = world.new_explored();
        let (mut a, mut b) = ([0.0; 360], [0.0; 360]);
        for seed in 0..30 {
            env.reset(seed).unwrap();
            let p = env.pose();
            world.lidar().scan(&p, &[], &mut a);
            world
                .lidar()
                .scan_explore(&p, &[], &[false; 360], &mut ex, &mut b);
            for i in 0..360 {
                assert!(
                    (a[i] - b[i]).abs() < 1e-9,
                    "seed {seed} beam {i}: {} vs {}",
                    a[i],
                    b[i]
                );
            }
        }
    }
}
