//! The robot's mapper: a synthetic room with a door, scrolling, robustness, work bounds,
//! and a slow reference ray marcher compared cell for cell.

use core::f64::consts::TAU;
use vxs_runtime::mapper::{
    CellState, Frontier, Mapper, Pose2, BLOCKS, CELL, CELLS, HIT_EPS, HOLD_STEPS, LOOKAHEAD,
    MEM_BYTES, RAY_LIMIT, SIDE,
};
use vxs_runtime::Error;

const N: usize = 360;
const MAX_RANGE: f32 = 5.0;

/// Small deterministic generator (xorshift64*), so the tests need no dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

fn new_mapper() -> Mapper<Vec<u8>> {
    Mapper::new(vec![0u8; MEM_BYTES]).expect("memory is large enough")
}

/// World cell index of a coordinate, as the mapper defines it.
fn cell_of(v: f64) -> i32 {
    (v / 0.1).floor() as i32
}

/// An axis-aligned wall segment: `x = c` for `y in [lo, hi]` (vertical) or `y = c` for
/// `x in [lo, hi]`.
#[derive(Clone, Copy)]
struct Wall {
    vertical: bool,
    c: f64,
    lo: f64,
    hi: f64,
}

/// The room: interior `[-2.05, 2.05]^2` (walls in the middle of cells), a door in the
/// `x = 2.05` wall for `|y| < 0.45`. Nothing outside.
const HALF: f64 = 2.05;
const DOOR: f64 = 0.45;

fn room() -> Vec<Wall> {
    vec![
        Wall {
            vertical: true,
            c: -HALF,
            lo: -HALF,
            hi: HALF,
        },
        Wall {
            vertical: false,
            c: -HALF,
            lo: -HALF,
            hi: HALF,
        },
        Wall {
            vertical: false,
            c: HALF,
            lo: -HALF,
            hi: HALF,
        },
        Wall {
            vertical: true,
            c: HALF,
            lo: -HALF,
            hi: -DOOR,
        },
        Wall {
            vertical: true,
            c: HALF,
            lo: DOOR,
            hi: HALF,
        },
    ]
}

/// Exact distance from `(x, y)` along `(dx, dy)` to the first wall, if any.
fn ray_walls(walls: &[Wall], x: f64, y: f64, dx: f64, dy: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    for w in walls {
        let (p, d, q, e) = if w.vertical {
            (x, dx, y, dy)
        } else {
            (y, dy, x, dx)
        };
        if d.abs() < 1e-12 {
            continue;
        }
        let t = (w.c - p) / d;
        let s = q + t * e;
        if t > 0.0 && s >= w.lo && s <= w.hi && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    }
    best
}

/// A 360-beam scan (max range 5 m, `+inf` for no return) from `pose` in the room.
fn room_scan(pose: Pose2) -> Vec<f32> {
    let walls = room();
    (0..N)
        .map(|i| {
            let a = pose.yaw as f64 + i as f64 * TAU / N as f64;
            match ray_walls(&walls, pose.x as f64, pose.y as f64, a.cos(), a.sin()) {
                Some(t) if t < MAX_RANGE as f64 => t as f32,
                _ => f32::INFINITY,
            }
        })
        .collect()
}

const ROBOT: Pose2 = Pose2 {
    x: 0.03,
    y: 0.07,
    yaw: 0.3,
};

