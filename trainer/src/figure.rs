//! PNG figures without a plotting stack: an RGB canvas with lines, dots and 8x8 bitmap text
//! (font8x8), and a line chart with axes, tick labels, a legend and horizontal reference
//! levels. Used for loss curves, learning curves and scan pictures.

use std::io::BufWriter;
use std::path::Path;

/// Colours for successive series.
pub const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
    [188, 189, 34],
];

/// Text colour.
pub const INK: [u8; 3] = [30, 30, 30];
const GRID: [u8; 3] = [225, 225, 225];
const GLYPH: usize = 8;

/// An RGB image, white at first. Drawing outside it is clipped.
pub struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    /// A white `w x h` canvas.
    pub fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            px: vec![255; w * h * 3],
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.w
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.h
    }

    /// The pixels, row-major RGB.
    pub fn pixels(&self) -> &[u8] {
        &self.px
    }

    /// Sets one pixel.
    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }

    /// A filled disk of radius `r` pixels.
    pub fn disk(&mut self, x: f64, y: f64, r: f64, c: [u8; 3]) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if (dx * dx + dy * dy) as f64 <= r * r + 0.25 {
                    self.put(x.round() as i64 + dx, y.round() as i64 + dy, c);
                }
            }
        }
    }

    /// A 3x3 dot.
    pub fn dot(&mut self, x: f64, y: f64, c: [u8; 3]) {
        for dy in -1..=1 {
            for dx in -1..=1 {
                self.put(x.round() as i64 + dx, y.round() as i64 + dy, c);
            }
        }
    }

    /// A one-pixel line.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
            return;
        }
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 100_000);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            self.put(
                (a.0 + (b.0 - a.0) * t).round() as i64,
                (a.1 + (b.1 - a.1) * t).round() as i64,
                c,
            );
        }
    }

    /// A line `thick` pixels wide.
    pub fn thick_line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3], thick: f64) {
        if thick <= 1.0 {
            return self.line(a, b, c);
        }
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 100_000);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            self.disk(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t, thick / 2.0, c);
        }
    }

    /// A dashed horizontal line from `x0` to `x1` at `y`.
    pub fn dashed_hline(&mut self, x0: f64, x1: f64, y: f64, c: [u8; 3]) {
        let mut x = x0;
        while x < x1 {
            self.line((x, y), ((x + 6.0).min(x1), y), c);
            x += 10.0;
        }
    }

    /// A filled rectangle.
    pub fn rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: [u8; 3]) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.put(xx, yy, c);
            }
        }
    }

    /// Text in the 8x8 font with its top-left corner at `(x, y)`; `scale` 1 or 2. Returns
    /// the width drawn in pixels. Characters outside ASCII are drawn as `?`.
    pub fn text(&mut self, x: i64, y: i64, s: &str, c: [u8; 3], scale: i64) -> i64 {
        let scale = scale.max(1);
        let mut cx = x;
        for ch in s.chars() {
            let code = if ch.is_ascii() {
                ch as usize
            } else {
                b'?' as usize
            };
            let glyph = font8x8::legacy::BASIC_LEGACY[code];
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..GLYPH {
                    if bits & (1 << col) != 0 {
                        let (px, py) = (cx + col as i64 * scale, y + row as i64 * scale);
                        self.rect(px, py, scale, scale, c);
                    }
                }
            }
            cx += GLYPH as i64 * scale;
        }
        cx - x
    }

    /// Text drawn bottom-to-top (for a y-axis label), its top-left corner at `(x, y)`.
    pub fn text_vertical(&mut self, x: i64, y: i64, s: &str, c: [u8; 3]) {
        let n = s.chars().count() as i64;
        for (k, ch) in s.chars().enumerate() {
            let code = if ch.is_ascii() {
                ch as usize
            } else {
                b'?' as usize
            };
            let glyph = font8x8::legacy::BASIC_LEGACY[code];
            let base = y + (n - 1 - k as i64) * GLYPH as i64;
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..GLYPH {
                    if bits & (1 << col) != 0 {
                        self.put(x + row as i64, base + (GLYPH - 1 - col) as i64, c);
                    }
                }
            }
        }
    }

    /// Writes the canvas as an 8-bit RGB PNG.
    pub fn save(&self, path: &Path) -> Result<(), String> {
        let f = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut enc = png::Encoder::new(BufWriter::new(f), self.w as u32, self.h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc
            .write_header()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        wr.write_image_data(&self.px)
            .map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// Width in pixels of `s` at scale 1.
pub fn text_width(s: &str) -> i64 {
    (s.chars().count() * GLYPH) as i64
}

/// A short label for a tick value.
pub fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 1e3 {
        format!("{:.0}k", v / 1e3)
    } else if a >= 10.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// About `n` round tick positions covering `[lo, hi]`.
pub fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = vec![];
    while t <= hi + step * 1e-9 {
        out.push(if t.abs() < step * 1e-9 { 0.0 } else { t });
        t += step;
    }
    out
}

/// One line of a [`Chart`].
pub struct Series {
    /// Legend entry.
    pub label: String,
    /// Points `(x, y)`; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
    /// Draw unconnected dots instead of a line.
    pub dots: bool,
}

/// A horizontal reference level (e.g. a baseline's mean), dashed, labelled at the right.
pub struct Level {
    /// Legend entry.
    pub label: String,
    /// The y value.
    pub y: f64,
}

/// A line chart panel.
pub struct Chart {
    /// Title above the panel.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Log10 y axis (values must be > 0; others are skipped).
    pub log_y: bool,
    /// The lines.
    pub series: Vec<Series>,
    /// Reference levels, drawn dashed in grey shades after the series colours.
    pub levels: Vec<Level>,
}

impl Chart {
    /// A chart with no data.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_y: false,
            series: vec![],
            levels: vec![],
        }
    }

    /// Adds a line.
    pub fn line(mut self, label: &str, points: Vec<(f64, f64)>) -> Self {
        self.series.push(Series {
            label: label.into(),
            points,
            dots: false,
        });
        self
    }

    /// Adds unconnected dots (e.g. one per training episode).
    pub fn dots(mut self, label: &str, points: Vec<(f64, f64)>) -> Self {
        self.series.push(Series {
            label: label.into(),
            points,
            dots: true,
        });
        self
    }

    /// Adds a reference level.
    pub fn level(mut self, label: &str, y: f64) -> Self {
        self.levels.push(Level {
            label: label.into(),
            y,
        });
        self
    }

    fn y_of(&self, y: f64) -> Option<f64> {
        if !y.is_finite() {
            None
        } else if self.log_y {
            (y > 0.0).then(|| y.log10())
        } else {
            Some(y)
        }
    }

    /// Draws the chart into the rectangle `(x0, y0, w, h)` of `c`.
    pub fn draw(&self, c: &mut Canvas, x0: i64, y0: i64, w: i64, h: i64) {
        let (left, right, top, bottom) = (64i64, 16i64, 22i64, 30i64);
        let legend_rows = (self.series.len() + self.levels.len()) as i64;
        let (px0, py0) = (x0 + left, y0 + top);
        let (pw, ph) = (w - left - right, h - top - bottom);
        if pw < 20 || ph < 20 {
            return;
        }
        c.text(x0 + left, y0 + 6, &self.title, INK, 1);
        let pts: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter_map(|&(x, y)| Some((x, self.y_of(y)?)).filter(|p| p.0.is_finite()))
            .collect();
        let lv: Vec<f64> = self.levels.iter().filter_map(|l| self.y_of(l.y)).collect();
        let fold = |it: &mut dyn Iterator<Item = f64>| {
            it.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
        };
        let (mut xl, mut xh) = fold(&mut pts.iter().map(|p| p.0));
        let (mut yl, mut yh) = fold(&mut pts.iter().map(|p| p.1).chain(lv.iter().copied()));
        if !xl.is_finite() {
            (xl, xh) = (0.0, 1.0);
        }
        if !yl.is_finite() {
            (yl, yh) = (0.0, 1.0);
        }
        if xh - xl < 1e-12 {
            xh = xl + 1.0;
        }
        if yh - yl < 1e-12 {
            (yl, yh) = (yl - 0.5, yh + 0.5);
        }
        let pad = 0.05 * (yh - yl);
        let (yl, yh) = (yl - pad, yh + pad);
        let sx = |x: f64| px0 as f64 + (x - xl) / (xh - xl) * pw as f64;
        let sy = |y: f64| py0 as f64 + (1.0 - (y - yl) / (yh - yl)) * ph as f64;
        // Grid, ticks and labels.
        for t in ticks(xl, xh, 6) {
            let x = sx(t);
            c.line((x, py0 as f64), (x, (py0 + ph) as f64), GRID);
            let s = tick_label(t);
            c.text(x as i64 - text_width(&s) / 2, py0 + ph + 4, &s, INK, 1);
        }
        for t in ticks(yl, yh, 5) {
            let y = sy(t);
            c.line((px0 as f64, y), ((px0 + pw) as f64, y), GRID);
            let s = if self.log_y {
                tick_label(10f64.powf(t))
            } else {
                tick_label(t)
            };
            c.text(px0 - 4 - text_width(&s), y as i64 - 4, &s, INK, 1);
        }
        c.line(
            (px0 as f64, (py0 + ph) as f64),
            ((px0 + pw) as f64, (py0 + ph) as f64),
            INK,
        );
        c.line(
            (px0 as f64, py0 as f64),
            (px0 as f64, (py0 + ph) as f64),
            INK,
        );
        c.text(
            px0 + pw / 2 - text_width(&self.x_label) / 2,
            py0 + ph + 16,
            &self.x_label,
            INK,
            1,
        );
        let yl_w = text_width(&self.y_label);
        c.text_vertical(x0 + 2, py0 + ph / 2 - yl_w / 2, &self.y_label, INK);
        // Levels, then series on top.
        let greys: [[u8; 3]; 4] = [[90, 90, 90], [150, 150, 150], [60, 60, 60], [120, 120, 120]];
        for (i, l) in self.levels.iter().enumerate() {
            if let Some(y) = self.y_of(l.y) {
                c.dashed_hline(px0 as f64, (px0 + pw) as f64, sy(y), greys[i % greys.len()]);
            }
        }
        for (i, s) in self.series.iter().enumerate() {
            let col = PALETTE[i % PALETTE.len()];
            let mut prev: Option<(f64, f64)> = None;
            for &(x, y) in &s.points {
                let Some(y) = self.y_of(y).filter(|_| x.is_finite()) else {
                    prev = None;
                    continue;
                };
                let p = (sx(x), sy(y));
                if s.dots {
                    c.disk(p.0, p.1, 1.5, col);
                } else if let Some(q) = prev {
                    c.thick_line(q, p, col, 2.0);
                } else if s.points.len() == 1 {
                    c.disk(p.0, p.1, 2.0, col);
                }
                prev = Some(p);
            }
        }
        // Legend in the top-left corner of the plot area.
        if legend_rows > 0 {
            let lw = self
                .series
                .iter()
                .map(|s| text_width(&s.label))
                .chain(self.levels.iter().map(|l| text_width(&l.label)))
                .max()
                .unwrap_or(0)
                + 30;
            let (lx, ly) = (px0 + 6, py0 + 4);
            c.rect(
                lx - 2,
                ly - 2,
                lw + 4,
                legend_rows * 11 + 2,
                [250, 250, 250],
            );
            for (i, s) in self.series.iter().enumerate() {
                let y = ly + i as i64 * 11;
                let col = PALETTE[i % PALETTE.len()];
                if s.dots {
                    c.disk((lx + 9) as f64, (y + 4) as f64, 2.0, col);
                } else {
                    c.thick_line(
                        (lx as f64, (y + 4) as f64),
                        ((lx + 18) as f64, (y + 4) as f64),
                        col,
                        2.0,
                    );
                }
                c.text(lx + 24, y, &s.label, INK, 1);
            }
            for (i, l) in self.levels.iter().enumerate() {
                let y = ly + (self.series.len() + i) as i64 * 11;
                c.dashed_hline(
                    lx as f64,
                    (lx + 18) as f64,
                    (y + 4) as f64,
                    greys[i % greys.len()],
                );
                c.text(lx + 24, y, &l.label, INK, 1);
            }
        }
    }
}

