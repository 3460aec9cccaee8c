//! Every bad input gives its status, never a crash: NULL for each pointer, damaged and
//! truncated models, small and misaligned workspaces, misaligned models, empty and malformed
//! scans, a missing pose for a map model; and `vxs_status_str` for any integer.

mod common;

use common::*;
use std::ffi::CStr;
use std::ptr::{null, null_mut};
use vxs::vxs_status::{self, *};
use vxs::*;

/// An 8-byte aligned buffer of at least `bytes` bytes.
fn buffer(bytes: usize) -> Vec<u64> {
    vec![0u64; bytes.div_ceil(8) + 2]
}

fn workspace_bytes(model: &[u8]) -> Result<usize, vxs_status> {
    let mut n = 0usize;
    // SAFETY: valid pointers and lengths.
    let s = unsafe { vxs_workspace_bytes(model.as_ptr(), model.len(), &mut n) };
    if s == VXS_OK {
        Ok(n)
    } else {
        assert_eq!(n, 0, "{s:?}: out_bytes must be 0 on error");
        Err(s)
    }
}

fn init(model: &[u8], ws: *mut u8, ws_bytes: usize) -> Result<*mut vxs_policy, vxs_status> {
    let mut p = std::ptr::dangling_mut::<vxs_policy>(); // must be overwritten
                                                        // SAFETY: valid pointers; `ws` points at `ws_bytes` writable bytes.
    let s = unsafe { vxs_policy_init(model.as_ptr(), model.len(), ws.cast(), ws_bytes, &mut p) };
    if s == VXS_OK {
        assert!(!p.is_null());
        Ok(p)
    } else {
        assert!(p.is_null(), "{s:?}: *out must be NULL on error");
        Err(s)
    }
}

fn load(model: &[u8]) -> Result<usize, vxs_status> {
    let need = workspace_bytes(model)?;
    let mut ws = buffer(need);
    init(model, ws.as_mut_ptr().cast(), need).map(|_| need)
}

struct Stepper {
    _model: vxs_runtime::AlignedBytes,
    _ws: Vec<u64>,
    p: *mut vxs_policy,
}

fn stepper(path: &std::path::Path) -> Stepper {
    let model = read_aligned(path);
    let need = workspace_bytes(&model).unwrap();
    let mut ws = buffer(need);
    let p = init(&model, ws.as_mut_ptr().cast(), need).unwrap();
    Stepper {
        _model: model,
        _ws: ws,
        p,
    }
}

fn scan_of(ranges: &[f32]) -> vxs_laser_scan {
    vxs_laser_scan {
        ranges: ranges.as_ptr(),
        len: ranges.len(),
        angle_min: 0.0,
        angle_increment: std::f32::consts::TAU / ranges.len().max(1) as f32,
        range_min: 0.05,
        range_max: 12.0,
    }
}

const POSE: vxs_pose2d = vxs_pose2d {
    x: 0.0,
    y: 0.0,
    yaw: 0.0,
};

fn step(p: *mut vxs_policy, scan: &vxs_laser_scan, pose: Option<&vxs_pose2d>) -> vxs_status {
    let mut a = vxs_action { v: 7.0, w: 7.0 };
    // SAFETY: valid pointers (or NULL).
    let s = unsafe { vxs_policy_step(p, scan, pose.map_or(null(), |q| q), &mut a) };
    if s != VXS_OK {
        assert_eq!((a.v, a.w), (0.0, 0.0), "{s:?}: the action must be a stop");
    }
    s
}

