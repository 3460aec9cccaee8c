//! `vxs replay --mcap`: the fixture bag written by an independent writer (PyPI
//! `mcap-ros2-support`, tests/data/make_bag.py) decodes to the messages the script wrote,
//! and the replay's actions equal the runtime's own steps on them.

use std::path::{Path, PathBuf};

use clap::Parser;
use vxs_runtime::{AlignedBytes, LaserScan, Model, Policy, Pose2};
use vxs_trainer::bag::{read_bag, read_bag_bytes, BagError};
use vxs_trainer::cli::{run, Cli};

const BAG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/room.mcap");
const SCAN_MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../models/complex-quick-int8.vxs"
);
const MAP_MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../capi/tests/data/tiny-map-int8.vxs"
);
const T0: u64 = 1_700_000_000;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-replay-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The room's ray cast, as make_bag.py computes it (f64, then stored as f32).
fn cast(x: f64, y: f64, a: f64) -> f64 {
    let (c, s) = (a.cos(), a.sin());
    let mut best = f64::INFINITY;
    if c > 1e-12 {
        best = best.min((3.0 - x) / c);
    }
    if c < -1e-12 {
        best = best.min((-3.0 - x) / c);
    }
    if s > 1e-12 {
        best = best.min((2.0 - y) / s);
    }
    if s < -1e-12 {
        best = best.min((-2.0 - y) / s);
    }
    best
}

#[test]
fn fixture_decodes_to_what_the_writer_wrote() {
    let bag = read_bag(Path::new(BAG), "/scan", "/odom").unwrap();
    assert_eq!(bag.scans.len(), 30);
    assert_eq!(bag.odoms.len(), 60);
    assert_eq!(bag.other, 2, "the two /cmd_vel Twists");
    assert_eq!(bag.malformed.len(), 1);
    assert_eq!(bag.malformed[0].topic, "/scan");
    let beams: Vec<usize> = bag.scans.iter().map(|s| s.msg.ranges.len()).collect();
    assert_eq!(&beams[..10], &[360; 10]);
    assert_eq!(&beams[10..20], &[720; 10]);
    assert_eq!(&beams[20..], &[1081; 10]);
    for (k, s) in bag.scans.iter().enumerate() {
        let m = &s.msg;
        assert_eq!(m.header.frame_id, "laser");
        assert_eq!(
            s.log_time,
            (T0 * 1_000_000_000) + k as u64 * 100_000_000 + 1_000_000
        );
        assert_eq!(m.header.stamp.sec as u64, T0 + k as u64 / 10);
        assert!(m.ranges[5].is_nan());
        assert_eq!(m.ranges[6], f32::INFINITY);
        assert_eq!(m.ranges[7], f32::NEG_INFINITY);
        assert_eq!(m.ranges[8], 0.01);
        assert_eq!((m.range_min, m.range_max), (0.05, 12.0));
        let fov = m.angle_increment as f64 * (m.ranges.len() - 1) as f64;
        if m.ranges.len() == 360 {
            assert!((m.angle_min as f64 + std::f64::consts::PI).abs() < 1e-6);
        } else {
            assert!((fov - 270f64.to_radians()).abs() < 0.01, "{fov}");
        }
        // Beams away from the marked ones are the ray cast from the scan's true pose.
        let t = k as f64 * 0.1;
        let (x, y, yaw) = (-1.5 + 0.3 * t, -0.5 + 0.1 * t, 0.2 * t);
        for i in [0, 100, m.ranges.len() / 2, m.ranges.len() - 1] {
            let a = yaw + m.angle_min as f64 + i as f64 * m.angle_increment as f64;
            let want = cast(x, y, a);
            assert!(
                (m.ranges[i] as f64 - want).abs() < 1e-3 * want.max(1.0),
                "scan {k} beam {i}: {} vs {want}",
                m.ranges[i]
            );
        }
    }
    for (j, o) in bag.odoms.iter().enumerate() {
        let t = j as f64 * 0.05;
        let p = vxs_ros::convert::pose(&o.msg).unwrap();
        assert!((p.x as f64 - (-1.5 + 0.3 * t)).abs() < 1e-6);
        assert!((p.y as f64 - (-0.5 + 0.1 * t)).abs() < 1e-6);
        assert!((p.yaw as f64 - 0.2 * t).abs() < 1e-6);
        assert_eq!(o.msg.child_frame_id, "base_link");
    }
}

