//! SAC and TD3 baselines (Arch::TINY): updates on a fixed batch lower the losses, targets
//! follow Polyak averaging (TD3's only every `policy_delay` updates), a tiny run on Simple
//! writes its files, resumes bit-exactly and loads as `--policy checkpoint:DIR`.

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use std::path::PathBuf;
use std::sync::Arc;
use vxs_runtime::Arch;
use vxs_trainer::baselines::{
    detect, resolve_config, Algo, OffPolicyTrainer, Sac, Td3, Transitions,
};
use vxs_trainer::config::{SacConfig, Td3Config};
use vxs_trainer::nn::ConvOps;
use vxs_trainer::policy::PolicyContext;
use vxs_trainer::rng::{normal, seeded};
use vxs_trainer::sim::{BuiltinEnv, Env, EnvConfig, World, START_CLEARANCE};
use vxs_trainer::trained::policy_from_spec;

const B: usize = 16;

/// A fixed batch: smooth random scans, random actions, rewards that depend on the action
/// (so Q has something to fit), one terminal and one masked pair.
fn batch() -> Transitions {
    let dev = Device::Cpu;
    let mut rng = seeded(11);
    let noise = normal(&mut rng, (B, 360), &dev).unwrap();
    let obs = ((noise * 0.1).unwrap() + 0.5)
        .unwrap()
        .clamp(0.0, 1.0)
        .unwrap();
    let next = obs.roll(3, 1).unwrap();
    let action = normal(&mut rng, (B, 2), &dev).unwrap().tanh().unwrap();
    let reward = action.sum(1).unwrap();
    let mut cont = vec![1f32; B];
    cont[0] = 0.0;
    let mut mask = vec![1f32; B];
    mask[1] = 0.0;
    Transitions {
        obs,
        action,
        reward,
        next_obs: next,
        cont: Tensor::new(cont, &dev).unwrap(),
        mask: Tensor::new(mask, &dev).unwrap(),
        valid: (B - 1) as f64,
    }
}

fn scalar(t: &Tensor) -> f64 {
    t.to_scalar::<f32>().unwrap() as f64
}

fn var(vm: &VarMap, name: &str) -> Vec<f32> {
    vm.data().lock().unwrap()[name]
        .as_tensor()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

fn close(a: &[f32], b: &[f32]) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-6 * (1.0 + y.abs()))
}

#[test]
fn sac_updates_lower_critic_and_actor_losses_on_a_fixed_batch() {
    let t = batch();
    let cfg = SacConfig {
        critic_lr: 1e-3,
        actor_lr: 1e-3,
        ..SacConfig::default()
    };
    let vm = VarMap::new();
    let mut sac = Sac::new(&Arch::TINY, &cfg, ConvOps::PLAIN, &vm, &mut seeded(1)).unwrap();
    // Same RNG seed for both measurements: same target actions.
    let before = scalar(&sac.critic_loss(&t, &mut seeded(5)).unwrap());
    let mut rng = seeded(2);
    for _ in 0..30 {
        sac.critic_step(&t, &mut rng).unwrap().unwrap();
    }
    let after = scalar(&sac.critic_loss(&t, &mut seeded(5)).unwrap());
    assert!(after < 0.5 * before, "critic loss {before} -> {after}");

    // With the critics fixed, actor steps lower the actor loss (same noise for both).
    let ed = sac.encoder().forward(&t.obs).unwrap().detach();
    let a0 = scalar(&sac.actor_loss(&ed, &t, &mut seeded(9)).unwrap().0);
    for _ in 0..30 {
        sac.actor_step(&ed, &t, &mut seeded(9)).unwrap().unwrap();
    }
    let a1 = scalar(&sac.actor_loss(&ed, &t, &mut seeded(9)).unwrap().0);
    assert!(a1 < a0, "actor loss {a0} -> {a1}");
}

