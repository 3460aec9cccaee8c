//! `vxs replay --mcap FILE.mcap --policy runtime:FILE.vxs --out DIR`: runs an exported model
//! on a recorded ROS 2 bag, one step per LaserScan with the odometry recorded before it,
//! and writes `DIR/actions.csv` (time, v, w) and `DIR/replay.png` (the map the robot's
//! mapper builds from those scans and poses, the recorded path, and the commands).

use std::path::{Path, PathBuf};

use clap::Args;
use vxs_runtime::mapper::{CellState, Mapper, CELL, SIDE};
use vxs_runtime::Pose2;

use super::CliError;
use crate::bag::replay::{build_map, replay_bag, Replay};
use crate::bag::{read_bag, BagError};
use crate::figure::{Canvas, Chart, INK, PALETTE};
use crate::policy::{PolicyError, RuntimePolicy};

/// Arguments of `vxs replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The ROS 2 bag (MCAP, as `ros2 bag record` writes by default).
    #[arg(long, value_name = "FILE.mcap")]
    pub mcap: PathBuf,
    /// The exported model: runtime:FILE.vxs.
    #[arg(long, value_name = "runtime:FILE.vxs")]
    pub policy: String,
    /// LaserScan topic.
    #[arg(long, default_value = "/scan")]
    pub scan_topic: String,
    /// Odometry topic.
    #[arg(long, default_value = "/odom")]
    pub odom_topic: String,
    /// Yaw of the laser on the robot (rad, counter-clockwise from the heading), as vxs-node.
    #[arg(
        long,
        default_value_t = 0.0,
        allow_hyphen_values = true,
        value_name = "RAD"
    )]
    pub laser_yaw: f32,
    /// Step at most this often (Hz), skipping scans that come sooner, as vxs-node --rate
    /// does with a faster sensor. Default: every scan.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Output directory (actions.csv, replay.png).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The bag.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The policy.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// A flag.
    #[error("replay: {0}")]
    Usage(String),
}

