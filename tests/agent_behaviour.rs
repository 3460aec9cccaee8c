//! Behaviour learning: lambda-returns against hand-computed values, and gradients reaching
//! only the networks they should (stop-gradient on the critic's states and targets, the
//! actor's gradient through the dynamics, no optimiser touching the world model).

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use vxs_trainer::agent::{lambda_return, shield_imagined, Behaviour, Imitation};
use vxs_trainer::config::Config;
use vxs_trainer::nn::he_init;
use vxs_trainer::rng::{normal, seeded};
use vxs_trainer::wm::{RssmState, WorldModel};

#[test]
fn lambda_return_matches_a_hand_computed_case() {
    // H = 2, one rollout: r = [1, 2], d = [0.9, 0.5], v = [10, 20, 30].
    //   lambda 0.5: R2 = 30, R1 = 2 + 0.5 (0.5*30 + 0.5*30) = 17,
    //               R0 = 1 + 0.9 (0.5*20 + 0.5*17) = 17.65
    //   lambda 1 (Monte Carlo + bootstrap): R1 = 2 + 0.5*30 = 17, R0 = 1 + 0.9*17 = 16.3
    //   lambda 0 (one-step TD): R1 = 17, R0 = 1 + 0.9*20 = 19
    let dev = Device::Cpu;
    let r = Tensor::new(&[[1f32], [2.0]], &dev).unwrap();
    let d = Tensor::new(&[[0.9f32], [0.5]], &dev).unwrap();
    let v = Tensor::new(&[[10f32], [20.0], [30.0]], &dev).unwrap();
    for (lambda, want) in [
        (0.5, [17.65, 17.0]),
        (1.0, [16.3, 17.0]),
        (0.0, [19.0, 17.0]),
    ] {
        let got: Vec<Vec<f32>> = lambda_return(&r, &d, &v, lambda)
            .unwrap()
            .to_vec2()
            .unwrap();
        for k in 0..2 {
            assert!(
                (got[k][0] as f64 - want[k]).abs() < 1e-5,
                "lambda {lambda} step {k}: {} vs {}",
                got[k][0],
                want[k]
            );
        }
    }
    // Wrong lengths are an error, not a panic.
    assert!(lambda_return(&r, &d, &r, 0.5).is_err());
}

struct Setup {
    varmap: VarMap,
    wm: WorldModel,
    beh: Behaviour,
    start: RssmState,
}

fn setup(slow_critic: bool) -> Setup {
    setup_with(slow_critic, "fast")
}

fn setup_with(slow_critic: bool, conv_op: &str) -> Setup {
    setup_full(slow_critic, conv_op, 0.0)
}

fn setup_full(slow_critic: bool, conv_op: &str, imitation: f64) -> Setup {
    let dev = Device::Cpu;
    let mut cfg = Config::preset("debug").unwrap();
    cfg.agent.imitation = imitation;
    if imitation > 0.0 {
        // A step size at which a few dozen updates show the pull.
        cfg.agent.actor_adam.lr = 3e-3;
    }
    cfg.agent.slow_critic = slow_critic;
    cfg.world_model.conv_op = conv_op.parse().unwrap();
    cfg.agent.horizon = 4;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let wm = WorldModel::new(&cfg.arch, &cfg.world_model, vb.clone()).unwrap();
    let beh = Behaviour::new(&cfg.arch, &cfg.agent, &varmap, vb)
        .unwrap()
        .with_ops(vxs_trainer::wm::conv_op(cfg.world_model.conv_op));
    let mut rng = seeded(11);
    he_init(&varmap, &mut rng).unwrap();
    beh.after_init().unwrap();
    let a = cfg.arch;
    let start = RssmState {
        h: normal(&mut rng, (6, a.deter as usize), &dev).unwrap(),
        z: normal(&mut rng, (6, a.stoch as usize), &dev).unwrap(),
    };
    Setup {
        varmap,
        wm,
        beh,
        start,
    }
}

fn with_grad(varmap: &VarMap, grads: &candle_core::backprop::GradStore) -> Vec<String> {
    let data = varmap.data().lock().unwrap();
    let mut v: Vec<String> = data
        .iter()
        .filter(|(_, var)| {
            grads.get(var.as_tensor()).is_some_and(|g| {
                g.abs()
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap()
                    > 0.0
            })
        })
        .map(|(k, _)| k.clone())
        .collect();
    v.sort();
    v
}

