//! Deterministic generator of the four built-in maps (`vxs make-maps` writes them to
//! `sim/maps/`; a test checks the committed files still match this code).
//!
//! Maps are carved: start fully blocked, cut free rectangles (rooms, corridors), then put
//! furniture back. All sizes in metres; cells are 0.05 m.

use super::map::OccupancyMap;

/// Cell size of the built-in maps.
pub const RESOLUTION: f64 = 0.05;

/// A carving canvas: starts fully blocked; rectangles and disks are cut free or put back.
/// Shared with the floor-plan generator ([`super::floorplan`]).
pub(crate) struct Canvas {
    pub(crate) w: usize,
    pub(crate) h: usize,
    pub(crate) blocked: Vec<bool>,
}

/// Cell index range `lo..=hi` (clamped to `0..n`) that can hold a cell centre in [a, b],
/// one cell wider on each side; callers still test the exact condition.
fn span(a: f64, b: f64, n: usize) -> Option<(usize, usize)> {
    let lo = ((a / RESOLUTION - 0.5).floor() - 1.0).max(0.0);
    let hi = ((b / RESOLUTION - 0.5).ceil() + 1.0).min(n as f64 - 1.0);
    (hi >= lo && n > 0).then_some((lo as usize, hi as usize))
}

impl Canvas {
    pub(crate) fn new(wm: f64, hm: f64) -> Self {
        let w = (wm / RESOLUTION).round() as usize;
        let h = (hm / RESOLUTION).round() as usize;
        Self {
            w,
            h,
            blocked: vec![true; w * h],
        }
    }
    /// Sets every cell whose centre lies in [x0, x1] x [y0, y1].
    pub(crate) fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, blocked: bool) {
        let (Some((ix0, ix1)), Some((iy0, iy1))) = (span(x0, x1, self.w), span(y0, y1, self.h))
        else {
            return;
        };
        for iy in iy0..=iy1 {
            let cy = (iy as f64 + 0.5) * RESOLUTION;
            if cy < y0 || cy > y1 {
                continue;
            }
            for ix in ix0..=ix1 {
                let cx = (ix as f64 + 0.5) * RESOLUTION;
                if cx >= x0 && cx <= x1 {
                    self.blocked[iy * self.w + ix] = blocked;
                }
            }
        }
    }
    pub(crate) fn free(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
        self.rect(x0, y0, x1, y1, false);
    }
    pub(crate) fn wall(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
        self.rect(x0, y0, x1, y1, true);
    }
    pub(crate) fn disk(&mut self, x: f64, y: f64, r: f64) {
        let (Some((ix0, ix1)), Some((iy0, iy1))) =
            (span(x - r, x + r, self.w), span(y - r, y + r, self.h))
        else {
            return;
        };
        for iy in iy0..=iy1 {
            for ix in ix0..=ix1 {
                let cx = (ix as f64 + 0.5) * RESOLUTION - x;
                let cy = (iy as f64 + 0.5) * RESOLUTION - y;
                if cx * cx + cy * cy <= r * r {
                    self.blocked[iy * self.w + ix] = true;
                }
            }
        }
    }
    pub(crate) fn finish(self, name: &str) -> OccupancyMap {
        OccupancyMap::from_cells(name, self.w, self.h, RESOLUTION, [0.0, 0.0], self.blocked)
            .expect("generated maps are valid")
    }
}

/// Simple: 20 x 20 m open hall, a few boxes and a pillar.
pub fn simple() -> OccupancyMap {
    let mut c = Canvas::new(20.0, 20.0);
    c.free(0.25, 0.25, 19.75, 19.75);
    c.wall(4.0, 4.5, 5.5, 5.5);
    c.wall(13.5, 5.0, 14.5, 7.0);
    c.wall(9.0, 12.5, 11.0, 14.0);
    c.wall(3.5, 14.5, 4.5, 15.5);
    c.disk(15.5, 15.0, 0.6);
    c.finish("simple")
}