/// `DIR/actions.csv`: `time,v,w`, one row per step (f32 values printed exactly).
pub fn write_actions(path: &Path, r: &Replay) -> Result<(), CliError> {
    let mut s = String::from("time,v,w\n");
    for st in &r.steps {
        s.push_str(&format!("{:.9},{},{}\n", st.time, st.action.v, st.action.w));
    }
    std::fs::write(path, s).map_err(|source| CliError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Pixels per map cell in `replay.png`.
const PX: usize = 3;

/// `replay.png`: the map (its window at the end), the path and the commands over time.
pub fn render_replay(
    path: &Path,
    map: Option<&Mapper<Vec<u8>>>,
    r: &Replay,
    title: &str,
) -> Result<(), CliError> {
    let side = SIDE * PX;
    let (top, chart_w) = (24usize, 520usize);
    let mut c = Canvas::new(side + chart_w, side + top);
    c.text(4, 4, title, INK, 1);
    let origin = map.and_then(|m| m.window_origin());
    match (map, origin) {
        (Some(m), Some((lx, ly))) => {
            for oy in 0..SIDE as i32 {
                for ox in 0..SIDE as i32 {
                    let col = match m.cell(lx + ox, ly + oy) {
                        CellState::Occupied => [40, 40, 40],
                        CellState::Free => [255, 255, 255],
                        CellState::Unknown | CellState::Outside => [200, 200, 205],
                    };
                    let (px, py) = (
                        ox as i64 * PX as i64,
                        (SIDE as i64 - 1 - oy as i64) * PX as i64,
                    );
                    for dy in 0..PX as i64 {
                        for dx in 0..PX as i64 {
                            c.put(px + dx, top as i64 + py + dy, col);
                        }
                    }
                }
            }
            // World metres to pixels (y up in the world, down in the picture).
            let to_px = |p: &Pose2| {
                let s = PX as f64 / f64::from(CELL);
                (
                    (f64::from(p.x) - f64::from(lx) * f64::from(CELL)) * s,
                    top as f64 + side as f64
                        - (f64::from(p.y) - f64::from(ly) * f64::from(CELL)) * s,
                )
            };
            let poses: Vec<Pose2> = r.steps.iter().filter_map(|s| s.pose).collect();
            for w in poses.windows(2) {
                c.thick_line(to_px(&w[0]), to_px(&w[1]), PALETTE[0], 2.0);
            }
            // Each command as a short arrow: length v (1 m per m/s), turned by w * 0.5 s.
            for st in &r.steps {
                let Some(p) = st.pose else { continue };
                let a = p.yaw + st.action.w * 0.5;
                let tip = Pose2 {
                    x: p.x + st.action.v * a.cos(),
                    y: p.y + st.action.v * a.sin(),
                    yaw: a,
                };
                c.line(to_px(&p), to_px(&tip), PALETTE[1]);
            }
            if let Some(p) = poses.first() {
                let (x, y) = to_px(p);
                c.disk(x, y, 5.0, PALETTE[0]);
            }
            if let Some(p) = poses.last() {
                let (x, y) = to_px(p);
                c.disk(x, y, 4.0, [0, 0, 0]);
            }
        }
        _ => {
            c.text(
                20,
                (top + side / 2) as i64,
                "no odometry: no map or path",
                INK,
                2,
            );
        }
    }
    let t0 = r.steps.first().map_or(0.0, |s| s.time);
    let v: Vec<(f64, f64)> = r
        .steps
        .iter()
        .map(|s| (s.time - t0, f64::from(s.action.v)))
        .collect();
    let w: Vec<(f64, f64)> = r
        .steps
        .iter()
        .map(|s| (s.time - t0, f64::from(s.action.w)))
        .collect();
    let half = ((side + top) / 2) as i64;
    Chart::new("linear velocity", "time (s)", "v (m/s)")
        .line("v", v)
        .draw(&mut c, side as i64, 0, chart_w as i64, half);
    Chart::new("angular velocity", "time (s)", "w (rad/s)")
        .line("w", w)
        .draw(&mut c, side as i64, half, chart_w as i64, half);
    c.save(path).map_err(|msg| {
        CliError::Render(crate::render::RenderError::Write {
            path: path.display().to_string(),
            msg,
        })
    })
}

/// Runs `vxs replay`.
pub fn run(a: &ReplayArgs) -> Result<(), CliError> {
    let file = a.policy.strip_prefix("runtime:").ok_or_else(|| {
        ReplayError::Usage(format!(
            "--policy {}: replay runs exported models, give runtime:FILE.vxs",
            a.policy
        ))
    })?;
    if let Some(hz) = a.rate {
        if !(hz.is_finite() && hz > 0.0) {
            return Err(ReplayError::Usage(format!("--rate must be > 0 Hz (got {hz})")).into());
        }
    }
    if !a.laser_yaw.is_finite() {
        return Err(ReplayError::Usage("--laser-yaw must be finite".into()).into());
    }
    let mut policy = RuntimePolicy::load(Path::new(file))?;
    let bag = read_bag(&a.mcap, &a.scan_topic, &a.odom_topic).map_err(ReplayError::from)?;
    if bag.scans.is_empty() {
        return Err(ReplayError::Usage(format!(
            "{}: no LaserScan on {} ({} malformed, {} messages on other topics)",
            a.mcap.display(),
            a.scan_topic,
            bag.malformed.len(),
            bag.other
        ))
        .into());
    }
    let arch = *policy.arch();
    if arch.inputs.needs_pose() && bag.odoms.is_empty() {
        return Err(ReplayError::Usage(format!(
            "{}: the model reads the map and needs odometry, but {} has no Odometry",
            a.mcap.display(),
            a.odom_topic
        ))
        .into());
    }
    let r = replay_bag(
        &bag,
        &mut policy,
        a.laser_yaw,
        a.rate.map_or(0.0, |hz| 1.0 / hz),
    );
    std::fs::create_dir_all(&a.out).map_err(|source| CliError::Io {
        path: a.out.clone(),
        source,
    })?;
    let csv = a.out.join("actions.csv");
    write_actions(&csv, &r)?;
    let map = build_map(&bag, &r, arch.beams as usize, arch.max_range, a.laser_yaw);
    let png = a.out.join("replay.png");
    let title = format!(
        "{} on {}: {} steps",
        file,
        a.mcap.file_name().unwrap_or_default().to_string_lossy(),
        r.steps.len()
    );
    render_replay(&png, map.as_ref(), &r, &title)?;

    let mut beams: Vec<(usize, usize)> = Vec::new();
    for s in &bag.scans {
        match beams.iter_mut().find(|(n, _)| *n == s.msg.ranges.len()) {
            Some((_, c)) => *c += 1,
            None => beams.push((s.msg.ranges.len(), 1)),
        }
    }
    let layouts: Vec<String> = beams.iter().map(|(n, c)| format!("{c} x {n}")).collect();
    println!(
        "{}: {} LaserScans on {} (beams: {}), {} Odometry on {}, {} messages on other topics",
        a.mcap.display(),
        bag.scans.len(),
        a.scan_topic,
        layouts.join(", "),
        bag.odoms.len(),
        a.odom_topic,
        bag.other
    );
    for m in &bag.malformed {
        println!(
            "skipped a malformed message on {} at {} ns: {}",
            m.topic, m.log_time, m.error
        );
    }
    for (i, why) in &r.bad_odoms {
        println!("skipped Odometry {i}: {why}");
    }
    for (i, why) in &r.skipped {
        println!("skipped LaserScan {i}: {why}");
    }
    println!(
        "{} steps; wrote {} and {}",
        r.steps.len(),
        csv.display(),
        png.display()
    );
    Ok(())
}