#[test]
fn null_pointers() {
    let model = read_aligned(&scan_model_path());
    let need = workspace_bytes(&model).unwrap();
    let mut ws = buffer(need);
    let wsp = ws.as_mut_ptr().cast::<std::ffi::c_void>();
    let mut n = 0usize;
    let mut p = null_mut();
    // SAFETY: every pointer is valid or NULL.
    unsafe {
        assert_eq!(vxs_workspace_bytes(null(), 10, &mut n), VXS_ERR_NULL);
        assert_eq!(
            vxs_workspace_bytes(model.as_ptr(), model.len(), null_mut()),
            VXS_ERR_NULL
        );
        assert_eq!(vxs_policy_init(null(), 10, wsp, need, &mut p), VXS_ERR_NULL);
        assert_eq!(
            vxs_policy_init(model.as_ptr(), model.len(), null_mut(), need, &mut p),
            VXS_ERR_NULL
        );
        assert_eq!(
            vxs_policy_init(model.as_ptr(), model.len(), wsp, need, null_mut()),
            VXS_ERR_NULL
        );
        assert_eq!(
            vxs_policy_init(model.as_ptr(), model.len(), wsp, need, &mut p),
            VXS_OK
        );
        let ranges = [1.0f32; 360];
        let scan = scan_of(&ranges);
        let mut a = vxs_action { v: 1.0, w: 1.0 };
        assert_eq!(
            vxs_policy_step(null_mut(), &scan, null(), &mut a),
            VXS_ERR_NULL
        );
        assert_eq!((a.v, a.w), (0.0, 0.0));
        assert_eq!(vxs_policy_step(p, null(), null(), &mut a), VXS_ERR_NULL);
        assert_eq!(vxs_policy_step(p, &scan, null(), null_mut()), VXS_ERR_NULL);
        let no_ranges = vxs_laser_scan {
            ranges: null(),
            ..scan
        };
        assert_eq!(vxs_policy_step(p, &no_ranges, null(), &mut a), VXS_ERR_NULL);
        let none = vxs_laser_scan {
            ranges: null(),
            len: 0,
            ..scan
        };
        assert_eq!(
            vxs_policy_step(p, &none, null(), &mut a),
            VXS_ERR_EMPTY_SCAN
        );
        // A NULL pose for a scan-only model is fine.
        assert_eq!(vxs_policy_step(p, &scan, null(), &mut a), VXS_OK);
        vxs_policy_reset(null_mut());
        vxs_policy_reset(p);
        assert_eq!(vxs_policy_step(p, &scan, null(), &mut a), VXS_OK);
    }
}

#[test]
fn truncated_models() {
    let model = read_aligned(&map_model_path());
    assert!(load(&model).is_ok());
    for len in (0..model.len()).step_by(97).chain([model.len() - 1]) {
        let cut = vxs_runtime::AlignedBytes::from_slice(&model[..len]);
        let s = load(&cut).unwrap_err();
        assert!(
            matches!(s, VXS_ERR_TRUNCATED | VXS_ERR_BAD_MAGIC | VXS_ERR_CRC),
            "cut at {len}: {s:?}"
        );
    }
    assert_eq!(load(&model[..0]).unwrap_err(), VXS_ERR_TRUNCATED);
}

#[test]
fn corrupted_models() {
    let good = std::fs::read(map_model_path()).unwrap();
    for i in (0..good.len()).step_by(61) {
        let mut b = good.clone();
        b[i] ^= 0x40;
        let a = vxs_runtime::AlignedBytes::from(b);
        let s = load(&a).unwrap_err();
        let want = if i < 8 {
            VXS_ERR_BAD_MAGIC
        } else if i < 12 {
            VXS_ERR_VERSION
        } else {
            VXS_ERR_CRC
        };
        assert_eq!(s, want, "flip at {i}");
    }
    // A version the library does not read, behind a valid CRC.
    let mut b = good.clone();
    b[8..12].copy_from_slice(&99u32.to_le_bytes());
    fix_crc(&mut b);
    assert_eq!(
        load(&vxs_runtime::AlignedBytes::from(b)).unwrap_err(),
        VXS_ERR_VERSION
    );
    // Not a model at all.
    let junk = vxs_runtime::AlignedBytes::from(vec![0x55u8; 4096]);
    assert_eq!(load(&junk).unwrap_err(), VXS_ERR_BAD_MAGIC);
}