#[test]
fn gradients_reach_only_where_they_should() {
    for slow in [true, false] {
        let s = setup(slow);
        let l = s.beh.losses(&s.wm, &s.start, None, &mut seeded(2)).unwrap();
        assert!(l.terms.values().all(|v| v.is_finite()), "{:?}", l.terms);

        // Critic loss: states and targets are stop-gradient, so only critic.* moves.
        let g = l.critic.backward().unwrap();
        let names = with_grad(&s.varmap, &g);
        assert!(!names.is_empty());
        assert!(names.iter().all(|n| n.starts_with("critic.")), "{names:?}");

        // Actor loss: the gradients flow through the actions and the dynamics, but the
        // model and the value network take part with constant weights, so only actor.*
        // gets any.
        let g = l.actor.backward().unwrap();
        let names = with_grad(&s.varmap, &g);
        assert!(
            names.iter().any(|n| n.starts_with("actor.out")),
            "{names:?}"
        );
        assert!(names.iter().all(|n| n.starts_with("actor.")), "{names:?}");
    }
}

/// The behaviour update imagines through `WorldModel::detached`: the same values and the
/// same gradients for what is fed in (here an action), none for the model's weights.
#[test]
fn a_detached_model_gives_the_same_values_and_input_gradients_and_no_weight_gradients() {
    let s = setup(true);
    let frozen = s.wm.detached();
    let a = s.wm.arch().action as usize;
    let act = candle_core::Var::from_tensor(
        &normal(&mut seeded(5), (6, a), &Device::Cpu)
            .unwrap()
            .tanh()
            .unwrap(),
    )
    .unwrap();
    let mut out = Vec::new();
    for wm in [&s.wm, &frozen] {
        let (next, _) = wm
            .rssm()
            .img_step(&s.start, act.as_tensor(), Some(&mut seeded(3)))
            .unwrap();
        let feat = next.feat().unwrap();
        let y = (wm.reward(&feat).unwrap().sum_all().unwrap()
            + wm.cont_logit(&feat).unwrap().sum_all().unwrap())
        .unwrap();
        let g = y.backward().unwrap();
        let ga: Vec<f32> = g
            .get(act.as_tensor())
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        out.push((y.to_scalar::<f32>().unwrap(), ga, with_grad(&s.varmap, &g)));
    }
    assert_eq!(out[0].0.to_bits(), out[1].0.to_bits());
    assert_eq!(out[0].1, out[1].1);
    assert!(out[0].1.iter().any(|v| *v != 0.0));
    assert!(
        out[0].2.iter().any(|n| n.starts_with("gru.")),
        "{:?}",
        out[0].2
    );
    assert!(out[1].2.is_empty(), "{:?}", out[1].2);
}

fn snapshot(varmap: &VarMap) -> Vec<(String, Vec<f32>)> {
    let data = varmap.data().lock().unwrap();
    let mut v: Vec<(String, Vec<f32>)> = data
        .iter()
        .map(|(k, var)| (k.clone(), var.flatten_all().unwrap().to_vec1().unwrap()))
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn an_update_changes_only_the_actor_and_the_critics() {
    let mut s = setup(true);
    let before = snapshot(&s.varmap);
    let terms = s
        .beh
        .update(&s.wm, &s.start, None, &mut seeded(3))
        .unwrap()
        .expect("finite update");
    assert!(terms["grad/actor"] > 0.0 && terms["grad/critic"] > 0.0);
    let after = snapshot(&s.varmap);
    for ((name, a), (_, b)) in before.iter().zip(after.iter()) {
        let changed = a != b;
        let should = name.starts_with("actor.")
            || name.starts_with("critic.")
            || name.starts_with("critic_target.");
        // Biases start at zero and may stay there if unused; weights must move.
        if should && name.ends_with("weight") {
            assert!(changed, "{name} did not change");
        }
        if !should {
            assert!(!changed, "{name} changed");
        }
    }
    assert!(s.beh.return_scale > 0.0);
}

/// The fast ops (faer linear, fused GRU gates, fused ELU) give the plain candle ops'
/// behaviour losses and gradients: same weights, same start states, same noise.
#[test]
fn fast_ops_give_the_plain_behaviour_losses() {
    let run = |op: &str| {
        let s = setup_with(true, op);
        let l = s.beh.losses(&s.wm, &s.start, None, &mut seeded(2)).unwrap();
        let grads = l.actor.backward().unwrap();
        let data = s.varmap.data().lock().unwrap();
        let mut g: Vec<(String, Vec<f32>)> = data
            .iter()
            .filter_map(|(k, v)| {
                let t = grads.get(v.as_tensor())?;
                Some((k.clone(), t.flatten_all().unwrap().to_vec1().unwrap()))
            })
            .collect();
        g.sort_by(|a, b| a.0.cmp(&b.0));
        (l.terms, g)
    };
    let (plain, gp) = run("plain");
    let (fast, gf) = run("fast");
    assert_eq!(
        plain.keys().collect::<Vec<_>>(),
        fast.keys().collect::<Vec<_>>()
    );
    for (k, p) in &plain {
        let f = fast[k];
        assert!(
            (p - f).abs() <= 1e-4 * (1.0 + p.abs()),
            "{k}: plain {p} fast {f}"
        );
    }
    assert_eq!(gp.len(), gf.len());
    assert!(!gp.is_empty());
    for ((name, p), (_, f)) in gp.iter().zip(&gf) {
        let scale = p.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
        let max = p.iter().zip(f).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            max <= 1e-3 * scale,
            "{name}: max gradient difference {max} (scale {scale})"
        );
    }
}

