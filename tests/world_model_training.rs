//! World-model training on synthetic rooms (Arch::TINY): the loss falls, runs are
//! deterministic, checkpoints round-trip and resume exactly, damage is reported, NaN losses
//! never reach the weights.

use candle_core::{Device, Tensor};
use std::path::PathBuf;
use vxs_trainer::checkpoint::{Checkpoint, CheckpointError};
use vxs_trainer::config::Config;
use vxs_trainer::rng::seeded;
use vxs_trainer::wm::synthetic::SyntheticRoom;
use vxs_trainer::wm::{Batch, TrainError, UpdateReport, WmTrainer};

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-wm-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn debug_config(seed: u64) -> Config {
    let mut c = Config::preset("debug").unwrap();
    c.seed = seed;
    c.train.batch = 8;
    c.train.seq_len = 10;
    c.world_model.adam.lr = 2e-3;
    c
}

fn trainer_with_data(seed: u64, episodes: usize) -> WmTrainer {
    let mut t = WmTrainer::new(debug_config(seed), &Device::Cpu).unwrap();
    let mut room = SyntheticRoom::new(t.config.arch, 6.0, 4.0);
    room.max_steps = 30;
    let mut rng = seeded(seed + 1000);
    let eps = (0..episodes).map(|_| room.episode(&mut rng)).collect();
    t.add_episodes(eps).unwrap();
    t
}

fn weights(t: &WmTrainer) -> Vec<(String, Vec<f32>)> {
    let data = t.varmap.data().lock().unwrap();
    let mut v: Vec<(String, Vec<f32>)> = data
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                v.as_tensor().flatten_all().unwrap().to_vec1().unwrap(),
            )
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

fn applied(r: UpdateReport) -> std::collections::BTreeMap<String, f64> {
    match r {
        UpdateReport::Applied { terms, .. } => terms,
        UpdateReport::Skipped => panic!("update skipped"),
    }
}

#[test]
fn reconstruction_error_halves_on_a_fixed_dataset() {
    let mut t = trainer_with_data(1, 6);
    let eval = t
        .replay
        .sample(8, 10, 5.0, &mut seeded(99), &Device::Cpu)
        .unwrap();
    let before = t.model.loss(&eval, None).unwrap().terms["metric/recon_mse"];
    for _ in 0..40 {
        applied(t.update().unwrap());
    }
    let out = t.model.loss(&eval, None).unwrap();
    let after = out.terms["metric/recon_mse"];
    assert!(after < 0.5 * before, "recon MSE {before} -> {after}");
    for k in [
        "loss/recon",
        "loss/kl",
        "loss/reward",
        "loss/cont",
        "loss/total",
    ] {
        assert!(out.terms[k].is_finite(), "{k}");
    }
}

#[test]
fn same_seed_same_run() {
    let run = |seed| {
        let mut t = trainer_with_data(seed, 3);
        let terms: Vec<f64> = (0..3)
            .map(|_| applied(t.update().unwrap())["loss/total"])
            .collect();
        (terms, weights(&t))
    };
    let (a, wa) = run(5);
    let (b, wb) = run(5);
    assert_eq!(a, b);
    assert_eq!(wa, wb);
    let (c, _) = run(6);
    assert_ne!(a, c);
}

#[test]
fn checkpoint_round_trip_and_resume_equality() {
    let dir = tmpdir("resume");
    // Straight run: 4 updates.
    let mut straight = trainer_with_data(7, 3);
    for _ in 0..4 {
        applied(straight.update().unwrap());
    }
    // Same run stopped after 2, saved, resumed, 2 more.
    let mut first = trainer_with_data(7, 3);
    for _ in 0..2 {
        applied(first.update().unwrap());
    }
    first.save(&dir).unwrap();
    let w_saved = weights(&first);
    drop(first);
    let mut resumed = WmTrainer::resume(&dir, &Device::Cpu).unwrap();
    assert_eq!(weights(&resumed), w_saved, "round trip");
    assert_eq!(resumed.counters.updates, 2);
    assert_eq!(resumed.replay.transitions(), straight.replay.transitions());
    for _ in 0..2 {
        applied(resumed.update().unwrap());
    }
    assert_eq!(
        weights(&resumed),
        weights(&straight),
        "resume continues exactly"
    );
    // Saving again replaces the generation and leaves one set of data files.
    resumed.save(&dir).unwrap();
    let n = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with("model.g")
        })
        .count();
    assert_eq!(n, 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn corrupt_or_mismatched_checkpoint_is_a_clear_error() {
    let dir = tmpdir("corrupt");
    let t = trainer_with_data(8, 2);
    let meta = t.save(&dir).unwrap();
    // Flip one byte in the weights.
    let p = dir.join(&meta.model.name);
    let mut bytes = std::fs::read(&p).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&p, &bytes).unwrap();
    let err = WmTrainer::resume(&dir, &Device::Cpu)
        .err()
        .expect("must fail");
    assert!(
        matches!(err, TrainError::Checkpoint(CheckpointError::Corrupt { .. })),
        "{err}"
    );
    assert!(err.to_string().contains("corrupt"), "{err}");
    // Garbage metadata.
    std::fs::write(dir.join("checkpoint.json"), b"{ not json").unwrap();
    assert!(matches!(
        Checkpoint::load(&dir, &Device::Cpu),
        Err(CheckpointError::Corrupt { .. })
    ));
    // A missing directory.
    assert!(matches!(
        Checkpoint::load(&dir.join("nope"), &Device::Cpu),
        Err(CheckpointError::Io { .. })
    ));
    // Weights from another architecture.
    let dir2 = tmpdir("mismatch");
    let t = trainer_with_data(8, 2);
    t.save(&dir2).unwrap();
    let ck = Checkpoint::load(&dir2, &Device::Cpu).unwrap();
    let mut cfg = Config::preset("debug").unwrap();
    cfg.arch.embed = 24;
    let other = WmTrainer::new(cfg, &Device::Cpu).unwrap();
    let err = ck.apply_weights(&other.varmap).unwrap_err();
    assert!(matches!(err, CheckpointError::Mismatch(_)), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&dir2).unwrap();
}