#[test]
fn td3_updates_lower_critic_and_actor_losses_on_a_fixed_batch() {
    let t = batch();
    let cfg = Td3Config {
        critic_lr: 1e-3,
        actor_lr: 1e-3,
        ..Td3Config::default()
    };
    let vm = VarMap::new();
    let mut td3 = Td3::new(&Arch::TINY, &cfg, ConvOps::PLAIN, &vm, &mut seeded(1)).unwrap();
    let before = scalar(&td3.critic_loss(&t, &mut seeded(5)).unwrap());
    let mut rng = seeded(2);
    let mut ed = None;
    for _ in 0..30 {
        ed = Some(td3.critic_step(&t, &mut rng).unwrap().unwrap().0);
    }
    let after = scalar(&td3.critic_loss(&t, &mut seeded(5)).unwrap());
    assert!(after < 0.5 * before, "critic loss {before} -> {after}");
    let ed = ed.unwrap();
    let a0 = scalar(&td3.actor_loss(&t).unwrap());
    for _ in 0..30 {
        td3.actor_step(&ed, &t).unwrap().unwrap();
    }
    let a1 = scalar(&td3.actor_loss(&t).unwrap());
    assert!(a1 < a0, "actor loss {a0} -> {a1}");
}

#[test]
fn sac_targets_follow_polyak_after_every_update() {
    use vxs_trainer::baselines::Agent;
    let t = batch();
    let cfg = SacConfig {
        tau: 0.1,
        ..SacConfig::default()
    };
    let vm = VarMap::new();
    let mut sac = Sac::new(&Arch::TINY, &cfg, ConvOps::PLAIN, &vm, &mut seeded(1)).unwrap();
    let mut rng = seeded(3);
    for (online, target) in [
        ("sac.q1.fc0.weight", "sac.q1_target.fc0.weight"),
        ("sac.enc.conv1.weight", "sac.enc_target.conv1.weight"),
    ] {
        assert_eq!(
            var(&vm, online),
            var(&vm, target),
            "targets start as copies"
        );
    }
    for _ in 0..2 {
        let old: Vec<Vec<f32>> = ["sac.q1_target.fc0.weight", "sac.enc_target.conv1.weight"]
            .iter()
            .map(|n| var(&vm, n))
            .collect();
        sac.update(&t, &mut rng).unwrap();
        for (k, (online, target)) in [
            ("sac.q1.fc0.weight", "sac.q1_target.fc0.weight"),
            ("sac.enc.conv1.weight", "sac.enc_target.conv1.weight"),
        ]
        .iter()
        .enumerate()
        {
            let on = var(&vm, online);
            let want: Vec<f32> = on
                .iter()
                .zip(&old[k])
                .map(|(o, t)| 0.1 * o + 0.9 * t)
                .collect();
            let got = var(&vm, target);
            assert!(close(&got, &want), "{target}");
            assert_ne!(got, old[k], "{target} moved");
        }
    }
}