fn fix_crc(b: &mut [u8]) {
    let n = b.len() - 4;
    let c = vxs_runtime::crc32(&b[..n]);
    b[n..].copy_from_slice(&c.to_le_bytes());
}

#[test]
fn header_flips_behind_a_valid_crc_give_a_status() {
    // The runtime's own checks past the CRC: each flip is rejected with a model-file status
    // or yields a model that loads and steps (a changed weight).
    let good = std::fs::read(map_model_path()).unwrap();
    let model_statuses = [
        VXS_ERR_TRUNCATED,
        VXS_ERR_BAD_MAGIC,
        VXS_ERR_VERSION,
        VXS_ERR_HEADER,
        VXS_ERR_ARCH,
        VXS_ERR_MISSING_TENSOR,
        VXS_ERR_UNEXPECTED_TENSOR,
        VXS_ERR_TENSOR_SHAPE,
        VXS_ERR_TENSOR_PRECISION,
        VXS_ERR_TENSOR_BOUNDS,
        VXS_ERR_MODEL_MISALIGNED,
        VXS_ERR_NON_FINITE_WEIGHT,
    ];
    let mut seen = std::collections::BTreeSet::new();
    for i in 12..good.len().min(1024) {
        let mut b = good.clone();
        b[i] ^= 0xFF;
        fix_crc(&mut b);
        let a = vxs_runtime::AlignedBytes::from(b);
        match load(&a) {
            Ok(_) => {}
            Err(s) => {
                assert!(model_statuses.contains(&s), "flip at {i}: {s:?}");
                seen.insert(s as i32);
            }
        }
    }
    assert!(seen.len() >= 3, "only {seen:?}");
}

#[test]
fn workspace_too_small_or_misaligned() {
    let model = read_aligned(&map_model_path());
    let need = workspace_bytes(&model).unwrap();
    let mut ws = buffer(need + 16);
    let base = ws.as_mut_ptr().cast::<u8>();
    assert_eq!(
        init(&model, base, 0).unwrap_err(),
        VXS_ERR_WORKSPACE_TOO_SMALL
    );
    assert_eq!(
        init(&model, base, need - 1).unwrap_err(),
        VXS_ERR_WORKSPACE_TOO_SMALL
    );
    for off in [1, 2, 4] {
        // SAFETY: inside the buffer.
        let at = unsafe { base.add(off) };
        assert_eq!(
            init(&model, at, need).unwrap_err(),
            VXS_ERR_WORKSPACE_MISALIGNED,
            "offset {off}"
        );
    }
    assert!(init(&model, base, need).is_ok());
    // SAFETY: inside the buffer, 8-aligned, `need` bytes available.
    assert!(init(&model, unsafe { base.add(8) }, need).is_ok());
}

#[test]
fn misaligned_model() {
    let model = std::fs::read(map_model_path()).unwrap();
    let mut shifted = buffer(model.len() + 16);
    let bytes = shifted.as_mut_ptr().cast::<u8>();
    for off in [1usize, 2, 3, 4] {
        // SAFETY: inside the buffer, which has 16 spare bytes.
        let m = unsafe {
            let at = bytes.add(off);
            std::ptr::copy_nonoverlapping(model.as_ptr(), at, model.len());
            std::slice::from_raw_parts(at, model.len())
        };
        let r = load(m);
        if off % VXS_MODEL_ALIGN == 0 {
            assert!(r.is_ok(), "offset {off}: {r:?}");
        } else {
            assert_eq!(r.unwrap_err(), VXS_ERR_MODEL_MISALIGNED, "offset {off}");
        }
    }
}

#[test]
fn workspace_overlapping_the_model() {
    let model = std::fs::read(map_model_path()).unwrap();
    let need = workspace_bytes(&vxs_runtime::AlignedBytes::from_slice(&model)).unwrap();
    let mut buf = buffer(model.len() + need + 64);
    let base = buf.as_mut_ptr().cast::<u8>();
    // SAFETY: the model is copied to the buffer's start; the workspace starts inside it.
    let (m, ws) = unsafe {
        std::ptr::copy_nonoverlapping(model.as_ptr(), base, model.len());
        (std::slice::from_raw_parts(base, model.len()), base.add(64))
    };
    assert_eq!(init(m, ws, need).unwrap_err(), VXS_ERR_OVERLAP);
}