#[test]
fn nan_loss_is_skipped_counted_and_stops_when_repeated() {
    let mut t = trainer_with_data(9, 2);
    let good = t
        .replay
        .sample(4, 6, 5.0, &mut seeded(1), &Device::Cpu)
        .unwrap();
    let bad = Batch {
        reward: (good.reward.clone() * f64::NAN).unwrap(),
        ..good.clone()
    };
    let before = weights(&t);
    assert_eq!(t.update_on(&bad).unwrap(), UpdateReport::Skipped);
    assert_eq!(weights(&t), before, "weights untouched");
    assert_eq!(t.counters.nonfinite_skips, 1);
    applied(t.update_on(&good).unwrap());
    let limit = t.config.train.max_nonfinite;
    for _ in 0..limit - 1 {
        assert_eq!(t.update_on(&bad).unwrap(), UpdateReport::Skipped);
    }
    assert!(matches!(t.update_on(&bad), Err(TrainError::NonFinite(n)) if n == limit));
}

#[test]
fn ablations_build_and_train() {
    for (det, norec) in [(true, false), (false, true)] {
        let mut c = debug_config(3);
        c.world_model.deterministic = det;
        c.world_model.no_recurrent = norec;
        c.world_model.beta = 1.0;
        let mut t = WmTrainer::new(c, &Device::Cpu).unwrap();
        let mut room = SyntheticRoom::new(t.config.arch, 5.0, 5.0);
        let mut rng = seeded(4);
        t.add_episodes(vec![room.episode(&mut rng), room.episode(&mut rng)])
            .unwrap();
        let names: Vec<String> = t.varmap.data().lock().unwrap().keys().cloned().collect();
        assert_eq!(names.iter().any(|n| n.starts_with("gru.")), !norec);
        assert_eq!(names.iter().any(|n| n.starts_with("trans.")), norec);
        let terms = applied(t.update().unwrap());
        assert!(terms["loss/total"].is_finite());
    }
}

#[test]
fn observe_imagine_and_curiosity_shapes() {
    let t = trainer_with_data(11, 2);
    let a = t.config.arch;
    let b = t
        .replay
        .sample(3, 7, 5.0, &mut seeded(2), &Device::Cpu)
        .unwrap();
    let wm = &t.model;
    let obs = wm
        .observe(&wm.initial(3).unwrap(), &b, Some(&mut seeded(3)))
        .unwrap();
    assert_eq!(obs.feat().unwrap().dims(), &[3, 7, a.state()]);
    let kl = wm.intrinsic_kl(&b, None).unwrap();
    assert_eq!(kl.dims(), &[3, 7]);
    assert!(kl
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
        .iter()
        .all(|&k| k >= -1e-5));
    let start = obs.last.detach();
    let im = wm
        .imagine(
            &start,
            |s| Tensor::zeros((s.dim(0)?, 2), candle_core::DType::F32, s.device()),
            5,
            Some(&mut seeded(4)),
        )
        .unwrap();
    assert_eq!(im.feat.dims(), &[6, 3, a.state()]);
    assert_eq!(im.actions.dims(), &[5, 3, 2]);
    let pred = wm.open_loop(&b, 2, 5).unwrap();
    assert_eq!(pred.dims(), &[3, 5, 360]);
}

/// The fast conv op (trainer/src/ops) trains the same model as the plain candle op: same
/// seed, same data, a few updates, the loss terms and weights agree to float tolerance.
#[test]
fn fast_conv_op_trains_like_plain() {
    let run = |op: &str| {
        let mut c = debug_config(5);
        c.world_model.conv_op = op.parse().unwrap();
        let mut t = WmTrainer::new(c, &Device::Cpu).unwrap();
        let mut room = SyntheticRoom::new(t.config.arch, 6.0, 4.0);
        room.max_steps = 30;
        let mut rng = seeded(1005);
        let eps = (0..6).map(|_| room.episode(&mut rng)).collect();
        t.add_episodes(eps).unwrap();
        let terms: Vec<_> = (0..3).map(|_| applied(t.update().unwrap())).collect();
        (terms, weights(&t))
    };
    let (plain_terms, plain_w) = run("plain");
    let (fast_terms, fast_w) = run("fast");
    for (p, f) in plain_terms.iter().zip(&fast_terms) {
        for (k, pv) in p {
            let fv = f[k];
            assert!(
                (pv - fv).abs() <= 1e-4 * (1.0 + pv.abs()),
                "{k}: plain {pv} fast {fv}"
            );
        }
    }
    for ((name, p), (_, f)) in plain_w.iter().zip(&fast_w) {
        let max = p
            .iter()
            .zip(f)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(max <= 1e-4, "{name}: max weight difference {max}");
    }
}
