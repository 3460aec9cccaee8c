//! `curves.png` of a training run: return (top) and coverage (bottom) against environment
//! steps, training episodes as grey dots, evaluations as a black line, and the classical
//! explorers' mean levels as horizontal lines (random walk red, frontier blue).

use crate::wm::plot::{Canvas, COLORS};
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
    /// Reads the `episode` and `eval` records of a `log.jsonl`.
    pub fn from_log(text: &str) -> Self {
        let mut c = Curves::default();
        for line in text.lines() {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                continue;
            };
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

    /// Draws the two panels into `path`.
    pub fn save_png(&self, path: &Path) -> Result<(), String> {
        let (w, ph, pad) = (720usize, 260usize, 16.0f64);
        let mut c = Canvas::new(w, 2 * ph);
        let xmax = self
            .train_return
            .iter()
            .chain(&self.eval_return)
            .map(|p| p.0)
            .fold(1.0f64, f64::max);
        for (panel, (train, eval)) in [
            (&self.train_return, &self.eval_return),
            (&self.train_coverage, &self.eval_coverage),
        ]
        .into_iter()
        .enumerate()
        {
            let levels: Vec<f64> = self
                .baselines
                .iter()
                .map(|b| if panel == 0 { b.1 } else { b.2 })
                .collect();
            let ys = train
                .iter()
                .chain(eval)
                .map(|p| p.1)
                .chain(levels.iter().copied());
            let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
                (a.min(y), b.max(y))
            });
            if !lo.is_finite() {
                continue;
            }
            let span = (hi - lo).max(1e-9);
            let y0 = (panel * ph) as f64;
            let pt = |x: f64, y: f64| {
                (
                    pad + (w as f64 - 2.0 * pad) * x / xmax,
                    y0 + pad + (ph as f64 - 2.0 * pad) * (1.0 - (y - lo) / span),
                )
            };
            // Frame and zero line.
            c.line(
                (0.0, y0 + ph as f64 - 1.0),
                (w as f64, y0 + ph as f64 - 1.0),
                [200; 3],
            );
            if lo < 0.0 && hi > 0.0 {
                c.line(pt(0.0, 0.0), pt(xmax, 0.0), [225; 3]);
            }
            for (i, l) in levels.iter().enumerate() {
                c.line(
                    pt(0.0, *l),
                    pt(xmax, *l),
                    COLORS[1 + i % (COLORS.len() - 1)],
                );
            }
            for p in train.iter() {
                let (x, y) = pt(p.0, p.1);
                c.put(x.round() as i64, y.round() as i64, [150; 3]);
                c.put(x.round() as i64 + 1, y.round() as i64, [150; 3]);
            }
            for k in 0..eval.len() {
                let b = pt(eval[k].0, eval[k].1);
                c.dot(b.0, b.1, COLORS[0]);
                if k > 0 {
                    c.line(pt(eval[k - 1].0, eval[k - 1].1), b, COLORS[0]);
                }
            }
        }
        c.save(path)
    }
}