#[test]
fn bad_scans() {
    let s = stepper(&scan_model_path());
    let ranges = [1.5f32; 360];
    let good = scan_of(&ranges);
    assert_eq!(step(s.p, &good, None), VXS_OK);
    let empty = vxs_laser_scan { len: 0, ..good };
    assert_eq!(step(s.p, &empty, None), VXS_ERR_EMPTY_SCAN);
    for inc in [0.0f32, -0.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let bad = vxs_laser_scan {
            angle_increment: inc,
            ..good
        };
        assert_eq!(step(s.p, &bad, None), VXS_ERR_BAD_SCAN, "increment {inc}");
    }
    for min in [f32::NAN, f32::INFINITY] {
        let bad = vxs_laser_scan {
            angle_min: min,
            ..good
        };
        assert_eq!(step(s.p, &bad, None), VXS_ERR_BAD_SCAN, "angle_min {min}");
    }
    let huge = vxs_laser_scan {
        len: usize::MAX / 2,
        ..good
    };
    assert_eq!(step(s.p, &huge, None), VXS_ERR_BAD_SCAN);
    // Misaligned ranges.
    let words = [0u32; 400];
    let odd = vxs_laser_scan {
        // SAFETY: inside `words`; never read (rejected first).
        ranges: unsafe { words.as_ptr().cast::<u8>().add(1).cast::<f32>() },
        len: 360,
        ..good
    };
    assert_eq!(step(s.p, &odd, None), VXS_ERR_MISALIGNED_POINTER);
    // NaN, infinities, negatives and out-of-range values are valid input (REP 117).
    for fill in [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        -3.0,
        0.0,
        1e30,
        f32::MIN_POSITIVE,
    ] {
        let r = [fill; 360];
        assert_eq!(step(s.p, &scan_of(&r), None), VXS_OK, "ranges {fill}");
    }
    let mixed: Vec<f32> = (0..997)
        .map(|i| match i % 4 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => 0.7,
            _ => f32::NEG_INFINITY,
        })
        .collect();
    assert_eq!(step(s.p, &scan_of(&mixed), None), VXS_OK);
    // NaN range limits make every range invalid: still a defined step.
    let nan_limits = vxs_laser_scan {
        range_min: f32::NAN,
        range_max: f32::NAN,
        ..good
    };
    assert_eq!(step(s.p, &nan_limits, None), VXS_OK);
    // One beam is enough.
    let one = [2.0f32];
    assert_eq!(step(s.p, &scan_of(&one), None), VXS_OK);
}

#[test]
fn map_model_needs_a_pose() {
    let s = stepper(&map_model_path());
    let ranges = [2.0f32; 360];
    let scan = scan_of(&ranges);
    assert_eq!(step(s.p, &scan, None), VXS_ERR_POSE_REQUIRED);
    assert_eq!(step(s.p, &scan, Some(&POSE)), VXS_OK);
    // A non-finite pose adds nothing to the map; not an error.
    let lost = vxs_pose2d {
        x: f32::NAN,
        y: f32::INFINITY,
        yaw: f32::NAN,
    };
    assert_eq!(step(s.p, &scan, Some(&lost)), VXS_OK);
    // The scan-only model ignores any pose.
    let s2 = stepper(&scan_model_path());
    assert_eq!(step(s2.p, &scan, Some(&lost)), VXS_OK);
}

