//! LaserScans that do not cover the whole circle: bins that no beam points into, or whose
//! beams were all invalid, are unknown (NaN after resampling). The mapper neither clears
//! nor marks anything along them and the scan channel reads them as an invalid beam (0);
//! `+inf` stays "no return within range" (free space out to the model's range).

use vxs_runtime::mapper::CellState;
use vxs_runtime::{
    AlignedBytes, Arch, Heads, Inputs, LaserScan, Model, ModelWriter, Policy, Pose2,
};

const DEG: f32 = std::f32::consts::PI / 180.0;

/// Interior of the test room: `[-HX, HX] x [-HY, HY]` (walls in the middle of cells).
const HX: f32 = 2.95;
const HY: f32 = 1.95;

const ROBOT: Pose2 = Pose2 {
    x: 0.03,
    y: 0.07,
    yaw: 0.0,
};

/// Distance from `pose` along the angle `a` (world frame) to the room's walls.
fn room_range(pose: Pose2, a: f32) -> f32 {
    let (dx, dy) = (a.cos(), a.sin());
    let tx = if dx > 1e-9 {
        (HX - pose.x) / dx
    } else if dx < -1e-9 {
        (-HX - pose.x) / dx
    } else {
        f32::INFINITY
    };
    let ty = if dy > 1e-9 {
        (HY - pose.y) / dy
    } else if dy < -1e-9 {
        (-HY - pose.y) / dy
    } else {
        f32::INFINITY
    };
    tx.min(ty)
}

/// `n` ranges seen from `pose` in the room, beam `i` at `start + i * inc` from the heading.
fn room_ranges(pose: Pose2, start: f32, inc: f32, n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| room_range(pose, pose.yaw + start + i as f32 * inc))
        .collect()
}

fn laser(ranges: &[f32], angle_min: f32, angle_increment: f32) -> LaserScan<'_> {
    LaserScan {
        angle_min,
        angle_increment,
        ranges,
        range_min: 0.05,
        range_max: 30.0,
    }
}

fn model_bytes(arch: Arch) -> AlignedBytes {
    ModelWriter::random(arch, Heads::ALL, 11)
        .unwrap()
        .to_aligned()
        .unwrap()
}

fn map_arch() -> Arch {
    Arch {
        inputs: Inputs::ScanMap,
        ..Arch::TINY
    }
}

/// Every cell of the map's window, row by row.
fn snapshot(p: &Policy<'_>) -> Vec<CellState> {
    let map = p.map().unwrap();
    let (x0, y0) = map.window_origin().unwrap();
    (0..256)
        .flat_map(|j| (0..256).map(move |i| (x0 + i, y0 + j)))
        .map(|(x, y)| map.cell(x, y))
        .collect()
}

/// Cells of the map's window in the given state.
fn cells_in(p: &Policy<'_>, state: CellState) -> Vec<(i32, i32)> {
    let map = p.map().unwrap();
    let (x0, y0) = map.window_origin().unwrap();
    (0..256)
        .flat_map(|j| (0..256).map(move |i| (x0 + i, y0 + j)))
        .filter(|&(x, y)| map.cell(x, y) == state)
        .collect()
}

