//! The 360-beam LiDAR: Amanatides-Woo grid traversal on the occupancy grid plus exact
//! ray-circle intersection for moving obstacles. The same traversal marks explored cells.
//!
//! Why it is fast: beam directions are precomputed, the grid is padded with one ring of
//! blocked cells (so the inner loop needs no bounds checks), explored-cell indices come from
//! two small per-column / per-row tables, and nothing is allocated per scan.

use super::explored::ExploredGrid;
use super::map::OccupancyMap;

/// Beams per scan; beam `i` points `i` degrees counter-clockwise from the heading.
pub const NUM_BEAMS: usize = 360;
/// Maximum range (m); a beam without a return reads exactly this.
pub const MAX_RANGE: f32 = 5.0;

/// One scan: the ranges in metres.
pub type Scan = [f32; NUM_BEAMS];

/// A circular obstacle seen by the LiDAR.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Circle {
    /// Centre x (m).
    pub x: f64,
    /// Centre y (m).
    pub y: f64,
    /// Radius (m).
    pub r: f64,
}

/// Distance along the unit ray `(px, py) + t (dx, dy)` to circle `c`, if it is hit.
/// A ray starting inside the circle hits at 0.
#[inline]
pub fn ray_circle(px: f64, py: f64, dx: f64, dy: f64, c: &Circle) -> Option<f64> {
    let (mx, my) = (px - c.x, py - c.y);
    let b = mx * dx + my * dy;
    let cc = mx * mx + my * my - c.r * c.r;
    if cc <= 0.0 {
        return Some(0.0);
    }
    if b > 0.0 {
        return None;
    }
    let disc = b * b - cc;
    if disc < 0.0 {
        return None;
    }
    Some(-b - disc.sqrt())
}

/// Ray caster for one map (immutable, shared by every env on the map).
#[derive(Debug, Clone)]
pub struct Lidar {
    cos: [f64; NUM_BEAMS],
    sin: [f64; NUM_BEAMS],
    /// Padded grid, 1 = blocked; `(w + 2) x (h + 2)`, padding ring blocked.
    grid: Vec<u8>,
    stride: usize,
    res: f64,
    origin: [f64; 2],
    max_range: f64,
    /// Explored-cell column of padded column `i` (padding maps to the nearest edge cell).
    col_ex: Vec<u32>,
    /// Explored-cell row offset (`row * width`) of padded row `j`.
    row_ex: Vec<u32>,
}

impl Lidar {
    /// Builds the caster for `map`; `explored` fixes the explored-grid geometry.
    pub fn new(map: &OccupancyMap, explored: &ExploredGrid) -> Self {
        let (w, h) = (map.width(), map.height());
        let stride = w + 2;
        let mut grid = vec![1u8; stride * (h + 2)];
        for iy in 0..h {
            for ix in 0..w {
                grid[(iy + 1) * stride + ix + 1] = map.cells()[iy * w + ix] as u8;
            }
        }
        let k = explored.k();
        let col_ex = (0..w + 2)
            .map(|i| (i.saturating_sub(1).min(w - 1) / k) as u32)
            .collect();
        let row_ex = (0..h + 2)
            .map(|j| ((j.saturating_sub(1).min(h - 1) / k) * explored.width()) as u32)
            .collect();
        let mut cos = [0.0; NUM_BEAMS];
        let mut sin = [0.0; NUM_BEAMS];
        for i in 0..NUM_BEAMS {
            let a = (i as f64).to_radians();
            cos[i] = a.cos();
            sin[i] = a.sin();
        }
        Self {
            cos,
            sin,
            grid,
            stride,
            res: map.resolution(),
            origin: map.origin(),
            max_range: MAX_RANGE as f64,
            col_ex,
            row_ex,
        }
    }

    /// Range of one ray from `(x, y)` at world angle `angle`, no explored bookkeeping.
    pub fn cast(&self, x: f64, y: f64, angle: f64, circles: &[Circle]) -> f64 {
        let (dx, dy) = (angle.cos(), angle.sin());
        let t = self.circles_limit(x, y, dx, dy, circles);
        self.traverse::<false>(x, y, dx, dy, t, None)
    }

    /// A full scan from pose `(x, y, heading)` into `out` (metres, `MAX_RANGE` = no return).
    pub fn scan(&self, x: f64, y: f64, heading: f64, circles: &[Circle], out: &mut [f64; 360]) {
        let (ch, sh) = (heading.cos(), heading.sin());
        for i in 0..NUM_BEAMS {
            let dx = ch * self.cos[i] - sh * self.sin[i];
            let dy = sh * self.cos[i] + ch * self.sin[i];
            let t = self.circles_limit(x, y, dx, dy, circles);
            out[i] = self.traverse::<false>(x, y, dx, dy, t, None);
        }
    }

