//! Small PNG figures: the loss curves of a run and a real scan next to its reconstruction and
//! its open-loop prediction. Drawn on a plain RGB canvas (no plotting dependency).

use std::io::BufWriter;
use std::path::Path;

/// An RGB image.
pub(crate) struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    pub(crate) fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            px: vec![255; w * h * 3],
        }
    }
    pub(crate) fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    pub(crate) fn dot(&mut self, x: f64, y: f64, c: [u8; 3]) {
        for dy in -1..=1 {
            for dx in -1..=1 {
                self.put(x.round() as i64 + dx, y.round() as i64 + dy, c);
            }
        }
    }
    pub(crate) fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            self.put(
                (a.0 + (b.0 - a.0) * t).round() as i64,
                (a.1 + (b.1 - a.1) * t).round() as i64,
                c,
            );
        }
    }
    pub(crate) fn save(&self, path: &Path) -> Result<(), String> {
        let f = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut enc = png::Encoder::new(BufWriter::new(f), self.w as u32, self.h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| e.to_string())?;
        wr.write_image_data(&self.px).map_err(|e| e.to_string())
    }
}

pub(crate) const COLORS: [[u8; 3]; 6] = [
    [0, 0, 0],
    [214, 39, 40],
    [31, 119, 180],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
];

/// Loss curves: one panel per series (`name`, values over updates), log10 y axis, min-max
/// scaled per panel; panels stacked vertically.
pub fn loss_png(series: &[(String, Vec<f64>)], path: &Path) -> Result<(), String> {
    let (pw, ph, pad) = (640usize, 120usize, 10usize);
    let mut c = Canvas::new(pw, series.len().max(1) * ph);
    for (i, (_name, v)) in series.iter().enumerate() {
        let col = COLORS[i % COLORS.len()];
        let y0 = (i * ph) as f64;
        c.line(
            (0.0, y0 + ph as f64 - 1.0),
            (pw as f64, y0 + ph as f64 - 1.0),
            [200, 200, 200],
        );
        let ys: Vec<f64> = v.iter().map(|x| x.abs().max(1e-8).log10()).collect();
        if ys.len() < 2 {
            continue;
        }
        let (lo, hi) = ys
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
                (a.min(y), b.max(y))
            });
        let span = (hi - lo).max(1e-9);
        let pt = |k: usize, y: f64| {
            let x = pad as f64 + (pw - 2 * pad) as f64 * k as f64 / (ys.len() - 1) as f64;
            (
                x,
                y0 + pad as f64 + (ph - 2 * pad) as f64 * (1.0 - (y - lo) / span),
            )
        };
        for k in 1..ys.len() {
            c.line(pt(k - 1, ys[k - 1]), pt(k, ys[k]), col);
        }
    }
    c.save(path)
}

/// Three top-down polar views side by side: the real scan (black), its reconstruction (red),
/// the 5-step open-loop prediction (blue); values are normalised ranges in [0, 1], beam `i`
/// at `i * 360 / n` degrees counter-clockwise from the heading (up).
pub fn scans_png(real: &[f32], recon: &[f32], pred: &[f32], path: &Path) -> Result<(), String> {
    let s = 300usize;
    let mut c = Canvas::new(3 * s, s);
    for (p, (scan, col)) in [(real, COLORS[0]), (recon, COLORS[1]), (pred, COLORS[2])]
        .into_iter()
        .enumerate()
    {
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
