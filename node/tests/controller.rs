//! The node's decisions without DDS: actions equal the runtime's step, the rate limit, the
//! watchdog, and malformed input.

use vxs_node::{Config, Controller, Stale, Tick};
use vxs_ros::msg::{LaserScanMsg, Odometry, Quaternion, Twist};
use vxs_runtime::{AlignedBytes, LaserScan, Model, Policy, Pose2};

const SCAN_MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../models/complex-quick-int8.vxs"
);
const MAP_MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../capi/tests/data/tiny-map-int8.vxs"
);

fn load(path: &str) -> AlignedBytes {
    AlignedBytes::from(std::fs::read(path).unwrap())
}

const CFG: Config = Config {
    rate_hz: 10.0,
    watchdog_s: 0.5,
    laser_yaw: 0.0,
};

/// A 270-degree scan of `n` beams with a NaN, both infinities and a range beyond the max.
fn scan(n: usize, k: usize) -> LaserScanMsg {
    let fov = 270f32.to_radians();
    let mut ranges: Vec<f32> = (0..n)
        .map(|i| 0.5 + ((i * 7 + k * 13) % 40) as f32 * 0.1)
        .collect();
    ranges[1] = f32::NAN;
    ranges[2] = f32::INFINITY;
    ranges[3] = f32::NEG_INFINITY;
    ranges[4] = 50.0;
    LaserScanMsg {
        angle_min: -fov / 2.0,
        angle_max: fov / 2.0,
        angle_increment: fov / (n - 1) as f32,
        range_min: 0.05,
        range_max: 8.0,
        ranges,
        ..LaserScanMsg::default()
    }
}

fn odom(x: f64, y: f64, yaw: f64) -> Odometry {
    let mut o = Odometry::default();
    o.pose.pose.position.x = x;
    o.pose.pose.position.y = y;
    o.pose.pose.orientation = Quaternion::from_yaw(yaw);
    o
}

fn view(m: &LaserScanMsg) -> LaserScan<'_> {
    LaserScan {
        angle_min: m.angle_min,
        angle_increment: m.angle_increment,
        ranges: &m.ranges,
        range_min: m.range_min,
        range_max: m.range_max,
    }
}

#[test]
fn drive_equals_the_runtime_step_on_720_and_1081_beams() {
    let bytes = load(SCAN_MODEL);
    let model = Model::from_bytes(bytes.as_bytes()).unwrap();
    let mut ws_a = vec![0.0; model.workspace_len()];
    let mut ws_b = vec![0.0; model.workspace_len()];
    let mut ctl = Controller::new(Policy::new(&model, &mut ws_a).unwrap(), CFG, 0.0);
    let mut direct = Policy::new(&model, &mut ws_b).unwrap();
    assert!(!ctl.needs_pose());
    let mut t = 0.0;
    let mut moved = false;
    for k in 0..6 {
        let m = scan(if k % 2 == 0 { 720 } else { 1081 }, k);
        ctl.on_scan(t, m.clone()).unwrap();
        let want = direct.step_laser(&view(&m), None).unwrap();
        match ctl.tick(t) {
            Tick::Drive { twist, action } => {
                assert_eq!(action, want, "step {k}");
                assert_eq!(twist, Twist::planar(want.v, want.w));
                moved |= want.v != 0.0 || want.w != 0.0;
            }
            other => panic!("step {k}: {other:?}"),
        }
        t += 0.1;
    }
    assert!(
        moved,
        "every command was zero: the test would not see a wrong step"
    );
}

