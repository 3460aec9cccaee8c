//! The agent's training loop end to end on Simple with the `debug` preset (Arch::TINY, a few
//! hundred steps): it completes, writes a loadable checkpoint and finite losses, and a run
//! interrupted at a checkpoint and resumed ends bit for bit where the uninterrupted run does.

use candle_core::Device;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use vxs_trainer::agent::train::eval_episode_seeds;
use vxs_trainer::agent::AgentTrainer;
use vxs_trainer::checkpoint::Checkpoint;
use vxs_trainer::config::Config;
use vxs_trainer::episode::run_episode;
use vxs_trainer::rng::RngState;
use vxs_trainer::sim::{BuiltinEnv, Env, EnvConfig, World, START_CLEARANCE};
use vxs_trainer::trained::LearnedPolicy;

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-agent-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn world() -> (Arc<World>, EnvConfig) {
    let map = BuiltinEnv::Simple.load_map().unwrap();
    let world = Arc::new(World::new(Arc::new(map), START_CLEARANCE).unwrap());
    let cfg = EnvConfig {
        max_steps: 60,
        ..EnvConfig::default()
    };
    (world, cfg)
}

fn config(total: usize) -> Config {
    let mut c = Config::preset("debug").unwrap();
    c.seed = 4;
    c.train.total_steps = total;
    c.train.checkpoint_every = 150;
    c.train.envs = 2;
    c.agent.eval_every = 150;
    c
}