/// Complex: 30 x 30 m, four rooms and a central hall joined by 1.4 m corridors.
pub fn complex() -> OccupancyMap {
    let mut c = Canvas::new(30.0, 30.0);
    // Rooms.
    c.free(1.0, 1.0, 11.0, 11.0); // A, bottom-left
    c.free(19.0, 1.0, 29.0, 9.0); // B, bottom-right
    c.free(1.0, 19.0, 9.0, 29.0); // C, top-left
    c.free(17.0, 17.0, 29.0, 29.0); // D, top-right
    c.free(12.5, 12.5, 17.5, 17.5); // E, centre
                                    // Corridors (1.4 m wide).
    c.free(11.0, 4.3, 19.0, 5.7); // A-B
    c.free(4.3, 11.0, 5.7, 19.0); // A-C
    c.free(9.0, 23.3, 17.0, 24.7); // C-D
    c.free(23.3, 9.0, 24.7, 17.0); // B-D
    c.free(11.0, 9.3, 15.7, 10.7); // A-E, first leg
    c.free(14.3, 9.3, 15.7, 12.5); // A-E, second leg
    c.free(14.3, 17.5, 15.7, 20.7); // E-D, first leg
    c.free(14.3, 19.3, 17.0, 20.7); // E-D, second leg
                                    // Room A: a partition with a 1.6 m door, and a table.
    c.wall(6.9, 1.0, 7.1, 6.4);
    c.wall(2.5, 7.5, 4.5, 9.0);
    // Room B: pillars.
    c.disk(22.0, 4.0, 0.4);
    c.disk(26.0, 6.0, 0.4);
    // Room C: shelves along a wall.
    c.wall(1.0, 25.0, 3.0, 25.6);
    c.wall(5.5, 21.0, 6.5, 23.0);
    // Room D: an L-shaped inner wall and boxes.
    c.wall(20.0, 21.0, 26.0, 21.2);
    c.wall(25.8, 21.0, 26.0, 25.0);
    c.wall(19.0, 26.0, 20.5, 27.5);
    c.wall(27.0, 18.0, 28.0, 19.0);
    // Centre hall: a column.
    c.disk(15.0, 15.0, 0.5);
    c.finish("complex")
}

/// Maze: 25 x 30 m perfect maze (recursive backtracker) on a 2.5 m pitch, 0.2 m walls.
pub fn maze() -> OccupancyMap {
    const PITCH: f64 = 2.5;
    const HALF_WALL: f64 = 0.1;
    let (nx, ny) = (10usize, 12usize);
    let mut c = Canvas::new(nx as f64 * PITCH, ny as f64 * PITCH);
    // open[cell][dir]: passage from the cell east (0) or north (1).
    let mut east = vec![false; nx * ny];
    let mut north = vec![false; nx * ny];
    let mut seen = vec![false; nx * ny];
    let mut rng = SplitMix(0x005e_ed0f_3a2e);
    let mut stack = vec![0usize];
    seen[0] = true;
    while let Some(&cur) = stack.last() {
        let (x, y) = (cur % nx, cur / nx);
        let mut next = [(0usize, 0u8); 4];
        let mut n = 0;
        if x + 1 < nx && !seen[cur + 1] {
            next[n] = (cur + 1, 0);
            n += 1;
        }
        if x > 0 && !seen[cur - 1] {
            next[n] = (cur - 1, 1);
            n += 1;
        }
        if y + 1 < ny && !seen[cur + nx] {
            next[n] = (cur + nx, 2);
            n += 1;
        }
        if y > 0 && !seen[cur - nx] {
            next[n] = (cur - nx, 3);
            n += 1;
        }
        if n == 0 {
            stack.pop();
            continue;
        }
        let (to, dir) = next[(rng.next() % n as u64) as usize];
        match dir {
            0 => east[cur] = true,
            1 => east[to] = true,
            2 => north[cur] = true,
            _ => north[to] = true,
        }
        seen[to] = true;
        stack.push(to);
    }
    for y in 0..ny {
        for x in 0..nx {
            let (x0, y0) = (x as f64 * PITCH, y as f64 * PITCH);
            let (x1, y1) = (x0 + PITCH, y0 + PITCH);
            c.free(
                x0 + HALF_WALL,
                y0 + HALF_WALL,
                x1 - HALF_WALL,
                y1 - HALF_WALL,
            );
            let i = y * nx + x;
            if east[i] {
                c.free(
                    x1 - HALF_WALL,
                    y0 + HALF_WALL,
                    x1 + HALF_WALL,
                    y1 - HALF_WALL,
                );
            }
            if north[i] {
                c.free(
                    x0 + HALF_WALL,
                    y1 - HALF_WALL,
                    x1 - HALF_WALL,
                    y1 + HALF_WALL,
                );
            }
        }
    }
    c.finish("maze")
}

/// Small fixed PRNG so the maze layout never depends on a crate's stream.
struct SplitMix(u64);
impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}
