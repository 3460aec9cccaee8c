//! The runtime against the plain-loop reference in `common.rs`, on seeded random weights.

mod common;

use common::{rel_err, scans, Reference};
use vxs_runtime::{Arch, Heads, Imagined, Model, ModelWriter, Policy, Precision};

/// Runs `steps` steps of runtime and reference side by side; returns the largest relative
/// error of (action, h, z) and of (surprise, reward, cont), and the largest absolute
/// action error.
fn compare(arch: Arch, p: Precision, steps: usize, seed: u64) -> (f32, f32, f32) {
    let w = {
        let mut w = ModelWriter::random(arch, Heads::ALL, seed).unwrap();
        w.set_precision(p);
        w
    };
    let bytes = w.to_aligned().unwrap();
    let model = Model::from_bytes(&bytes).unwrap();
    let mut ws = vec![0.0; model.workspace_len()];
    let mut policy = Policy::new(&model, &mut ws).unwrap();
    let r = Reference::new(&w);
    let mut h = vec![0.0; arch.deter as usize];
    let (mut e_state, mut e_heads, mut e_act) = (0.0f32, 0.0f32, 0.0f32);
    for scan in scans(seed as u32, steps, arch.beams as usize) {
        let want = r.step(&h, &scan);
        let got = policy.step_report(&scan, None).unwrap();
        e_act = e_act.max(
            got.action
                .normalized
                .iter()
                .zip(&want.action)
                .fold(0.0, |m, (a, b)| m.max((a - b).abs())),
        );
        e_state = e_state
            .max(rel_err(&got.action.normalized, &want.action))
            .max(rel_err(policy.latent(), &want.z))
            .max(rel_err(policy.posterior().1, &want.post_std))
            .max(rel_err(policy.deter(), &want.h_next));
        let heads = [
            (got.surprise.unwrap(), want.surprise.unwrap()),
            (got.reward.unwrap(), want.reward.unwrap()),
            (got.cont.unwrap(), want.cont.unwrap()),
        ];
        for (g, w) in heads {
            e_heads = e_heads.max(rel_err(&[g], &[w]));
        }
        // Robot units follow from the normalised action.
        let v = (want.action[0] + 1.0) / 2.0 * arch.v_max;
        assert!((got.action.v - v).abs() <= 1e-5 + 0.5 * arch.v_max * e_act);
        h = want.h_next;
    }
    (e_state, e_heads, e_act)
}

#[test]
fn tiny_f32_matches_reference() {
    let (state, heads, _) = compare(Arch::TINY, Precision::F32, 12, 1);
    eprintln!("tiny f32: state rel err {state:.2e}, heads rel err {heads:.2e}");
    assert!(state <= 1e-5, "state rel err {state}");
    assert!(heads <= 1e-5, "heads rel err {heads}");
}

#[test]
fn paper_f32_matches_reference() {
    let (state, heads, _) = compare(Arch::PAPER, Precision::F32, 3, 2);
    eprintln!("paper f32: state rel err {state:.2e}, heads rel err {heads:.2e}");
    assert!(state <= 1e-5, "state rel err {state}");
    assert!(heads <= 1e-5, "heads rel err {heads}");
}

/// Quantised files against the f32 reference. Bounds (max |a - a_ref| over the normalised
/// action in [-1, 1]) are those stated in docs/runtime.md.
#[test]
fn quantized_action_error_is_bounded() {
    for (arch, name, steps) in [(Arch::TINY, "tiny", 12), (Arch::PAPER, "paper", 3)] {
        let (_, _, e8) = compare(arch, Precision::Int8, steps, 3);
        let (_, _, e4) = compare(arch, Precision::Int4, steps, 3);
        let (_, _, e64) = compare(arch, Precision::Int4G64, steps, 3);
        eprintln!(
            "{name}: max |action - f32 reference|: int8 {e8:.4}, int4 {e4:.4}, int4g64 {e64:.4}"
        );
        assert!(e8 <= 0.02, "{name} int8 action error {e8}");
        assert!(e4 <= 0.10, "{name} int4 action error {e4}");
        assert!(e64 <= 0.10, "{name} int4g64 action error {e64}");
    }
}

#[test]
fn imagination_matches_reference() {
    let arch = Arch::TINY;
    let w = ModelWriter::random(arch, Heads::ALL, 5).unwrap();
    let bytes = w.to_aligned().unwrap();
    let model = Model::from_bytes(&bytes).unwrap();
    let mut ws = vec![0.0; model.workspace_len()];
    let mut policy = Policy::new(&model, &mut ws).unwrap();
    let r = Reference::new(&w);
    let scan = &scans(9, 1, 360)[0];
    policy.step(scan, None).unwrap();
    let h = policy.deter().to_vec();
    let mut out = [Imagined::default(); 5];
    policy.imagine(&mut out).unwrap();
    assert_eq!(policy.deter(), &h[..], "imagination must not touch h");
    let want = r.imagine(&h, 5);
    for (g, (rw, c, a)) in out.iter().zip(want) {
        assert!(rel_err(&[g.reward, g.cont], &[rw, c]) <= 1e-5);
        assert!(rel_err(&g.action, &a) <= 1e-5);
    }
}

#[test]
fn reset_restarts_the_episode() {
    let arch = Arch::TINY;
    let w = ModelWriter::random(arch, Heads::NONE, 6).unwrap();
    let bytes = w.to_aligned().unwrap();
    let model = Model::from_bytes(&bytes).unwrap();
    let mut ws = vec![0.0; model.workspace_len()];
    let mut policy = Policy::new(&model, &mut ws).unwrap();
    let s = scans(4, 3, 360);
    let first: Vec<_> = s.iter().map(|x| policy.step(x, None).unwrap()).collect();
    policy.reset();
    let again: Vec<_> = s.iter().map(|x| policy.step(x, None).unwrap()).collect();
    assert_eq!(first, again);
    // The recurrence matters: the second step differs from a fresh first step on the same scan.
    policy.reset();
    let fresh = policy.step(&s[1], None).unwrap();
    assert_ne!(fresh, first[1]);
    // Heads the file lacks are an error, not a silent default.
    assert_eq!(
        policy.imagine(&mut [Imagined::default()]),
        Err(vxs_runtime::Error::MissingHead)
    );
    let rep = policy.step_report(&s[0], None).unwrap();
    assert_eq!((rep.surprise, rep.reward, rep.cont), (None, None, None));
}

/// Larger sample of the quantisation error (several seeds); run by hand:
/// `cargo test -p vxs-runtime --release --test runtime_reference -- --ignored --nocapture`.
#[test]
#[ignore]
fn quantized_action_error_survey() {
    for (arch, name, steps) in [(Arch::TINY, "tiny", 12), (Arch::PAPER, "paper", 4)] {
        for p in [Precision::Int8, Precision::Int4, Precision::Int4G64] {
            let errs: Vec<f32> = (10..16)
                .map(|seed| compare(arch, p, steps, seed).2)
                .collect();
            let mean = errs.iter().sum::<f32>() / errs.len() as f32;
            let max = errs.iter().fold(0.0f32, |m, &e| m.max(e));
            eprintln!("survey {name} {p:?}: mean of per-seed max |da| {mean:.4}, max {max:.4}");
        }
    }
}
