//! How well imagination predicts what really happens: predicted vs real return over
//! `H`-step windows of real episodes run by the trained actor.
//!
//! For every window start `t` of a real episode, the posterior state `s_t` (means, as the
//! robot runs it) is rolled forward `H` steps with the prior means twice:
//! - **open loop**: with the actions the robot really took (`a_t .. a_{t+H-1}`), which
//!   isolates the dynamics and reward head;
//! - **policy**: with the actor's own actions on the imagined states, which is what behaviour
//!   learning optimises.
//!
//! The predicted return is `sum_k w_k r̂(s_{t+k})`, `w_1 = 1`, `w_{k+1} = w_k c(s_{t+k})` with
//! the continue head's probability `c`, the weighting imagination uses (without gamma: 15
//! steps of 0.99 change little and the real side has no discount either). The real return
//! the reward head was trained for is `sum_k (r_{t+k} + r_int(t+k))`, the intrinsic part
//! being the curiosity bonus `alpha * f(KL(q || p))` measured on the real step; the
//! extrinsic part alone is reported too. Windows stop at the episode's last observation.

use candle_core::{DType, Result, Tensor};

use super::Actor;
use crate::metrics::mean_ci95;
use crate::policy::learned::{command, observation, robot_map_for};
use crate::sim::Env;
use crate::trained::LearnedPolicy;
use crate::wm::{Batch, RssmState, WorldModel};

/// One window's returns.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Window {
    /// Episode index.
    pub episode: usize,
    /// Start step `t`.
    pub start: usize,
    /// Real extrinsic return `sum r_{t+k}`.
    pub real_extrinsic: f64,
    /// Real extrinsic plus the curiosity bonus on the real steps: the reward head's target.
    pub real_total: f64,
    /// Predicted return along the real actions.
    pub pred_open_loop: f64,
    /// Predicted return along the actor's imagined actions.
    pub pred_policy: f64,
}

/// Agreement of one prediction with one real return.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Agreement {
    /// Windows.
    pub n: usize,
    /// Mean absolute error.
    pub mae: f64,
    /// Root mean squared error.
    pub rmse: f64,
    /// Mean of predicted minus real.
    pub bias: f64,
    /// Pearson correlation.
    pub corr: f64,
    /// Mean and 95% CI half-width of the real return.
    pub real_mean_ci: (f64, f64),
    /// Mean and 95% CI half-width of the prediction.
    pub pred_mean_ci: (f64, f64),
}

impl Agreement {
    /// Compares `pred` with `real` (same length).
    pub fn of(pred: &[f64], real: &[f64]) -> Self {
        let n = pred.len().min(real.len());
        let (p, r) = (&pred[..n], &real[..n]);
        let nf = n.max(1) as f64;
        let err: Vec<f64> = p.iter().zip(r).map(|(a, b)| a - b).collect();
        let mae = err.iter().map(|e| e.abs()).sum::<f64>() / nf;
        let rmse = (err.iter().map(|e| e * e).sum::<f64>() / nf).sqrt();
        let bias = err.iter().sum::<f64>() / nf;
        let (mp, mr) = (p.iter().sum::<f64>() / nf, r.iter().sum::<f64>() / nf);
        let cov: f64 = p.iter().zip(r).map(|(a, b)| (a - mp) * (b - mr)).sum();
        let vp: f64 = p.iter().map(|a| (a - mp).powi(2)).sum();
        let vr: f64 = r.iter().map(|b| (b - mr).powi(2)).sum();
        let corr = if vp > 0.0 && vr > 0.0 {
            cov / (vp * vr).sqrt()
        } else {
            f64::NAN
        };
        Self {
            n,
            mae,
            rmse,
            bias,
            corr,
            real_mean_ci: mean_ci95(r),
            pred_mean_ci: mean_ci95(p),
        }
    }
}

/// Everything [`evaluate`] measured.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    /// Window length `H`.
    pub horizon: usize,
    /// Steps between window starts.
    pub stride: usize,
    /// Real episodes run.
    pub episodes: usize,
    /// Every window.
    pub windows: Vec<Window>,
    /// Open-loop prediction vs the reward head's target.
    pub open_loop_vs_total: Agreement,
    /// Policy-imagination prediction vs the reward head's target.
    pub policy_vs_total: Agreement,
    /// Open-loop prediction vs the extrinsic return alone.
    pub open_loop_vs_extrinsic: Agreement,
}