#[test]
fn td3_actor_and_targets_move_only_every_policy_delay_updates() {
    use vxs_trainer::baselines::Agent;
    let t = batch();
    let cfg = Td3Config {
        tau: 0.1,
        policy_delay: 2,
        ..Td3Config::default()
    };
    let vm = VarMap::new();
    let mut td3 = Td3::new(&Arch::TINY, &cfg, ConvOps::PLAIN, &vm, &mut seeded(1)).unwrap();
    let mut rng = seeded(3);
    let names = [
        "td3.actor.fc0.weight",
        "td3.actor_target.fc0.weight",
        "td3.q1_target.out.weight",
        "td3.enc_target.fc.weight",
    ];
    let snap = |vm: &VarMap| -> Vec<Vec<f32>> { names.iter().map(|n| var(vm, n)).collect() };
    let s0 = snap(&vm);
    let q0 = var(&vm, "td3.q1.out.weight");
    td3.update(&t, &mut rng).unwrap();
    assert_ne!(
        var(&vm, "td3.q1.out.weight"),
        q0,
        "the critic moves every update"
    );
    assert_eq!(snap(&vm), s0, "update 1: actor and targets unchanged");
    td3.update(&t, &mut rng).unwrap();
    assert_eq!(td3.critic_updates(), 2);
    let s2 = snap(&vm);
    assert_ne!(s2[0], s0[0], "update 2: the actor moved");
    for (k, (online, _)) in [
        ("td3.actor.fc0.weight", 1),
        ("td3.q1.out.weight", 2),
        ("td3.enc.fc.weight", 3),
    ]
    .iter()
    .enumerate()
    {
        let slot = k + 1;
        let on = var(&vm, online);
        let want: Vec<f32> = on
            .iter()
            .zip(&s0[slot])
            .map(|(o, t)| 0.1 * o + 0.9 * t)
            .collect();
        assert!(close(&s2[slot], &want), "{}", names[slot]);
    }
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-baselines-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn simple() -> (Arc<World>, EnvConfig) {
    let map = BuiltinEnv::Simple.load_map().unwrap();
    let world = World::new(Arc::new(map), START_CLEARANCE).unwrap();
    let cfg = EnvConfig {
        max_steps: 60,
        ..EnvConfig::default()
    };
    (Arc::new(world), cfg)
}

fn weights(t: &OffPolicyTrainer) -> Vec<(String, Vec<f32>)> {
    let data = t.varmap().data().lock().unwrap();
    let mut v: Vec<(String, Vec<f32>)> = data
        .iter()
        .map(|(k, x)| {
            (
                k.clone(),
                x.as_tensor().flatten_all().unwrap().to_vec1().unwrap(),
            )
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

fn tiny_run_checkpoints_and_resumes_bit_exactly(algo: Algo) {
    let (world, env) = simple();
    let cfg = resolve_config("debug", None).unwrap();
    assert_eq!(cfg.arch, Arch::TINY);
    assert_eq!(cfg.off_policy.checkpoint_every, 128);
    let (a, b) = (
        tmpdir(&format!("{}-a", algo.name())),
        tmpdir(&format!("{}-b", algo.name())),
    );

    let mut full = OffPolicyTrainer::new(cfg.clone(), algo).unwrap();
    full.run(world.clone(), env, &a, |_| {}).unwrap();
    assert_eq!(full.counters.env_steps, 256);
    assert!(full.counters.updates > 50, "{:?}", full.counters);
    for f in [
        "checkpoint/checkpoint.json",
        "log.jsonl",
        "curves.png",
        "config.toml",
    ] {
        assert!(a.join(f).is_file(), "{f}");
    }
    let log = std::fs::read_to_string(a.join("log.jsonl")).unwrap();
    assert_eq!(log.matches("\"kind\":\"eval\"").count(), 2, "{log}");
    assert!(log.contains("\"kind\":\"update\""));

    let mut half = cfg.clone();
    half.off_policy.total_steps = 128;
    let mut first = OffPolicyTrainer::new(half, algo).unwrap();
    first.run(world.clone(), env, &b, |_| {}).unwrap();
    drop(first);
    // A crash after 192 steps whose last checkpoint is the one at 128: run on, then put the
    // 128-step checkpoint back. What the lost stretch logged must not survive the resume.
    let kept = b.join("checkpoint-128");
    copy_dir(&b.join("checkpoint"), &kept);
    let mut lost = OffPolicyTrainer::resume(&b).unwrap();
    lost.config.off_policy.total_steps = 192;
    lost.run(world.clone(), env, &b, |_| {}).unwrap();
    drop(lost);
    std::fs::remove_dir_all(b.join("checkpoint")).unwrap();
    std::fs::rename(&kept, b.join("checkpoint")).unwrap();
    let mut resumed = OffPolicyTrainer::resume(&b).unwrap();
    resumed.config.off_policy.total_steps = 256;
    resumed.run(world, env, &b, |_| {}).unwrap();
    assert_eq!(resumed.counters, full.counters);
    assert!(
        weights(&resumed) == weights(&full),
        "resume is not bit-exact"
    );
    let blog = std::fs::read_to_string(b.join("log.jsonl")).unwrap();
    assert_eq!(blog.matches("\"kind\":\"resume\"").count(), 2, "{blog}");
    assert!(
        blog.len() > log.len(),
        "the lost stretch's records are in the file"
    );
    assert_eq!(
        vxs_trainer::run_log::records(&blog),
        vxs_trainer::run_log::records(&log),
        "the surviving records of the interrupted run are the uninterrupted run's"
    );

    // The run loads as a policy and acts deterministically within the limits.
    assert_eq!(detect(&a), Some(algo));
    let spec = format!("checkpoint:{}", a.display());
    let mut p = policy_from_spec(&spec).unwrap();
    let (world, env) = simple();
    let mut e = Env::new(world, env).unwrap();
    let obs = e.reset(4).unwrap();
    let x = p.act(&obs, &PolicyContext::from_env(&e)).unwrap();
    let y = p.act(&obs, &PolicyContext::from_env(&e)).unwrap();
    assert_eq!(x, y);
    assert!(
        (0.0..=0.5).contains(&x[0]) && (-1.0..=1.0).contains(&x[1]),
        "{x:?}"
    );
    // A DREAMer-VXS-style or missing directory is not taken for a baseline.
    assert_eq!(detect(&b.join("nope")), None);
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn sac_tiny_run_checkpoints_and_resumes_bit_exactly() {
    tiny_run_checkpoints_and_resumes_bit_exactly(Algo::Sac);
}

#[test]
fn td3_tiny_run_checkpoints_and_resumes_bit_exactly() {
    tiny_run_checkpoints_and_resumes_bit_exactly(Algo::Td3);
}

/// Pairs cut from the episode replay: real transitions keep their action, reward and
/// termination; pairs across two stored episodes (or the wrap-around) are masked out.
#[test]
fn transitions_from_replay_mask_episode_boundaries_and_keep_terminals() {
    use vxs_trainer::replay::{Episode, Replay};
    let scan = |r: f32| vec![r; 360];
    let mut replay = Replay::new(360, 100);
    let mut a = Episode::new(&scan(1.0));
    for k in 1..=3 {
        a.push([0.1 * k as f32, 0.0], k as f32, &scan(1.0 + 0.1 * k as f32))
            .unwrap();
    }
    a.set_terminated(true);
    let mut b = Episode::new(&scan(2.0));
    for k in 1..=2 {
        b.push(
            [-0.1 * k as f32, 0.5],
            10.0 + k as f32,
            &scan(2.0 + 0.1 * k as f32),
        )
        .unwrap();
    }
    replay.add(a).unwrap();
    replay.add(b).unwrap();
    let batch = replay
        .sample(200, 2, 5.0, &mut seeded(4), &Device::Cpu)
        .unwrap();
    let t = Transitions::from_batch(&batch).unwrap();
    let first = |x: &Tensor| -> Vec<f32> {
        let v: Vec<Vec<f32>> = x.to_vec2().unwrap();
        v.iter().map(|r| (r[0] * 50.0).round() / 10.0).collect()
    };
    let (o, o2) = (first(&t.obs), first(&t.next_obs));
    let act: Vec<Vec<f32>> = t.action.to_vec2().unwrap();
    let rew: Vec<f32> = t.reward.to_vec1().unwrap();
    let cont: Vec<f32> = t.cont.to_vec1().unwrap();
    let mask: Vec<f32> = t.mask.to_vec1().unwrap();
    let mut seen_masked = 0;
    for i in 0..200 {
        // Real transitions step 0.1 m within an episode (1.x or 2.x).
        let real = (o2[i] - o[i] - 0.1).abs() < 1e-3 && o[i].floor() == o2[i].floor();
        assert_eq!(mask[i] == 1.0, real, "pair {} -> {}", o[i], o2[i]);
        if !real {
            seen_masked += 1;
            continue;
        }
        let k = ((o2[i] - o2[i].floor()) * 10.0).round();
        if o[i] < 2.0 {
            assert_eq!((act[i][0] * 10.0).round(), k);
            assert_eq!(rew[i], k);
            assert_eq!(cont[i] == 0.0, k == 3.0, "only the collision step ends");
        } else {
            assert_eq!((act[i][0] * -10.0).round(), k);
            assert_eq!(rew[i], 10.0 + k);
            assert_eq!(cont[i], 1.0, "truncation bootstraps");
        }
    }
    assert!(seen_masked > 0 && seen_masked < 200);
    assert_eq!(t.valid, (200 - seen_masked) as f64);
}