    /// A full scan that also marks explored cells; beams with `skip[i]` set (occluded) are
    /// still measured but explore nothing. Returns the newly explored free area (m^2).
    pub fn scan_explore(
        &self,
        x: f64,
        y: f64,
        heading: f64,
        circles: &[Circle],
        skip: &[bool; NUM_BEAMS],
        explored: &mut ExploredGrid,
        out: &mut [f64; NUM_BEAMS],
    ) -> f64 {
        let (ch, sh) = (heading.cos(), heading.sin());
        let before = explored.explored_m2();
        for i in 0..NUM_BEAMS {
            let dx = ch * self.cos[i] - sh * self.sin[i];
            let dy = sh * self.cos[i] + ch * self.sin[i];
            let t = self.circles_limit(x, y, dx, dy, circles);
            out[i] = if skip[i] {
                self.traverse::<false>(x, y, dx, dy, t, None)
            } else {
                self.traverse::<true>(x, y, dx, dy, t, Some(explored))
            };
        }
        explored.explored_m2() - before
    }

    #[inline]
    fn circles_limit(&self, x: f64, y: f64, dx: f64, dy: f64, circles: &[Circle]) -> f64 {
        let mut t = self.max_range;
        for c in circles {
            if let Some(tc) = ray_circle(x, y, dx, dy, c) {
                t = t.min(tc);
            }
        }
        t
    }

    /// Walks the cells of the ray up to `t_max` metres; returns the range to the first
    /// blocked cell or `MAX_RANGE` when the ray ends in free space before `max_range`
    /// (a circle hit before that returns `t_max`).
    #[inline(always)]
    fn traverse<const MARK: bool>(
        &self,
        x: f64,
        y: f64,
        dx: f64,
        dy: f64,
        t_max: f64,
        mut explored: Option<&mut ExploredGrid>,
    ) -> f64 {
        let inv = 1.0 / self.res;
        // Position in padded-cell units.
        let px = (x - self.origin[0]) * inv + 1.0;
        let py = (y - self.origin[1]) * inv + 1.0;
        let limit = t_max * inv;
        let mut ix = px.floor() as isize;
        let mut iy = py.floor() as isize;
        let w = self.stride as isize;
        let h = (self.grid.len() / self.stride) as isize;
        if ix < 0 || iy < 0 || ix >= w || iy >= h {
            return 0.0;
        }
        let mut idx = (iy * w + ix) as usize;
        let grid = &self.grid[..];
        if grid[idx] != 0 {
            return 0.0;
        }
        let (sx, tdx, mut tmx) = axis(px, dx);
        let (sy, tdy, mut tmy) = axis(py, dy);
        let step_x = sx;
        let step_y = sy * w;
        loop {
            if MARK {
                if let Some(e) = explored.as_deref_mut() {
                    let c = self.col_ex[ix as usize] + self.row_ex[iy as usize];
                    e.mark(c as usize);
                }
            }
            let t;
            if tmx < tmy {
                t = tmx;
                tmx += tdx;
                ix += sx;
                idx = (idx as isize + step_x) as usize;
            } else {
                t = tmy;
                tmy += tdy;
                iy += sy;
                idx = (idx as isize + step_y) as usize;
            }
            if t >= limit {
                return if t_max < self.max_range {
                    t_max
                } else {
                    MAX_RANGE as f64
                };
            }
            // The padding ring is blocked, so idx never leaves the grid.
            if grid[idx] != 0 {
                if MARK {
                    if let Some(e) = explored.as_deref_mut() {
                        let c = self.col_ex[ix as usize] + self.row_ex[iy as usize];
                        e.mark(c as usize);
                    }
                }
                return t * self.res;
            }
        }
    }
}

/// Step sign, t per cell and t to the first boundary along one axis (cell units).
#[inline(always)]
fn axis(p: f64, d: f64) -> (isize, f64, f64) {
    if d > 0.0 {
        (1, 1.0 / d, (p.floor() + 1.0 - p) / d)
    } else if d < 0.0 {
        (-1, -1.0 / d, (p - p.floor()) / -d)
    } else {
        (0, f64::INFINITY, f64::INFINITY)
    }
}