/// One real episode as the model sees it.
struct Episode {
    /// Network inputs `o_0 .. o_T` (`arch.obs_len()` each).
    obs: Vec<f32>,
    /// Normalised actions `a_0 .. a_{T-1}` (`a_t` taken at `o_t`).
    actions: Vec<f32>,
    /// `r_1 .. r_T` (`r_t` received with `o_t`).
    rewards: Vec<f32>,
    /// The episode ended by a collision.
    terminated: bool,
}

fn run_episode(policy: &mut LearnedPolicy, env: &mut Env, seed: u64) -> Result<Episode> {
    use crate::policy::Policy;
    let arch = *policy.arch();
    // The observations as the model saw them: a second map fed exactly as the policy's.
    let mut map = robot_map_for(&arch);
    policy.reset(seed);
    let mut scan = env.reset(seed).map_err(candle_core::Error::wrap)?;
    let odom = env.info().odom;
    let mut ep = Episode {
        obs: observation(&arch, &mut map, &scan[..], Some(&odom))?,
        actions: vec![],
        rewards: vec![],
        terminated: false,
    };
    loop {
        let odom = env.info().odom;
        let a = policy.step_trace(&scan[..], Some(&odom))?.action;
        let step = env
            .step(command(&a, &arch))
            .map_err(candle_core::Error::wrap)?;
        ep.actions.extend_from_slice(&a);
        ep.rewards.push(step.reward);
        let odom = step.info.odom;
        ep.obs
            .extend(observation(&arch, &mut map, &step.obs[..], Some(&odom))?);
        scan = step.obs;
        if step.terminated || step.truncated {
            ep.terminated = step.terminated;
            return Ok(ep);
        }
    }
}

/// Predicted returns of `starts [N]` over `horizon` steps; `actions` gives `[N, action]`
/// for step `k`, `None` asks the actor.
fn predicted(
    wm: &WorldModel,
    actor: &Actor,
    starts: &RssmState,
    horizon: usize,
    mut actions: Option<&mut dyn FnMut(usize) -> Result<Tensor>>,
) -> Result<Vec<f64>> {
    let mut k = 0;
    let im = wm.imagine(
        starts,
        |feat| {
            let a = match actions.as_mut() {
                Some(f) => f(k)?,
                None => actor.mode(feat)?,
            };
            k += 1;
            Ok(a)
        },
        horizon,
        None,
    )?;
    // feat [H + 1, N, F]: index 0 is the start state.
    let feat = im.feat.narrow(0, 1, horizon)?;
    let r = wm.reward(&feat)?;
    let c = candle_nn::ops::sigmoid(&wm.cont_logit(&feat)?)?;
    let n = starts.h.dim(0)?;
    // w_1 = 1, w_{k+1} = w_k c_k: prepend ones, drop the last continue, cumulative product.
    let ones = Tensor::ones((1, n), DType::F32, wm.device())?;
    let c_prev = Tensor::cat(&[&ones, &c.narrow(0, 0, horizon - 1)?], 0)?;
    let mut w = vec![1.0f32; n];
    let c_prev: Vec<Vec<f32>> = c_prev.to_vec2()?;
    let r: Vec<Vec<f32>> = r.to_vec2()?;
    let mut out = vec![0.0f64; n];
    for k in 0..horizon {
        for i in 0..n {
            w[i] *= c_prev[k][i];
            out[i] += (w[i] * r[k][i]) as f64;
        }
    }
    Ok(out)
}

