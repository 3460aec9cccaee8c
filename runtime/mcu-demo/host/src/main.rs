//! Writes what the MCU demo firmware embeds, computed on the host by the same runtime:
//!
//! - `model.vxs`: the paper-size network (`Arch::PAPER`, no optional heads) from seeded random
//!   weights, written by the runtime's `ModelWriter` at the requested precision;
//! - `scans.bin`: a fixed sequence of 360-beam scans (f32 little-endian, metres) from a robot
//!   driving through a rectangular room, with REP 117 specials (NaN, +inf) mixed in;
//! - `actions.bin`: the host policy's normalised action `[a0, a1]` for each scan (f32 LE);
//! - `sizes.txt`: model file sizes of the paper network at f32 / int8 / int4 / int4g64, with and
//!   without the optional heads (for the flash budget in docs/mcu.md);
//!
//! and for the map model (`Arch { inputs: Inputs::ScanMap, ..Arch::PAPER }`, which runs the
//! runtime's mapper inside every step):
//!
//! - `map_model.vxs`: the same network reading 3 channels per beam, at the same precision,
//!   or with `--map-model FILE` a trained model file reading the map (for example
//!   `models/explorer-int8.vxs`), copied as it is;
//! - `map_scans.bin`, `map_poses.bin`: scans ray-cast in a room-and-corridor world (see
//!   [`World`]) along a driven path, and the odometry pose of each (`x, y, yaw`, f32 LE);
//! - `map_actions.bin`: the host policy's normalised actions for those scans and poses;
//! - `map_features.bin`: per step the CRC-32 of the mapper's `[unknown; frontier]` features
//!   (720 f32 LE) from a mapper of its own fed the same scans and poses (u32 LE).
//!
//! Usage: `vxs-mcu-host OUT_DIR [--precision int8|int4|int4g64|f32] [--steps N] [--seed S]
//! [--map-steps M] [--map-model FILE]`

use std::{env, fs, path::PathBuf, process::ExitCode};
use vxs_runtime::mapper::{self, Mapper, Pose2};
use vxs_runtime::{writer::ModelWriter, Arch, Heads, Inputs, Model, Policy, Precision};

/// The paper network reading the robot's map (scan, unknown, frontier per beam).
const MAP_ARCH: Arch = Arch {
    inputs: Inputs::ScanMap,
    ..Arch::PAPER
};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vxs-mcu-host: {e}");
            ExitCode::FAILURE
        }
    }
}

struct Args {
    out: PathBuf,
    precision: Precision,
    steps: usize,
    seed: u64,
    map_steps: usize,
    map_model: Option<PathBuf>,
}