#[test]
fn laser_yaw_turns_the_beams() {
    let bytes = load(SCAN_MODEL);
    let model = Model::from_bytes(bytes.as_bytes()).unwrap();
    let mut ws_a = vec![0.0; model.workspace_len()];
    let mut ws_b = vec![0.0; model.workspace_len()];
    let cfg = Config {
        laser_yaw: std::f32::consts::PI,
        ..CFG
    };
    let mut ctl = Controller::new(Policy::new(&model, &mut ws_a).unwrap(), cfg, 0.0);
    let mut direct = Policy::new(&model, &mut ws_b).unwrap();
    let m = scan(720, 0);
    let mut turned = view(&m);
    turned.angle_min += std::f32::consts::PI;
    let want = direct.step_laser(&turned, None).unwrap();
    ctl.on_scan(0.0, m).unwrap();
    let Tick::Drive { action, .. } = ctl.tick(0.0) else {
        panic!("no step")
    };
    assert_eq!(action, want);
}

#[test]
fn at_most_rate_steps_and_no_scan_lost_at_the_rate() {
    let bytes = load(SCAN_MODEL);
    let model = Model::from_bytes(bytes.as_bytes()).unwrap();
    let mut ws = vec![0.0; model.workspace_len()];
    let mut ctl = Controller::new(Policy::new(&model, &mut ws).unwrap(), CFG, 0.0);
    // Scans at 40 Hz for 2 s, ticks every millisecond: at most 10 Hz of commands.
    let mut drives = Vec::new();
    for ms in 0..2000 {
        let t = ms as f64 / 1000.0;
        if ms % 25 == 0 {
            ctl.on_scan(t, scan(360, ms)).unwrap();
        }
        if let Tick::Drive { .. } = ctl.tick(t) {
            drives.push(t);
        }
    }
    assert!((19..=21).contains(&drives.len()), "{}", drives.len());
    for w in drives.windows(2) {
        assert!(w[1] - w[0] >= 0.1 - 1e-9, "{w:?}");
    }
    // Scans at the control rate, arriving a little early or late: every one is stepped.
    let mut ws = vec![0.0; model.workspace_len()];
    let mut ctl = Controller::new(Policy::new(&model, &mut ws).unwrap(), CFG, 0.0);
    let mut drives = 0;
    for ms in 0..3000 {
        let t = ms as f64 / 1000.0;
        // Scan k at 100 k ms, 3 ms late for even k, 3 ms early for odd k.
        let k = (ms + 50) / 100;
        if ms == 100 * k + 3 - 6 * (k % 2) {
            ctl.on_scan(t, scan(360, ms)).unwrap();
        }
        if let Tick::Drive { .. } = ctl.tick(t) {
            drives += 1;
        }
    }
    assert_eq!(drives, 30);
}

#[test]
fn watchdog_stops_and_recovers() {
    let bytes = load(SCAN_MODEL);
    let model = Model::from_bytes(bytes.as_bytes()).unwrap();
    let mut ws = vec![0.0; model.workspace_len()];
    let mut ctl = Controller::new(Policy::new(&model, &mut ws).unwrap(), CFG, 0.0);
    // No scan since the start: a stop once the watchdog time has passed, not before.
    assert_eq!(ctl.tick(0.4), Tick::Idle);
    assert_eq!(
        ctl.tick(0.51),
        Tick::Stop {
            reason: Stale::Scan,
            started: true
        }
    );
    // Zero Twists at the rate, the hold announced once.
    assert_eq!(ctl.tick(0.55), Tick::Idle);
    assert_eq!(
        ctl.tick(0.62),
        Tick::Stop {
            reason: Stale::Scan,
            started: false
        }
    );
    ctl.on_scan(0.65, scan(720, 1)).unwrap();
    assert!(matches!(ctl.tick(0.72), Tick::Drive { .. }));
    assert_eq!(ctl.holding(), None);
    // Scans stop at 0.65: a stop at 1.16 with a new announcement.
    assert_eq!(ctl.tick(0.9), Tick::Idle);
    assert_eq!(
        ctl.tick(1.16),
        Tick::Stop {
            reason: Stale::Scan,
            started: true
        }
    );
    // A stale scan is not stepped when scans come back: only the new one is.
    ctl.on_scan(1.3, scan(720, 2)).unwrap();
    assert!(matches!(ctl.tick(1.3), Tick::Drive { .. }));
    assert_eq!(ctl.tick(1.45), Tick::Idle);
}

