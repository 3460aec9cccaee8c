//! The experiment runner's plan and tables (`vxs experiment`, docs/results.md):
//! which agents each suite trains and evaluates, how test episodes and seeds aggregate into
//! mean ± 95% CI cells, the markdown tables of the paper's layout, and the learning curves of
//! the efficiency suite read from the runs' `log.jsonl`.
//!
//! The orchestration (training, evaluation, caching, files) is in `cli::experiment`; this
//! module only computes and formats, so it is tested on hand-made numbers.

use serde::Serialize;

use crate::metrics::mean_ci95;

/// A suite of `vxs experiment`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Suite {
    /// Table II: every agent and explorer on every env.
    Main,
    /// Table III: DREAMer-VXS ablations on Complex.
    Ablation,
    /// Return under sensor noise, actuator noise and beam occlusion on Complex.
    Robustness,
    /// Return against env steps; env steps to reach a target return.
    Efficiency,
}

impl Suite {
    /// Every suite, in the order they are run.
    pub const ALL: [Suite; 4] = [
        Suite::Main,
        Suite::Ablation,
        Suite::Robustness,
        Suite::Efficiency,
    ];

    /// The name used on the command line and for `DIR/<name>.md` / `.json`.
    pub fn name(self) -> &'static str {
        match self {
            Suite::Main => "main",
            Suite::Ablation => "ablation",
            Suite::Robustness => "robustness",
            Suite::Efficiency => "efficiency",
        }
    }

    /// Parses one `--suite` value; `all` gives every suite.
    pub fn parse_list(s: &str) -> Result<Vec<Suite>, String> {
        match s {
            "all" => Ok(Suite::ALL.to_vec()),
            _ => Suite::ALL
                .iter()
                .find(|x| x.name() == s)
                .map(|x| vec![*x])
                .ok_or_else(|| {
                    format!(
                        "unknown suite `{s}` (expected main, ablation, robustness, efficiency or all)"
                    )
                }),
        }
    }

    /// The trained agents this suite uses (before `--agents` filtering).
    pub fn trained_agents(self) -> &'static [&'static str] {
        match self {
            Suite::Main | Suite::Robustness | Suite::Efficiency => &MAIN_AGENTS,
            Suite::Ablation => &ABLATION_AGENTS,
        }
    }
}

/// A trained agent of the runner: its run-directory name and the `vxs train` flags that make
/// it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentSpec {
    /// Name in `DIR/runs/<name>-s<seed>/` and in `--agents`.
    pub name: &'static str,
    /// `vxs train --agent` value: dreamer, sac or td3.
    pub base: &'static str,
    /// Label in the tables.
    pub label: &'static str,
    /// The ablation flags (`vxs train` spelling), empty for none.
    pub flags: &'static [&'static str],
}

/// Every trained agent the runner knows.
pub const AGENTS: [AgentSpec; 8] = [
    AgentSpec {
        name: "td3",
        base: "td3",
        label: "TD3",
        flags: &[],
    },
    AgentSpec {
        name: "sac",
        base: "sac",
        label: "SAC",
        flags: &[],
    },
    AgentSpec {
        name: "dreamer",
        base: "dreamer",
        label: "DREAMer-VXS",
        flags: &[],
    },
    AgentSpec {
        name: "dreamer-deterministic",
        base: "dreamer",
        label: "Deterministic model",
        flags: &["--deterministic"],
    },
    AgentSpec {
        name: "dreamer-no-curiosity",
        base: "dreamer",
        label: "No curiosity",
        flags: &["--no-curiosity"],
    },
    AgentSpec {
        name: "dreamer-beta1",
        base: "dreamer",
        label: "Fixed beta = 1",
        flags: &["--beta", "1"],
    },
    AgentSpec {
        name: "dreamer-h5",
        base: "dreamer",
        label: "Shorter horizon (H = 5)",
        flags: &["--horizon", "5"],
    },
    AgentSpec {
        name: "dreamer-no-recurrent",
        base: "dreamer",
        label: "No recurrent state",
        flags: &["--no-recurrent"],
    },
];

/// The trained agents of Table II (paper order).
pub const MAIN_AGENTS: [&str; 3] = ["td3", "sac", "dreamer"];
/// The rows of Table III; the first (`dreamer`) is the full model, shared with the main suite.
pub const ABLATION_AGENTS: [&str; 6] = [
    "dreamer",
    "dreamer-deterministic",
    "dreamer-no-curiosity",
    "dreamer-beta1",
    "dreamer-h5",
    "dreamer-no-recurrent",
];

