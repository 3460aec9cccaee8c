//! Format stability: a committed MICRO int8 file must load through `include_model!` and equal
//! what the writer produces today. If this fails after an intended format change, bump
//! `FORMAT_VERSION` and regenerate with `VXS_REGEN=1 cargo test -p vxs-runtime --test runtime_format`.

mod common;

use vxs_runtime::format::{FORMAT_VERSION, MAGIC};
use vxs_runtime::{Heads, Model, ModelWriter, Policy, Precision};

static FIXTURE: &[u8] = vxs_runtime::include_model!("data/micro_int8.vxs");

fn fresh() -> Vec<u8> {
    let mut w = ModelWriter::random(common::MICRO, Heads::ALL, 21).unwrap();
    w.set_precision(Precision::Int8);
    w.to_bytes().unwrap()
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
