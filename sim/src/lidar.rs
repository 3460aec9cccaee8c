//! The 360-beam LiDAR: Amanatides-Woo grid traversal on the occupancy grid plus exact
//! ray-circle intersection for moving obstacles; explored cells are marked by a second walk
//! on the 0.1 m explored grid that visits exactly the explored cells of the fine walk.
//!
//! Why it is fast: beam directions are precomputed, the ray jumps through open space by a
//! distance-field bound and walks cells only near walls, the grid is padded with one ring of
//! blocked cells (so the inner loop needs no bounds checks) and holds one byte per cell, the
//! explored walk takes 0.1 m steps, and nothing is allocated per scan.

use super::explored::ExploredGrid;
use super::map::OccupancyMap;
use super::robot::Pose;

/// Beams per scan; beam `i` points `i` degrees counter-clockwise from the heading.
pub const NUM_BEAMS: usize = 360;
/// Maximum range (m); a beam without a return reads exactly this.
pub const MAX_RANGE: f32 = 5.0;

/// Cell value of a blocked cell in the caster's grid.
const BLOCKED: u8 = u8::MAX;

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
    /// Padded grid, `(w + 2) x (h + 2)`, padding ring blocked. [`BLOCKED`] marks a blocked
    /// cell; a free cell holds a lower bound (whole cells, at most 254) on the distance from
    /// any point of the cell to any blocked cell, which lets the march jump through open
    /// space. One byte per cell keeps the Complex grid (360 KB) in L2.
    cells: Vec<u8>,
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
    /// `clearance` is the map's chamfer field (see [`super::World::clearance`]).
    pub fn new(map: &OccupancyMap, explored: &ExploredGrid, clearance: &[f32]) -> Self {
        let (w, h) = (map.width(), map.height());
        let stride = w + 2;
        let mut cells = vec![BLOCKED; stride * (h + 2)];
        let inv = 1.0 / map.resolution() as f32;
        for iy in 0..h {
            for ix in 0..w {
                if map.cells()[iy * w + ix] {
                    continue;
                }
                // The chamfer overestimates Euclidean distance by at most 8.24%; a point in
                // the cell and a point of the blocked cell are at most sqrt(2)/2 cell from
                // their centres each.
                let c = clearance[iy * w + ix] * inv / 1.0824 - std::f32::consts::SQRT_2;
                // Flooring keeps it a lower bound.
                cells[(iy + 1) * stride + ix + 1] = c.clamp(0.0, 254.0) as u8;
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
            cells,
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
        self.march(x, y, dx, dy, t)
    }

    /// A full scan from `pose` into `out` (metres, `MAX_RANGE` = no return).
    pub fn scan(&self, pose: &Pose, circles: &[Circle], out: &mut [f64; NUM_BEAMS]) {
        let (x, y) = (pose.x, pose.y);
        let (ch, sh) = (pose.theta.cos(), pose.theta.sin());
        for (i, o) in out.iter_mut().enumerate() {
            let dx = ch * self.cos[i] - sh * self.sin[i];
            let dy = sh * self.cos[i] + ch * self.sin[i];
            let t = self.circles_limit(x, y, dx, dy, circles);
            *o = self.march(x, y, dx, dy, t);
        }
    }

    /// A full scan that also marks explored cells; beams with `skip[i]` set (occluded) are
    /// still measured but explore nothing. Returns the newly explored free area (m^2).
    ///
    /// Ranges come from the distance-field march (same as [`Lidar::scan`]); the explored
    /// cells are then marked by a second, coarse cell walk on the 0.1 m grid up to the
    /// range, plus the explored cell of the blocked cell that stopped the beam. That is the
    /// same set of cells as marking every map cell of the fine walk (a 0.1 m cell is the
    /// union of its map cells), with `k^2`-fold fewer cells to visit.
    pub fn scan_explore(
        &self,
        pose: &Pose,
        circles: &[Circle],
        skip: &[bool; NUM_BEAMS],
        explored: &mut ExploredGrid,
        out: &mut [f64; NUM_BEAMS],
    ) -> f64 {
        let (x, y) = (pose.x, pose.y);
        let (ch, sh) = (pose.theta.cos(), pose.theta.sin());
        let before = explored.explored_m2();
        let inv = 1.0 / self.res;
        let px = (x - self.origin[0]) * inv + 1.0;
        let py = (y - self.origin[1]) * inv + 1.0;
        let (fx, fy) = (px.floor() as isize, py.floor() as isize);
        let h = (self.cells.len() / self.stride) as isize;
        let start_free = fx >= 0
            && fy >= 0
            && fx < self.stride as isize
            && fy < h
            && self.cells[fy as usize * self.stride + fx as usize] != BLOCKED;
        for (i, o) in out.iter_mut().enumerate() {
            let dx = ch * self.cos[i] - sh * self.sin[i];
            let dy = sh * self.cos[i] + ch * self.sin[i];
            let t = self.circles_limit(x, y, dx, dy, circles);
            let (r, hit) = self.march_hit(x, y, dx, dy, t);
            *o = r;
            if start_free && !skip[i] {
                // The fine walk stops at the blocked cell's entry or at the limit.
                let end = if hit != usize::MAX { r } else { t };
                self.mark_coarse(px, py, fx, fy, dx, dy, end * inv, explored);
                if hit != usize::MAX {
                    let c = self.col_ex[hit % self.stride] + self.row_ex[hit / self.stride];
                    explored.mark(c as usize);
                }
            }
        }
        explored.explored_m2() - before
    }

    /// Marks the explored cells the ray from padded-cell position `(px, py)` (in padded
    /// cell `(fx, fy)`, free) enters before `limit` (cell units).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn mark_coarse(
        &self,
        px: f64,
        py: f64,
        fx: isize,
        fy: isize,
        dx: f64,
        dy: f64,
        limit: f64,
        explored: &mut ExploredGrid,
    ) {
        let k = explored.k();
        let (cw, chh) = (explored.width(), explored.height());
        // Start cell from the same tables the fine walk used.
        let mut cx = self.col_ex[fx as usize] as usize;
        let mut cy = self.row_ex[fy as usize] as usize / cw;
        let kf = k as f64;
        // Boundaries of explored cell cx are padded-cell coordinates cx*k+1 and (cx+1)*k+1.
        let axis_c = |p: f64, d: f64, c: usize| -> (isize, f64, f64) {
            let lo = (c * k + 1) as f64;
            if d > 0.0 {
                (1, kf / d, (lo + kf - p) / d)
            } else if d < 0.0 {
                (-1, -kf / d, (p - lo) / -d)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            }
        };
        let (sx, tdx, mut tmx) = axis_c(px, dx, cx);
        let (sy, tdy, mut tmy) = axis_c(py, dy, cy);
        let step_y = sy.wrapping_mul(cw as isize);
        let mut c = cy * cw + cx;
        explored.mark(c);
        loop {
            let along_x = tmx < tmy;
            let t = if along_x { tmx } else { tmy };
            if t >= limit {
                return;
            }
            tmx += if along_x { tdx } else { 0.0 };
            tmy += if along_x { 0.0 } else { tdy };
            cx = cx.wrapping_add_signed(if along_x { sx } else { 0 });
            cy = cy.wrapping_add_signed(if along_x { 0 } else { sy });
            c = c.wrapping_add_signed(if along_x { sx } else { step_y });
            // Only float rounding at the map edge could step outside (the padding ring
            // stops the beam first); wrapping makes negatives huge.
            if cx >= cw || cy >= chh {
                return;
            }
            explored.mark(c);
        }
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

    /// Same result as the plain traversal, faster in open space: jump by the safe distance
    /// while it is at least 2 cells, walk cells (DDA) near obstacles.
    #[inline(always)]
    fn march(&self, x: f64, y: f64, dx: f64, dy: f64, t_max: f64) -> f64 {
        self.march_hit(x, y, dx, dy, t_max).0
    }

    /// [`Self::march`] plus the padded index of the blocked cell hit (`usize::MAX`: none,
    /// or the ray starts in a blocked cell).
    #[inline(always)]
    fn march_hit(&self, x: f64, y: f64, dx: f64, dy: f64, t_max: f64) -> (f64, usize) {
        let inv = 1.0 / self.res;
        let px0 = (x - self.origin[0]) * inv + 1.0;
        let py0 = (y - self.origin[1]) * inv + 1.0;
        let limit = t_max * inv;
        let no_hit = if t_max < self.max_range {
            t_max
        } else {
            MAX_RANGE as f64
        };
        let w = self.stride as isize;
        let h = (self.cells.len() / self.stride) as isize;
        if !(px0 >= 0.0 && py0 >= 0.0) {
            return (0.0, usize::MAX);
        }
        // Non-negative, so truncation is floor (and avoids a libm call).
        let (fx, fy) = (px0 as isize, py0 as isize);
        if fx >= w || fy >= h || self.cells[(fy * w + fx) as usize] == BLOCKED {
            return (0.0, usize::MAX);
        }
        let cells = &self.cells[..];
        let mut t0 = 0.0;
        loop {
            let (px, py) = (px0 + t0 * dx, py0 + t0 * dy);
            // Every point marched to is in a free cell inside the padding ring: px, py >= 1.
            let mut idx = (py as usize)
                .wrapping_mul(w as usize)
                .wrapping_add(px as usize);
            let s = cells[idx] as f64;
            if s >= 2.0 {
                t0 += s;
                if t0 >= limit {
                    return (no_hit, usize::MAX);
                }
                continue;
            }
            let (sx, tdx, mut tmx) = axis_pos(px, dx);
            let (sy, tdy, mut tmy) = axis_pos(py, dy);
            let (step_x, step_y) = (sx, sy.wrapping_mul(w));
            loop {
                let along_x = tmx < tmy;
                let t = if along_x { tmx } else { tmy };
                tmx += if along_x { tdx } else { 0.0 };
                tmy += if along_x { 0.0 } else { tdy };
                idx = idx.wrapping_add_signed(if along_x { step_x } else { step_y });
                if t0 + t >= limit {
                    return (no_hit, usize::MAX);
                }
                let b = cells[idx];
                if b == BLOCKED {
                    return ((t0 + t) * self.res, idx);
                }
                let s = b as f64;
                if s >= 4.0 {
                    // The entry point lies in this cell, so its safe distance holds there.
                    t0 += t + s;
                    if t0 >= limit {
                        return (no_hit, usize::MAX);
                    }
                    break;
                }
            }
        }
    }

    /// Walks the cells of the ray up to `t_max` metres; returns the range to the first
    /// blocked cell or `MAX_RANGE` when the ray ends in free space before `max_range`
    /// (a circle hit before that returns `t_max`).
    /// Kept as the reference the fast paths are tested against.
    #[cfg(test)]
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
        let h = (self.cells.len() / self.stride) as isize;
        if ix < 0 || iy < 0 || ix >= w || iy >= h {
            return 0.0;
        }
        let mut idx = (iy * w + ix) as usize;
        let cells = &self.cells[..];
        if cells[idx] == BLOCKED {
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
            // Branch-free step (selects compile to conditional moves): which axis is
            // crossed next is a coin flip the branch predictor cannot learn.
            let along_x = tmx < tmy;
            let t = if along_x { tmx } else { tmy };
            tmx += if along_x { tdx } else { 0.0 };
            tmy += if along_x { 0.0 } else { tdy };
            ix += if along_x { sx } else { 0 };
            iy += if along_x { 0 } else { sy };
            idx = (idx as isize + if along_x { step_x } else { step_y }) as usize;
            if t >= limit {
                return if t_max < self.max_range {
                    t_max
                } else {
                    MAX_RANGE as f64
                };
            }
            // The padding ring is blocked, so idx never leaves the grid.
            if cells[idx] == BLOCKED {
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

/// [`axis`] for `p >= 0` without the libm `floor` call (truncation is floor there).
#[inline(always)]
fn axis_pos(p: f64, d: f64) -> (isize, f64, f64) {
    let f = (p as u64) as f64;
    if d > 0.0 {
        (1, 1.0 / d, (f + 1.0 - p) / d)
    } else if d < 0.0 {
        (-1, -1.0 / d, (p - f) / -d)
    } else {
        (0, f64::INFINITY, f64::INFINITY)
    }
}

/// Step sign, t per cell and t to the first boundary along one axis (cell units).
#[inline(always)]
#[cfg(test)]
fn axis(p: f64, d: f64) -> (isize, f64, f64) {
    if d > 0.0 {
        (1, 1.0 / d, (p.floor() + 1.0 - p) / d)
    } else if d < 0.0 {
        (-1, -1.0 / d, (p - p.floor()) / -d)
    } else {
        (0, f64::INFINITY, f64::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BuiltinEnv, Env, EnvConfig, World};
    use std::sync::Arc;

    /// The march plus coarse marking must give the fine walk's ranges and exactly its set
    /// of explored cells, from many poses on the maps with walls at all angles.
    #[test]
    fn scan_explore_matches_the_fine_walk() {
        for b in [BuiltinEnv::Complex, BuiltinEnv::Maze] {
            let world = Arc::new(World::new(Arc::new(b.load_map().unwrap()), 0.5).unwrap());
            let lidar = world.lidar();
            let mut env = Env::new(Arc::clone(&world), EnvConfig::default()).unwrap();
            let circles = [Circle {
                x: 0.0,
                y: 0.0,
                r: 0.3,
            }];
            for seed in 0..40u64 {
                env.reset(seed).unwrap();
                let mut p = env.pose();
                // Odd headings so beams are not axis-aligned; some with a circle nearby.
                p.theta += seed as f64 * 0.137;
                let cs: &[Circle] = if seed % 3 == 0 { &[] } else { &circles };
                let cs: Vec<Circle> = cs
                    .iter()
                    .map(|c| Circle {
                        x: p.x + 0.8 + 0.1 * (seed % 5) as f64,
                        y: p.y - 0.4,
                        ..*c
                    })
                    .collect();
                let mut fast = world.new_explored();
                let mut slow = world.new_explored();
                let mut out = [0.0; NUM_BEAMS];
                let skip: [bool; NUM_BEAMS] = std::array::from_fn(|i| i % 17 == seed as usize % 17);
                let d = lidar.scan_explore(&p, &cs, &skip, &mut fast, &mut out);
                for i in 0..NUM_BEAMS {
                    let a = p.theta + (i as f64).to_radians();
                    let (ch, sh) = (p.theta.cos(), p.theta.sin());
                    let dx = ch * lidar.cos[i] - sh * lidar.sin[i];
                    let dy = sh * lidar.cos[i] + ch * lidar.sin[i];
                    let t = lidar.circles_limit(p.x, p.y, dx, dy, &cs);
                    let r = if skip[i] {
                        lidar.traverse::<false>(p.x, p.y, dx, dy, t, None)
                    } else {
                        lidar.traverse::<true>(p.x, p.y, dx, dy, t, Some(&mut slow))
                    };
                    assert!(
                        (r - out[i]).abs() < 1e-9,
                        "{b:?} seed {seed} beam {i} (angle {a}): {r} vs {}",
                        out[i]
                    );
                }
                assert_eq!(fast.explored(), slow.explored(), "{b:?} seed {seed}");
                assert!((d - slow.explored_m2()).abs() < 1e-9);
            }
        }
    }
}
