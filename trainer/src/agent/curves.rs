//! `curves.png` of a training run: return (top) and coverage (bottom) against environment
//! steps, training episodes as dots, evaluations as a line, and the classical explorers'
//! mean levels as dashed horizontal lines, with axes, ticks and a legend.

use crate::figure::{save_charts, Chart};
use std::path::Path;

/// One point per finished training episode and per evaluation, `(env_steps, value)`.
#[derive(Clone, Debug, Default)]
pub struct Curves {
    /// Training episodes' returns.
    pub train_return: Vec<(f64, f64)>,
    /// Training episodes' coverage.
    pub train_coverage: Vec<(f64, f64)>,
    /// Evaluation mean returns.
    pub eval_return: Vec<(f64, f64)>,
    /// Evaluation mean coverage.
    pub eval_coverage: Vec<(f64, f64)>,
    /// Classical explorers' (name, mean return, mean coverage).
    pub baselines: Vec<(String, f64, f64)>,
}

impl Curves {
    /// Reads the `episode` and `eval` records of a `log.jsonl` that survived its resumes
    /// ([`crate::run_log::records`]).
    pub fn from_log(text: &str) -> Self {
        let mut c = Curves::default();
        for v in crate::run_log::records(text) {
            let f = |k: &str| v.get(k).and_then(|x| x.as_f64());
            let (Some(s), Some(r), Some(cov)) = (f("env_steps"), f("return"), f("coverage")) else {
                continue;
            };
            match v.get("kind").and_then(|k| k.as_str()) {
                Some("episode") => {
                    c.train_return.push((s, r));
                    c.train_coverage.push((s, cov));
                }
                Some("eval") => {
                    c.eval_return.push((s, r));
                    c.eval_coverage.push((s, cov));
                }
                _ => {}
            }
        }
        c
    }

    /// Draws the two labelled panels (return, coverage) into `path`.
    pub fn save_png(&self, path: &Path) -> Result<(), String> {
        let mut charts = vec![
            Chart::new("return", "env steps", "return")
                .dots("training episodes", self.train_return.clone())
                .line("evaluation (mean)", self.eval_return.clone()),
            Chart::new("coverage", "env steps", "coverage")
                .dots("training episodes", self.train_coverage.clone())
                .line("evaluation (mean)", self.eval_coverage.clone()),
        ];
        for (name, ret, cov) in &self.baselines {
            charts[0] = std::mem::replace(&mut charts[0], Chart::new("", "", ""))
                .level(&format!("{name} (mean)"), *ret);
            charts[1] = std::mem::replace(&mut charts[1], Chart::new("", "", ""))
                .level(&format!("{name} (mean)"), *cov);
        }
        save_charts(&charts, 1, 720, 300, path)
    }
}
