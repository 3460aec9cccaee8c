//! The learning curves of the efficiency suite, read from the runs' `log.jsonl`, their
//! tables and `efficiency.png`.

use serde::Serialize;

/// One periodic evaluation of a training run, from its `log.jsonl`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EvalPoint {
    /// Env steps at the evaluation.
    pub env_steps: u64,
    /// Mean return of its episodes.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Collision rate of its episodes.
    pub collision_rate: f64,
    /// Episodes it ran.
    pub episodes: u64,
}

/// The `kind: eval` records of a `log.jsonl`, DREAMer-VXS (`collision_rate`) and SAC/TD3
/// (`collision`) spellings alike, sorted by env steps, from the records that survived the
/// run's resumes ([`crate::run_log::records`]). Logs written before the `resume` marker
/// existed hold the evaluations between a crash and its last checkpoint twice; the later
/// record (the one the resumed run made) is kept.
pub fn parse_eval_log(text: &str) -> Vec<EvalPoint> {
    let mut by_step = std::collections::BTreeMap::new();
    for v in crate::run_log::records(text) {
        if v["kind"].as_str() != Some("eval") {
            continue;
        }
        let (Some(s), Some(r)) = (v["env_steps"].as_u64(), v["return"].as_f64()) else {
            continue;
        };
        let col = v["collision_rate"]
            .as_f64()
            .or_else(|| v["collision"].as_f64())
            .unwrap_or(f64::NAN);
        by_step.insert(
            s,
            EvalPoint {
                env_steps: s,
                ret: r,
                collision_rate: col,
                episodes: v["episodes"].as_u64().unwrap_or(0),
            },
        );
    }
    by_step.into_values().collect()
}

/// The first evaluation at or above `target`, as env steps.
pub fn steps_to_reach(points: &[(u64, f64)], target: f64) -> Option<u64> {
    points.iter().find(|p| p.1 >= target).map(|p| p.0)
}

/// The mean return over seeds at the env steps every seed evaluated at.
pub fn mean_curve(seeds: &[Vec<EvalPoint>]) -> Vec<(u64, f64)> {
    let Some(first) = seeds.first() else {
        return vec![];
    };
    first
        .iter()
        .filter_map(|p| {
            let vals: Option<Vec<f64>> = seeds
                .iter()
                .map(|s| s.iter().find(|q| q.env_steps == p.env_steps).map(|q| q.ret))
                .collect();
            vals.map(|v| (p.env_steps, v.iter().sum::<f64>() / v.len() as f64))
        })
        .collect()
}

/// One seed's learning curve.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SeedCurve {
    /// Training seed.
    pub seed: u64,
    /// Its periodic evaluations.
    pub points: Vec<EvalPoint>,
    /// Env steps of its first evaluation at or above the target (`None`: not reached).
    pub steps_to_target: Option<u64>,
    /// Random walk's mean return on this run's evaluation episodes (`None`: not measured).
    pub random_walk: Option<f64>,
    /// Env steps of its first evaluation at or above `random_walk` (`None`: not reached).
    pub steps_to_random_walk: Option<u64>,
}

/// One training seed's evaluations, with random walk's mean return on the same episodes.
#[derive(Clone, Debug, PartialEq)]
pub struct SeedEvals {
    /// Training seed.
    pub seed: u64,
    /// Its periodic evaluations (`kind: eval` of its log).
    pub points: Vec<EvalPoint>,
    /// Random walk's mean return on the episodes those evaluations run (`None`: unknown).
    pub random_walk: Option<f64>,
}

/// One agent's learning curves and sample efficiency.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Curve {
    /// Agent name.
    pub agent: String,
    /// Table label.
    pub label: String,
    /// Per seed.
    pub seeds: Vec<SeedCurve>,
    /// Mean over seeds at the env steps all seeds evaluated at.
    pub mean: Vec<(u64, f64)>,
    /// Env steps of the mean curve's first point at or above the target.
    pub steps_to_target: Option<u64>,
    /// Mean over seeds of return / random walk's return on the same episodes, at the env
    /// steps all seeds evaluated at (empty unless every seed has a positive `random_walk`).
    pub mean_ratio: Vec<(u64, f64)>,
    /// Env steps of the ratio curve's first point at or above 1.
    pub steps_to_random_walk: Option<u64>,
}