/// The agent called `name`.
pub fn agent(name: &str) -> Option<&'static AgentSpec> {
    AGENTS.iter().find(|a| a.name == name)
}

/// The classical explorers: `--policy` name and table label.
pub const EXPLORERS: [(&str, &str); 3] = [
    ("random", "random walk"),
    ("wall", "wall follower"),
    ("frontier", "frontier"),
];

/// The table label of explorer `name`.
pub fn explorer_label(name: &str) -> Option<&'static str> {
    EXPLORERS.iter().find(|e| e.0 == name).map(|e| e.1)
}

/// A perturbation of the robustness suite (the paper's section "Robustness Analysis").
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Perturbation {
    /// Suffix of the evaluation directory (`complex-<name>`).
    pub name: &'static str,
    /// Table label.
    pub label: &'static str,
    /// `--sensor-noise` (m).
    pub sensor_noise: f64,
    /// `--actuator-noise`.
    pub actuator_noise: f64,
    /// `--occlusion` (fraction of beams).
    pub occlusion: f64,
}

/// Sensor noise 0.1 m, actuator noise 0.1, 20% of the beams occluded.
pub const PERTURBATIONS: [Perturbation; 3] = [
    Perturbation {
        name: "sensor-noise",
        label: "sensor noise 0.1 m",
        sensor_noise: 0.1,
        actuator_noise: 0.0,
        occlusion: 0.0,
    },
    Perturbation {
        name: "actuator-noise",
        label: "actuator noise 0.1",
        sensor_noise: 0.0,
        actuator_noise: 0.1,
        occlusion: 0.0,
    },
    Perturbation {
        name: "occlusion",
        label: "20% beams occluded",
        sensor_noise: 0.0,
        actuator_noise: 0.0,
        occlusion: 0.2,
    },
];

/// The numbers of one test episode the tables use (from `metrics.json`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeValues {
    /// Undiscounted return.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Exploration quality score.
    pub eqs: f64,
    /// Exploration efficiency score.
    pub ees: f64,
    /// 1 if the episode ended in a collision, else 0.
    pub collision: f64,
    /// Explored fraction of the free area.
    pub coverage: f64,
}

/// Reads the per-episode numbers of a `metrics.json` written by `vxs eval --out`.
pub fn parse_metrics(text: &str) -> Result<Vec<EpisodeValues>, String> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let eps = v["episodes"]
        .as_array()
        .ok_or("no `episodes` array (not a metrics.json of vxs eval?)")?;
    if eps.is_empty() {
        return Err("no episodes".into());
    }
    eps.iter()
        .enumerate()
        .map(|(i, e)| {
            let f = |k: &str| {
                e[k].as_f64()
                    .ok_or_else(|| format!("episode {i}: `{k}` missing or not a number"))
            };
            let collision = e["collision"]
                .as_bool()
                .ok_or_else(|| format!("episode {i}: `collision` missing or not a bool"))?;
            Ok(EpisodeValues {
                ret: f("return")?,
                eqs: f("eqs")?,
                ees: f("ees")?,
                collision: collision as u8 as f64,
                coverage: f("coverage")?,
            })
        })
        .collect()
}

/// A mean with its 95% CI half-width (`None` when there is one sample).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Cell {
    /// The mean.
    pub mean: f64,
    /// Half-width of the 95% CI (Student t), `None` for a single sample.
    pub ci95: Option<f64>,
}

impl Cell {
    fn of(x: &[f64]) -> Self {
        let (mean, h) = mean_ci95(x);
        Self {
            mean,
            ci95: h.is_finite().then_some(h),
        }
    }

    /// `mean ± ci` with `decimals` decimals (`± n/a` without a CI).
    pub fn fmt(&self, decimals: usize) -> String {
        match self.ci95 {
            Some(h) => format!("{:.*} ± {:.*}", decimals, self.mean, decimals, h),
            None => format!("{:.*} ± n/a", decimals, self.mean),
        }
    }
}

/// What a CI is taken over.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CiOver {
    /// The per-seed means (two or more training seeds).
    Seeds,
    /// The test episodes (one seed, or a classical explorer).
    Episodes,
}

