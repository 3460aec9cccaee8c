//! The world model's figures: loss curves of a run, and a real scan next to its
//! reconstruction and its open-loop prediction.

use crate::figure::{save_charts, Canvas, Chart, INK, PALETTE};
use std::path::Path;

/// Loss curves: one labelled panel per series (`name`, values over updates), log10 y axis
/// where every value is positive, two panels per row.
pub fn loss_png(series: &[(String, Vec<f64>)], path: &Path) -> Result<(), String> {
    let charts: Vec<Chart> = series
        .iter()
        .map(|(name, v)| {
            let pts = v.iter().enumerate().map(|(k, &y)| (k as f64, y)).collect();
            let mut c = Chart::new(name, "update", "value").line(name, pts);
            c.log_y = !v.is_empty() && v.iter().all(|&y| y > 0.0);
            c
        })
        .collect();
    save_charts(&charts, 2, 480, 260, path)
}

/// Three top-down polar views side by side: the real scan (black), its reconstruction (red),
/// the 5-step open-loop prediction (blue); values are normalised ranges in [0, 1], beam `i`
/// at `i * 360 / n` degrees counter-clockwise from the heading (up).
pub fn scans_png(real: &[f32], recon: &[f32], pred: &[f32], path: &Path) -> Result<(), String> {
    let s = 300usize;
    let mut c = Canvas::new(3 * s, s + 16);
    let cols = [INK, PALETTE[1], PALETTE[0]];
    for (p, (scan, col)) in [(real, cols[0]), (recon, cols[1]), (pred, cols[2])]
        .into_iter()
        .enumerate()
    {
        let title = ["real scan", "reconstruction", "5-step prediction"][p];
        c.text((p * s + 8) as i64, (s + 4) as i64, title, col, 1);
        let (cx, cy) = ((p * s + s / 2) as f64, (s / 2) as f64);
        let r = (s / 2 - 8) as f64;
        for k in 0..360 {
            let a = (k as f64).to_radians();
            c.put(
                (cx + r * a.cos()).round() as i64,
                (cy + r * a.sin()).round() as i64,
                [220, 220, 220],
            );
        }
        c.dot(cx, cy, [0, 160, 0]);
        c.line((cx, cy), (cx, cy - 12.0), [0, 160, 0]);
        let n = scan.len().max(1);
        for (i, &v) in scan.iter().enumerate() {
            // Heading up, counter-clockwise: angle from +y towards -x.
            let a = i as f64 * std::f64::consts::TAU / n as f64;
            let d = r * v.clamp(0.0, 1.0) as f64;
            c.dot(cx - d * a.sin(), cy - d * a.cos(), col);
        }
        if p > 0 {
            c.line(
                ((p * s) as f64, 0.0),
                ((p * s) as f64, s as f64),
                [180, 180, 180],
            );
        }
    }
    c.save(path)
}