impl Curve {
    /// The curve of `agent` from each seed's evaluations.
    pub fn new(agent: &str, label: &str, seeds: Vec<SeedEvals>, target: f64) -> Self {
        let pts: Vec<Vec<EvalPoint>> = seeds.iter().map(|s| s.points.clone()).collect();
        let mean = mean_curve(&pts);
        let steps_to_target = steps_to_reach(&mean, target);
        // Each run's returns over random walk's on its own evaluation episodes: the two
        // training loops evaluate on different episodes, some far easier than others.
        let ratios: Option<Vec<Vec<EvalPoint>>> = seeds
            .iter()
            .map(|s| {
                let rw = s.random_walk.filter(|r| r.is_finite() && *r > 0.0)?;
                Some(
                    s.points
                        .iter()
                        .map(|p| EvalPoint {
                            ret: p.ret / rw,
                            ..*p
                        })
                        .collect(),
                )
            })
            .collect();
        let mean_ratio = ratios.map(|r| mean_curve(&r)).unwrap_or_default();
        let steps_to_random_walk = steps_to_reach(&mean_ratio, 1.0);
        let seeds = seeds
            .into_iter()
            .map(|s| {
                let xy: Vec<(u64, f64)> = s.points.iter().map(|p| (p.env_steps, p.ret)).collect();
                SeedCurve {
                    seed: s.seed,
                    steps_to_target: steps_to_reach(&xy, target),
                    random_walk: s.random_walk,
                    steps_to_random_walk: s.random_walk.and_then(|r| steps_to_reach(&xy, r)),
                    points: s.points,
                }
            })
            .collect();
        Self {
            agent: agent.into(),
            label: label.into(),
            seeds,
            mean,
            steps_to_target,
            mean_ratio,
            steps_to_random_walk,
        }
    }
}

fn steps_text(s: Option<u64>) -> String {
    s.map(|v| v.to_string())
        .unwrap_or_else(|| "not reached".into())
}

/// Two tables: env steps to reach the fixed `target`, and env steps to reach random walk's
/// return on each run's own evaluation episodes.
pub fn efficiency_markdown(curves: &[Curve], target: f64) -> String {
    let mut s = format!(
        "| Agent | Seeds | Evaluations (episodes each) | Env steps to reach {target:.1} (mean over seeds) | Per seed | Last evaluation return (mean over seeds) |\n|---|---|---|---|---|---|\n"
    );
    for c in curves {
        let per: Vec<String> = c
            .seeds
            .iter()
            .map(|sc| format!("s{}: {}", sc.seed, steps_text(sc.steps_to_target)))
            .collect();
        let evals = c.seeds.first().map(|s| s.points.len()).unwrap_or(0);
        let eps = c
            .seeds
            .first()
            .and_then(|s| s.points.first())
            .map(|p| p.episodes)
            .unwrap_or(0);
        let last = c
            .mean
            .last()
            .map(|p| format!("{:.1} at {}", p.1, p.0))
            .unwrap_or_else(|| "no evaluation logged".into());
        s += &format!(
            "| {} | {} | {evals} ({eps}) | {} | {} | {last} |\n",
            c.label,
            c.seeds.len(),
            steps_text(c.steps_to_target),
            per.join(", "),
        );
    }
    s += "\nAgainst random walk on the same episodes (each run's evaluation episodes replayed \
          with random walk; the ratio is the run's evaluation return over random walk's):\n\n\
          | Agent | Random walk on the evaluation episodes (per seed) | Env steps to reach it (per seed) | Env steps to ratio 1 (mean ratio over seeds) | Last evaluation ratio (mean over seeds) |\n\
          |---|---|---|---|---|\n";
    for c in curves {
        let rw: Vec<String> = c
            .seeds
            .iter()
            .map(|sc| match sc.random_walk {
                Some(r) => format!("s{}: {r:.1}", sc.seed),
                None => format!("s{}: -", sc.seed),
            })
            .collect();
        let per: Vec<String> = c
            .seeds
            .iter()
            .map(|sc| format!("s{}: {}", sc.seed, steps_text(sc.steps_to_random_walk)))
            .collect();
        let last = c
            .mean_ratio
            .last()
            .map(|p| format!("{:.2} at {}", p.1, p.0))
            .unwrap_or_else(|| "-".into());
        let mean = if c.mean_ratio.is_empty() {
            "-".to_string()
        } else {
            steps_text(c.steps_to_random_walk)
        };
        s += &format!(
            "| {} | {} | {} | {mean} | {last} |\n",
            c.label,
            rw.join(", "),
            per.join(", "),
        );
    }
    s
}