/// The cells of one table row.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Stats {
    /// Return.
    #[serde(rename = "return")]
    pub ret: Cell,
    /// EQS.
    pub eqs: Cell,
    /// EES.
    pub ees: Cell,
    /// Collision rate in percent.
    pub collision_pct: Cell,
    /// Coverage (not in the paper's tables; kept in the JSON).
    pub coverage: Cell,
    /// What the CIs are over.
    pub ci_over: CiOver,
    /// Number of samples behind each CI (seeds or episodes).
    pub n: usize,
    /// Test episodes in all.
    pub episodes: usize,
}

/// Aggregates test episodes, one list per training seed: with two or more seeds each cell
/// is the mean of the per-seed means with the 95% CI across seeds (Student t, K - 1 dof);
/// with one seed (or an explorer, passed as one list) the CI is across its episodes.
pub fn aggregate(per_seed: &[Vec<EpisodeValues>]) -> Result<Stats, String> {
    if per_seed.is_empty() || per_seed.iter().any(|s| s.is_empty()) {
        return Err("no episodes to aggregate".into());
    }
    let cols: [fn(&EpisodeValues) -> f64; 5] = [
        |e| e.ret,
        |e| e.eqs,
        |e| e.ees,
        |e| e.collision * 100.0,
        |e| e.coverage,
    ];
    let (ci_over, samples): (CiOver, Vec<Vec<f64>>) = if per_seed.len() >= 2 {
        let s = cols
            .iter()
            .map(|f| {
                per_seed
                    .iter()
                    .map(|eps| eps.iter().map(f).sum::<f64>() / eps.len() as f64)
                    .collect()
            })
            .collect();
        (CiOver::Seeds, s)
    } else {
        let s = cols
            .iter()
            .map(|f| per_seed[0].iter().map(f).collect())
            .collect();
        (CiOver::Episodes, s)
    };
    let c: Vec<Cell> = samples.iter().map(|x| Cell::of(x)).collect();
    Ok(Stats {
        ret: c[0],
        eqs: c[1],
        ees: c[2],
        collision_pct: c[3],
        coverage: c[4],
        ci_over,
        n: samples[0].len(),
        episodes: per_seed.iter().map(|s| s.len()).sum(),
    })
}

/// Which weights a trained agent's row was evaluated with, per seed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WeightsUsed {
    /// Training seed.
    pub seed: u64,
    /// `final` (`DIR/runs/<run>/checkpoint`, what `--policy checkpoint:RUN` loads) or
    /// `best` (`DIR/runs/<run>/best`, the best periodic evaluation).
    pub kind: String,
    /// The directory loaded.
    pub dir: String,
    /// Env steps the weights had been trained for.
    pub env_steps: u64,
}

/// One row of the main, ablation or robustness tables.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// Environment (with `-<perturbation>` for perturbed runs).
    pub env: String,
    /// Agent or explorer name (`dreamer`, `sac`, `random`, ...).
    pub agent: String,
    /// Table label.
    pub label: String,
    /// The training seeds behind the row (empty for an explorer).
    pub seeds: Vec<u64>,
    /// The weights used (empty for an explorer).
    pub weights: Vec<WeightsUsed>,
    /// The numbers.
    pub stats: Stats,
}

fn ci_note(s: &Stats) -> String {
    match s.ci_over {
        CiOver::Seeds => format!("{} seeds", s.n),
        CiOver::Episodes => format!("{} episodes", s.n),
    }
}

/// Decimals of the return, EQS, EES and collision % cells in every table (the JSON holds
/// the unrounded values).
pub const DECIMALS: [usize; 4] = [1, 1, 3, 1];

/// Table II: `| Env. | Agent | Return | EQS | EES | % Coll | CI over |`, rows grouped by env
/// in the order given.
pub fn main_markdown(rows: &[Row]) -> String {
    let mut s = String::from(
        "| Env. | Agent | Return | EQS | EES | % Coll | CI over |\n|---|---|---|---|---|---|---|\n",
    );
    let mut last = "";
    for r in rows {
        let env = if r.env == last { "" } else { r.env.as_str() };
        last = &r.env;
        let st = &r.stats;
        s += &format!(
            "| {env} | {} | {} | {} | {} | {} | {} |\n",
            r.label,
            st.ret.fmt(DECIMALS[0]),
            st.eqs.fmt(DECIMALS[1]),
            st.ees.fmt(DECIMALS[2]),
            st.collision_pct.fmt(DECIMALS[3]),
            ci_note(st),
        );
    }
    s
}

/// The return of `row` relative to `full`'s, in percent (`None` when `full`'s is 0).
pub fn relative_pct(row: f64, full: f64) -> Option<f64> {
    (full != 0.0).then(|| 100.0 * (row - full) / full.abs())
}

