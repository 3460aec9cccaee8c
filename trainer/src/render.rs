//! PNG pictures of episodes: the map, the explored cells (shaded by the share of episodes
//! that explored them) and each episode's path.

use std::path::Path;

use crate::sim::{Circle, ExploredGrid, OccupancyMap};

/// Why a picture could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// File creation or PNG encoding failed.
    #[error("{path}: cannot write PNG: {msg}")]
    Write {
        /// The file.
        path: String,
        /// What went wrong.
        msg: String,
    },
}

/// What to draw of one episode.
#[derive(Debug, Clone, Default)]
pub struct EpisodeTrace {
    /// Robot positions, start first.
    pub path: Vec<[f64; 2]>,
    /// Ended in a collision (drawn as a red cross at the end).
    pub collision: bool,
    /// Moving obstacles at the end of the episode.
    pub obstacles: Vec<Circle>,
    /// The step from which the policy had nothing left to do ([`crate::policy::Policy::finished_at`]).
    pub finished_at: Option<usize>,
}

use crate::figure::{Canvas, PALETTE};

/// World coordinates onto a [`Canvas`] (y up in the world, down in the picture).
struct View<'a> {
    map: &'a OccupancyMap,
    scale: usize,
    c: Canvas,
}

impl View<'_> {
    fn to_px(&self, p: [f64; 2]) -> (f64, f64) {
        let [ox, oy] = self.map.origin();
        let s = self.scale as f64 / self.map.resolution();
        ((p[0] - ox) * s, self.c.height() as f64 - (p[1] - oy) * s)
    }
    fn dot(&mut self, p: [f64; 2], r: f64, col: [u8; 3]) {
        let (x, y) = self.to_px(p);
        self.c.disk(x, y, r, col);
    }
    fn line(&mut self, a: [f64; 2], b: [f64; 2], col: [u8; 3], thick: f64) {
        let (a, b) = (self.to_px(a), self.to_px(b));
        self.c.thick_line(a, b, col, thick);
    }
}

/// Draws `map`, explored-cell counts (`counts[i]` of `episodes` explored cell `i` of the
/// `grid`'s geometry) and the traces into a PNG at `path`.
pub fn render_png(
    path: &Path,
    map: &OccupancyMap,
    grid: &ExploredGrid,
    counts: &[u32],
    episodes: usize,
    traces: &[EpisodeTrace],
) -> Result<(), RenderError> {
    let scale = (900 / map.width().max(map.height())).clamp(1, 8);
    let (w, h) = (map.width() * scale, map.height() * scale);
    let mut cv = View {
        map,
        scale,
        c: Canvas::new(w, h),
    };
    let k = grid.k();
    for iy in 0..map.height() {
        for ix in 0..map.width() {
            let blocked = map.cells()[iy * map.width() + ix];
            let e = (iy / k) * grid.width() + ix / k;
            let f = if episodes > 0 {
                counts.get(e).copied().unwrap_or(0) as f32 / episodes as f32
            } else {
                0.0
            };
            let c = if blocked {
                [40, 40, 40]
            } else {
                // White -> light blue with the share of episodes that explored the cell.
                let t = 0.15 + 0.55 * f;
                let t = if f > 0.0 { t } else { 0.0 };
                [
                    (255.0 * (1.0 - t) + 160.0 * t) as u8,
                    (255.0 * (1.0 - t) + 200.0 * t) as u8,
                    255,
                ]
            };
            let py = map.height() - 1 - iy;
            for sy in 0..scale {
                for sx in 0..scale {
                    cv.c.put((ix * scale + sx) as i64, (py * scale + sy) as i64, c);
                }
            }
        }
    }
    let thick = (scale as f64).max(2.0);
    for (n, t) in traces.iter().enumerate() {
        let col = PALETTE[n % PALETTE.len()];
        for o in &t.obstacles {
            cv.dot(
                [o.x, o.y],
                o.r / map.resolution() * scale as f64,
                [120, 120, 120],
            );
        }
        for seg in t.path.windows(2) {
            cv.line(seg[0], seg[1], col, thick);
        }
        if let Some(s) = t.path.first() {
            cv.dot(*s, 3.0 * thick, col);
        }
        if let Some(e) = t.path.last() {
            if t.collision {
                let d = 0.3;
                cv.line(
                    [e[0] - d, e[1] - d],
                    [e[0] + d, e[1] + d],
                    [220, 20, 20],
                    thick,
                );
                cv.line(
                    [e[0] - d, e[1] + d],
                    [e[0] + d, e[1] - d],
                    [220, 20, 20],
                    thick,
                );
            } else {
                cv.dot(*e, 1.5 * thick, [0, 0, 0]);
            }
        }
    }
    cv.c.save(path).map_err(|msg| RenderError::Write {
        path: path.display().to_string(),
        msg,
    })
}
