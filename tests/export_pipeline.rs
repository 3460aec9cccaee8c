//! End to end: a tiny checkpoint trained here -> export at f32 / int8 / int4 / int4g64 -> the runtime's
//! step sequence against candle's `LearnedPolicy::step_trace` -> `inspect` round trip ->
//! `--policy runtime:FILE` drives the simulator like the float policy -> the closed-loop
//! comparison runs.
//!
//! Bounds (Arch::TINY: layers 5 to 32 inputs wide, the worst case for integer weights; the
//! sequences are 150 steps, so the bounds include recurrent drift):
//! - f32 file: every layer output within 1e-4 relative (max |diff| / max |float|);
//! - int8 (default plan): every layer's relative RMS error <= 0.1, the largest action error
//!   <= 0.3 of the normalised [-1, 1] range, at most 10 % of steps differing by more than 5 %
//!   of the range, and no drift: h's error over steps 100-150 is at most twice that of
//!   steps 1-10;
//! - int4 (default plan): relative RMS <= 0.6 on every layer, at most 60 % of steps
//!   differing by more than 5 % (TINY at int4 is not usable; the test pins where it stands);
//! - errors grow f32 < int8 < int4.

mod export_support;

use export_support::{tiny_checkpoint, tmpdir};
use vxs_export::calibration::RolloutSpec;
use vxs_export::compare::{compare, table, CompareSpec};
use vxs_export::{export, inspect, report, CalibrationSource, HeadSet, PrecisionPlan};
use vxs_runtime::{crc32, tensor_specs, Precision};
use vxs_trainer::episode::{run_episode, EnvSpec};
use vxs_trainer::sim::BuiltinEnv;
use vxs_trainer::trained::policy_from_spec;

fn calibration(sequences: usize, steps: usize) -> CalibrationSource {
    CalibrationSource::Sim(RolloutSpec {
        env: BuiltinEnv::Complex,
        drive: "random".into(),
        sequences,
        steps,
        seed: 500,
    })
}