/// Table III: `| Agent variant | Return | EQS | % Coll | return vs full | CI over |`; the
/// row whose agent is `dreamer` is the full model.
pub fn ablation_markdown(rows: &[Row]) -> String {
    let full = rows
        .iter()
        .find(|r| r.agent == "dreamer")
        .map(|r| r.stats.ret.mean);
    let mut s = String::from(
        "| Agent variant | Return | EQS | % Coll | return vs full | CI over |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let st = &r.stats;
        let label = if r.agent == "dreamer" {
            "DREAMer-VXS (full)"
        } else {
            r.label.as_str()
        };
        let rel = match full.and_then(|f| relative_pct(st.ret.mean, f)) {
            Some(p) if r.agent != "dreamer" => format!("{p:+.1}%"),
            _ => "-".into(),
        };
        s += &format!(
            "| {label} | {} | {} | {} | {rel} | {} |\n",
            st.ret.fmt(DECIMALS[0]),
            st.eqs.fmt(DECIMALS[1]),
            st.collision_pct.fmt(DECIMALS[3]),
            ci_note(st),
        );
    }
    s
}

/// One row of the robustness table: an agent's return under one perturbation against its
/// clean return on the same env.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RobustRow {
    /// Agent or explorer name.
    pub agent: String,
    /// Table label.
    pub label: String,
    /// The perturbation's name (`sensor-noise`, ...).
    pub perturbation: String,
    /// The perturbation's label.
    pub perturbation_label: String,
    /// Clean return (same agent, same env, same test seeds).
    pub clean: Cell,
    /// Clean coverage.
    pub clean_coverage: Cell,
    /// The perturbed run's numbers.
    pub perturbed: Stats,
    /// `clean - perturbed` mean return.
    pub drop: f64,
    /// `drop / |clean|` in percent (`None` when the clean return is 0).
    pub drop_pct: Option<f64>,
}

impl RobustRow {
    /// The row from the clean and perturbed numbers.
    pub fn new(
        agent: &str,
        label: &str,
        p: &Perturbation,
        clean: &Stats,
        perturbed: Stats,
    ) -> Self {
        let drop = clean.ret.mean - perturbed.ret.mean;
        let drop_pct = (clean.ret.mean != 0.0).then(|| 100.0 * drop / clean.ret.mean.abs());
        Self {
            agent: agent.into(),
            label: label.into(),
            perturbation: p.name.into(),
            perturbation_label: p.label.into(),
            clean: clean.ret,
            clean_coverage: clean.coverage,
            perturbed,
            drop,
            drop_pct,
        }
    }
}

