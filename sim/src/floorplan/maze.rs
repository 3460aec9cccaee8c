//! Maze sections: a grid of cells carved into passages, some merged into open rooms.

use super::*;

/// A maze filling `r`: `nx x ny` cells, walls `2 hw` thick. Cells inside one of `merge`
/// (cell ranges) become open rooms. Returns walls and passages.
pub(super) struct Maze {
    pub(super) r: Rect,
    pub(super) nx: usize,
    pub(super) ny: usize,
}

impl Maze {
    pub(super) fn new(r: Rect, pitch: f64) -> Self {
        let nx = ((r.w() / pitch).round() as usize).max(2);
        let ny = ((r.h() / pitch).round() as usize).max(2);
        Self { r, nx, ny }
    }
    pub(super) fn gx(&self, i: usize) -> f64 {
        if i == self.nx {
            self.r.x1
        } else {
            snap(self.r.x0 + self.r.w() * i as f64 / self.nx as f64)
        }
    }
    pub(super) fn gy(&self, j: usize) -> f64 {
        if j == self.ny {
            self.r.y1
        } else {
            snap(self.r.y0 + self.r.h() * j as f64 / self.ny as f64)
        }
    }
    /// Centres of the cells along the bottom (`along_x`) or left edge.
    pub(super) fn centres(&self, along_x: bool) -> Vec<(f64, f64)> {
        if along_x {
            (0..self.nx).map(|i| (self.gx(i), self.gx(i + 1))).collect()
        } else {
            (0..self.ny).map(|j| (self.gy(j), self.gy(j + 1))).collect()
        }
    }
    pub(super) fn carve(
        &self,
        plan: &mut Plan,
        rng: &mut ChaCha8Rng,
        hw: f64,
        merge: &[(usize, usize, usize, usize)],
        braid: f64,
    ) {
        let (nx, ny) = (self.nx, self.ny);
        let merged = |x: usize, y: usize| {
            merge
                .iter()
                .any(|&(x0, y0, x1, y1)| x >= x0 && x < x1 && y >= y0 && y < y1)
        };
        // Recursive backtracker; east[i] / north[i]: passage to the east / north neighbour.
        let mut east = vec![false; nx * ny];
        let mut north = vec![false; nx * ny];
        let mut seen = vec![false; nx * ny];
        let start = rng.random_range(0..nx * ny);
        let mut stack = vec![start];
        seen[start] = true;
        while let Some(&cur) = stack.last() {
            let (x, y) = (cur % nx, cur / nx);
            let mut next = Vec::with_capacity(4);
            if x + 1 < nx && !seen[cur + 1] {
                next.push(cur + 1);
            }
            if x > 0 && !seen[cur - 1] {
                next.push(cur - 1);
            }
            if y + 1 < ny && !seen[cur + nx] {
                next.push(cur + nx);
            }
            if y > 0 && !seen[cur - nx] {
                next.push(cur - nx);
            }
            if next.is_empty() {
                stack.pop();
                continue;
            }
            let to = next[rng.random_range(0..next.len())];
            match to {
                t if t == cur + 1 => east[cur] = true,
                t if t + 1 == cur => east[t] = true,
                t if t == cur + nx => north[cur] = true,
                t => north[t] = true,
            }
            seen[to] = true;
            stack.push(to);
        }
        for i in 0..nx * ny {
            east[i] |= rng.random_bool(braid);
            north[i] |= rng.random_bool(braid);
        }
        let e = RESOLUTION;
        for y in 0..ny {
            for x in 0..nx {
                let i = y * nx + x;
                let (x0, x1, y0, y1) = (self.gx(x), self.gx(x + 1), self.gy(y), self.gy(y + 1));
                // A passage runs between posts, or up to the maze's edge where there is none.
                let (py0, py1) = (
                    if y == 0 { y0 } else { y0 + hw },
                    if y + 1 == ny { y1 } else { y1 - hw },
                );
                let (px0, px1) = (
                    if x == 0 { x0 } else { x0 + hw },
                    if x + 1 == nx { x1 } else { x1 - hw },
                );
                if x + 1 < nx && !(merged(x, y) && merged(x + 1, y)) {
                    if east[i] {
                        plan.doors.push(Door {
                            x: x1,
                            y: snap((py0 + py1) / 2.0),
                            along_x: false,
                            width: py1 - py0,
                            passage: true,
                        });
                    } else {
                        plan.wall(Rect::new(x1 - hw, y0 - e, x1 + hw, y1 + e));
                    }
                }
                if y + 1 < ny && !(merged(x, y) && merged(x, y + 1)) {
                    if north[i] {
                        plan.doors.push(Door {
                            x: snap((px0 + px1) / 2.0),
                            y: y1,
                            along_x: true,
                            width: px1 - px0,
                            passage: true,
                        });
                    } else {
                        plan.wall(Rect::new(x0 - e, y1 - hw, x1 + e, y1 + hw));
                    }
                }
            }
        }
        // Posts at inner grid points (not inside a merged room) keep every passage exactly
        // pitch minus one wall wide.
        for gy in 1..ny {
            for gx in 1..nx {
                let inside = merged(gx - 1, gy - 1)
                    && merged(gx, gy - 1)
                    && merged(gx - 1, gy)
                    && merged(gx, gy);
                if !inside {
                    let (px, py) = (self.gx(gx), self.gy(gy));
                    plan.wall(Rect::new(px - hw, py - hw, px + hw, py + hw));
                }
            }
        }
    }
}