/// The runtime's steps on the bag, computed here without the replay code: every scan with
/// the latest odometry logged before it.
fn direct_steps(model_path: &str, bag: &vxs_trainer::bag::Bag) -> Vec<(f32, f32)> {
    let bytes = AlignedBytes::from(std::fs::read(model_path).unwrap());
    let model = Model::from_bytes(bytes.as_bytes()).unwrap();
    let mut ws = vec![0.0; model.workspace_len()];
    let mut policy = Policy::new(&model, &mut ws).unwrap();
    let mut out = Vec::new();
    for s in &bag.scans {
        let o = bag
            .odoms
            .iter()
            .rev()
            .find(|o| o.log_time <= s.log_time)
            .unwrap();
        let pose: Pose2 = vxs_ros::convert::pose(&o.msg).unwrap();
        let m = &s.msg;
        let scan = LaserScan {
            angle_min: m.angle_min,
            angle_increment: m.angle_increment,
            ranges: &m.ranges,
            range_min: m.range_min,
            range_max: m.range_max,
        };
        let a = policy.step_laser(&scan, Some(&pose)).unwrap();
        out.push((a.v, a.w));
    }
    out
}

fn read_csv(path: &Path) -> Vec<(f64, f32, f32)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("time,v,w"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 3, "{l}");
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
            )
        })
        .collect()
}

fn replay_cli(model: &str, out: &Path, extra: &[&str]) {
    let policy = format!("runtime:{model}");
    let mut argv = vec![
        "vxs",
        "replay",
        "--mcap",
        BAG,
        "--policy",
        &policy,
        "--out",
        out.to_str().unwrap(),
    ];
    argv.extend_from_slice(extra);
    run(Cli::try_parse_from(argv).unwrap()).unwrap();
}

