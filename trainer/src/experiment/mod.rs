//! The experiment runner's plan and tables (`vxs experiment`, docs/results.md):
//! which agents each suite trains and evaluates, how test episodes and seeds aggregate into
//! mean ± 95% CI cells, the markdown tables of the paper's layout, and the learning curves of
//! the efficiency suite read from the runs' `log.jsonl`.
//!
//! The orchestration (training, evaluation, caching, files) is in `cli::experiment`; this
//! module only computes and formats, so it is tested on hand-made numbers. The tables are in
//! [`tables`], the learning curves in [`curves`]; both are re-exported here.

use serde::Serialize;

use crate::metrics::mean_ci95;

pub mod curves;
pub mod tables;

pub use curves::*;
pub use tables::*;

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

/// The map the runner's suites train on (the paper's setup).
pub const TRAIN_ENV: crate::sim::BuiltinEnv = crate::sim::BuiltinEnv::Complex;

/// What `vxs train --agent` trains.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Learner {
    /// DREAMer-VXS (docs/agent.md).
    Dreamer,
    /// Soft actor-critic (docs/baselines.md).
    Sac,
    /// Twin delayed DDPG (docs/baselines.md).
    Td3,
}

impl Learner {
    /// The `--agent` spelling.
    pub fn name(self) -> &'static str {
        match self {
            Learner::Dreamer => "dreamer",
            Learner::Sac => "sac",
            Learner::Td3 => "td3",
        }
    }

    /// The off-policy algorithm, `None` for DREAMer-VXS.
    pub fn algo(self) -> Option<crate::config::Algo> {
        match self {
            Learner::Dreamer => None,
            Learner::Sac => Some(crate::config::Algo::Sac),
            Learner::Td3 => Some(crate::config::Algo::Td3),
        }
    }
}

/// The ablation switches of a DREAMer-VXS run (`vxs train` flags; docs/agent.md,
/// "Ablations"); [`Ablation::NONE`] is the full model.
#[derive(Clone, Copy, Debug, Default, PartialEq, clap::Args)]
pub struct Ablation {
    /// Ablation: deterministic model (no z).
    #[arg(long)]
    pub deterministic: bool,
    /// Ablation: no curiosity (alpha = 0).
    #[arg(long)]
    pub no_curiosity: bool,
    /// Ablation: no recurrent state (no h).
    #[arg(long)]
    pub no_recurrent: bool,
    /// Ablation: KL weight beta (paper 1.5; the ablation uses 1).
    #[arg(long)]
    pub beta: Option<f64>,
    /// Ablation: imagination horizon H (paper 15; the ablation uses 5).
    #[arg(long)]
    pub horizon: Option<usize>,
}

impl Ablation {
    /// The full model.
    pub const NONE: Ablation = Ablation {
        deterministic: false,
        no_curiosity: false,
        no_recurrent: false,
        beta: None,
        horizon: None,
    };

    /// Whether any switch is on.
    pub fn any(&self) -> bool {
        *self != Ablation::NONE
    }

    /// The `vxs train` flags that ask for it, empty for [`Ablation::NONE`].
    pub fn flags(&self) -> Vec<String> {
        let mut v: Vec<String> = [
            (self.deterministic, "--deterministic"),
            (self.no_curiosity, "--no-curiosity"),
            (self.no_recurrent, "--no-recurrent"),
        ]
        .iter()
        .filter(|(on, _)| *on)
        .map(|(_, f)| f.to_string())
        .collect();
        if let Some(b) = self.beta {
            v.extend(["--beta".into(), b.to_string()]);
        }
        if let Some(h) = self.horizon {
            v.extend(["--horizon".into(), h.to_string()]);
        }
        v
    }
}

/// A trained agent of the runner: its run-directory name, what it trains and its ablation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentSpec {
    /// Name in `DIR/runs/<name>-s<seed>/` and in `--agents`.
    pub name: &'static str,
    /// What it trains.
    pub base: Learner,
    /// Label in the tables.
    pub label: &'static str,
    /// The ablation (DREAMer-VXS only).
    pub ablation: Ablation,
}

const fn spec(
    name: &'static str,
    base: Learner,
    label: &'static str,
    ablation: Ablation,
) -> AgentSpec {
    AgentSpec {
        name,
        base,
        label,
        ablation,
    }
}

/// Every trained agent the runner knows.
pub const AGENTS: [AgentSpec; 8] = [
    spec("td3", Learner::Td3, "TD3", Ablation::NONE),
    spec("sac", Learner::Sac, "SAC", Ablation::NONE),
    spec("dreamer", Learner::Dreamer, "DREAMer-VXS", Ablation::NONE),
    spec(
        "dreamer-deterministic",
        Learner::Dreamer,
        "Deterministic model",
        Ablation {
            deterministic: true,
            ..Ablation::NONE
        },
    ),
    spec(
        "dreamer-no-curiosity",
        Learner::Dreamer,
        "No curiosity",
        Ablation {
            no_curiosity: true,
            ..Ablation::NONE
        },
    ),
    spec(
        "dreamer-beta1",
        Learner::Dreamer,
        "Fixed beta = 1",
        Ablation {
            beta: Some(1.0),
            ..Ablation::NONE
        },
    ),
    spec(
        "dreamer-h5",
        Learner::Dreamer,
        "Shorter horizon (H = 5)",
        Ablation {
            horizon: Some(5),
            ..Ablation::NONE
        },
    ),
    spec(
        "dreamer-no-recurrent",
        Learner::Dreamer,
        "No recurrent state",
        Ablation {
            no_recurrent: true,
            ..Ablation::NONE
        },
    ),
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
    /// `--odom-drift` (relative error of the odometry's distance and turn; only agents that
    /// read the pose, the map models and the map follower, see it).
    pub odom_drift: f64,
}

/// Sensor noise 0.1 m, actuator noise 0.1, 20% of the beams occluded, 3 % odometry drift.
pub const PERTURBATIONS: [Perturbation; 4] = [
    Perturbation {
        name: "sensor-noise",
        label: "sensor noise 0.1 m",
        sensor_noise: 0.1,
        actuator_noise: 0.0,
        occlusion: 0.0,
        odom_drift: 0.0,
    },
    Perturbation {
        name: "actuator-noise",
        label: "actuator noise 0.1",
        sensor_noise: 0.0,
        actuator_noise: 0.1,
        occlusion: 0.0,
        odom_drift: 0.0,
    },
    Perturbation {
        name: "occlusion",
        label: "20% beams occluded",
        sensor_noise: 0.0,
        actuator_noise: 0.0,
        occlusion: 0.2,
        odom_drift: 0.0,
    },
    Perturbation {
        name: "odom-drift",
        label: "odometry drift 3 %",
        sensor_noise: 0.0,
        actuator_noise: 0.0,
        occlusion: 0.0,
        odom_drift: 0.03,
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

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// An episode's values for tests of the aggregation and the tables.
    pub(in crate::experiment) fn ep(ret: f64, collision: bool) -> EpisodeValues {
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
        assert_eq!(
            agent("dreamer-beta1").unwrap().ablation.flags(),
            ["--beta", "1"]
        );
    }
}