/// Charts stacked in a grid of `cols` columns, each panel `pw x ph`, saved as one PNG.
pub fn save_charts(
    charts: &[Chart],
    cols: usize,
    pw: usize,
    ph: usize,
    path: &Path,
) -> Result<(), String> {
    let cols = cols.max(1);
    let rows = charts.len().div_ceil(cols).max(1);
    let mut c = Canvas::new(cols * pw, rows * ph);
    for (i, ch) in charts.iter().enumerate() {
        let (x, y) = ((i % cols) * pw, (i / cols) * ph);
        ch.draw(&mut c, x as i64, y as i64, pw as i64, ph as i64);
    }
    c.save(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            ticks(0.0, 1.0, 5),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
        let t = ticks(-37.0, 912.0, 5);
        assert!(t.first().unwrap() >= &-37.0 && t.last().unwrap() <= &912.0);
        assert!(t.windows(2).all(|w| (w[1] - w[0] - 200.0).abs() < 1e-9));
        assert_eq!(ticks(f64::NAN, 1.0, 5).len(), 1);
        assert_eq!(tick_label(20000.0), "20k");
        assert_eq!(tick_label(0.25), "0.25");
    }

    #[test]
    fn text_and_charts_put_ink_on_the_canvas_and_survive_bad_data() {
        let mut c = Canvas::new(100, 20);
        assert_eq!(c.text(0, 0, "Ab", INK, 1), 16);
        assert!(c.pixels().iter().any(|&p| p != 255));
        let ch = Chart::new("t", "x", "y")
            .line("a", vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0)])
            .line("empty", vec![])
            .level("ref", 2.0);
        let mut c = Canvas::new(400, 300);
        ch.draw(&mut c, 0, 0, 400, 300);
        // The first series' colour appears (the line was drawn).
        let col = PALETTE[0];
        assert!(c.pixels().chunks(3).any(|p| p == col));
        let mut log = Chart::new("t", "x", "y").line("neg", vec![(0.0, -1.0), (1.0, 0.0)]);
        log.log_y = true;
        log.draw(&mut c, 0, 0, 400, 300);
    }
}