#[test]
fn arguments_inside_the_workspace_and_foreign_policies() {
    let model = read_aligned(&map_model_path());
    let need = workspace_bytes(&model).unwrap();
    let mut ws = buffer(need);
    let base = ws.as_mut_ptr().cast::<u8>();
    let p = init(&model, base, need).unwrap();
    let ranges = [2.0f32; 360];
    let scan = scan_of(&ranges);
    // SAFETY: `need / 2` rounded down to 16 is inside the workspace (the runtime's f32 region); these
    // pointers are only compared, never dereferenced, by the library.
    unsafe {
        let inside = base.add((need / 2) & !15);
        let mut a = vxs_action { v: 1.0, w: 1.0 };
        assert_eq!(
            vxs_policy_step(p, &scan, &POSE, inside.cast()),
            VXS_ERR_OVERLAP
        );
        assert_eq!(
            vxs_policy_step(p, inside.cast(), &POSE, &mut a),
            VXS_ERR_OVERLAP
        );
        assert_eq!(
            vxs_policy_step(p, &scan, inside.cast(), &mut a),
            VXS_ERR_OVERLAP
        );
        let in_ws = vxs_laser_scan {
            ranges: inside.cast(),
            len: 4,
            ..scan
        };
        assert_eq!(vxs_policy_step(p, &in_ws, &POSE, &mut a), VXS_ERR_OVERLAP);
        // Misaligned pose and output.
        let words = [0u32; 8];
        let odd = words.as_ptr().cast::<u8>().add(1);
        assert_eq!(
            vxs_policy_step(p, &scan, odd.cast(), &mut a),
            VXS_ERR_MISALIGNED_POINTER
        );
        assert_eq!(
            vxs_policy_step(p, &scan, &POSE, odd.cast_mut().cast()),
            VXS_ERR_MISALIGNED_POINTER
        );
        assert_eq!(
            vxs_policy_step(p, odd.cast_mut().cast(), &POSE, &mut a),
            VXS_ERR_MISALIGNED_POINTER
        );
        assert_eq!(vxs_policy_step(p, &scan, &POSE, &mut a), VXS_OK);
        // A zeroed buffer, and a misaligned pointer, are not policies.
        let mut zeros = buffer(4096);
        let fake = zeros.as_mut_ptr().cast::<vxs_policy>();
        assert_eq!(
            vxs_policy_step(fake, &scan, &POSE, &mut a),
            VXS_ERR_BAD_POLICY
        );
        assert_eq!((a.v, a.w), (0.0, 0.0));
        vxs_policy_reset(fake);
        // A copy of a live policy's workspace is not a policy (its pointers lead back).
        let mut copy = buffer(need);
        std::ptr::copy_nonoverlapping(base, copy.as_mut_ptr().cast::<u8>(), need);
        let moved = copy.as_mut_ptr().cast::<vxs_policy>();
        assert_eq!(
            vxs_policy_step(moved, &scan, &POSE, &mut a),
            VXS_ERR_BAD_POLICY
        );
        let odd_policy = zeros.as_mut_ptr().cast::<u8>().add(4).cast::<vxs_policy>();
        assert_eq!(
            vxs_policy_step(odd_policy, &scan, &POSE, &mut a),
            VXS_ERR_MISALIGNED_POINTER
        );
    }
}

#[test]
fn status_strings_for_any_value() {
    let text = |s: i32| {
        let p = vxs_status_str(s);
        assert!(!p.is_null());
        // SAFETY: the library returns static NUL-terminated strings.
        unsafe { CStr::from_ptr(p) }.to_str().unwrap().to_owned()
    };
    assert_eq!(text(0), "ok");
    let mut all = std::collections::BTreeSet::new();
    for s in 1..=VXS_ERR_INTERNAL as i32 {
        let t = text(s);
        assert!(t != "unknown status" && !t.is_empty(), "{s}");
        all.insert(t);
    }
    assert_eq!(all.len(), VXS_ERR_INTERNAL as usize, "one text per status");
    for s in [
        -1,
        VXS_ERR_INTERNAL as i32 + 1,
        1000,
        i32::MIN,
        i32::MAX,
        VXS_STATUS_MAX as i32,
    ] {
        assert_eq!(text(s), "unknown status", "{s}");
    }
}