#[test]
fn the_imitation_term_pulls_the_actor_toward_its_targets() {
    let target = Tensor::new(&[[0.6f32, -0.4]; 6], &Device::Cpu).unwrap();
    let imitation = |s: &Setup| Imitation {
        states: s.start.clone(),
        target: target.clone(),
    };
    let mse = |s: &Setup| -> f32 {
        let mode = s.beh.actor.mode(&s.start.feat().unwrap()).unwrap();
        (mode - &target)
            .unwrap()
            .sqr()
            .unwrap()
            .mean_all()
            .unwrap()
            .to_scalar()
            .unwrap()
    };
    // Off: no term, and the target changes nothing.
    let s = setup_full(true, "fast", 0.0);
    let im = imitation(&s);
    let l = s
        .beh
        .losses(&s.wm, &s.start, Some(&im), &mut seeded(2))
        .unwrap();
    assert!(!l.terms.contains_key("loss/imitation"));
    // On: the term is the mean squared distance of the mode, and updates shrink it.
    let mut s = setup_full(true, "fast", 10.0);
    let im = imitation(&s);
    let before = mse(&s);
    let l = s
        .beh
        .losses(&s.wm, &s.start, Some(&im), &mut seeded(2))
        .unwrap();
    let term = l.terms["loss/imitation"] as f32;
    assert!((term - before).abs() < 1e-5, "{term} vs {before}");
    for k in 0..40 {
        s.beh
            .update(&s.wm, &s.start, Some(&im), &mut seeded(100 + k))
            .unwrap();
    }
    let after = mse(&s);
    assert!(
        after < 0.25 * before,
        "imitation did not pull the actor: {before} -> {after}"
    );
}

#[test]
fn imagined_actions_get_the_shield_cap_of_the_decoded_scan() {
    let s = setup_full(true, "fast", 0.0);
    let arch = *s.wm.arch();
    let feat = s.start.feat().unwrap();
    let n = feat.dim(0).unwrap();
    // Full speed ahead and a slow one, each with a turn.
    let mut rows = vec![];
    for i in 0..n {
        rows.extend([if i % 2 == 0 { 1.0f32 } else { -0.9 }, 0.3]);
    }
    let action = Tensor::from_vec(rows.clone(), (n, 2), &Device::Cpu).unwrap();
    let got: Vec<Vec<f32>> = shield_imagined(&s.wm, &feat, &action)
        .unwrap()
        .to_vec2()
        .unwrap();
    let decoded: Vec<Vec<f32>> = s.wm.decode(&feat).unwrap().to_vec2().unwrap();
    let mut capped = 0;
    for (i, (g, d)) in got.iter().zip(&decoded).enumerate() {
        let want = vxs_runtime::shield::apply(&d[..arch.beams as usize], [rows[2 * i], 0.3], &arch);
        assert_eq!(g[..], want[..], "row {i}");
        capped += usize::from(g[0] < rows[2 * i]);
    }
    // The decoded scans of random states are short enough somewhere ahead to cap some rows.
    assert!(capped > 0, "no row was capped: {got:?}");
    // Gradients pass where the cap does not bind.
    let var = candle_core::Var::from_tensor(&action).unwrap();
    let out = shield_imagined(&s.wm, &feat, var.as_tensor()).unwrap();
    let grads = out.sum_all().unwrap().backward().unwrap();
    let g: Vec<Vec<f32>> = grads.get(var.as_tensor()).unwrap().to_vec2().unwrap();
    for (i, gi) in g.iter().enumerate() {
        assert_eq!(gi[1], 1.0, "w always passes");
        let free = got[i][0] == rows[2 * i];
        assert_eq!(gi[0], if free { 1.0 } else { 0.0 }, "row {i}: {:?}", got[i]);
    }
}
