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
    assert_eq!(version(FIXTURE_V2), 2);
    assert_eq!(FIXTURE_V2, &fresh_at(Precision::Int4G64)[..]);
    let m = Model::from_bytes(FIXTURE_V2).unwrap();
    assert_eq!(m.precision(), Precision::Int4G64);
    let mut ws = vec![0.0; m.workspace_len()];
    let mut p = Policy::new(&m, &mut ws).unwrap();
    assert!(p.step(&[2.0; 360], None).is_ok());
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
    assert_eq!(
        Model::from_bytes(&a).err(),
        Some(Error::Version(LATEST_FORMAT_VERSION + 1))
    );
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
    let r = p.step_report(&[2.0; 360], None).unwrap();
    assert!(r.surprise.is_some() && r.reward.is_some() && r.cont.is_some());
}

#[test]
fn map_models_are_version_3_need_a_pose_and_refuse_an_older_label() {
    let arch = vxs_runtime::Arch {
        inputs: vxs_runtime::Inputs::ScanMap,
        ..common::MICRO
    };
    let bytes = ModelWriter::random(arch, Heads::ALL, 4)
        .unwrap()
        .to_bytes()
        .unwrap();
    assert_eq!(version(&bytes), 3);
    // Scan-only files keep the older header (and version) byte for byte.
    assert_eq!(version(&fresh()), FORMAT_VERSION);
    let a = AlignedBytes::from(bytes.clone());
    let m = Model::from_bytes(&a).unwrap();
    assert_eq!(m.arch().inputs, vxs_runtime::Inputs::ScanMap);
    assert!(m.workspace_len() > vxs_runtime::workspace_len(&common::MICRO));
    let mut ws = vec![0.0; m.workspace_len()];
    let mut p = Policy::new(&m, &mut ws).unwrap();
    assert_eq!(p.step(&[2.0; 360], None).err(), Some(Error::PoseRequired));
    let pose = vxs_runtime::Pose2 {
        x: 0.0,
        y: 0.0,
        yaw: 0.0,
    };
    assert!(p.step(&[2.0; 360], Some(&pose)).is_ok());
    // The scan went into the map: cells near the robot are known now.
    let map = p.map().unwrap();
    assert_eq!(
        map.cell(5, 0),
        vxs_runtime::mapper::CellState::Free,
        "a 2 m return leaves the cells before it free"
    );
    // A version-3 file relabelled as version 2 is not misread as a scan-only model.
    let mut old = bytes.clone();
    old[8..12].copy_from_slice(&2u32.to_le_bytes());
    let n = old.len() - 4;
    let c = crc32(&old[..n]);
    old[n..].copy_from_slice(&c.to_le_bytes());
    let a = AlignedBytes::from(old);
    assert!(Model::from_bytes(&a).is_err());
    // And the error for a newer file names both versions.
    let msg = Error::Version(7).to_string();
    assert!(
        msg.contains('7') && msg.contains(&LATEST_FORMAT_VERSION.to_string()),
        "{msg}"
    );
}

#[test]
fn shielded_models_are_version_3_and_stop_before_a_wall() {
    let arch = vxs_runtime::Arch {
        shield: true,
        ..common::MICRO
    };
    let bytes = ModelWriter::random(arch, Heads::NONE, 5)
        .unwrap()
        .to_bytes()
        .unwrap();
    assert_eq!(version(&bytes), 3);
    let a = AlignedBytes::from(bytes);
    let m = Model::from_bytes(&a).unwrap();
    assert!(m.arch().shield);
    let mut ws = vec![0.0; m.workspace_len()];
    let mut p = Policy::new(&m, &mut ws).unwrap();
    // A wall 0.35 m ahead: whatever the random network wants, the robot does not advance.
    let mut wall = [5.0f32; 360];
    for d in 0..30 {
        wall[d] = 0.35;
        wall[359 - d] = 0.35;
    }
    for _ in 0..5 {
        let act = p.step(&wall, None).unwrap();
        assert_eq!(act.v, 0.0);
        assert_eq!(act.normalized[0], -1.0);
    }
    // In the open the cap is off: the same weights without the shield act the same.
    p.reset();
    let open = p.step(&[5.0; 360], None).unwrap();
    let b = ModelWriter::random(common::MICRO, Heads::NONE, 5)
        .unwrap()
        .to_bytes()
        .unwrap();
    let b = AlignedBytes::from(b);
    let m2 = Model::from_bytes(&b).unwrap();
    let mut ws2 = vec![0.0; m2.workspace_len()];
    let mut q = Policy::new(&m2, &mut ws2).unwrap();
    assert_eq!(q.step(&[5.0; 360], None).unwrap(), open);
}