#[test]
fn replay_actions_equal_the_runtime_step_scan_and_map_models() {
    let bag = read_bag(Path::new(BAG), "/scan", "/odom").unwrap();
    for (name, model) in [("scan", SCAN_MODEL), ("map", MAP_MODEL)] {
        let out = tmp(name);
        replay_cli(model, &out, &[]);
        let rows = read_csv(&out.join("actions.csv"));
        let want = direct_steps(model, &bag);
        assert_eq!(rows.len(), 30, "{name}");
        for (k, ((t, v, w), (wv, ww))) in rows.iter().zip(&want).enumerate() {
            assert_eq!(
                (v.to_bits(), w.to_bits()),
                (wv.to_bits(), ww.to_bits()),
                "{name} step {k}"
            );
            let stamp = bag.scans[k].msg.header.stamp.seconds();
            assert!(
                (t - stamp).abs() < 1e-6,
                "{name} step {k}: time {t} vs {stamp}"
            );
        }
        assert!(
            want.iter().any(|&(v, w)| v != 0.0 || w != 0.0),
            "{name}: all commands zero, the comparison would not see a wrong step"
        );
        let png = std::fs::read(out.join("replay.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn replay_map_shows_the_room() {
    let bag = read_bag(Path::new(BAG), "/scan", "/odom").unwrap();
    let mut policy = vxs_trainer::policy::RuntimePolicy::load(Path::new(MAP_MODEL)).unwrap();
    let r = vxs_trainer::bag::replay::replay_bag(&bag, &mut policy, 0.0, 0.0);
    assert_eq!(r.steps.len(), 30);
    let arch = *policy.arch();
    let map =
        vxs_trainer::bag::replay::build_map(&bag, &r, arch.beams as usize, arch.max_range, 0.0)
            .unwrap();
    use vxs_runtime::mapper::CellState;
    let cell = |x: f64, y: f64| map.cell((x / 0.1).floor() as i32, (y / 0.1).floor() as i32);
    // Walls at x = 3 and y = 2 seen as occupied; the room's middle free.
    assert_eq!(cell(3.02, 0.0), CellState::Occupied);
    assert_eq!(cell(0.0, 2.02), CellState::Occupied);
    // The wall behind the robot, mapped by the 360-degree scans, is in the blind sector of
    // the later 270-degree ones, which leave it alone.
    assert_eq!(cell(-3.02, -0.3), CellState::Occupied);
    assert_eq!(cell(-3.5, -0.3), CellState::Unknown);
    assert_eq!(cell(0.0, 0.0), CellState::Free);
    assert_eq!(cell(1.0, -1.0), CellState::Free);
}

#[test]
fn rate_limit_skips_scans() {
    let out = tmp("rate");
    replay_cli(SCAN_MODEL, &out, &["--rate", "4"]);
    let rows = read_csv(&out.join("actions.csv"));
    // Stamps 0.1 s apart: at 4 Hz every third scan is stepped (0.3 s >= 0.25 s).
    let times: Vec<f64> = rows.iter().map(|r| r.0).collect();
    assert!(
        times.windows(2).all(|w| w[1] - w[0] >= 0.25 - 1e-9),
        "{times:?}"
    );
    assert_eq!(rows.len(), 10);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_inputs_are_clear_errors() {
    let out = tmp("bad");
    let err = |argv: Vec<&str>| {
        run(Cli::try_parse_from(argv).unwrap())
            .unwrap_err()
            .to_string()
    };
    let o = out.to_str().unwrap();
    let policy = format!("runtime:{SCAN_MODEL}");
    let e = err(vec![
        "vxs", "replay", "--mcap", BAG, "--policy", "frontier", "--out", o,
    ]);
    assert!(e.contains("runtime:FILE.vxs"), "{e}");
    let e = err(vec![
        "vxs",
        "replay",
        "--mcap",
        "/nonexistent.mcap",
        "--policy",
        &policy,
        "--out",
        o,
    ]);
    assert!(e.contains("/nonexistent.mcap"), "{e}");
    let e = err(vec![
        "vxs",
        "replay",
        "--mcap",
        BAG,
        "--policy",
        &policy,
        "--scan-topic",
        "/nope",
        "--out",
        o,
    ]);
    assert!(e.contains("no LaserScan on /nope"), "{e}");
    // A topic of another type.
    let e = err(vec![
        "vxs",
        "replay",
        "--mcap",
        BAG,
        "--policy",
        &policy,
        "--scan-topic",
        "/cmd_vel",
        "--out",
        o,
    ]);
    assert!(e.contains("geometry_msgs/msg/Twist"), "{e}");
    let map_policy = format!("runtime:{MAP_MODEL}");
    let e = err(vec![
        "vxs",
        "replay",
        "--mcap",
        BAG,
        "--policy",
        &map_policy,
        "--odom-topic",
        "/none",
        "--out",
        o,
    ]);
    assert!(e.contains("needs odometry"), "{e}");
    // Not MCAP, and every truncation of the bag: errors, no panic.
    let bytes = std::fs::read(BAG).unwrap();
    assert!(matches!(
        read_bag_bytes(Path::new("x"), b"not an mcap file", "/scan", "/odom"),
        Err(BagError::Mcap { .. })
    ));
    for n in (0..bytes.len()).step_by(997) {
        let _ = read_bag_bytes(Path::new("x"), &bytes[..n], "/scan", "/odom");
    }
    let _ = std::fs::remove_dir_all(&out);
}
