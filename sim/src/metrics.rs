//! Episode metrics of docs/design.md §3 and their aggregation (mean, 95% CI, Student t).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::{Env, Step};

/// Discount for `discounted_return`.
pub const GAMMA: f64 = 0.99;
/// Cell edge (m) of the visit-count grid behind `eqs`.
pub const VISIT_CELL: f64 = 1.0;

/// Metrics of one episode (names as in docs/design.md §3 and `metrics.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeMetrics {
    /// Undiscounted sum of rewards.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Sum of gamma^t r_t, t from 0.
    pub discounted_return: f64,
    /// Explored free area at the end (m^2), including the first scan.
    pub explored_m2: f64,
    /// `explored_m2` / free area of the map.
    pub coverage: f64,
    /// Distance driven (m).
    pub path_length_m: f64,
    /// Exploration efficiency: `explored_m2 / max(path_length_m, EES_MIN_PATH_M)`.
    pub ees: f64,
    /// Exploration quality: `explored_m2 x evenness` of the 1 m visit counts.
    pub eqs: f64,
    /// Did the episode end in a collision?
    pub collision: bool,
    /// Steps taken.
    pub steps: usize,
}

/// The same metrics as numbers (collision as a rate) for means and CIs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct MetricValues {
    /// See [`EpisodeMetrics::ret`].
    #[serde(rename = "return")]
    pub ret: f64,
    /// See [`EpisodeMetrics`].
    pub discounted_return: f64,
    /// See [`EpisodeMetrics`].
    pub explored_m2: f64,
    /// See [`EpisodeMetrics`].
    pub coverage: f64,
    /// See [`EpisodeMetrics`].
    pub path_length_m: f64,
    /// See [`EpisodeMetrics`].
    pub ees: f64,
    /// See [`EpisodeMetrics`].
    pub eqs: f64,
    /// Collision rate.
    pub collision: f64,
    /// See [`EpisodeMetrics`].
    pub steps: f64,
}

/// Metric names in table / JSON order.
pub const METRIC_NAMES: [&str; 9] = [
    "return",
    "discounted_return",
    "explored_m2",
    "coverage",
    "path_length_m",
    "ees",
    "eqs",
    "collision",
    "steps",
];

impl MetricValues {
    /// The values in [`METRIC_NAMES`] order.
    pub fn to_array(&self) -> [f64; 9] {
        [
            self.ret,
            self.discounted_return,
            self.explored_m2,
            self.coverage,
            self.path_length_m,
            self.ees,
            self.eqs,
            self.collision,
            self.steps,
        ]
    }
    fn from_array(a: [f64; 9]) -> Self {
        Self {
            ret: a[0],
            discounted_return: a[1],
            explored_m2: a[2],
            coverage: a[3],
            path_length_m: a[4],
            ees: a[5],
            eqs: a[6],
            collision: a[7],
            steps: a[8],
        }
    }
}

impl From<&EpisodeMetrics> for MetricValues {
    fn from(m: &EpisodeMetrics) -> Self {
        Self {
            ret: m.ret,
            discounted_return: m.discounted_return,
            explored_m2: m.explored_m2,
            coverage: m.coverage,
            path_length_m: m.path_length_m,
            ees: m.ees,
            eqs: m.eqs,
            collision: m.collision as u8 as f64,
            steps: m.steps as f64,
        }
    }
}

/// Floor on the path length in EES (m). Without it a policy that turns on the spot divides
/// the area of its first scan by a path near 0 (a TD3 run scored 3.4e7). One metre is 20
/// steps (2 s) at the top speed of 0.5 m/s; for any episode that drives farther, EES is
/// the design's `explored_m2 / path_length_m` unchanged.
pub const EES_MIN_PATH_M: f64 = 1.0;

/// Accumulates one episode from the steps of an env.
#[derive(Debug, Clone, Default)]
pub struct EpisodeRecorder {
    ret: f64,
    disc: f64,
    pow: f64,
    path: f64,
    last: [f64; 2],
    visits: BTreeMap<(i64, i64), u32>,
    origin: [f64; 2],
    steps: usize,
    collision: bool,
    explored_m2: f64,
    coverage: f64,
}