#[test]
fn room_interior_free_walls_occupied_outside_unknown() {
    let mut m = new_mapper();
    m.update(&room_scan(ROBOT), ROBOT, MAX_RANGE);
    // Interior cells [-2.0, 2.0) are entirely inside the walls.
    for wx in -20..20 {
        for wy in -20..20 {
            assert_eq!(
                m.cell(wx, wy),
                CellState::Free,
                "interior cell ({wx}, {wy})"
            );
        }
    }
    // Wall cells (the cells containing the wall lines), away from the corners and door.
    let (lo, hi) = (cell_of(-HALF), cell_of(HALF));
    for k in (lo + 2)..=(hi - 2) {
        assert_eq!(m.cell(lo, k), CellState::Occupied, "left wall {k}");
        assert_eq!(m.cell(k, lo), CellState::Occupied, "bottom wall {k}");
        assert_eq!(m.cell(k, hi), CellState::Occupied, "top wall {k}");
        let y = (k as f64 + 0.5) * 0.1;
        if y.abs() > DOOR + 0.1 {
            assert_eq!(m.cell(hi, k), CellState::Occupied, "right wall {k}");
        }
    }
    // The door cells are free, not walls.
    for k in -4..4 {
        assert_eq!(m.cell(hi, k), CellState::Free, "door cell {k}");
    }
    // Behind the walls is unknown; through the door is seen up to 5 m.
    for wx in (hi + 1)..(hi + 60) {
        for wy in [-30, -15, 15, 30] {
            assert_eq!(
                m.cell(wx, wy),
                CellState::Unknown,
                "behind right wall ({wx}, {wy})"
            );
            // The left and bottom walls are in cell lo = -21, so behind is -22 and lower.
            assert_eq!(m.cell(-wx - 1, wy), CellState::Unknown, "behind left wall");
            assert_eq!(m.cell(wy, wx), CellState::Unknown, "behind top wall");
            assert_eq!(
                m.cell(wy, -wx - 1),
                CellState::Unknown,
                "behind bottom wall"
            );
        }
    }
    assert_eq!(m.cell(40, 0), CellState::Free, "outside through the door");
    assert_eq!(m.cell(60, 0), CellState::Unknown, "beyond max range");
    assert_eq!(m.cell(200, 0), CellState::Outside);
}

/// Where beam `i`'s ray crosses the door wall's line (`None` if it does not go that way).
fn door_line_y(pose: Pose2, i: usize) -> Option<f64> {
    let a = pose.yaw as f64 + i as f64 * TAU / N as f64;
    let (dx, dy) = (a.cos(), a.sin());
    if dx <= 1e-9 {
        return None;
    }
    let t = (HALF - pose.x as f64) / dx;
    let y = pose.y as f64 + t * dy;
    // Only if it gets there before another wall.
    let first = ray_walls(&room(), pose.x as f64, pose.y as f64, dx, dy);
    (first.is_none_or(|f| f >= t - 1e-9)).then_some(y)
}

#[test]
fn unknown_channel_lights_up_through_the_door_only() {
    let mut m = new_mapper();
    m.update(&room_scan(ROBOT), ROBOT, MAX_RANGE);
    let (mut unknown, mut frontier) = ([0f32; N], [0f32; N]);
    m.features(ROBOT, &mut unknown, &mut frontier);
    let mut through = 0;
    for (i, &u) in unknown.iter().enumerate() {
        assert!((0.0..=1.0).contains(&u));
        match door_line_y(ROBOT, i) {
            Some(y) if y.abs() < DOOR - 0.1 => {
                // Free to 5 m, then unknown: 1 - ~5/12.
                assert!(u > 0.5 && u < 0.65, "beam {i} through the door: {u}");
                through += 1;
            }
            Some(y) if y.abs() < DOOR + 0.1 => {}
            _ => assert_eq!(u, 0.0, "beam {i} towards a wall"),
        }
    }
    assert!(through >= 15, "{through} beams through the door");
}

fn wrap(a: f64) -> f64 {
    (a + core::f64::consts::PI).rem_euclid(TAU) - core::f64::consts::PI
}

#[test]
fn frontier_points_at_the_door() {
    let mut m = new_mapper();
    m.update(&room_scan(ROBOT), ROBOT, MAX_RANGE);
    let (mut unknown, mut frontier) = ([0f32; N], [0f32; N]);
    let f: Frontier = m
        .features(ROBOT, &mut unknown, &mut frontier)
        .expect("the door leads to a frontier");
    let door = (0.0 - ROBOT.y as f64).atan2(HALF - ROBOT.x as f64);
    let world = f.bearing as f64 + ROBOT.yaw as f64;
    assert!(
        wrap(world - door).abs() < 20f64.to_radians(),
        "bearing {f:?}"
    );
    // The frontier is outside the room, reached through the door.
    assert!(f.target[0] > HALF as f32, "{f:?}");
    assert!(f.path_length > 2.0 && f.path_length < 6.0, "{f:?}");
    // The bump peaks at the bearing and has the documented height.
    let peak = frontier
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
        .unwrap_or(0);
    let peak_angle = peak as f64 * TAU / N as f64;
    assert!(wrap(peak_angle - f.bearing as f64).abs() < 1f64.to_radians());
    let height = 1.0 / (1.0 + f.path_length / 5.0);
    assert!(
        (frontier[peak] - height).abs() < 1e-3,
        "{} vs {height}",
        frontier[peak]
    );
    // Behind the robot (relative to the bearing) the bump is ~0.
    let back = (peak + N / 2) % N;
    assert!(frontier[back] < 1e-6);
}

