//! Format stability: a committed MICRO int8 file must load through `include_model!` and equal
//! what the writer produces today. If this fails after an intended format change, bump
//! `FORMAT_VERSION` and regenerate with `VXS_REGEN=1 cargo test -p vxs-runtime --test runtime_format`.

mod common;

use vxs_runtime::format::{FORMAT_VERSION, LATEST_FORMAT_VERSION, MAGIC};
use vxs_runtime::{crc32, AlignedBytes, Error, Heads, Model, ModelWriter, Policy, Precision};

static FIXTURE: &[u8] = vxs_runtime::include_model!("data/micro_int8.vxs");
/// A version-2 file (`Precision::Int4G64`), committed when version 2 was introduced.
static FIXTURE_V2: &[u8] = vxs_runtime::include_model!("data/micro_int4g64.vxs");

fn fresh_at(p: Precision) -> Vec<u8> {
    let mut w = ModelWriter::random(common::MICRO, Heads::ALL, 21).unwrap();
    w.set_precision(p);
    w.to_bytes().unwrap()
}

fn fresh() -> Vec<u8> {
    fresh_at(Precision::Int8)
}

fn version(b: &[u8]) -> u32 {
    u32::from_le_bytes(b[8..12].try_into().unwrap())
}

#[test]
fn version_2_file_loads_and_matches_the_writer() {
    if std::env::var_os("VXS_REGEN").is_some() {
        std::fs::write(
            concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/micro_int4g64.vxs"),
            fresh_at(Precision::Int4G64),
        )
        .unwrap();
        return;
    }
    assert_eq!(version(FIXTURE_V2), LATEST_FORMAT_VERSION);
    assert_eq!(FIXTURE_V2, &fresh_at(Precision::Int4G64)[..]);
    let m = Model::from_bytes(FIXTURE_V2).unwrap();
    assert_eq!(m.precision(), Precision::Int4G64);
    let mut ws = vec![0.0; m.workspace_len()];
    let mut p = Policy::new(&m, &mut ws).unwrap();
    assert!(p.step(&[2.0; 360]).is_ok());
    // Only files that need version 2 say so; a version-1 label on it is refused.
    assert_eq!(version(&fresh_at(Precision::Int4)), FORMAT_VERSION);
    let mut relabeled = FIXTURE_V2.to_vec();
    relabeled[8..12].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    let n = relabeled.len() - 4;
    let c = crc32(&relabeled[..n]);
    relabeled[n..].copy_from_slice(&c.to_le_bytes());
    let a = AlignedBytes::from(relabeled);
    assert_eq!(Model::from_bytes(&a).err(), Some(Error::TensorPrecision));
    // And an unknown future version is refused.
    let mut future = FIXTURE_V2.to_vec();
    future[8..12].copy_from_slice(&(LATEST_FORMAT_VERSION + 1).to_le_bytes());
    let c = crc32(&future[..n]);
    future[n..].copy_from_slice(&c.to_le_bytes());
    let a = AlignedBytes::from(future);
    assert_eq!(Model::from_bytes(&a).err(), Some(Error::Version));
}

#[test]
fn committed_file_loads_and_matches_the_writer() {
    if std::env::var_os("VXS_REGEN").is_some() {
        std::fs::write(
            concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/micro_int8.vxs"),
            fresh(),
        )
        .unwrap();
        return;
    }
    assert_eq!(
        FIXTURE.as_ptr() as usize % 16,
        0,
        "include_model! must align"
    );
    assert_eq!(&FIXTURE[..8], &MAGIC);
    assert_eq!(
        u32::from_le_bytes(FIXTURE[8..12].try_into().unwrap()),
        FORMAT_VERSION
    );
    assert_eq!(FIXTURE, &fresh()[..], "format or writer output changed");
    let m = Model::from_bytes(FIXTURE).unwrap();
    assert_eq!(m.arch(), &common::MICRO);
    assert_eq!(m.precision(), Precision::Int8);
    let mut ws = vec![0.0; m.workspace_len()];
    let mut p = Policy::new(&m, &mut ws).unwrap();
    let r = p.step_report(&[2.0; 360]).unwrap();
    assert!(r.surprise.is_some() && r.reward.is_some() && r.cont.is_some());
}
