//! No panic on any input: corrupted and truncated files, hostile scans; fixed work per step.

mod common;

use common::MICRO;
use vxs_runtime::format::{Header, HeaderV1, ALIGN, PREAMBLE_LEN};
use vxs_runtime::{
    crc32, AlignedBytes, Arch, Error, Heads, LaserScan, Model, ModelWriter, Policy, Precision,
};

fn micro_file(p: Precision) -> Vec<u8> {
    let mut w = ModelWriter::random(MICRO, Heads::ALL, 21).unwrap();
    w.set_precision(p);
    w.to_bytes().unwrap()
}

fn fix_crc(b: &mut [u8]) {
    let n = b.len() - 4;
    let c = crc32(&b[..n]);
    b[n..].copy_from_slice(&c.to_le_bytes());
}

/// Loads and, when the file is accepted, steps it once: must never panic.
fn exercise(bytes: &[u8]) -> Result<(), Error> {
    let a = AlignedBytes::from_slice(bytes);
    let m = Model::from_bytes(&a)?;
    let mut ws = vec![0.0; m.workspace_len()];
    let mut p = Policy::new(&m, &mut ws)?;
    let scan = vec![1.0; m.arch().beams as usize];
    p.step_report(&scan, None).map(|_| ())
}

#[test]
fn every_flipped_byte_is_rejected() {
    for p in [
        Precision::F32,
        Precision::Int8,
        Precision::Int4,
        Precision::Int4G64,
    ] {
        let good = micro_file(p);
        assert!(exercise(&good).is_ok());
        for i in 0..good.len() {
            let mut b = good.clone();
            b[i] ^= 0xFF;
            assert!(exercise(&b).is_err(), "{p:?}: flip at {i} accepted");
        }
    }
}

#[test]
fn flips_behind_a_valid_crc_never_panic() {
    // With the CRC recomputed the parser's own checks are exercised: header flips must be
    // rejected or yield a valid model; payload flips change weights (then steps still run or
    // report a non-finite weight).
    let good = micro_file(Precision::Int8);
    for i in 0..good.len() - 4 {
        for mask in [0x01u8, 0x80, 0xFF] {
            let mut b = good.clone();
            b[i] ^= mask;
            fix_crc(&mut b);
            let r = exercise(&b);
            if i < 16 {
                assert!(r.is_err(), "preamble flip at {i} accepted");
            }
        }
    }
}

#[test]
fn every_truncation_is_rejected() {
    let v2 = micro_file(Precision::Int4G64);
    for n in 0..v2.len() {
        assert!(exercise(&v2[..n]).is_err(), "v2 truncation to {n} accepted");
    }
    let good = micro_file(Precision::Int4);
    for n in 0..good.len() {
        assert!(exercise(&good[..n]).is_err(), "truncation to {n} accepted");
    }
    let mut longer = good.clone();
    longer.push(0);
    assert!(exercise(&longer).is_err());
}

