//! The tables of `vxs experiment`: rows of the main, ablation and robustness suites and their
//! markdown (the paper's layout).

use serde::Serialize;

use super::{Cell, CiOver, Perturbation, Stats};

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

#[cfg(test)]
mod tests {
    use super::super::tests::ep;
    use super::super::*;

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
}
