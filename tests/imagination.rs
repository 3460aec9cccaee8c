//! `agent::imagination_quality` on a tiny checkpoint: the windows line up with the real
//! episode (their rewards add up to the episode's return) and the first imagined action is
//! the one the robot took.

mod export_support;

use export_support::{tiny_checkpoint, tmpdir};
use vxs_trainer::agent::imagination_quality::evaluate;
use vxs_trainer::episode::{run_episode, EnvSpec};
use vxs_trainer::sim::BuiltinEnv;
use vxs_trainer::trained::LearnedPolicy;

fn env() -> vxs_trainer::sim::Env {
    EnvSpec::builtin(BuiltinEnv::Complex, 60).build().unwrap()
}

#[test]
fn windows_cover_the_real_episode_and_start_from_the_real_action() {
    let dir = tmpdir("imagination");
    tiny_checkpoint(&dir, 5, true, |_| {});
    let mut policy = LearnedPolicy::load(&dir).unwrap();
    let seeds = [100_000u64, 100_001];

    // H = 1, every step: the windows' real rewards are the episode's rewards, and the open
    // loop (real action) and the policy (actor on the same posterior state) agree.
    let r1 = evaluate(&mut policy, &mut env(), &seeds, 1, 1).unwrap();
    for (i, &seed) in seeds.iter().enumerate() {
        let (m, _) = run_episode(&mut env(), &mut policy, seed).unwrap();
        let ws: Vec<_> = r1.windows.iter().filter(|w| w.episode == i).collect();
        assert_eq!(ws.len(), m.steps, "one window per step");
        let sum: f64 = ws.iter().map(|w| w.real_extrinsic).sum();
        assert!(
            (sum - m.ret).abs() < 1e-3 * m.ret.abs().max(1.0),
            "{sum} vs {}",
            m.ret
        );
    }
    for w in &r1.windows {
        assert!(w.real_total.is_finite() && w.pred_open_loop.is_finite());
        assert!(
            (w.pred_open_loop - w.pred_policy).abs() <= 1e-4 * w.pred_policy.abs().max(1.0),
            "{w:?}"
        );
    }

    // H = 15, stride 5: starts 0, 5, ... while a full window fits; the two predictions differ.
    let r15 = evaluate(&mut policy, &mut env(), &seeds, 15, 5).unwrap();
    for w in &r15.windows {
        assert_eq!(w.start % 5, 0);
    }
    assert!(r15
        .windows
        .iter()
        .any(|w| w.pred_open_loop != w.pred_policy));
    assert_eq!(r15.open_loop_vs_total.n, r15.windows.len());
    let _ = std::fs::remove_dir_all(&dir);
}