#[test]
fn header_is_checked_against_the_arch() {
    let good = micro_file(Precision::F32);
    let hl = u32::from_le_bytes(good[12..16].try_into().unwrap()) as usize;
    // The scan-only file has a version-1 header; it is rewritten as version 3 (which records
    // the inputs) so the test can change every field of the architecture.
    let old: HeaderV1 = postcard::from_bytes(&good[PREAMBLE_LEN..PREAMBLE_LEN + hl]).unwrap();
    let header: Header = old.into();
    let rewrite = |h: &Header| -> Vec<u8> {
        // Same payload, new header (offsets stay valid because the payload is unchanged).
        let payload_start = (PREAMBLE_LEN + hl).div_ceil(ALIGN) * ALIGN;
        let mut hb = vec![0u8; 1 << 16];
        let hb = postcard::to_slice(h, &mut hb).unwrap().to_vec();
        let mut out = good[..8].to_vec();
        out.extend_from_slice(&3u32.to_le_bytes());
        out.extend_from_slice(&(hb.len() as u32).to_le_bytes());
        out.extend_from_slice(&hb);
        out.resize(out.len().div_ceil(ALIGN) * ALIGN, 0);
        out.extend_from_slice(&good[payload_start..good.len() - 4]);
        out.extend_from_slice(&[0; 4]);
        fix_crc(&mut out);
        out
    };
    assert!(exercise(&rewrite(&header)).is_ok());
    let mut h = header.clone();
    h.arch.deter = 5;
    assert_eq!(exercise(&rewrite(&h)), Err(Error::TensorShape));
    let mut h = header.clone();
    h.arch.enc_kernels[0] = 4;
    assert!(matches!(exercise(&rewrite(&h)), Err(Error::Arch(_))));
    let mut h = header.clone();
    h.tensors.pop();
    assert_eq!(exercise(&rewrite(&h)), Err(Error::MissingTensor));
    let mut h = header.clone();
    let dup = h.tensors[0];
    h.tensors.push(dup).unwrap();
    assert_eq!(exercise(&rewrite(&h)), Err(Error::UnexpectedTensor));
    let mut h = header.clone();
    h.tensors[1].precision = Precision::Int8;
    assert_eq!(exercise(&rewrite(&h)), Err(Error::TensorPrecision));
    let mut h = header.clone();
    h.tensors[0].offset = u32::MAX - 2;
    assert_eq!(exercise(&rewrite(&h)), Err(Error::TensorBounds));
    let mut h = header.clone();
    h.tensors[0].offset += 2;
    assert_eq!(exercise(&rewrite(&h)), Err(Error::Misaligned));
    let mut h = header.clone();
    h.heads.prior = false;
    assert_eq!(exercise(&rewrite(&h)), Err(Error::UnexpectedTensor));
    let mut h = header;
    h.tensors[0].name = "enc.conv9.weight";
    assert_eq!(exercise(&rewrite(&h)), Err(Error::UnexpectedTensor));
}

#[test]
fn unaligned_bytes_are_an_error_not_a_copy() {
    let good = micro_file(Precision::F32);
    let a = AlignedBytes::from_slice(&[&[0u8][..], &good].concat());
    assert_eq!(Model::from_bytes(&a[1..]).err(), Some(Error::Misaligned));
}

#[test]
fn hostile_scans_give_defined_results_and_fixed_work() {
    for p in [
        Precision::F32,
        Precision::Int8,
        Precision::Int4,
        Precision::Int4G64,
    ] {
        let mut w = ModelWriter::random(Arch::TINY, Heads::ALL, 8).unwrap();
        w.set_precision(p);
        let bytes = w.to_aligned().unwrap();
        let m = Model::from_bytes(&bytes).unwrap();
        let mut ws = vec![0.0; m.workspace_len()];
        let mut pol = Policy::new(&m, &mut ws).unwrap();
        let mut mixed: Vec<f32> = (0..360).map(|i| i as f32 * 0.01).collect();
        for (i, v) in mixed.iter_mut().enumerate().step_by(3) {
            *v = [
                f32::NAN,
                f32::INFINITY,
                f32::NEG_INFINITY,
                -3.0,
                1e38,
                f32::MIN_POSITIVE,
            ][i % 6];
        }
        let cases: Vec<Vec<f32>> = vec![
            vec![f32::NAN; 360],
            vec![f32::INFINITY; 360],
            vec![f32::NEG_INFINITY; 360],
            vec![-1.0; 360],
            vec![f32::MAX; 360],
            vec![0.0; 360],
            mixed,
            common::scans(1, 1, 360).remove(0),
        ];
        let mut macs = Vec::new();
        for c in &cases {
            let before = pol.macs_executed();
            let a = pol.step(c, None).unwrap();
            macs.push(pol.macs_executed() - before);
            assert!(a.normalized.iter().all(|v| v.is_finite() && v.abs() <= 1.0));
            assert!((0.0..=0.5).contains(&a.v) && (-1.0..=1.0).contains(&a.w));
        }
        // Same work whatever the scan, equal to the model's own count.
        assert!(
            macs.iter().all(|&n| n == m.macs_per_step() as u64),
            "{p:?}: {macs:?}"
        );
        // NaN and -inf mean "too close" (0), +inf and huge mean "no return" (max range).
        pol.reset();
        let a_nan = pol.step(&cases[0], None).unwrap();
        pol.reset();
        let a_zero = pol.step(&cases[5], None).unwrap();
        pol.reset();
        let a_ninf = pol.step(&cases[2], None).unwrap();
        assert_eq!(a_nan, a_zero);
        assert_eq!(a_ninf, a_zero);
        pol.reset();
        let a_inf = pol.step(&cases[1], None).unwrap();
        pol.reset();
        let a_max = pol.step(&cases[4], None).unwrap();
        assert_eq!(a_inf, a_max);
        // Wrong lengths are errors and leave the state alone.
        let h = pol.deter().to_vec();
        for n in [0, 1, 359, 361, 720] {
            assert_eq!(pol.step(&vec![1.0; n], None), Err(Error::ScanLength));
        }
        assert_eq!(pol.deter(), &h[..]);
    }
}

