//! Shared by the C API tests: the test models, the seeded scan sequence of `tests/c/step.c`
//! mirrored in Rust, and the Rust runtime's expected output lines for it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use vxs_runtime::{AlignedBytes, LaserScan, Model, Policy, Pose2};

/// The scan-only model: a trained int8 policy shipped in `models/`.
pub fn scan_model_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/complex-quick-int8.vxs")
}

/// The map-input model (`Inputs::ScanMap`): `Arch::TINY`, random int8
/// weights, kept as a fixture (rewritten by the ignored test `write_map_fixture`).
pub fn map_model_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny-map-int8.vxs")
}

/// The map fixture's bytes, as `write_map_fixture` makes them.
pub fn make_map_model() -> Vec<u8> {
    use vxs_runtime::{Arch, Heads, Inputs, ModelWriter, Precision};
    let arch = Arch {
        inputs: Inputs::ScanMap,
        ..Arch::TINY
    };
    let mut w = ModelWriter::random(arch, Heads::NONE, 17).unwrap();
    w.set_precision(Precision::Int8);
    w.to_bytes().unwrap()
}

pub fn read_aligned(path: &Path) -> AlignedBytes {
    AlignedBytes::from(std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
}

/// xorshift32, as `next_u32` in step.c.
pub struct Rng(pub u32);

impl Rng {
    pub fn new(seed: u32) -> Self {
        Rng(if seed == 0 { 1 } else { seed })
    }
    fn next_u32(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }
    fn next_unit(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16777216.0)
    }
}

/// One scan of the sequence (`make_scan` in step.c): ranges, angle_min, angle_increment,
/// range_min, range_max, pose.
pub struct Scan {
    pub ranges: Vec<f32>,
    pub angle_min: f32,
    pub angle_increment: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub pose: Pose2,
}

pub fn make_scan(t: u32, rng: &mut Rng) -> Scan {
    let even = t.is_multiple_of(2);
    let n = if even { 720 } else { 500 };
    let ranges = (0..n)
        .map(|i| {
            let mut r = 0.2f32 + 6.0f32 * rng.next_unit();
            if i % 37 == 5 {
                r = f32::NAN;
            }
            if i % 53 == 7 {
                r = f32::INFINITY;
            }
            if i % 71 == 11 {
                r = f32::NEG_INFINITY;
            }
            r
        })
        .collect();
    Scan {
        ranges,
        // step.c's -3.14159265f is the float nearest pi.
        angle_min: if even { -std::f32::consts::PI } else { 3.0 },
        angle_increment: if even {
            0.008_726_646_f32
        } else {
            -0.012_566_371_f32
        },
        range_min: 0.1,
        range_max: 6.0,
        pose: Pose2 {
            x: 0.05f32 * t as f32,
            y: -0.02f32 * t as f32,
            yaw: 0.03f32 * t as f32,
        },
    }
}

/// The `step ...` lines step.c must print for `model` (the Rust runtime's `step_laser`).
pub fn expected_lines(model: &[u8], seed: u32, steps: u32, with_pose: bool) -> Vec<String> {
    let m = Model::from_bytes(model).unwrap();
    let mut ws = vec![0.0f32; m.workspace_len()];
    let mut p = Policy::new(&m, &mut ws).unwrap();
    let mut rng = Rng::new(seed);
    (0..steps)
        .map(|t| {
            let s = make_scan(t, &mut rng);
            let laser = LaserScan {
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                ranges: &s.ranges,
                range_min: s.range_min,
                range_max: s.range_max,
            };
            let pose = with_pose.then_some(&s.pose);
            let (status, v, w) = match p.step_laser(&laser, pose) {
                Ok(a) => (0, a.v, a.w),
                Err(vxs_runtime::Error::PoseRequired) => (21, 0.0, 0.0),
                Err(e) => panic!("step {t}: {e:?}"),
            };
            format!(
                "step {t} status {status} v {:08x} w {:08x}",
                v.to_bits(),
                w.to_bits()
            )
        })
        .collect()
}

/// The `step ...` lines of a program's output.
pub fn step_lines(out: &str) -> Vec<String> {
    out.lines()
        .filter(|l| l.starts_with("step "))
        .map(str::to_owned)
        .collect()
}

/// `target/<profile>`, where cargo put libvxs.a and libvxs.so for this test run.
pub fn lib_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    // target/<profile>/deps/<test>-<hash>. Cargo builds libvxs.a / libvxs.so into deps/
    // next to the rlib the test links, but does not always copy them up to
    // target/<profile>/ (`cargo test --workspace` in this workspace leaves them in deps/
    // only), so deps/ is looked at first.
    let deps = exe.parent().unwrap().to_path_buf();
    if deps.join("libvxs.a").exists() {
        deps
    } else {
        deps.parent().unwrap().to_path_buf()
    }
}

/// A scratch directory of this test binary.
pub fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("vxs-capi")
        .join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}