#[test]
fn uncovered_and_invalid_bins_resample_to_nan_and_inf_stays_no_return() {
    // 270 degrees in 1-degree steps from -135 degrees (beam i at i - 135 degrees): bins
    // 225..=359 and 0..=135 covered, 136..=224 not.
    let at = |deg: usize| deg + 135;
    let mut ranges = vec![2.0f32; 271];
    ranges[at(0)] = f32::INFINITY; // no return within range
    ranges[at(1)] = f32::NAN; // invalid
    ranges[at(10)] = 0.01; // below range_min
    ranges[at(11)] = 99.0; // above range_max
    ranges[at(12)] = f32::NEG_INFINITY; // too close: a return at 0 m
    let mut bins = [0.0f32; 360];
    laser(&ranges, -135.0 * DEG, DEG)
        .resample(&mut bins)
        .unwrap();
    // No beam points behind the scanner: unknown.
    for (b, v) in bins.iter().enumerate().take(225).skip(136) {
        assert!(v.is_nan(), "bin {b} = {v}");
    }
    assert_eq!(bins[135], 2.0);
    assert_eq!(bins[225], 2.0);
    assert_eq!(bins[0], f32::INFINITY);
    // Only invalid readings: unknown as well.
    assert!(bins[1].is_nan(), "bin 1 = {}", bins[1]);
    assert!(bins[10].is_nan(), "bin 10 = {}", bins[10]);
    assert!(bins[11].is_nan(), "bin 11 = {}", bins[11]);
    assert_eq!(bins[12], 0.0);
    assert_eq!(bins[13], 2.0);
    // Several beams per bin (0.2-degree steps): an invalid beam beside a +inf or finite
    // reading changes nothing, and the smallest reading wins over +inf.
    let mixed = [f32::NAN, f32::INFINITY, f32::NAN];
    laser(&mixed, 19.8 * DEG, 0.2 * DEG)
        .resample(&mut bins)
        .unwrap();
    assert_eq!(bins[20], f32::INFINITY);
    assert!(bins[19].is_nan() && bins[21].is_nan());
    let mixed = [f32::NAN, 3.0, f32::INFINITY];
    laser(&mixed, 29.8 * DEG, 0.2 * DEG)
        .resample(&mut bins)
        .unwrap();
    assert_eq!(bins[30], 3.0);
    // An all-NaN scan is unknown everywhere, an all-+inf one no return everywhere.
    laser(&[f32::NAN; 720], 0.0, 0.5 * DEG)
        .resample(&mut bins)
        .unwrap();
    assert!(bins.iter().all(|v| v.is_nan()));
    laser(&[f32::INFINITY; 720], 0.0, 0.5 * DEG)
        .resample(&mut bins)
        .unwrap();
    assert!(bins.iter().all(|&v| v == f32::INFINITY));
}

#[test]
fn walls_behind_a_270_degree_scanner_stay_mapped() {
    let bytes = model_bytes(map_arch());
    let model = Model::from_bytes(&bytes).unwrap();
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut p = Policy::new(&model, &mut ws).unwrap();
    // Ten full scans map the room.
    let full = room_ranges(ROBOT, 0.0, DEG, 360);
    for _ in 0..10 {
        p.step_laser(&laser(&full, 0.0, DEG), Some(&ROBOT)).unwrap();
    }
    // The wall behind the robot: occupied cells left of x = -2.5 m.
    let back: Vec<(i32, i32)> = cells_in(&p, CellState::Occupied)
        .into_iter()
        .filter(|&(x, _)| x < -25)
        .collect();
    assert!(back.len() >= 35, "back wall cells: {}", back.len());
    // Thirty 270-degree scans from the same pose: the back wall is outside their view.
    let part = room_ranges(ROBOT, -135.0 * DEG, 0.5 * DEG, 541);
    for _ in 0..30 {
        p.step_laser(&laser(&part, -135.0 * DEG, 0.5 * DEG), Some(&ROBOT))
            .unwrap();
    }
    let map = p.map().unwrap();
    for &(x, y) in &back {
        assert_eq!(
            map.cell(x, y),
            CellState::Occupied,
            "back wall cell {x} {y}"
        );
    }
    // Nothing beyond it became known either: the blind sector marked no free space.
    let outside_back = cells_in(&p, CellState::Free)
        .into_iter()
        .filter(|&(x, _)| x < -30)
        .count();
    assert_eq!(outside_back, 0);
}

#[test]
fn an_all_nan_scan_leaves_the_map_unchanged() {
    let bytes = model_bytes(map_arch());
    let model = Model::from_bytes(&bytes).unwrap();
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut p = Policy::new(&model, &mut ws).unwrap();
    let full = room_ranges(ROBOT, 0.0, DEG, 360);
    for _ in 0..3 {
        p.step_laser(&laser(&full, 0.0, DEG), Some(&ROBOT)).unwrap();
    }
    let before = snapshot(&p);
    assert!(before.contains(&CellState::Occupied) && before.contains(&CellState::Free));
    let nan = vec![f32::NAN; 720];
    for _ in 0..20 {
        p.step_laser(&laser(&nan, -180.0 * DEG, 0.5 * DEG), Some(&ROBOT))
            .unwrap();
    }
    assert!(snapshot(&p) == before, "an all-NaN scan changed the map");
    // A 90-degree scanner looking ahead: everything outside its view is left as it was.
    let ahead = room_ranges(ROBOT, -45.0 * DEG, 0.5 * DEG, 181);
    let mut nan_ahead = ahead.clone();
    nan_ahead.fill(f32::NAN);
    for _ in 0..20 {
        p.step_laser(&laser(&nan_ahead, -45.0 * DEG, 0.5 * DEG), Some(&ROBOT))
            .unwrap();
    }
    assert!(snapshot(&p) == before);
}