/// Runs `seeds.len()` episodes with the trained actor and compares imagined with real
/// returns over `horizon`-step windows starting every `stride` steps.
pub fn evaluate(
    policy: &mut LearnedPolicy,
    env: &mut Env,
    seeds: &[u64],
    horizon: usize,
    stride: usize,
) -> Result<Report> {
    if horizon == 0 || stride == 0 {
        candle_core::bail!("horizon and stride must be >= 1");
    }
    let arch = *policy.arch();
    let (beams, adim) = (arch.obs_len(), arch.action as usize);
    let mut windows = vec![];
    for (ei, &seed) in seeds.iter().enumerate() {
        let ep = run_episode(policy, env, seed)?;
        let steps = ep.rewards.len();
        if steps < horizon {
            continue;
        }
        let wm = policy.world_model();
        let dev = wm.device().clone();
        let t1 = steps + 1;
        // prev_action_t = a_{t-1}; reward_t = r_t; o_0 starts the episode.
        let mut prev = vec![0.0f32; adim];
        prev.extend_from_slice(&ep.actions);
        let mut reward = vec![0.0f32];
        reward.extend_from_slice(&ep.rewards);
        let mut cont = vec![1.0f32; t1];
        if ep.terminated {
            cont[steps] = 0.0;
        }
        let mut first = vec![0.0f32; t1];
        first[0] = 1.0;
        let batch = Batch {
            obs: Tensor::from_vec(ep.obs.clone(), (1, t1, beams), &dev)?,
            prev_action: Tensor::from_vec(prev, (1, t1, adim), &dev)?,
            reward: Tensor::from_vec(reward.clone(), (1, t1), &dev)?,
            cont: Tensor::from_vec(cont, (1, t1), &dev)?,
            is_first: Tensor::from_vec(first, (1, t1), &dev)?,
        };
        let obs = wm.observe(&wm.initial(1)?, &batch, None)?;
        let bonus: Vec<f32> = wm
            .intrinsic_reward(&wm.kl(&obs)?)?
            .flatten_all()?
            .to_vec1()?;
        let starts: Vec<usize> = (0..=steps - horizon).step_by(stride).collect();
        let idx = Tensor::from_vec(
            starts.iter().map(|&t| t as u32).collect::<Vec<_>>(),
            starts.len(),
            &dev,
        )?;
        let s = RssmState {
            h: obs.h.squeeze(0)?.index_select(&idx, 0)?,
            z: obs.z.squeeze(0)?.index_select(&idx, 0)?,
        };
        let acts = Tensor::from_vec(ep.actions.clone(), (steps, adim), &dev)?;
        let mut real_actions = |k: usize| -> Result<Tensor> {
            let i: Vec<u32> = starts.iter().map(|&t| (t + k) as u32).collect();
            acts.index_select(&Tensor::from_vec(i, starts.len(), &dev)?, 0)
        };
        let open = predicted(wm, policy.actor(), &s, horizon, Some(&mut real_actions))?;
        let pol = predicted(wm, policy.actor(), &s, horizon, None)?;
        for (j, &t) in starts.iter().enumerate() {
            let ext: f64 = (1..=horizon).map(|k| reward[t + k] as f64).sum();
            let int: f64 = (1..=horizon).map(|k| bonus[t + k] as f64).sum();
            windows.push(Window {
                episode: ei,
                start: t,
                real_extrinsic: ext,
                real_total: ext + int,
                pred_open_loop: open[j],
                pred_policy: pol[j],
            });
        }
    }
    let col = |f: fn(&Window) -> f64| -> Vec<f64> { windows.iter().map(f).collect() };
    let (total, ext) = (col(|w| w.real_total), col(|w| w.real_extrinsic));
    let (open, pol) = (col(|w| w.pred_open_loop), col(|w| w.pred_policy));
    Ok(Report {
        horizon,
        stride,
        episodes: seeds.len(),
        open_loop_vs_total: Agreement::of(&open, &total),
        policy_vs_total: Agreement::of(&pol, &total),
        open_loop_vs_extrinsic: Agreement::of(&open, &ext),
        windows,
    })
}

/// The scatter plot: predicted against real return, with the `y = x` line.
pub fn chart(report: &Report) -> crate::figure::Chart {
    let pts = |f: fn(&Window) -> (f64, f64)| report.windows.iter().map(f).collect::<Vec<_>>();
    let all: Vec<f64> = report
        .windows
        .iter()
        .flat_map(|w| [w.real_total, w.pred_open_loop, w.pred_policy])
        .filter(|v| v.is_finite())
        .collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo < hi { (lo, hi) } else { (0.0, 1.0) };
    crate::figure::Chart::new(
        &format!("{}-step return: imagined vs real", report.horizon),
        "real return (extrinsic + curiosity bonus)",
        "imagined return",
    )
    .line("y = x", vec![(lo, lo), (hi, hi)])
    .dots(
        "open loop (real actions)",
        pts(|w| (w.real_total, w.pred_open_loop)),
    )
    .dots(
        "policy (imagined actions)",
        pts(|w| (w.real_total, w.pred_policy)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_of_exact_and_shifted_predictions() {
        let real = [1.0, 2.0, 3.0, 4.0];
        let a = Agreement::of(&real, &real);
        assert_eq!((a.mae, a.rmse, a.bias), (0.0, 0.0, 0.0));
        assert!((a.corr - 1.0).abs() < 1e-12);
        let shifted: Vec<f64> = real.iter().map(|r| r + 2.0).collect();
        let b = Agreement::of(&shifted, &real);
        assert!((b.mae - 2.0).abs() < 1e-12 && (b.bias - 2.0).abs() < 1e-12);
        assert!((b.corr - 1.0).abs() < 1e-12);
        let flipped: Vec<f64> = real.iter().map(|r| -r).collect();
        assert!((Agreement::of(&flipped, &real).corr + 1.0).abs() < 1e-12);
    }
}