#[test]
fn workspace_too_small_is_an_error() {
    let w = ModelWriter::random(MICRO, Heads::NONE, 1).unwrap();
    let bytes = w.to_aligned().unwrap();
    let m = Model::from_bytes(&bytes).unwrap();
    assert_eq!(m.workspace_len(), vxs_runtime::workspace_len(&MICRO));
    let mut ws = vec![0.0; m.workspace_len() - 1];
    assert!(matches!(
        Policy::new(&m, &mut ws),
        Err(Error::WorkspaceTooSmall)
    ));
}

#[test]
fn laserscan_resampling_follows_rep117() {
    let deg = std::f32::consts::PI / 180.0;
    // A 270-degree scanner, 0.5 degree steps, starting at -135 degrees.
    let mut ranges = vec![f32::INFINITY; 541];
    ranges[270] = 2.0; // 0 degrees
    ranges[272] = 1.5; // 1 degree -> bin 1
    ranges[268] = 3.0; // -1 degree -> bin 359 (wraps)
    ranges[10] = f32::NAN; // invalid: no reading
    ranges[20] = f32::NEG_INFINITY; // too close: a return at 0 m
    ranges[30] = 0.01; // below range_min: no reading
    ranges[40] = 99.0; // above range_max: no reading
    let scan = LaserScan {
        angle_min: -135.0 * deg,
        angle_increment: 0.5 * deg,
        ranges: &ranges,
        range_min: 0.1,
        range_max: 30.0,
    };
    let mut bins = [0.0f32; 360];
    scan.resample(&mut bins).unwrap();
    assert_eq!(bins[0], 2.0);
    assert_eq!(bins[1], 1.5);
    assert_eq!(bins[359], 3.0);
    // ranges[20] at -125 degrees -> bin 235.
    assert_eq!(bins[235], 0.0);
    // NaN at -130 (bin 230), too-short at -120 (bin 240), too-long at -115 (bin 245): each
    // bin's other beam says no return.
    assert_eq!(bins[230], f32::INFINITY);
    assert_eq!(bins[240], f32::INFINITY);
    assert_eq!(bins[245], f32::INFINITY);
    // Behind the scanner's field of view: unknown.
    assert!(bins[180].is_nan());
    // Minimum of the valid returns in a bin.
    let two = [4.0, 3.0];
    let s2 = LaserScan {
        angle_min: 10.0 * deg,
        angle_increment: 0.2 * deg,
        ranges: &two,
        range_min: 0.0,
        range_max: 10.0,
    };
    s2.resample(&mut bins).unwrap();
    assert_eq!(bins[10], 3.0);
    // Bad angles are an error; any count (including none) is fine.
    let bad = LaserScan {
        angle_min: f32::NAN,
        ..s2
    };
    assert_eq!(bad.resample(&mut bins), Err(Error::BadLaserScan));
    let still = LaserScan {
        angle_increment: 0.0,
        ..s2
    };
    assert_eq!(still.resample(&mut bins), Err(Error::BadLaserScan));
    let none = LaserScan { ranges: &[], ..s2 };
    none.resample(&mut bins).unwrap();
    assert!(bins.iter().all(|b| b.is_nan()));

    // A full-circle LaserScan at one-degree steps equals the beam array.
    let w = ModelWriter::random(Arch::TINY, Heads::NONE, 2).unwrap();
    let bytes = w.to_aligned().unwrap();
    let m = Model::from_bytes(&bytes).unwrap();
    let mut ws = vec![0.0; m.workspace_len()];
    let mut pol = Policy::new(&m, &mut ws).unwrap();
    let beams = common::scans(5, 1, 360).remove(0);
    let a = pol.step(&beams, None).unwrap();
    pol.reset();
    let full = LaserScan {
        angle_min: 0.0,
        angle_increment: deg,
        ranges: &beams,
        range_min: 0.0,
        range_max: 100.0,
    };
    assert_eq!(pol.step_laser(&full, None).unwrap(), a);
}