#[test]
fn inf_still_clears_free_space_out_to_the_models_range() {
    let bytes = model_bytes(map_arch());
    let model = Model::from_bytes(&bytes).unwrap();
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut p = Policy::new(&model, &mut ws).unwrap();
    let full = room_ranges(ROBOT, 0.0, DEG, 360);
    for _ in 0..10 {
        p.step_laser(&laser(&full, 0.0, DEG), Some(&ROBOT)).unwrap();
    }
    // The wall ahead (x = 2.95 m, cell 29) around the heading.
    let ahead = (-2..=2).map(|y| (29, y)).collect::<Vec<_>>();
    for &(x, y) in &ahead {
        assert_eq!(p.map().unwrap().cell(x, y), CellState::Occupied);
    }
    // The wall ahead is gone: +inf (no return) in a 20-degree sector around the heading,
    // from a 270-degree scanner.
    let mut part = room_ranges(ROBOT, -135.0 * DEG, 0.5 * DEG, 541);
    for r in part.iter_mut().skip(250).take(41) {
        *r = f32::INFINITY;
    }
    for _ in 0..12 {
        p.step_laser(&laser(&part, -135.0 * DEG, 0.5 * DEG), Some(&ROBOT))
            .unwrap();
    }
    let map = p.map().unwrap();
    for &(x, y) in &ahead {
        assert_eq!(map.cell(x, y), CellState::Free, "wall cell {x} {y}");
    }
    // Free out to the model's 5 m range: cell 50 (x 5.0 .. 5.1) is entered at 4.97 m, cell
    // 51 only beyond the range.
    assert_eq!(map.cell(50, 0), CellState::Free);
    assert_eq!(map.cell(51, 0), CellState::Unknown);
}

#[test]
fn the_scan_channel_reads_unknown_bins_as_invalid_beams() {
    // A scan-only model steps the same on the 270-degree scan as on 360 beams with the
    // blind bins at 0 m (what NaN reads as), and not the same as with them at +inf.
    let bytes = model_bytes(Arch::TINY);
    let model = Model::from_bytes(&bytes).unwrap();
    let part = room_ranges(ROBOT, -135.0 * DEG, 0.5 * DEG, 541);
    let mut bins = [0.0f32; 360];
    laser(&part, -135.0 * DEG, 0.5 * DEG)
        .resample(&mut bins)
        .unwrap();
    let zero: Vec<f32> = bins
        .iter()
        .map(|&v| if v.is_nan() { 0.0 } else { v })
        .collect();
    let inf: Vec<f32> = bins
        .iter()
        .map(|&v| if v.is_nan() { f32::INFINITY } else { v })
        .collect();
    let run = |f: &dyn Fn(&mut Policy<'_>) -> vxs_runtime::Action| {
        let mut ws = vec![0.0f32; model.workspace_len()];
        let mut p = Policy::new(&model, &mut ws).unwrap();
        (0..3).map(|_| f(&mut p)).collect::<Vec<_>>()
    };
    let laser_steps = run(&|p| {
        p.step_laser(&laser(&part, -135.0 * DEG, 0.5 * DEG), None)
            .unwrap()
    });
    assert_eq!(laser_steps, run(&|p| p.step(&zero, None).unwrap()));
    assert_ne!(laser_steps, run(&|p| p.step(&inf, None).unwrap()));
}

#[test]
fn a_shielded_model_stops_when_its_lane_is_not_covered() {
    // The shield treats an invalid beam in the lane ahead as an obstacle at 0 m: a 60-degree
    // scanner leaves lane beams unknown, a 270-degree one covers the whole front half.
    let arch = Arch {
        shield: true,
        ..Arch::TINY
    };
    let bytes = model_bytes(arch);
    let model = Model::from_bytes(&bytes).unwrap();
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut p = Policy::new(&model, &mut ws).unwrap();
    let open = vec![f32::INFINITY; 541];
    let wide = p
        .step_laser(&laser(&open, -135.0 * DEG, 0.5 * DEG), None)
        .unwrap();
    p.reset();
    let narrow = p
        .step_laser(&laser(&open[..121], -30.0 * DEG, 0.5 * DEG), None)
        .unwrap();
    assert_eq!(narrow.v, 0.0);
    assert!(wide.v > 0.0, "open lane, v = {}", wide.v);
}