#[test]
fn closed_room_has_no_frontier() {
    let mut m = new_mapper();
    let walls = [
        Wall {
            vertical: true,
            c: -HALF,
            lo: -HALF,
            hi: HALF,
        },
        Wall {
            vertical: true,
            c: HALF,
            lo: -HALF,
            hi: HALF,
        },
        Wall {
            vertical: false,
            c: -HALF,
            lo: -HALF,
            hi: HALF,
        },
        Wall {
            vertical: false,
            c: HALF,
            lo: -HALF,
            hi: HALF,
        },
    ];
    let scan: Vec<f32> = (0..N)
        .map(|i| {
            let a = ROBOT.yaw as f64 + i as f64 * TAU / N as f64;
            ray_walls(&walls, ROBOT.x as f64, ROBOT.y as f64, a.cos(), a.sin())
                .map_or(f32::INFINITY, |t| t as f32)
        })
        .collect();
    m.update(&scan, ROBOT, MAX_RANGE);
    let (mut unknown, mut frontier) = ([1f32; N], [1f32; N]);
    assert_eq!(m.features(ROBOT, &mut unknown, &mut frontier), None);
    assert!(unknown.iter().all(|&u| u == 0.0));
    assert!(frontier.iter().all(|&u| u == 0.0));
    assert!(m.work().search_blocks > 100, "{:?}", m.work());
}

fn grid_snapshot(m: &Mapper<Vec<u8>>) -> Vec<CellState> {
    let (lx, ly) = m.window_origin().expect("placed");
    let mut v = Vec::with_capacity(CELLS);
    for wy in ly..ly + SIDE as i32 {
        for wx in lx..lx + SIDE as i32 {
            v.push(m.cell(wx, wy));
        }
    }
    v
}

#[test]
fn scrolling_keeps_what_stays_and_forgets_what_leaves() {
    let mut m = new_mapper();
    m.update(&room_scan(ROBOT), ROBOT, MAX_RANGE);
    let before: Vec<(i32, i32, CellState)> = (-25..25)
        .flat_map(|x| (-25..25).map(move |y| (x, y)))
        .map(|(x, y)| (x, y, m.cell(x, y)))
        .collect();
    let nan = [f32::NAN; N];
    // 3 m away in small steps: the room is still inside the window and unchanged.
    let mut pose = ROBOT;
    for _ in 0..60 {
        pose.x += 0.05;
        pose.y -= 0.02;
        m.update(&nan, pose, MAX_RANGE);
        let w = m.work();
        // One block step per axis at most: two columns and two rows of cells.
        assert!(w.cleared_cells <= 4 * SIDE as u32, "{w:?}");
        assert_eq!(w.update_cells, 0);
    }
    for &(x, y, s) in &before {
        assert_eq!(m.cell(x, y), s, "cell ({x}, {y}) after a short move");
    }
    // On to 20 m away, then back: the room has left the window and is forgotten.
    for _ in 0..400 {
        pose.x += 0.05;
        m.update(&nan, pose, MAX_RANGE);
    }
    assert_eq!(m.cell(0, 0), CellState::Outside);
    for _ in 0..460 {
        pose.x -= 0.05;
        m.update(&nan, pose, MAX_RANGE);
    }
    for &(x, y, _) in &before {
        assert_eq!(
            m.cell(x, y),
            CellState::Unknown,
            "cell ({x}, {y}) after 20 m"
        );
    }
    // A jump (pose reset) clears everything at once.
    m.update(&room_scan(ROBOT), ROBOT, MAX_RANGE);
    let far = Pose2 {
        x: 5000.0,
        y: -3000.0,
        yaw: 1.0,
    };
    m.update(&nan, far, MAX_RANGE);
    assert_eq!(m.work().cleared_cells, CELLS as u32);
    assert!(grid_snapshot(&m).iter().all(|&s| s == CellState::Unknown));
    // And the map works there.
    m.update(&[1.0; N], far, MAX_RANGE);
    assert_eq!(m.cell(cell_of(5000.0), cell_of(-3000.0)), CellState::Free);
}

