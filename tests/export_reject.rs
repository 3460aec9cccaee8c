//! The exporter and the runtime refuse what they cannot use, with an error and never a
//! panic: missing or damaged checkpoints, architectures the runtime cannot run, corrupted
//! and truncated model files.

mod export_support;

use export_support::{tiny_checkpoint, tmpdir};
use vxs_export::convert::{read_checkpoint, writer};
use vxs_export::{export, inspect, CalibrationSource, ExportError, HeadSet, PrecisionPlan};
use vxs_runtime::{AlignedBytes, Model, Precision};

fn no_calibration() -> CalibrationSource {
    CalibrationSource::Replay {
        sequences: 0,
        steps: 0,
    }
}

#[test]
fn missing_corrupt_and_unsupported_checkpoints_are_errors() {
    let plan = PrecisionPlan::with_defaults(Precision::Int8);
    let root = tmpdir("reject");
    let missing = export(
        &root.join("nothing"),
        &plan,
        HeadSet::Policy,
        &no_calibration(),
    );
    assert!(
        matches!(missing, Err(ExportError::MissingCheckpoint(_))),
        "{:?}",
        missing.err()
    );

    // A modified weight file is reported as corrupt (size/hash check).
    let ok = root.join("ok");
    tiny_checkpoint(&ok, 1, true, |_| {});
    let meta = vxs_trainer::checkpoint::Checkpoint::read_meta(&ok).unwrap();
    let wpath = ok.join(&meta.model.name);
    let mut w = std::fs::read(&wpath).unwrap();
    let k = w.len() - 10;
    w[k] ^= 1;
    std::fs::write(&wpath, &w).unwrap();
    let e = export(&ok, &plan, HeadSet::Policy, &no_calibration())
        .err()
        .unwrap();
    assert!(matches!(e, ExportError::Checkpoint(_)), "{e}");
    assert!(e.to_string().contains("corrupt"), "{e}");

    // No recurrent state: the runtime only runs the GRU.
    let nr = root.join("no_recurrent");
    tiny_checkpoint(&nr, 1, true, |c| c.world_model.no_recurrent = true);
    let e = read_checkpoint(&nr, HeadSet::Policy).err().unwrap();
    assert!(matches!(e, ExportError::Unsupported(_)), "{e}");
    assert!(e.to_string().contains("no-recurrent"), "{e}");

    // Deterministic model: the policy exports, the prior (surprise) does not.
    let det = root.join("deterministic");
    tiny_checkpoint(&det, 1, true, |c| c.world_model.deterministic = true);
    assert!(read_checkpoint(&det, HeadSet::Policy).is_ok());
    let e = read_checkpoint(&det, HeadSet::All).err().unwrap();
    assert!(matches!(e, ExportError::Unsupported(_)), "{e}");

    // A world-model-only checkpoint has no actor.
    let wm = root.join("wm_only");
    tiny_checkpoint(&wm, 1, false, |_| {});
    let e = read_checkpoint(&wm, HeadSet::Policy).err().unwrap();
    assert!(e.to_string().contains("no actor"), "{e}");

    // An override naming a tensor the file does not have is a usage error.
    let good = root.join("good");
    tiny_checkpoint(&good, 1, true, |_| {});
    let mut p = PrecisionPlan::with_defaults(Precision::Int8);
    p.keep("prior.fc0.weight=f32").unwrap();
    let e = export(&good, &p, HeadSet::Policy, &no_calibration())
        .err()
        .unwrap();
    assert!(matches!(e, ExportError::Usage(_)), "{e}");
    assert!(p.keep("enc.fc.bias=f32").is_err());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn corrupted_and_truncated_model_files_are_rejected_by_the_runtime() {
    let dir = tmpdir("reject-file");
    tiny_checkpoint(&dir, 1, true, |_| {});
    let src = read_checkpoint(&dir, HeadSet::All).unwrap();
    for p in [Precision::F32, Precision::Int8, Precision::Int4] {
        let bytes = writer(&src, &PrecisionPlan::with_defaults(p))
            .unwrap()
            .to_bytes()
            .unwrap();
        assert!(Model::from_bytes(&AlignedBytes::from_slice(&bytes)).is_ok());
        // Every truncation through the header, then every 13th length (the runtime's own
        // tests cover every length).
        for len in (0..bytes.len()).filter(|l| *l < 512 || l % 13 == 0) {
            let a = AlignedBytes::from_slice(&bytes[..len]);
            assert!(Model::from_bytes(&a).is_err(), "{p:?} truncated to {len}");
        }
        // A flipped bit anywhere (every 7th byte, all bits in turn).
        for (k, at) in (0..bytes.len()).step_by(7).enumerate() {
            let mut b = bytes.clone();
            b[at] ^= 1 << (k % 8);
            let a = AlignedBytes::from_slice(&b);
            assert!(Model::from_bytes(&a).is_err(), "{p:?} byte {at} flipped");
        }
        // inspect names the CRC mismatch.
        let mut b = bytes.clone();
        let mid = b.len() / 2;
        b[mid] ^= 0x10;
        let e = inspect(&b).err().unwrap().to_string();
        assert!(e.contains("CRC-32 mismatch"), "{e}");
        assert!(inspect(&bytes[..bytes.len() - 1]).is_err());
        assert!(inspect(&[]).is_err());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