impl EpisodeRecorder {
    /// Starts recording from the env's state right after `reset`.
    pub fn start(&mut self, env: &Env) {
        let info = env.info();
        self.start_at([info.pose.x, info.pose.y], env.map().origin());
        self.explored_m2 = info.explored_m2;
        self.coverage = info.coverage;
    }
    /// Starts from a position, with the visit grid anchored at `origin` (the map origin).
    pub fn start_at(&mut self, pos: [f64; 2], origin: [f64; 2]) {
        *self = Self {
            pow: 1.0,
            last: pos,
            origin,
            ..Self::default()
        };
        self.visit(pos);
    }
    /// Adds one step.
    pub fn record(&mut self, s: &Step) {
        let p = [s.info.pose.x, s.info.pose.y];
        self.record_raw(s.reward as f64, p, s.terminated && s.info.collision);
        self.explored_m2 = s.info.explored_m2;
        self.coverage = s.info.coverage;
    }
    /// Adds one step from raw values (for tests and other simulators).
    pub fn record_raw(&mut self, reward: f64, pos: [f64; 2], collision: bool) {
        self.ret += reward;
        self.disc += self.pow * reward;
        self.pow *= GAMMA;
        self.path += (pos[0] - self.last[0]).hypot(pos[1] - self.last[1]);
        self.last = pos;
        self.visit(pos);
        self.steps += 1;
        self.collision |= collision;
    }
    /// Sets the explored area and coverage (for [`EpisodeRecorder::record_raw`] users).
    pub fn set_explored(&mut self, explored_m2: f64, coverage: f64) {
        self.explored_m2 = explored_m2;
        self.coverage = coverage;
    }
    fn visit(&mut self, p: [f64; 2]) {
        let c = (
            ((p[0] - self.origin[0]) / VISIT_CELL).floor() as i64,
            ((p[1] - self.origin[1]) / VISIT_CELL).floor() as i64,
        );
        *self.visits.entry(c).or_insert(0) += 1;
    }
    /// Evenness of the visit counts: Shannon entropy / ln(visited cells), 0 for one cell.
    pub fn evenness(&self) -> f64 {
        let k = self.visits.len();
        if k <= 1 {
            return 0.0;
        }
        let total: f64 = self.visits.values().map(|v| *v as f64).sum();
        let h: f64 = self
            .visits
            .values()
            .map(|v| {
                let p = *v as f64 / total;
                -p * p.ln()
            })
            .sum();
        h / (k as f64).ln()
    }
    /// The metrics so far.
    pub fn metrics(&self) -> EpisodeMetrics {
        EpisodeMetrics {
            ret: self.ret,
            discounted_return: self.disc,
            explored_m2: self.explored_m2,
            coverage: self.coverage,
            path_length_m: self.path,
            ees: self.explored_m2 / self.path.max(EES_MIN_PATH_M),
            eqs: self.explored_m2 * self.evenness(),
            collision: self.collision,
            steps: self.steps,
        }
    }
}

/// Per-episode metrics with their mean and 95% confidence half-width.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// One entry per episode.
    pub episodes: Vec<EpisodeMetrics>,
    /// Means over episodes.
    pub mean: MetricValues,
    /// Half-width of the 95% CI of the mean (Student t, n - 1 dof); NaN (null in JSON)
    /// for a single episode.
    pub ci95: MetricValues,
}

impl Summary {
    /// Aggregates episodes (at least one).
    pub fn new(episodes: Vec<EpisodeMetrics>) -> Self {
        let n = episodes.len();
        let rows: Vec<[f64; 9]> = episodes
            .iter()
            .map(|e| MetricValues::from(e).to_array())
            .collect();
        let mut mean = [0.0; 9];
        let mut ci = [f64::NAN; 9];
        for j in 0..9 {
            let col: Vec<f64> = rows.iter().map(|r| r[j]).collect();
            let (m, h) = mean_ci95(&col);
            mean[j] = m;
            ci[j] = h;
        }
        let _ = n;
        Self {
            episodes,
            mean: MetricValues::from_array(mean),
            ci95: MetricValues::from_array(ci),
        }
    }

    /// A markdown table `metric | mean ± ci95`.
    pub fn markdown(&self, title: &str) -> String {
        let mut s = format!(
            "| metric ({title}, n = {}) | mean ± 95% CI |\n|---|---|\n",
            self.episodes.len()
        );
        let (m, c) = (self.mean.to_array(), self.ci95.to_array());
        for j in 0..9 {
            s += &format!("| {} | {} ± {} |\n", METRIC_NAMES[j], fmt(m[j]), fmt(c[j]));
        }
        s
    }
}

fn fmt(v: f64) -> String {
    if v.is_nan() {
        "n/a".into()
    } else if v.abs() >= 100.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

/// Mean and 95% CI half-width `t_{0.975, n-1} s / sqrt(n)`; half-width NaN when n < 2.
pub fn mean_ci95(x: &[f64]) -> (f64, f64) {
    let n = x.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let m = x.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (m, f64::NAN);
    }
    let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1) as f64;
    (m, t975(n - 1) * (var / n as f64).sqrt())
}

/// Two-sided 95% Student t quantile for `dof` degrees of freedom (table to 30, then the
/// Cornish-Fisher expansion, which is within 1e-3 there).
pub fn t975(dof: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    if dof == 0 {
        return f64::NAN;
    }
    if dof <= 30 {
        return T[dof - 1];
    }
    let z: f64 = 1.959_964;
    let v = dof as f64;
    z + (z.powi(3) + z) / (4.0 * v)
        + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * v * v)
}