#[test]
fn malformed_scans_are_refused_and_do_not_feed_the_watchdog() {
    let bytes = load(SCAN_MODEL);
    let model = Model::from_bytes(bytes.as_bytes()).unwrap();
    let mut ws = vec![0.0; model.workspace_len()];
    let mut ctl = Controller::new(Policy::new(&model, &mut ws).unwrap(), CFG, 0.0);
    let mut empty = scan(360, 0);
    empty.ranges.clear();
    assert!(ctl.on_scan(0.1, empty).is_err());
    let mut zero_inc = scan(360, 0);
    zero_inc.angle_increment = 0.0;
    assert!(ctl.on_scan(0.2, zero_inc).is_err());
    let mut nan_angle = scan(360, 0);
    nan_angle.angle_min = f32::NAN;
    assert!(ctl.on_scan(0.3, nan_angle).is_err());
    assert_eq!(ctl.tick(0.3), Tick::Idle);
    assert!(matches!(
        ctl.tick(0.6),
        Tick::Stop {
            reason: Stale::Scan,
            ..
        }
    ));
    // All-NaN ranges are a valid scan (REP 117): the robot sees nothing and drives.
    let mut blind = scan(360, 0);
    blind.ranges.fill(f32::NAN);
    ctl.on_scan(0.7, blind).unwrap();
    assert!(matches!(ctl.tick(0.7), Tick::Drive { .. }));
}

#[test]
fn map_model_needs_odometry_and_uses_it() {
    let bytes = load(MAP_MODEL);
    let model = Model::from_bytes(bytes.as_bytes()).unwrap();
    let mut ws_a = vec![0.0; model.workspace_len()];
    let mut ws_b = vec![0.0; model.workspace_len()];
    let mut ctl = Controller::new(Policy::new(&model, &mut ws_a).unwrap(), CFG, 0.0);
    let mut direct = Policy::new(&model, &mut ws_b).unwrap();
    assert!(ctl.needs_pose());
    // Scans but no odometry: wait, then stop for lack of odometry.
    ctl.on_scan(0.0, scan(720, 0)).unwrap();
    assert_eq!(ctl.tick(0.0), Tick::Idle);
    ctl.on_scan(0.45, scan(720, 1)).unwrap();
    assert_eq!(
        ctl.tick(0.55),
        Tick::Stop {
            reason: Stale::Odometry,
            started: true
        }
    );
    let mut bad = odom(0.0, 0.0, 0.0);
    bad.pose.pose.orientation.w = 0.0;
    assert!(ctl.on_odom(0.6, &bad).is_err());
    let mut t = 0.7;
    let mut moved = false;
    for k in 0..5 {
        let (x, y, yaw) = (0.1 * k as f64, -0.05 * k as f64, 0.2 * k as f64);
        ctl.on_odom(t, &odom(x, y, yaw)).unwrap();
        let m = scan(1081, k);
        ctl.on_scan(t, m.clone()).unwrap();
        let pose = Pose2 {
            x: x as f32,
            y: y as f32,
            yaw: yaw as f32,
        };
        let want = direct.step_laser(&view(&m), Some(&pose)).unwrap();
        match ctl.tick(t) {
            Tick::Drive { action, .. } => {
                let d = (action.v - want.v).abs().max((action.w - want.w).abs());
                // The pose's yaw goes through a quaternion: equal to rounding.
                assert!(d <= 1e-5, "step {k}: {action:?} vs {want:?}");
                moved |= want.v != 0.0 || want.w != 0.0;
            }
            other => panic!("step {k}: {other:?}"),
        }
        t += 0.1;
    }
    assert!(moved);
    assert!(ctl.on_odom(t, &odom(f64::NAN, 0.0, 0.0)).is_err());
}