fn parse_args() -> Result<Args, String> {
    let mut it = env::args().skip(1);
    let out = it.next().ok_or("missing OUT_DIR")?.into();
    let mut a = Args {
        out,
        precision: Precision::Int8,
        steps: 8,
        seed: 7,
        map_steps: 64,
        map_model: None,
    };
    while let Some(flag) = it.next() {
        let val = it.next().ok_or(format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--precision" => a.precision = parse_precision(&val)?,
            "--steps" => a.steps = val.parse().map_err(|e| format!("--steps: {e}"))?,
            "--seed" => a.seed = val.parse().map_err(|e| format!("--seed: {e}"))?,
            "--map-steps" => a.map_steps = val.parse().map_err(|e| format!("--map-steps: {e}"))?,
            "--map-model" => a.map_model = Some(val.into()),
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    if a.steps == 0 || a.map_steps == 0 {
        return Err("--steps and --map-steps must be at least 1".into());
    }
    Ok(a)
}

fn parse_precision(s: &str) -> Result<Precision, String> {
    match s {
        "f32" => Ok(Precision::F32),
        "int8" => Ok(Precision::Int8),
        "int4" => Ok(Precision::Int4),
        "int4g64" => Ok(Precision::Int4G64),
        _ => Err(format!("unknown precision {s} (f32, int8, int4, int4g64)")),
    }
}

fn model_bytes(p: Precision, heads: Heads, seed: u64) -> Result<Vec<u8>, String> {
    arch_model_bytes(Arch::PAPER, p, heads, seed)
}

fn arch_model_bytes(arch: Arch, p: Precision, heads: Heads, seed: u64) -> Result<Vec<u8>, String> {
    let mut w = ModelWriter::random(arch, heads, seed).map_err(|e| e.to_string())?;
    w.set_precision(p);
    w.to_bytes().map_err(|e| e.to_string())
}

/// Ranges from `(x, y)` at heading `theta` inside the room `[0, 6] x [0, 4]` metres, with a
/// square pillar at `[2.5, 3.0] x [1.5, 2.0]`; beyond 5 m the sensor reports +inf, and a
/// few beams per scan are NaN (invalid) or -inf (too close), as REP 117 allows.
fn scan(t: usize, beams: usize) -> Vec<f32> {
    let tf = t as f32;
    let (x, y, theta) = (1.0 + 0.35 * tf, 1.0 + 0.05 * tf, 0.2 * tf);
    let boxes = [(0.0f32, 0.0f32, 6.0f32, 4.0f32), (2.5, 1.5, 3.0, 2.0)];
    (0..beams)
        .map(|i| {
            let ang = theta + (i as f32) * std::f32::consts::TAU / beams as f32;
            let (dx, dy) = (ang.cos(), ang.sin());
            let mut best = f32::INFINITY;
            for &(x0, y0, x1, y1) in &boxes {
                for &(px, py, vertical) in &[
                    (x0, y0, true),
                    (x1, y0, true),
                    (x0, y0, false),
                    (x0, y1, false),
                ] {
                    // Intersect with the line x = px (vertical) or y = py.
                    let d = if vertical {
                        (px - x) / dx
                    } else {
                        (py - y) / dy
                    };
                    if !d.is_finite() || d <= 0.0 {
                        continue;
                    }
                    let (hx, hy) = (x + d * dx, y + d * dy);
                    let on = if vertical {
                        hy >= y0 && hy <= y1
                    } else {
                        hx >= x0 && hx <= x1
                    };
                    if on {
                        best = best.min(d);
                    }
                }
            }
            match (i + t) % 53 {
                0 => f32::NAN,
                17 => f32::NEG_INFINITY,
                _ if best > 5.0 => f32::INFINITY,
                _ => best,
            }
        })
        .collect()
}

/// An analytic indoor world (metres, world frame) of axis-aligned wall segments: room A
/// `[0, 6] x [0, 4]` with a pillar and a cabinet, a 1 m door in its east wall into a 1 m
/// corridor running east to `x = 18`, and a 1 m side door in the corridor's north wall
/// (`x` 10..11) into room B `[8, 13] x [2.5, 6.5]`.
struct World {
    /// `(x, y0, y1)`: the wall `x = const` for `y` in `[y0, y1]`.
    vertical: Vec<(f64, f64, f64)>,
    /// `(y, x0, x1)`: the wall `y = const` for `x` in `[x0, x1]`.
    horizontal: Vec<(f64, f64, f64)>,
}

impl World {
    fn new() -> World {
        let mut w = World {
            vertical: vec![
                (0.0, 0.0, 4.0),  // room A, west
                (6.0, 0.0, 1.5),  // room A, east, below the door
                (6.0, 2.5, 4.0),  // room A, east, above the door
                (18.0, 1.5, 2.5), // corridor end
                (8.0, 2.5, 6.5),  // room B, west
                (13.0, 2.5, 6.5), // room B, east
            ],
            horizontal: vec![
                (0.0, 0.0, 6.0),   // room A, south
                (4.0, 0.0, 6.0),   // room A, north
                (1.5, 6.0, 18.0),  // corridor, south
                (2.5, 6.0, 10.0),  // corridor, north, west of the side door
                (2.5, 11.0, 18.0), // corridor, north, east of the side door
                (6.5, 8.0, 13.0),  // room B, north
            ],
        };
        // A pillar and a cabinet in room A.
        for (x0, y0, x1, y1) in [(2.5, 1.5, 3.0, 2.0), (4.0, 3.4, 5.0, 4.0)] {
            w.vertical.extend([(x0, y0, y1), (x1, y0, y1)]);
            w.horizontal.extend([(y0, x0, x1), (y1, x0, x1)]);
        }
        w
    }

    /// Distance from `(x, y)` along direction `ang` to the nearest wall (+inf if none).
    fn cast(&self, x: f64, y: f64, ang: f64) -> f64 {
        let (dy, dx) = ang.sin_cos();
        let mut best = f64::INFINITY;
        for &(px, y0, y1) in &self.vertical {
            let d = (px - x) / dx;
            if d.is_finite() && d > 0.0 && (y0..=y1).contains(&(y + d * dy)) {
                best = best.min(d);
            }
        }
        for &(py, x0, x1) in &self.horizontal {
            let d = (py - y) / dy;
            if d.is_finite() && d > 0.0 && (x0..=x1).contains(&(x + d * dx)) {
                best = best.min(d);
            }
        }
        best
    }
}

/// World poses `(x, y, yaw)` of a robot driving `MAP_SPEED` per step from room A's
/// south-west through the door and along the corridor past the side door, turning at most
/// `MAP_TURN` per step towards the next waypoint.
fn map_path(steps: usize) -> Vec<(f64, f64, f64)> {
    const MAP_SPEED: f64 = 0.08;
    const MAP_TURN: f64 = 0.12;
    let waypoints = [(3.5, 0.8), (4.8, 1.2), (5.7, 2.0), (17.0, 2.0)];
    let (mut x, mut y, mut yaw) = (2.0f64, 1.0f64, 0.0f64);
    let mut next = 0;
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        out.push((x, y, yaw));
        let (wx, wy) = waypoints[next];
        if next + 1 < waypoints.len() && (wx - x).hypot(wy - y) < 0.3 {
            next += 1;
        }
        let (wx, wy) = waypoints[next];
        let err = ((wy - y).atan2(wx - x) - yaw + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        yaw += err.clamp(-MAP_TURN, MAP_TURN);
        x += MAP_SPEED * yaw.cos();
        y += MAP_SPEED * yaw.sin();
    }
    out
}

/// The map model's inputs for `steps` steps: per step a 360-beam scan (metres, REP 117
/// specials as in [`scan`], +-5 mm of deterministic range noise) and the odometry pose:
/// the world pose relative to the start pose (odom starts at `(0, 0, 0)`; the robot starts
/// facing along a wall, so odom's axes are the walls' and the 1 m door and corridor stay
/// passable for the mapper's 0.2 m blocks, `docs/mapper.md`).
fn map_inputs(steps: usize, beams: usize) -> Vec<(Vec<f32>, Pose2)> {
    let world = World::new();
    let path = map_path(steps);
    let (x0, y0, yaw0) = path[0];
    let (s0, c0) = yaw0.sin_cos();
    let mut noise = 0x9e37_79b9_7f4a_7c15u64;
    path.iter()
        .enumerate()
        .map(|(t, &(x, y, yaw))| {
            let scan = (0..beams)
                .map(|i| {
                    let ang = yaw + (i as f64) * std::f64::consts::TAU / beams as f64;
                    noise ^= noise << 13;
                    noise ^= noise >> 7;
                    noise ^= noise << 17;
                    let r =
                        world.cast(x, y, ang) + ((noise >> 40) as f64 / 2f64.powi(24) - 0.5) * 0.01;
                    match (i + t) % 53 {
                        0 => f32::NAN,
                        17 => f32::NEG_INFINITY,
                        _ if r > 5.0 => f32::INFINITY,
                        _ => r as f32,
                    }
                })
                .collect();
            let (dx, dy) = (x - x0, y - y0);
            let pose = Pose2 {
                x: (c0 * dx + s0 * dy) as f32,
                y: (-s0 * dx + c0 * dy) as f32,
                yaw: (yaw - yaw0) as f32,
            };
            (scan, pose)
        })
        .collect()
}

/// Writes the map model's files (see the crate docs) and prints a line about the mapper's
/// work over the run.
fn write_map(a: &Args, write: &dyn Fn(&str, &[u8]) -> Result<(), String>) -> Result<(), String> {
    let bytes = match &a.map_model {
        Some(p) => fs::read(p).map_err(|e| format!("{}: {e}", p.display()))?,
        None => arch_model_bytes(MAP_ARCH, a.precision, Heads::NONE, a.seed)?,
    };
    let model = Model::from_bytes(&bytes).map_err(|e| format!("host map load: {e:?}"))?;
    // The firmware sizes its scan buffer and workspace for MAP_ARCH.
    let arch = model.arch();
    if arch.inputs != Inputs::ScanMap || arch.beams != MAP_ARCH.beams {
        return Err(format!(
            "the map model must read the map (inputs ScanMap) over {} beams; this one reads {:?} over {}",
            MAP_ARCH.beams, arch.inputs, arch.beams
        ));
    }
    let room = vxs_runtime::workspace_len(&MAP_ARCH);
    if model.workspace_len() > room {
        return Err(format!(
            "the map model needs {} workspace floats; the firmware has {room} (a network larger than the paper's)",
            model.workspace_len()
        ));
    }
    write("map_model.vxs", &bytes)?;
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut policy = Policy::new(&model, &mut ws).map_err(|e| format!("host map policy: {e:?}"))?;
    let mut own =
        Mapper::new(vec![0u8; mapper::MEM_BYTES]).map_err(|e| format!("mapper: {e:?}"))?;
    let beams = MAP_ARCH.beams as usize;
    let mut feat = vec![0.0f32; 2 * beams];
    let (mut scans, mut poses, mut actions, mut crcs) = (vec![], vec![], vec![], vec![]);
    let (mut frontiers, mut blocks, mut cleared) = (0, (u32::MAX, 0u32), 0u32);
    for (t, (s, pose)) in map_inputs(a.map_steps, beams).iter().enumerate() {
        let act = policy
            .step(s, Some(pose))
            .map_err(|e| format!("host map step {t}: {e:?}"))?;
        let f = mapper::observe(&mut own, s, *pose, MAP_ARCH.max_range, &mut feat);
        frontiers += usize::from(f.is_some());
        let w = own.work();
        blocks = (blocks.0.min(w.search_blocks), blocks.1.max(w.search_blocks));
        cleared += w.cleared_cells;
        let fb: Vec<u8> = feat.iter().flat_map(|v| v.to_le_bytes()).collect();
        crcs.extend(vxs_runtime::crc32(&fb).to_le_bytes());
        scans.extend(s.iter().flat_map(|v| v.to_le_bytes()));
        poses.extend(
            [pose.x, pose.y, pose.yaw]
                .iter()
                .flat_map(|v| v.to_le_bytes()),
        );
        actions.extend(act.normalized.iter().flat_map(|v| v.to_le_bytes()));
    }
    write("map_scans.bin", &scans)?;
    write("map_poses.bin", &poses)?;
    write("map_actions.bin", &actions)?;
    write("map_features.bin", &crcs)?;
    println!(
        "map steps={} model_bytes={} workspace_f32={} frontier_steps={} search_blocks_min={} search_blocks_max={} cleared_cells={}",
        a.map_steps,
        bytes.len(),
        model.workspace_len(),
        frontiers,
        blocks.0,
        blocks.1,
        cleared
    );
    Ok(())
}

fn run() -> Result<(), String> {
    let a = parse_args()?;
    fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let write = |name: &str, bytes: &[u8]| {
        let p = a.out.join(name);
        fs::write(&p, bytes).map_err(|e| format!("{}: {e}", p.display()))
    };

    let bytes = model_bytes(a.precision, Heads::NONE, a.seed)?;
    write("model.vxs", &bytes)?;

    let model = Model::from_bytes(&bytes).map_err(|e| format!("host load: {e:?}"))?;
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut policy = Policy::new(&model, &mut ws).map_err(|e| format!("host policy: {e:?}"))?;
    let beams = Arch::PAPER.beams as usize;
    let (mut scans, mut actions) = (Vec::new(), Vec::new());
    for t in 0..a.steps {
        let s = scan(t, beams);
        let act = policy
            .step(&s, None)
            .map_err(|e| format!("host step {t}: {e:?}"))?;
        scans.extend(s.iter().flat_map(|v| v.to_le_bytes()));
        actions.extend(act.normalized.iter().flat_map(|v| v.to_le_bytes()));
    }
    write("scans.bin", &scans)?;
    write("actions.bin", &actions)?;
    write_map(&a, &write)?;

    let mut sizes = String::new();
    for (pname, p) in [
        ("f32", Precision::F32),
        ("int8", Precision::Int8),
        ("int4", Precision::Int4),
        ("int4g64", Precision::Int4G64),
    ] {
        for (hname, h) in [("policy_only", Heads::NONE), ("all_heads", Heads::ALL)] {
            let n = if p == a.precision && h == Heads::NONE {
                bytes.len()
            } else {
                model_bytes(p, h, a.seed)?.len()
            };
            sizes.push_str(&format!(
                "model_bytes precision={pname} heads={hname} bytes={n}\n"
            ));
        }
    }
    sizes.push_str(&format!(
        "policy macs_per_step={} weight_bytes_per_step={} workspace_f32={}\n",
        model.macs_per_step(),
        model.weight_bytes_per_step(),
        model.workspace_len()
    ));
    write("sizes.txt", sizes.as_bytes())?;
    print!("{sizes}");
    Ok(())
}