/// Draws `efficiency.png`: return against env steps, one line per agent (mean over seeds),
/// the target as a dashed level; below it, when every curve has one, the ratio to random
/// walk on the same episodes with 1 as the level.
pub fn efficiency_png(
    curves: &[Curve],
    target: f64,
    target_label: &str,
    path: &std::path::Path,
) -> Result<(), String> {
    // One line per agent, `pick` choosing which of its mean curves.
    let chart = |title: &str, y: &str, pick: fn(&Curve) -> &[(u64, f64)]| {
        let mut ch = crate::figure::Chart::new(title, "env steps", y);
        for c in curves {
            ch = ch.line(
                &c.label,
                pick(c).iter().map(|p| (p.0 as f64, p.1)).collect(),
            );
        }
        ch
    };
    let mut charts = vec![chart(
        "evaluation return during training on Complex (mean over seeds)",
        "return",
        |c| &c.mean,
    )
    .level(target_label, target)];
    if !curves.is_empty() && curves.iter().all(|c| !c.mean_ratio.is_empty()) {
        charts.push(
            chart(
                "evaluation return / random walk's on the same episodes (mean over seeds)",
                "ratio",
                |c| &c.mean_ratio,
            )
            .level("random walk", 1.0),
        );
    }
    crate::figure::save_charts(&charts, 1, 800, 420, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_logs_of_both_loops_unify_and_dedupe() {
        let log = [
            r#"{"kind":"episode","env_steps":50,"return":1.0,"coverage":0.1}"#,
            r#"{"kind":"eval","env_steps":100,"return":5.0,"collision_rate":0.5,"episodes":2}"#,
            r#"{"kind":"eval","env_steps":200,"return":7.0,"collision":0.0,"episodes":2}"#,
            r#"{"kind":"eval","env_steps":100,"return":6.0,"collision_rate":0.0,"episodes":2}"#,
            "not json",
        ]
        .join("\n");
        let p = parse_eval_log(&log);
        assert_eq!(p.len(), 2);
        assert_eq!(
            (p[0].env_steps, p[0].ret, p[0].collision_rate),
            (100, 6.0, 0.0)
        );
        assert_eq!((p[1].env_steps, p[1].ret), (200, 7.0));
        let other = vec![
            EvalPoint {
                env_steps: 100,
                ret: 2.0,
                collision_rate: 0.0,
                episodes: 2,
            },
            EvalPoint {
                env_steps: 300,
                ret: 9.0,
                collision_rate: 0.0,
                episodes: 2,
            },
        ];
        // Only the steps both seeds evaluated at enter the mean.
        assert_eq!(mean_curve(&[p.clone(), other.clone()]), vec![(100, 4.0)]);
        let evals = |rw: [Option<f64>; 2]| {
            vec![
                SeedEvals {
                    seed: 0,
                    points: p.clone(),
                    random_walk: rw[0],
                },
                SeedEvals {
                    seed: 1,
                    points: other.clone(),
                    random_walk: rw[1],
                },
            ]
        };
        let c = Curve::new("sac", "SAC", evals([Some(3.0), Some(4.0)]), 6.5);
        assert_eq!(c.steps_to_target, None);
        assert_eq!(c.seeds[0].steps_to_target, Some(200));
        assert_eq!(c.seeds[1].steps_to_target, Some(300));
        // Seed 0: 6 / 3 = 2 at 100; seed 1: 2 / 4 = 0.5 at 100; mean 1.25 at 100.
        assert_eq!(c.mean_ratio, vec![(100, 1.25)]);
        assert_eq!(c.steps_to_random_walk, Some(100));
        assert_eq!(c.seeds[0].steps_to_random_walk, Some(100));
        assert_eq!(c.seeds[1].steps_to_random_walk, Some(300));
        let md = efficiency_markdown(&[c], 6.5);
        assert!(
            md.contains("| SAC | 2 | 2 (2) | not reached | s0: 200, s1: 300 | 4.0 at 100 |"),
            "{md}"
        );
        assert!(
            md.contains("| SAC | s0: 3.0, s1: 4.0 | s0: 100, s1: 300 | 100 | 1.25 at 100 |"),
            "{md}"
        );
        // A seed without a random-walk figure (or a non-positive one) leaves no ratio curve.
        for rw in [[Some(3.0), None], [Some(3.0), Some(0.0)]] {
            let c = Curve::new("sac", "SAC", evals(rw), 6.5);
            assert!(c.mean_ratio.is_empty());
            assert_eq!(c.steps_to_random_walk, None);
            assert!(efficiency_markdown(&[c], 6.5).contains("| - | - |"));
        }
    }
}