/// `| Agent | Perturbation | Clean return | Return | Drop | Drop % | Clean coverage |
/// Coverage | CI over |`.
pub fn robustness_markdown(rows: &[RobustRow]) -> String {
    let mut s = String::from(
        "| Agent | Perturbation | Clean return | Return | Drop | Drop % | Clean coverage | Coverage | CI over |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let pct = r
            .drop_pct
            .map(|p| format!("{p:.1}%"))
            .unwrap_or_else(|| "n/a".into());
        s += &format!(
            "| {} | {} | {} | {} | {:.1} | {pct} | {} | {} | {} |\n",
            r.label,
            r.perturbation_label,
            r.clean.fmt(DECIMALS[0]),
            r.perturbed.ret.fmt(DECIMALS[0]),
            r.drop,
            r.clean_coverage.fmt(3),
            r.perturbed.coverage.fmt(3),
            ci_note(&r.perturbed),
        );
    }
    s
}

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

    fn ep(ret: f64, collision: bool) -> EpisodeValues {
        EpisodeValues {
            ret,
            eqs: ret / 10.0,
            ees: 1.0,
            collision: collision as u8 as f64,
            coverage: 0.5,
        }
    }

    #[test]
    fn ci_across_seeds_uses_the_seed_means() {
        // Seed means 1, 2, 3 (each from two episodes): mean 2, sd 1, t(2) = 4.303.
        let seeds = vec![
            vec![ep(0.0, false), ep(2.0, true)],
            vec![ep(2.0, false), ep(2.0, false)],
            vec![ep(3.0, true), ep(3.0, true)],
        ];
        let s = aggregate(&seeds).unwrap();
        assert_eq!(s.ci_over, CiOver::Seeds);
        assert_eq!((s.n, s.episodes), (3, 6));
        assert!((s.ret.mean - 2.0).abs() < 1e-12);
        let h = 4.303 / 3f64.sqrt();
        assert!((s.ret.ci95.unwrap() - h).abs() < 1e-9);
        // Collision % per seed: 50, 0, 100 -> mean 50, sd 50.
        assert!((s.collision_pct.mean - 50.0).abs() < 1e-12);
        assert!((s.collision_pct.ci95.unwrap() - 50.0 * h).abs() < 1e-9);
        assert!((s.eqs.mean - 0.2).abs() < 1e-12);
        assert_eq!(s.ees.ci95, Some(0.0));
    }

    #[test]
    fn one_seed_takes_the_ci_across_episodes() {
        let s = aggregate(&[vec![ep(1.0, false), ep(3.0, false)]]).unwrap();
        assert_eq!(s.ci_over, CiOver::Episodes);
        assert_eq!(s.n, 2);
        assert!((s.ret.mean - 2.0).abs() < 1e-12);
        // sd sqrt(2), n 2: t(1) * sqrt(2) / sqrt(2) = 12.706.
        assert!((s.ret.ci95.unwrap() - 12.706).abs() < 1e-9);
        let one = aggregate(&[vec![ep(5.0, true)]]).unwrap();
        assert_eq!(one.ret.ci95, None);
        assert_eq!(one.collision_pct.mean, 100.0);
        assert_eq!(one.ret.fmt(1), "5.0 ± n/a");
        assert!(aggregate(&[]).is_err());
        assert!(aggregate(&[vec![]]).is_err());
    }

    #[test]
    fn tables_show_the_cells_and_the_ablation_relative_return() {
        let row = |agent: &str, ret: f64| Row {
            env: "complex".into(),
            agent: agent.into(),
            label: agent.into(),
            seeds: vec![0, 1],
            weights: vec![],
            stats: aggregate(&[vec![ep(ret - 1.0, false)], vec![ep(ret + 1.0, false)]]).unwrap(),
        };
        let rows = vec![row("dreamer", 200.0), row("dreamer-h5", 150.0)];
        let m = main_markdown(&rows);
        assert!(
            m.contains("| complex | dreamer | 200.0 ± 12.7 | 20.0 ± 1.3 |"),
            "{m}"
        );
        assert!(m.contains("|  | dreamer-h5 | 150.0 ± 12.7 |"), "{m}");
        assert!(m.contains("| 2 seeds |"));
        let a = ablation_markdown(&rows);
        assert!(a.contains("| DREAMer-VXS (full) | 200.0 ± 12.7 |"), "{a}");
        assert!(a.contains("| -25.0% |"), "{a}");
        let p = &PERTURBATIONS[0];
        let r = RobustRow::new(
            "dreamer",
            "DREAMer-VXS",
            p,
            &rows[0].stats,
            rows[1].stats.clone(),
        );
        assert_eq!(r.drop, 50.0);
        assert_eq!(r.drop_pct, Some(25.0));
        assert!(robustness_markdown(&[r]).contains("| 50.0 | 25.0% |"));
    }

    #[test]
    fn parses_metrics_json_and_rejects_broken_ones() {
        let text = r#"{"episodes":[{"return":10.0,"eqs":3.0,"ees":0.5,"collision":true,"coverage":0.2}],"mean":{}}"#;
        let e = parse_metrics(text).unwrap();
        assert_eq!(
            e,
            vec![EpisodeValues {
                ret: 10.0,
                eqs: 3.0,
                ees: 0.5,
                collision: 1.0,
                coverage: 0.2
            }]
        );
        assert!(parse_metrics("{").is_err());
        assert!(parse_metrics(r#"{"episodes":[]}"#).is_err());
        assert!(parse_metrics(r#"{"episodes":[{"return":1.0}]}"#)
            .unwrap_err()
            .contains("missing"));
    }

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

    #[test]
    fn suites_and_agents_parse() {
        assert_eq!(Suite::parse_list("all").unwrap().len(), 4);
        assert_eq!(
            Suite::parse_list("ablation").unwrap(),
            vec![Suite::Ablation]
        );
        assert!(Suite::parse_list("bogus").is_err());
        for n in MAIN_AGENTS.iter().chain(ABLATION_AGENTS.iter()) {
            assert!(agent(n).is_some(), "{n}");
        }
        assert_eq!(agent("dreamer-beta1").unwrap().flags, &["--beta", "1"]);
    }
}