fn weights(dir: &Path) -> Vec<(String, Vec<f32>)> {
    let ck = Checkpoint::load(dir, &Device::Cpu).unwrap();
    let mut v: Vec<(String, Vec<f32>)> = ck
        .weights
        .iter()
        .chain(ck.optim.iter())
        .map(|(k, t)| (k.clone(), t.flatten_all().unwrap().to_vec1().unwrap()))
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn a_tiny_run_completes_checkpoints_and_resumes_bit_exactly() {
    let (world, env) = world();
    let dev = Device::Cpu;

    // Uninterrupted: 300 steps (checkpoint at 150 and at the end).
    let a = tmpdir("a");
    let mut ta = AgentTrainer::new(config(300), &dev).unwrap();
    ta.run(&world, env, &a, |_| {}).unwrap();
    assert!(ta.wm.counters.env_steps >= 300);
    assert!(ta.wm.counters.updates > 0 && ta.behaviour.actor_adam.steps() > 0);
    assert_eq!(ta.wm.counters.nonfinite_skips, 0);

    // Every training record has finite losses; episodes and an evaluation were logged.
    let log = std::fs::read_to_string(a.join("log.jsonl")).unwrap();
    let recs: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let train: Vec<&serde_json::Value> = recs.iter().filter(|r| r["kind"] == "train").collect();
    assert!(!train.is_empty());
    for r in &train {
        for k in [
            "loss/total",
            "loss/actor",
            "loss/critic",
            "reward/intrinsic",
            "reward/extrinsic",
        ] {
            let v = r[k].as_f64().unwrap_or(f64::NAN);
            assert!(v.is_finite(), "{k} = {v} in {r}");
        }
    }
    assert!(recs.iter().any(|r| r["kind"] == "episode"));
    assert!(recs.iter().any(|r| r["kind"] == "eval"));

    // The checkpoint drives `--policy checkpoint:DIR`.
    let mut p = LearnedPolicy::load(&a).unwrap();
    let scan = [2.0f32; 360];
    let act = p.step_trace(&scan, None).unwrap().action;
    assert!(act.iter().all(|x| x.is_finite() && x.abs() <= 1.0));

    // The periodic evaluation runs the episodes `eval_episode_seeds` lists: the checkpoint's
    // policy run on them one at a time ends them at the same step with the same return (the
    // evaluation batches its envs, so the sums may differ in the last bits).
    let evals = ta.evaluate(&world, env, 3).unwrap();
    let mut single = Env::new(Arc::clone(&world), env).unwrap();
    let seeds = eval_episode_seeds(ta.wm.config.seed, 3);
    assert_eq!(evals.len(), seeds.len());
    for (m, &seed) in evals.iter().zip(&seeds) {
        let (one, _) = run_episode(&mut single, &mut p, seed).unwrap();
        assert_eq!(one.steps, m.steps, "seed {seed}");
        assert!(
            (one.ret - m.ret).abs() <= 1e-3 * m.ret.abs().max(1.0),
            "seed {seed}: {} vs {}",
            one.ret,
            m.ret
        );
    }

    // Interrupted at 150, resumed to 300: identical weights, optimiser moments, RNG, replay.
    let b = tmpdir("b");
    let mut tb = AgentTrainer::new(config(150), &dev).unwrap();
    tb.run(&world, env, &b, |_| {}).unwrap();
    drop(tb);
    let mut tb = AgentTrainer::resume(&b.join("checkpoint"), &dev).unwrap();
    tb.wm.config.train.total_steps = 300;
    tb.run(&world, env, &b, |_| {}).unwrap();
    assert_eq!(ta.wm.counters, tb.wm.counters);
    assert_eq!(RngState::capture(&ta.wm.rng), RngState::capture(&tb.wm.rng));
    assert_eq!(ta.behaviour.return_scale, tb.behaviour.return_scale);
    assert_eq!(ta.wm.replay.transitions(), tb.wm.replay.transitions());
    assert_eq!(
        weights(&a.join("checkpoint")),
        weights(&b.join("checkpoint"))
    );

    // A world-model-only checkpoint cannot be resumed as an agent.
    let c = tmpdir("c");
    let wm_only = vxs_trainer::wm::WmTrainer::new(config(10), &dev).unwrap();
    wm_only.save(&c).unwrap();
    let err = AgentTrainer::resume(&c, &dev)
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("weight") || err.contains("optimiser"), "{err}");
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// `vxs train --resume --replay-capacity N` continues a run with another buffer size: the
/// saved config and the buffer take the new size (a smaller one evicts the oldest episodes),
/// a size below one sequence is refused, and SAC/TD3 refuse the flag.
#[test]
fn a_run_resumes_with_another_replay_capacity() {
    use clap::Parser;
    use vxs_trainer::cli::{run, Cli};
    let d = tmpdir("capacity");
    let out = d.display().to_string();
    let train = |extra: &[&str]| -> Result<(), String> {
        let mut argv = vec![
            "vxs", "train", "--env", "simple", "--preset", "debug", "--seed", "3", "--out", &out,
        ];
        argv.extend_from_slice(extra);
        run(Cli::try_parse_from(argv).map_err(|e| e.to_string())?).map_err(|e| e.to_string())
    };
    train(&["--steps", "128"]).unwrap();
    let before = AgentTrainer::resume(&d.join("checkpoint"), &Device::Cpu).unwrap();
    assert_eq!(before.wm.replay.capacity(), 4096, "the debug preset's");
    assert!(
        before.wm.replay.transitions() > 100,
        "so that 100 must evict"
    );
    train(&["--steps", "192", "--resume", "--replay-capacity", "100"]).unwrap();
    let t = AgentTrainer::resume(&d.join("checkpoint"), &Device::Cpu).unwrap();
    assert!(t.wm.counters.env_steps >= 192, "{:?}", t.wm.counters);
    assert_eq!(t.wm.config.replay.capacity, 100);
    assert_eq!(t.wm.replay.capacity(), 100);
    assert!(t.wm.replay.transitions() <= 100);
    let cfg = std::fs::read_to_string(d.join("config.toml")).unwrap();
    assert!(cfg.contains("capacity = 100\n"), "{cfg}");

    let err = train(&["--resume", "--replay-capacity", "2"]).unwrap_err();
    assert!(err.contains("replay.capacity"), "{err}");
    let after = AgentTrainer::resume(&d.join("checkpoint"), &Device::Cpu).unwrap();
    assert_eq!(
        after.wm.counters, t.wm.counters,
        "the refused call changed nothing"
    );
    let err = train(&["--agent", "sac", "--replay-capacity", "100"]).unwrap_err();
    assert!(err.contains("dreamer only"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// `vxs train --resume --config FILE` is a next stage of the run: FILE is merged over the
/// saved configuration (here a lower actor learning rate and a longer budget), the weights
/// and counters carry on, the best weights kept so far move aside to `best-<env steps>`,
/// and a FILE that would change the network is refused without touching the run.
#[test]
fn a_resume_with_a_config_is_a_next_stage_with_its_own_best() {
    use clap::Parser;
    use vxs_trainer::cli::{run, Cli};
    let d = tmpdir("stage");
    let out = d.display().to_string();
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let train = |extra: &[&str]| -> Result<(), String> {
        let mut argv = vec![
            "vxs",
            "train",
            "--env",
            "simple",
            "--max-steps",
            "60",
            "--preset",
            "debug",
            "--seed",
            "5",
            "--out",
            &out,
        ];
        argv.extend_from_slice(extra);
        run(Cli::try_parse_from(argv).map_err(|e| e.to_string())?).map_err(|e| e.to_string())
    };
    let first = write("first.toml", "[agent]\neval_every = 100\n");
    train(&["--config", &first, "--steps", "200"]).unwrap();
    assert!(
        d.join("best/checkpoint.json").exists(),
        "stage one kept a best"
    );
    let before = AgentTrainer::resume(&d.join("checkpoint"), &Device::Cpu).unwrap();
    let steps = before.wm.counters.env_steps;

    // The run's own overlay again is no new stage: nothing moves.
    train(&["--config", &first, "--steps", "200", "--resume"]).unwrap();
    assert!(d.join("best/checkpoint.json").exists());

    let next = write("next.toml", "[agent.actor_adam]\nlr = 1e-5\n");
    train(&["--config", &next, "--steps", "300", "--resume"]).unwrap();
    let t = AgentTrainer::resume(&d.join("checkpoint"), &Device::Cpu).unwrap();
    assert_eq!(t.wm.config.agent.actor_adam.lr, 1e-5);
    assert_eq!(
        t.wm.config.agent.eval_every, 100,
        "stage one's settings stay"
    );
    assert!(t.wm.counters.env_steps >= 300 && t.wm.counters.updates > before.wm.counters.updates);
    assert!(
        d.join(format!("best-{steps}/checkpoint.json")).exists(),
        "stage one's best moved aside"
    );
    let saved = std::fs::read_to_string(d.join("config.toml")).unwrap();
    let saved = vxs_trainer::config::Config::from_toml(&saved).unwrap();
    assert_eq!(
        saved.agent.actor_adam.lr, 1e-5,
        "the run directory's config says so"
    );

    let wider = write("wider.toml", "[arch]\ndeter = 32\n");
    let err = train(&["--config", &wider, "--steps", "400", "--resume"]).unwrap_err();
    assert!(err.contains("arch"), "{err}");
    let after = AgentTrainer::resume(&d.join("checkpoint"), &Device::Cpu).unwrap();
    assert_eq!(
        after.wm.counters, t.wm.counters,
        "the refused call changed nothing"
    );
    let _ = std::fs::remove_dir_all(&d);
}