#[test]
fn export_at_each_precision_matches_the_float_policy_and_inspects_back() {
    let dir = tmpdir("pipeline");
    tiny_checkpoint(&dir, 10, true, |_| {});
    let mut action_rms = Vec::new();
    for p in [
        Precision::F32,
        Precision::Int8,
        Precision::Int4,
        Precision::Int4G64,
    ] {
        let plan = PrecisionPlan::with_defaults(p);
        let e = export(&dir, &plan, HeadSet::All, &calibration(4, 150)).unwrap();
        let text = report(&e);
        println!("{text}");
        let v = e.verification.as_ref().unwrap();
        assert_eq!(v.sequences, 4);
        assert!(v.steps >= 400, "{} steps", v.steps);
        assert!(v.drift.len() >= 100, "longest sequence {}", v.drift.len());
        match p {
            Precision::F32 => {
                for (name, l) in v.layers() {
                    assert!(l.rel_max() <= 1e-4, "{name}: rel max {}", l.rel_max());
                }
                assert_eq!(v.command.over_5pct, 0);
            }
            Precision::Int8 => {
                for (name, l) in v.layers() {
                    assert!(l.rel_rms() <= 0.1, "{name}: rel RMS {}", l.rel_rms());
                }
                assert!(v.action.max_abs <= 0.3, "action max {}", v.action.max_abs);
                assert!(v.command.frac_over_5pct() <= 0.1);
                let early = v.drift.rel_rms(1, 10).unwrap();
                let late = v.drift.rel_rms(100, 150).unwrap();
                assert!(late <= 2.0 * early, "h drift {early} -> {late}");
            }
            _ => {
                for (name, l) in v.layers() {
                    assert!(l.rel_rms() <= 0.6, "{name}: rel RMS {}", l.rel_rms());
                }
                assert!(v.command.frac_over_5pct() <= 0.6);
            }
        }
        action_rms.push(v.action.rel_rms());

        // inspect round trip, from the file on disk.
        let path = dir.join(format!("model-{p:?}.vxs"));
        std::fs::write(&path, &e.bytes).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let i = inspect(&bytes).unwrap();
        let n = bytes.len();
        assert_eq!(i.crc, crc32(&bytes[..n - 4]));
        assert!(
            i.text.contains("CRC-32") && i.text.contains("ok"),
            "{}",
            i.text
        );
        let arch = vxs_trainer::config::Config::preset("debug").unwrap().arch;
        let specs = tensor_specs(&arch, vxs_runtime::Heads::ALL);
        assert_eq!(i.tensors.len(), specs.len());
        for (name, shape) in &specs {
            let t = i.tensors.iter().find(|t| &t.0 == name).unwrap();
            let want = if shape.len() == 1 {
                Precision::F32
            } else {
                plan.precision_of(name)
            };
            assert_eq!(t.3, want, "{name}");
            assert!(i.text.contains(name.as_str()));
        }
    }
    assert!(
        action_rms[0] < action_rms[1] && action_rms[1] < action_rms[2],
        "{action_rms:?}"
    );

    // Calibration from the checkpoint's replay buffer works too.
    let e = export(
        &dir,
        &PrecisionPlan::with_defaults(Precision::F32),
        HeadSet::Policy,
        &CalibrationSource::Replay {
            sequences: 2,
            steps: 60,
        },
    )
    .unwrap();
    let v = e.verification.unwrap();
    assert_eq!(v.sequences, 2);
    assert!(v.worst_rel_max() <= 1e-4);

    // `--policy runtime:FILE` drives the simulator like the float policy does.
    let f32_file = dir.join("model-F32.vxs");
    let args = EnvSpec::builtin(BuiltinEnv::Complex, 100);
    let mut env = args.build().unwrap();
    let mut float = policy_from_spec(&format!("checkpoint:{}", dir.display())).unwrap();
    let mut file = policy_from_spec(&format!("runtime:{}", f32_file.display())).unwrap();
    assert_eq!(file.name(), "runtime:model-F32.vxs");
    for seed in [3, 4] {
        let (a, _) = run_episode(&mut env, float.as_mut(), seed).unwrap();
        let (b, _) = run_episode(&mut env, file.as_mut(), seed).unwrap();
        assert_eq!(a.steps, b.steps);
        assert_eq!(a.collision, b.collision);
        assert!(
            (a.path_length_m - b.path_length_m).abs() <= 1e-3 * (1.0 + a.path_length_m),
            "{} vs {}",
            a.path_length_m,
            b.path_length_m
        );
    }

    // The closed-loop table runs (the 20-seed report needs a trained agent).
    let rows = compare(
        &dir,
        &CompareSpec {
            env: BuiltinEnv::Complex,
            episodes: 2,
            seed: 0,
            max_steps: 40,
            precisions: vec![Precision::F32, Precision::Int8],
        },
    )
    .unwrap();
    let t = table("tiny", &rows);
    println!("{t}");
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0].name, "float");
    assert!(rows[0].differs.iter().all(|&d| d == 0.0));
    assert!(rows[1].differs.iter().all(|&d| d == 0.0), "f32 file");
    assert_eq!(rows[1].summary.episodes.len(), 2);
    assert!(t.contains("int8-file"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Paper-size network (world model trained for 2 updates on a small batch, actor
/// He-initialised): the figures quoted in docs/deployment.md. Slow (about a minute):
/// `cargo test -p dreamer-vxs --test export_pipeline paper -- --ignored --nocapture`.
#[test]
#[ignore]
fn paper_size_export_figures() {
    let dir = tmpdir("paper");
    export_support::checkpoint(&dir, "paper", 2, true, |c| {
        c.train.batch = 4;
        c.train.seq_len = 8;
    });
    for p in [Precision::F32, Precision::Int8, Precision::Int4] {
        for plan in [PrecisionPlan::with_defaults(p), PrecisionPlan::uniform(p)] {
            let e = export(&dir, &plan, HeadSet::Policy, &calibration(4, 120)).unwrap();
            println!("{}", report(&e));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Writes the tiny test checkpoint to `$VXS_TINY_CHECKPOINT` for trying the CLI by hand
/// (docs/deployment.md): `VXS_TINY_CHECKPOINT=/tmp/tiny cargo test -p dreamer-vxs --test
/// export_pipeline make_tiny -- --ignored`.
#[test]
#[ignore]
fn make_tiny_checkpoint() {
    let dir = std::env::var("VXS_TINY_CHECKPOINT").expect("set VXS_TINY_CHECKPOINT=DIR");
    tiny_checkpoint(std::path::Path::new(&dir), 10, true, |_| {});
}