#[test]
fn window_stays_centred_on_the_robot() {
    let mut m = new_mapper();
    let mut rng = Rng(7);
    for _ in 0..200 {
        let pose = Pose2 {
            x: rng.range(-300.0, 300.0) as f32,
            y: rng.range(-300.0, 300.0) as f32,
            yaw: 0.0,
        };
        m.update(&[], pose, MAX_RANGE);
        let (lx, ly) = m.window_origin().expect("placed");
        let (cx, cy) = (cell_of(pose.x as f64), cell_of(pose.y as f64));
        assert_eq!(lx % 2, 0);
        // At least 126 cells (12.6 m > RAY_LIMIT) to every edge.
        for (c, l) in [(cx, lx), (cy, ly)] {
            assert!(c - l >= 128 && c - l <= 129, "{c} {l}");
            assert!(((l + SIDE as i32 - c) as f32 - 1.0) * CELL >= RAY_LIMIT);
        }
    }
}

#[test]
fn bad_scans_and_poses_do_not_panic_and_bad_beams_change_nothing() {
    let mut m = new_mapper();
    m.update(&room_scan(ROBOT), ROBOT, MAX_RANGE);
    let snap = grid_snapshot(&m);
    let bad: Vec<f32> = (0..N)
        .map(|i| match i % 4 {
            0 => f32::NAN,
            1 => f32::NEG_INFINITY,
            2 => -1.0,
            _ => -f32::MIN_POSITIVE,
        })
        .collect();
    m.update(&bad, ROBOT, MAX_RANGE);
    assert_eq!(grid_snapshot(&m), snap, "skipped beams changed the map");
    let scan = room_scan(ROBOT);
    for pose in [
        Pose2 {
            x: f32::NAN,
            ..ROBOT
        },
        Pose2 {
            y: f32::INFINITY,
            ..ROBOT
        },
        Pose2 {
            yaw: f32::NAN,
            ..ROBOT
        },
        Pose2 {
            yaw: f32::NEG_INFINITY,
            ..ROBOT
        },
        Pose2 { x: 1e30, ..ROBOT },
        Pose2 { y: -2e5, ..ROBOT },
    ] {
        m.update(&scan, pose, MAX_RANGE);
        assert_eq!(grid_snapshot(&m), snap, "pose {pose:?} changed the map");
        let (mut u, mut f) = ([1f32; N], [1f32; N]);
        assert_eq!(m.features(pose, &mut u, &mut f), None);
        assert!(u.iter().chain(f.iter()).all(|&v| v == 0.0));
    }
    m.update(&scan, ROBOT, f32::NAN);
    assert_eq!(grid_snapshot(&m), snap, "NaN max_range changed the map");
    // Odd inputs that must merely not panic.
    let mut rng = Rng(3);
    let specials = [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        0.0,
        -0.0,
        1e-30,
        1e30,
        f32::MAX,
        4.999_999,
        5.0,
    ];
    for k in 0..200 {
        let n = [0, 1, 2, 3, 360, 1000][k % 6];
        let scan: Vec<f32> = (0..n)
            .map(|_| {
                if rng.unit() < 0.5 {
                    specials[(rng.next() % specials.len() as u64) as usize]
                } else {
                    rng.range(-1.0, 20.0) as f32
                }
            })
            .collect();
        let pose = Pose2 {
            x: rng.range(-1e5, 1e5) as f32,
            y: rng.range(-30.0, 30.0) as f32,
            yaw: rng.range(-1e9, 1e9) as f32,
        };
        let max = [5.0, 0.0, -1.0, f32::INFINITY, 100.0, 1e-6][k % 6];
        m.update(&scan, pose, max);
        let (mut u, mut f) = (vec![0f32; (k * 7) % 400], vec![0f32; (k * 13) % 400]);
        m.features(pose, &mut u, &mut f);
        assert!(u
            .iter()
            .chain(f.iter())
            .all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
    }
}

#[test]
fn memory_checks_and_storage_kinds() {
    assert_eq!(MEM_BYTES, 114_688);
    assert_eq!(
        Mapper::new(vec![0u8; MEM_BYTES - 1]).err(),
        Some(Error::WorkspaceTooSmall)
    );
    assert!(Mapper::new(&mut [][..]).is_err());
    // A borrowed slice (the policy's workspace), dirty: new() clears it.
    let mut ws = vec![0xa5u8; MEM_BYTES + 16];
    {
        let mut m = Mapper::new(&mut ws[..]).expect("large enough");
        assert_eq!(m.cell(0, 0), CellState::Outside);
        m.update(&room_scan(ROBOT), ROBOT, MAX_RANGE);
        assert_eq!(m.cell(0, 0), CellState::Free);
    }
    // The bytes past MEM_BYTES are not touched.
    assert!(ws[MEM_BYTES..].iter().all(|&b| b == 0xa5));
    let mut boxed = Mapper::new(vec![0u8; MEM_BYTES].into_boxed_slice()).expect("large enough");
    boxed.update(&room_scan(ROBOT), ROBOT, MAX_RANGE);
    assert_eq!(boxed.cell(0, 0), CellState::Free);
    boxed.reset();
    assert_eq!(boxed.cell(0, 0), CellState::Outside);
}

#[test]
fn evidence_fades_when_an_obstacle_moves_away() {
    let mut m = new_mapper();
    let pose = Pose2 {
        x: 0.05,
        y: 0.05,
        yaw: 0.0,
    };
    // An obstacle 1 m ahead in beam 0, then gone: the first miss-scan clears it.
    let mut scan = [f32::INFINITY; N];
    scan[0] = 1.0;
    m.update(&scan, pose, MAX_RANGE);
    assert_eq!(m.cell(10, 0), CellState::Occupied);
    scan[0] = f32::INFINITY;
    m.update(&scan, pose, MAX_RANGE);
    m.update(&scan, pose, MAX_RANGE);
    assert_eq!(m.cell(10, 0), CellState::Free);
}

#[test]
fn work_is_bounded_by_the_documented_limits() {
    let mut m = new_mapper();
    let mut rng = Rng(11);
    let per_ray = |r: f32| ((r / CELL) * core::f32::consts::SQRT_2).ceil() as u32 + 2;
    for k in 0..40 {
        let pose = Pose2 {
            x: rng.range(-3.0, 3.0) as f32,
            y: rng.range(-3.0, 3.0) as f32,
            yaw: rng.range(-4.0, 4.0) as f32,
        };
        let scan: Vec<f32> = if k % 2 == 0 {
            room_scan(pose)
        } else {
            (0..N).map(|_| rng.range(0.0, 8.0) as f32).collect()
        };
        m.update(&scan, pose, MAX_RANGE);
        let (mut u, mut f) = ([0f32; N], [0f32; N]);
        m.features(pose, &mut u, &mut f);
        let w = m.work();
        assert!(w.update_cells <= N as u32 * per_ray(MAX_RANGE), "{w:?}");
        assert!(w.feature_cells <= N as u32 * per_ray(LOOKAHEAD), "{w:?}");
        assert!(w.search_blocks as usize <= BLOCKS, "{w:?}");
    }
    // Max range beyond the ray limit is cut there.
    m.update(&[f32::INFINITY; N], Pose2::default(), 1e9);
    assert!(m.work().update_cells <= N as u32 * per_ray(RAY_LIMIT));
    assert!(m.work().update_cells >= N as u32 * (RAY_LIMIT / CELL) as u32);
}

/// Reference ray marching: for every cell near the segment, the exact (f64) interval of
/// the ray inside it. A cell is seen when the interval overlaps `[0, end)` with positive
/// length; the hit cell contains the point at `end`. `sure` uses a margin inwards,
/// `maybe` outwards, so only cells within float noise of a corner or the end are free to
/// go either way.
struct Reference {
    sure_seen: std::collections::HashSet<(i32, i32)>,
    maybe_seen: std::collections::HashSet<(i32, i32)>,
    sure_hit: std::collections::HashSet<(i32, i32)>,
    maybe_hit: std::collections::HashSet<(i32, i32)>,
}

fn reference(scan: &[f32], pose: Pose2, max_range: f32) -> Reference {
    const TOL: f64 = 1e-3; // cells
    let mut r = Reference {
        sure_seen: Default::default(),
        maybe_seen: Default::default(),
        sure_hit: Default::default(),
        maybe_hit: Default::default(),
    };
    let (px, py) = (pose.x as f64 / CELL as f64, pose.y as f64 / CELL as f64);
    let max = (max_range as f64).min(RAY_LIMIT as f64);
    let n = scan.len();
    for (i, &range) in scan.iter().enumerate() {
        if range.is_nan() || range < 0.0 {
            continue;
        }
        let is_hit = (range as f64) < max;
        let end = if is_hit {
            (range as f64 + HIT_EPS as f64) / CELL as f64
        } else {
            max / CELL as f64
        };
        let a = pose.yaw as f64 + i as f64 * TAU / n as f64;
        let (dx, dy) = (a.cos(), a.sin());
        let interval = |p: f64, d: f64, c: i32| -> (f64, f64) {
            let (lo, hi) = (c as f64, c as f64 + 1.0);
            let (t1, t2) = ((lo - p) / d, (hi - p) / d);
            (t1.min(t2), t1.max(t2))
        };
        let reach = end.ceil() as i32 + 2;
        let (cx, cy) = (px.floor() as i32, py.floor() as i32);
        for x in cx - reach..=cx + reach {
            for y in cy - reach..=cy + reach {
                let (ax, bx) = interval(px, dx, x);
                let (ay, by) = interval(py, dy, y);
                let (t_in, t_out) = (ax.max(ay), bx.min(by));
                if t_out > TOL && t_in < end - TOL && t_out - t_in > TOL {
                    r.sure_seen.insert((x, y));
                }
                if t_out > -TOL && t_in < end + TOL && t_out - t_in > -TOL {
                    r.maybe_seen.insert((x, y));
                }
                if is_hit {
                    if t_in < end - TOL && t_out > end + TOL {
                        r.sure_hit.insert((x, y));
                    }
                    if t_in < end + TOL && t_out > end - TOL {
                        r.maybe_hit.insert((x, y));
                    }
                }
            }
        }
    }
    r
}

#[test]
fn ray_marching_matches_a_slow_reference_cell_for_cell() {
    let mut rng = Rng(0x5eed);
    let mut checked = 0usize;
    for trial in 0..60 {
        let n = [360, 360, 97, 1][trial % 4];
        let pose = Pose2 {
            x: rng.range(-50.0, 50.0) as f32,
            y: rng.range(-50.0, 50.0) as f32,
            yaw: rng.range(-7.0, 7.0) as f32,
        };
        let max_range = [5.0f32, 5.0, 12.0, 30.0][trial % 4];
        let scan: Vec<f32> = (0..n)
            .map(|_| match rng.next() % 10 {
                0 => f32::NAN,
                1 => f32::INFINITY,
                2 => f32::NEG_INFINITY,
                3 => max_range,
                // Ranges on cell boundaries along the axes are the hard case.
                4 => (rng.next() % 60) as f32 * 0.1,
                _ => rng.range(0.0, max_range as f64 * 1.1) as f32,
            })
            .collect();
        let mut m = new_mapper();
        m.update(&scan, pose, max_range);
        let r = reference(&scan, pose, max_range);
        let (lx, ly) = m.window_origin().expect("placed");
        for wx in lx..lx + SIDE as i32 {
            for wy in ly..ly + SIDE as i32 {
                let c = (wx, wy);
                let state = m.cell(wx, wy);
                let seen = state != CellState::Unknown;
                if r.sure_seen.contains(&c) || r.sure_hit.contains(&c) {
                    assert!(seen, "trial {trial}: {c:?} must be seen");
                    checked += 1;
                }
                if seen {
                    assert!(
                        r.maybe_seen.contains(&c),
                        "trial {trial}: {c:?} seen by no ray"
                    );
                }
                if r.sure_hit.contains(&c) {
                    assert_eq!(state, CellState::Occupied, "trial {trial}: {c:?} is a hit");
                }
                if state == CellState::Occupied {
                    assert!(
                        r.maybe_hit.contains(&c),
                        "trial {trial}: {c:?} hit by no ray"
                    );
                }
                if r.sure_seen.contains(&c) && !r.maybe_hit.contains(&c) {
                    assert_eq!(state, CellState::Free, "trial {trial}: {c:?} only passed");
                }
            }
        }
    }
    assert!(checked > 100_000, "{checked}");
}

/// Scan from `pose` against `walls`, `+inf` beyond 5 m.
fn scan_of(walls: &[Wall], pose: Pose2) -> Vec<f32> {
    (0..N)
        .map(|i| {
            let a = pose.yaw as f64 + i as f64 * TAU / N as f64;
            match ray_walls(walls, pose.x as f64, pose.y as f64, a.cos(), a.sin()) {
                Some(t) if t < MAX_RANGE as f64 => t as f32,
                _ => f32::INFINITY,
            }
        })
        .collect()
}

#[test]
fn frontier_follows_the_path_around_a_wall() {
    // The door room with an inner wall at x = 0.95 from the bottom wall up to y = 1.0:
    // from behind it the door is out of sight and the way out goes over the wall's end.
    let mut walls = room();
    walls.push(Wall {
        vertical: true,
        c: 0.95,
        lo: -HALF,
        hi: 1.0,
    });
    let a = Pose2 {
        x: 1.5,
        y: 0.03,
        yaw: 0.0,
    };
    let b = Pose2 {
        x: -1.0,
        y: -1.0,
        yaw: 2.0,
    };
    let mut m = new_mapper();
    m.update(&scan_of(&walls, a), a, MAX_RANGE);
    m.update(&scan_of(&walls, b), b, MAX_RANGE);
    let (mut unknown, mut frontier) = ([0f32; N], [0f32; N]);
    let f = m
        .features(b, &mut unknown, &mut frontier)
        .expect("reachable through the door");
    let world = wrap(f.bearing as f64 + b.yaw as f64).to_degrees();
    let door = ((0.0 - b.y as f64).atan2(HALF - b.x as f64)).to_degrees();
    // Straight at the door would be ~18 degrees, through the inner wall.
    assert!(door < 25.0);
    assert!((35.0..=90.0).contains(&world), "bearing {world} deg, {f:?}");
    assert!(f.target[0] > HALF as f32, "{f:?}");
    // The path goes over the inner wall's end (y > 1), so it is much longer than the line.
    let line = ((f.target[0] - b.x).powi(2) + (f.target[1] - b.y).powi(2)).sqrt();
    assert!(f.path_length > line + 1.0, "{} vs {line}", f.path_length);
    // No beam from b sees out through the door.
    assert!(unknown.iter().all(|&u| u == 0.0));
}

#[test]
fn a_door_of_0_8_m_stays_passable_at_any_alignment() {
    for k in 0..10 {
        // Door edges at every offset against the 0.1 m cells and 0.2 m blocks.
        let lo = -0.4 + 0.023 * k as f64;
        let hi = lo + 0.8;
        let walls = [
            Wall {
                vertical: true,
                c: -HALF,
                lo: -HALF,
                hi: HALF,
            },
            Wall {
                vertical: false,
                c: -HALF,
                lo: -HALF,
                hi: HALF,
            },
            Wall {
                vertical: false,
                c: HALF,
                lo: -HALF,
                hi: HALF,
            },
            Wall {
                vertical: true,
                c: HALF,
                lo: -HALF,
                hi: lo,
            },
            Wall {
                vertical: true,
                c: HALF,
                lo: hi,
                hi: HALF,
            },
        ];
        let mut m = new_mapper();
        m.update(&scan_of(&walls, ROBOT), ROBOT, MAX_RANGE);
        let (mut unknown, mut frontier) = ([0f32; N], [0f32; N]);
        let f = m.features(ROBOT, &mut unknown, &mut frontier);
        let f = f.unwrap_or_else(|| panic!("door at {lo:.3}..{hi:.3}: no frontier"));
        assert!(f.target[0] > HALF as f32, "door at {lo:.3}: {f:?}");
    }
}

/// A 6 m x 4 m room (`x, y in [-3.05, 3.05] x [-2.05, 2.05]`) with a 1.2 m door in the
/// middle of each end wall.
fn two_door_room() -> Vec<Wall> {
    let (hx, hy, d) = (3.05, HALF, 0.6);
    let mut w = vec![
        Wall {
            vertical: false,
            c: -hy,
            lo: -hx,
            hi: hx,
        },
        Wall {
            vertical: false,
            c: hy,
            lo: -hx,
            hi: hx,
        },
    ];
    for c in [-hx, hx] {
        w.push(Wall {
            vertical: true,
            c,
            lo: -hy,
            hi: -d,
        });
        w.push(Wall {
            vertical: true,
            c,
            lo: d,
            hi: hy,
        });
    }
    w
}

#[test]
fn the_search_keeps_its_frontier_until_another_is_clearly_nearer() {
    let walls = two_door_room();
    let frontier_at = |m: &mut Mapper<Vec<u8>>, p: Pose2| {
        m.update(&scan_of(&walls, p), p, MAX_RANGE);
        let (mut unknown, mut frontier) = ([0f32; N], [0f32; N]);
        m.features(p, &mut unknown, &mut frontier)
            .expect("both doors lead out")
    };
    let pose = |x: f32| Pose2 {
        x,
        y: 0.05,
        yaw: 0.0,
    };
    // Nearer the east door: that one. The west door stays just out of LiDAR reach of the
    // east end, so both remain frontiers throughout.
    let mut m = new_mapper();
    assert!(frontier_at(&mut m, pose(0.45)).target[0] > 3.0);
    // Slightly nearer the west door now: still the east one.
    let f = frontier_at(&mut m, pose(-0.25));
    assert!(f.target[0] > 3.0, "kept the east door: {f:?}");
    // A fresh mapper at the same pose picks the nearest, the west door.
    let mut fresh = new_mapper();
    fresh.update(&scan_of(&walls, pose(0.45)), pose(0.45), MAX_RANGE);
    assert!(frontier_at(&mut fresh, pose(-0.25)).target[0] < -3.0);
    // Much nearer the west door: the east door is held for HOLD_STEPS more steps (it is
    // still a frontier), then the choice changes.
    for k in 0..=HOLD_STEPS {
        let f = frontier_at(&mut m, pose(-2.5));
        if k < HOLD_STEPS {
            assert!(f.target[0] > 3.0, "held the east door at step {k}: {f:?}");
        } else {
            assert!(f.target[0] < -3.0, "switched to the west door: {f:?}");
        }
    }
    // reset forgets the choice with the map.
    m.reset();
    let f = frontier_at(&mut m, pose(0.45));
    assert!(f.target[0] > 3.0, "after reset: {f:?}");
}

#[test]
fn a_frontier_cut_off_for_a_few_steps_is_held_then_dropped() {
    let mut m = new_mapper();
    m.update(&room_scan(ROBOT), ROBOT, MAX_RANGE);
    let (mut unknown, mut frontier) = ([0f32; N], [0f32; N]);
    let first = m
        .features(ROBOT, &mut unknown, &mut frontier)
        .expect("the door leads to a frontier");
    // Something now stands in the door: the frontier beyond it is still unexplored but
    // no longer reachable. The search holds it (bearing from the current pose) for
    // HOLD_STEPS steps, then reports nothing.
    let mut closed = room();
    closed.push(Wall {
        vertical: true,
        c: HALF,
        lo: -DOOR,
        hi: DOOR,
    });
    let turned = Pose2 { yaw: 1.0, ..ROBOT };
    for k in 0..=HOLD_STEPS {
        m.update(&scan_of(&closed, turned), turned, MAX_RANGE);
        let got = m.features(turned, &mut unknown, &mut frontier);
        if k < HOLD_STEPS {
            let f = got.unwrap_or_else(|| panic!("held at step {k}"));
            assert_eq!((f.aim, f.target), (first.aim, first.target));
            let want = wrap(first.bearing as f64 - 0.7);
            assert!((f.bearing as f64 - want).abs() < 1e-4, "{f:?} vs {want}");
        } else {
            assert_eq!(got, None, "dropped after {HOLD_STEPS} steps");
        }
    }
}
