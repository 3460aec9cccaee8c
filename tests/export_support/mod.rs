//! Shared by the `export_*` tests: a tiny checkpoint trained in the test.
//!
//! The world model (debug preset, `Arch::TINY`) is trained for a few updates on a few hundred
//! steps of random-walk experience from the simulator; the actor and critic are
//! He-initialised (the agent's own training is not needed to test the export plumbing: the
//! exporter reads whatever weights the checkpoint holds). Seconds.

#![allow(dead_code)]

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use std::path::{Path, PathBuf};
use vxs_trainer::agent::{Actor, Critic};
use vxs_trainer::checkpoint::{Checkpoint, SaveRequest};
use vxs_trainer::config::Config;
use vxs_trainer::episode::EnvSpec;
use vxs_trainer::nn::he_init;
use vxs_trainer::policy::PolicyContext;
use vxs_trainer::replay::Episode;
use vxs_trainer::rng::seeded;
use vxs_trainer::sim::BuiltinEnv;
use vxs_trainer::trained::policy_from_spec;
use vxs_trainer::wm::{normalise_action, UpdateReport, WmTrainer};

/// A fresh, empty temporary directory for `tag`.
pub fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-export-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Random-walk episodes on `env`: `episodes` of at most `steps` transitions.
pub fn random_walk_episodes(env: BuiltinEnv, episodes: usize, steps: usize) -> Vec<Episode> {
    let args = EnvSpec::builtin(env, steps);
    let mut sim = args.build().unwrap();
    let mut walk = policy_from_spec("random").unwrap();
    // Every preset has the same action limits, so the debug arch normalises actions for all.
    let arch = Config::preset("debug").unwrap().arch;
    (0..episodes as u64)
        .map(|seed| {
            let mut obs = sim.reset(seed).unwrap();
            walk.reset(seed);
            let mut ep = Episode::new(&obs);
            loop {
                let a = walk.act(&obs, &PolicyContext::from_env(&sim)).unwrap();
                let s = sim.step(a).unwrap();
                ep.push(normalise_action(a, &arch), s.reward, &s.obs)
                    .unwrap();
                obs = s.obs;
                if s.terminated || s.truncated {
                    ep.set_terminated(s.terminated);
                    break ep;
                }
            }
        })
        .collect()
}

/// Trains the tiny world model for `updates` updates, adds a He-initialised actor and critic
/// (when `actor`), and saves the checkpoint (with its replay buffer) into `dir`. `tweak`
/// edits the config first (ablations).
pub fn tiny_checkpoint(dir: &Path, updates: usize, actor: bool, tweak: impl FnOnce(&mut Config)) {
    checkpoint(dir, "debug", updates, actor, tweak)
}

/// [`tiny_checkpoint`] for any preset (e.g. `paper`, with a small batch set by `tweak`).
pub fn checkpoint(
    dir: &Path,
    preset: &str,
    updates: usize,
    actor: bool,
    tweak: impl FnOnce(&mut Config),
) {
    let dev = Device::Cpu;
    let mut config = Config::preset(preset).unwrap();
    config.seed = 11;
    config.world_model.adam.lr = 2e-3;
    tweak(&mut config);
    let mut t = WmTrainer::new(config, &dev).unwrap();
    t.add_episodes(random_walk_episodes(BuiltinEnv::Complex, 3, 100))
        .unwrap();
    for _ in 0..updates {
        assert!(matches!(t.update().unwrap(), UpdateReport::Applied { .. }));
    }
    let arch = t.config.arch;
    let agent = VarMap::new();
    let vb = VarBuilder::from_varmap(&agent, DType::F32, &dev);
    Actor::new(&arch, vb.pp("actor")).unwrap();
    Critic::new(&arch, vb.pp("critic")).unwrap();
    he_init(&agent, &mut seeded(23)).unwrap();
    if actor {
        let mut all = t.varmap.data().lock().unwrap();
        for (k, v) in agent.data().lock().unwrap().iter() {
            all.insert(k.clone(), v.clone());
        }
    }
    Checkpoint::save(
        dir,
        &SaveRequest {
            config: &t.config,
            varmap: &t.varmap,
            adam: &t.adam,
            replay: Some(&t.replay),
            counters: t.counters,
            rng: &t.rng,
        },
    )
    .unwrap();
}
