//! The robot's own map: a scrolling occupancy window built from each scan and the odometry
//! pose, turned into per-beam input channels for the policy's encoder.
//!
//! Why: the policy sees one scan; without a memory of what it has seen, every direction of
//! a finished room looks the same. [`Mapper::update`] folds each scan into a robot-centred
//! 25.6 m window; [`Mapper::features`] then says, per beam direction, how near unexplored
//! space is along that ray (`unknown`) and which way the nearest reachable frontier lies
//! along a path (`frontier`). `docs/mapper.md` gives the exact definitions and costs.
//!
//! Invariants (rust-embedded style, like the rest of the runtime):
//! - All memory is the caller's `M` (`&mut [u8]`, `Vec<u8>`, `Box<[u8]>`, ...), at least
//!   [`MEM_BYTES`] long, checked once in [`Mapper::new`]. Nothing is allocated.
//! - No input panics: NaN/inf ranges follow REP 117, a non-finite or huge pose updates
//!   nothing, any scan length works (work is linear in it).
//! - Work per call is bounded: at most [`MAX_RAY_CELLS`] cells per beam, at most
//!   [`BLOCKS`] blocks per search, at most [`CELLS`] cells cleared per scroll.
//!
//! Frames: REP 103/105 odom frame (x forward, y left, yaw counter-clockwise from +x, metres
//! and radians). Beam `i` of `n` points `i * 2 pi / n` counter-clockwise from the heading.
#![deny(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic
)]

use crate::error::Error;
use core::f32::consts::{SQRT_2, TAU};

/// Cell edge in metres. A cell's world index along an axis is `floor(coordinate / CELL)`.
pub const CELL: f32 = 0.1;
/// Cells along each side of the window (25.6 m).
pub const SIDE: usize = 256;
/// Cells in the window; also the grid's bytes (one byte per cell).
pub const CELLS: usize = SIDE * SIDE;
/// Cells along each side of a search block (0.2 m blocks).
pub const BLOCK: usize = 2;
/// Blocks along each side of the window.
pub const BLOCK_SIDE: usize = SIDE / BLOCK;
/// Blocks in the window; bounds the frontier search's work.
pub const BLOCKS: usize = BLOCK_SIDE * BLOCK_SIDE;
/// Bytes of caller memory a [`Mapper`] needs: the grid, one byte per block for the search,
/// and a `u16` queue of [`BLOCKS`] entries (also the scratch list of beam end cells).
pub const MEM_BYTES: usize = CELLS + BLOCKS + 2 * BLOCKS;

/// Cell byte of a never-seen cell (every cell after a clear: clearing is a zero fill).
pub const UNKNOWN: u8 = 0;
/// Bit set in every seen cell; the low bits hold the occupancy evidence.
pub const SEEN_BIT: u8 = 0x80;
/// Mask of the evidence counter in a cell byte.
pub const EVIDENCE_MASK: u8 = 0x0f;
/// Evidence added by each beam that ends in a cell (a real return).
pub const HIT_GAIN: u8 = 3;
/// Evidence removed by each beam that passes through a cell.
pub const MISS_LOSS: u8 = 1;
/// Evidence saturates here, so a wall seen for a long time needs at most this many
/// pass-throughs to fade (moving obstacles clear within a scan or two).
pub const EVIDENCE_MAX: u8 = 12;
/// A seen cell is occupied when its evidence is at least this. `HIT_GAIN >= OCCUPIED_AT`,
/// so every cell a beam ended in during the latest update reads occupied. The
/// word-parallel block building tests `evidence & 0x0e`, so it is fixed at 2 (asserted).
pub const OCCUPIED_AT: u8 = 2;

/// Rays (scan beams and look-ahead rays) stop at this distance in metres. The robot's cell
/// is at least 126 cells from every window edge, so every ray stays inside the window.
pub const RAY_LIMIT: f32 = 12.0;
/// Look-ahead of the `unknown` channel in metres.
pub const LOOKAHEAD: f32 = RAY_LIMIT;
/// Upper bound on the cells one ray visits (a ray of `RAY_LIMIT` crosses at most
/// `RAY_LIMIT / CELL * sqrt 2 + 2` cells; the walker also stops at the window edge).
pub const MAX_RAY_CELLS: usize = 2 * SIDE;
/// A hit's end cell is the cell containing the point this far (m) beyond the range, so a
/// return exactly on a cell boundary lands in the cell behind it (the obstacle's cell).
pub const HIT_EPS: f32 = 1e-3;
/// Poses with `|x|` or `|y|` above this (m) are rejected like NaN: f32 still resolves
/// 1 cm there and cell indices stay far from `i32` overflow.
pub const POSE_LIMIT: f32 = 1.0e5;

/// Occupied blocks are inflated by this many blocks (Chebyshev, 0.2 m) before the search:
/// keeps the path off walls while a 0.8 m door (at least 3 whole free blocks) stays open.
/// The word-parallel inflation is written for 1 (a compile-time assert guards it).
pub const INFLATE_BLOCKS: usize = 1;
/// The frontier's bearing is taken towards the path point nearest the robot (along the
/// path) that is at least this far (m) from it; the frontier itself when it is nearer.
pub const AIM_DISTANCE: f32 = 1.0;
/// Width (radians, 15 degrees) of the frontier channel's bump.
pub const FRONTIER_SIGMA: f32 = 15.0 * core::f32::consts::PI / 180.0;
/// The bump's height is `1 / (1 + path_length / FRONTIER_DECAY)` (m).
pub const FRONTIER_DECAY: f32 = 5.0;
/// The search keeps the previous step's frontier while one lies within [`STICK_RADIUS`]
/// blocks of it and at most this many more search steps (0.2 m each) away than the
/// nearest. Without it, two frontiers at nearly the same distance take turns as the
/// nearest while the evidence of a few cells flickers, and a robot that turns toward one
/// is sent back to the other.
pub const STICK_BLOCKS: u32 = 5;
/// For how many consecutive steps the previous frontier is kept while it is still a
/// frontier but the search did not reach it within [`STICK_BLOCKS`] of the nearest (its
/// aim point is kept, the bearing taken from the new pose). The evidence of a cell in a
/// narrow gap can flicker with the heading; a frontier that comes and goes every other
/// step would otherwise send a turning robot back and forth for ever. The cost: a
/// frontier that became truly unreachable, or much farther than a new one, is followed
/// for 1 s more.
pub const HOLD_STEPS: u8 = 10;
/// How far (blocks, Chebyshev) a frontier block may be from the previous step's and
/// still count as the same frontier (it recedes as the robot explores it).
pub const STICK_RADIUS: i32 = 2;

/// A pose in the odom frame (REP 103/105).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose2 {
    /// Forward position (m).
    pub x: f32,
    /// Left position (m).
    pub y: f32,
    /// Heading, counter-clockwise from +x (radians, any finite value).
    pub yaw: f32,
}

/// What [`Mapper::cell`] reports about one world cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellState {
    /// Inside the window, never seen since it entered the window.
    Unknown,
    /// Seen, evidence below [`OCCUPIED_AT`].
    Free,
    /// Seen, evidence at least [`OCCUPIED_AT`].
    Occupied,
    /// Not inside the window (or no scan has placed the window yet).
    Outside,
}

/// The nearest reachable frontier found by [`Mapper::features`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frontier {
    /// Bearing of the aim point relative to the heading, radians in `[-pi, pi]` (CCW).
    pub bearing: f32,
    /// Length (m) of the block path from the robot's block to the frontier block
    /// (0.2 m per straight step, 0.28 m per diagonal step).
    pub path_length: f32,
    /// Aim point (odom x, y; a block centre) the bearing points at, see [`AIM_DISTANCE`].
    pub aim: [f32; 2],
    /// Centre of the frontier block (odom x, y).
    pub target: [f32; 2],
}

/// Work done by the latest calls, for cost accounting and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Work {
    /// Cells visited by the latest [`Mapper::update`]'s rays.
    pub update_cells: u32,
    /// Cells cleared by the latest update's scroll (0, a few rows/columns, or [`CELLS`]).
    pub cleared_cells: u32,
    /// Cells visited by the latest [`Mapper::features`]' look-ahead rays.
    pub feature_cells: u32,
    /// Blocks taken from the queue by the latest frontier search (at most [`BLOCKS`]).
    pub search_blocks: u32,
}

// Search block bits.
const BLK_OCC: u8 = 1;
const BLK_SEEN: u8 = 2;
const BLK_NEAR: u8 = 4;
const BLK_VISITED: u8 = 8;
const BLK_PARENT_SHIFT: u8 = 4;
const BLK_PARENT_MASK: u8 = 0x70;

/// Search steps: the four straight moves first, then the diagonals.
const STEPS: [(i32, i32); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// Block index offsets of [`STEPS`] (`dy * BLOCK_SIDE + dx`).
const STEP_OFFSETS: [isize; 8] = {
    let w = BLOCK_SIDE as isize;
    [1, -1, w, -w, w + 1, -w + 1, w - 1, -w - 1]
};

/// The robot-owned scrolling map. See the module docs for the invariants.
///
/// Memory layout of `mem` (first [`MEM_BYTES`] bytes): the grid, `CELLS` bytes, cell of
/// world index `(wx, wy)` at `(wy mod 256) * 256 + (wx mod 256)` (ring addressing, so
/// scrolling never moves data); then `BLOCKS` bytes of search blocks (rebuilt by every
/// [`Mapper::features`]); then `2 * BLOCKS` bytes of `u16` queue/scratch.
#[derive(Clone, Debug)]
pub struct Mapper<M> {
    mem: M,
    /// World index of the window's lowest block (x, y); the window covers blocks
    /// `lo .. lo + BLOCK_SIDE`, cells `2 lo .. 2 lo + SIDE`. `None` until the first scan.
    lo: Option<(i32, i32)>,
    /// World index of the frontier block the latest search chose (see [`STICK_BLOCKS`]).
    target: Option<(i32, i32)>,
    /// The latest frontier returned and the steps it has been held unreached
    /// (see [`HOLD_STEPS`]).
    last: Option<Frontier>,
    held: u8,
    work: Work,
}

/// Where a ray starts: the start cell's window offset and the position inside it.
#[derive(Clone, Copy)]
struct Start {
    /// Offset of the start cell from the window's low corner, cells.
    ox: i32,
    oy: i32,
    /// Position inside the start cell, `[0, 1)` cells.
    fx: f32,
    fy: f32,
    /// Ring index of the window's low corner cell (x, y), `0..SIDE`.
    base: (i32, i32),
}

/// A validated pose in cell units: world cell index and fraction inside it.
#[derive(Clone, Copy)]
struct CellPose {
    cx: i32,
    cy: i32,
    fx: f32,
    fy: f32,
    cos: f32,
    sin: f32,
}

impl CellPose {
    /// `None` for a non-finite or too large pose.
    fn new(pose: Pose2) -> Option<Self> {
        let ok = |v: f32| v.is_finite() && v.abs() <= POSE_LIMIT;
        if !ok(pose.x) || !ok(pose.y) || !pose.yaw.is_finite() {
            return None;
        }
        let (px, py) = (pose.x / CELL, pose.y / CELL);
        let (flx, fly) = (libm::floorf(px), libm::floorf(py));
        // Reduce first: sincosf of a huge angle is exact but the beam offsets would vanish.
        let (sin, cos) = libm::sincosf(libm::remainderf(pose.yaw, TAU));
        Some(Self {
            cx: flx as i32,
            cy: fly as i32,
            // px - floor(px) can round up to 1.0 for tiny negative px; keep it below 1.
            fx: (px - flx).clamp(0.0, 0.999_999),
            fy: (py - fly).clamp(0.0, 0.999_999),
            cos,
            sin,
        })
    }

    fn block(&self) -> (i32, i32) {
        (
            self.cx.div_euclid(BLOCK as i32),
            self.cy.div_euclid(BLOCK as i32),
        )
    }
}

/// Unit direction of beam `i` of `n`, rotated by the heading.
#[inline]
fn beam_dir(p: &CellPose, i: usize, n: usize) -> (f32, f32) {
    let a = i as f32 * (TAU / n as f32);
    let (sa, ca) = libm::sincosf(a);
    (p.cos * ca - p.sin * sa, p.sin * ca + p.cos * sa)
}

/// Integer DDA (Amanatides-Woo) from `s` along unit `(dx, dy)`: calls `visit(ring index,
/// entry distance in cells)` for the start cell (entry 0) and each cell entered at a
/// distance below `limit` cells, until `visit` returns false. Stops at the window edge and
/// after [`MAX_RAY_CELLS`] cells. Returns the cells visited and, when the ray left the
/// window before its limit, the distance (cells) at which it did.
#[inline(always)]
fn walk(
    s: &Start,
    dx: f32,
    dy: f32,
    limit: f32,
    mut visit: impl FnMut(usize, f32) -> bool,
) -> (u32, Option<f32>) {
    let side = SIDE as i32;
    if s.ox < 0 || s.oy < 0 || s.ox >= side || s.oy >= side {
        return (0, Some(0.0));
    }
    // Per axis: ring step, t per cell, t to the first boundary, cells left to the edge.
    let axis = |f: f32, d: f32, o: i32| -> (isize, f32, f32, u32) {
        if d > 0.0 {
            (1, 1.0 / d, (1.0 - f) / d, (side - 1 - o) as u32)
        } else if d < 0.0 {
            (-1, -1.0 / d, f / -d, o as u32)
        } else {
            (0, f32::INFINITY, f32::INFINITY, u32::MAX)
        }
    };
    let (sx, tdx, mut tmx, mut left_x) = axis(s.fx, dx, s.ox);
    let (sy, tdy, mut tmy, mut left_y) = axis(s.fy, dy, s.oy);
    let mask = SIDE - 1;
    let mut rx = (s.ox + s.base.0) as usize & mask;
    let mut ry = (s.oy + s.base.1) as usize & mask;
    let mut t = 0.0f32;
    let mut n = 0u32;
    while (n as usize) < MAX_RAY_CELLS {
        n += 1;
        if !visit(ry * SIDE + rx, t) {
            return (n, None);
        }
        let along_x = tmx < tmy;
        t = if along_x { tmx } else { tmy };
        if t >= limit {
            return (n, None);
        }
        if along_x {
            if left_x == 0 {
                return (n, Some(t));
            }
            left_x -= 1;
            tmx += tdx;
            rx = rx.wrapping_add_signed(sx) & mask;
        } else {
            if left_y == 0 {
                return (n, Some(t));
            }
            left_y -= 1;
            tmy += tdy;
            ry = ry.wrapping_add_signed(sy) & mask;
        }
    }
    (n, None)
}

#[inline(always)]
fn miss(b: u8) -> u8 {
    SEEN_BIT | (b & EVIDENCE_MASK).saturating_sub(MISS_LOSS)
}

#[inline(always)]
fn hit(b: u8) -> u8 {
    SEEN_BIT | ((b & EVIDENCE_MASK) + HIT_GAIN).min(EVIDENCE_MAX)
}

#[inline(always)]
fn occupied(b: u8) -> bool {
    b & SEEN_BIT != 0 && b & EVIDENCE_MASK >= OCCUPIED_AT
}

impl<M: AsRef<[u8]> + AsMut<[u8]>> Mapper<M> {
    /// Takes `mem` (at least [`MEM_BYTES`] bytes; later bytes are unused) and clears it.
    /// Errors with [`Error::WorkspaceTooSmall`] when it is shorter.
    pub fn new(mut mem: M) -> Result<Self, Error> {
        match mem.as_mut().get_mut(..MEM_BYTES) {
            Some(m) => m.fill(0),
            None => return Err(Error::WorkspaceTooSmall),
        }
        Ok(Self {
            mem,
            lo: None,
            target: None,
            last: None,
            held: 0,
            work: Work::default(),
        })
    }

    /// Gives the memory back.
    pub fn into_inner(self) -> M {
        self.mem
    }

    /// Forgets everything (episode start); the next update places the window afresh.
    pub fn reset(&mut self) {
        if let Some(g) = self.mem.as_mut().get_mut(..CELLS) {
            g.fill(UNKNOWN);
        }
        self.lo = None;
        self.target = None;
        self.last = None;
        self.held = 0;
    }

    /// World index of the window's low corner cell (x, y); `None` before the first scan.
    /// The window covers cells `lo .. lo + SIDE` on both axes.
    pub fn window_origin(&self) -> Option<(i32, i32)> {
        self.lo
            .map(|(bx, by)| (bx * BLOCK as i32, by * BLOCK as i32))
    }

    /// Work done by the latest [`Self::update`] and [`Self::features`].
    pub fn work(&self) -> Work {
        self.work
    }

    /// State of world cell `(wx, wy)` (`wx = floor(x / CELL)`).
    pub fn cell(&self, wx: i32, wy: i32) -> CellState {
        let Some((lx, ly)) = self.window_origin() else {
            return CellState::Outside;
        };
        let (ox, oy) = (i64::from(wx) - i64::from(lx), i64::from(wy) - i64::from(ly));
        if !(0..SIDE as i64).contains(&ox) || !(0..SIDE as i64).contains(&oy) {
            return CellState::Outside;
        }
        let idx = (wy.rem_euclid(SIDE as i32) * SIDE as i32 + wx.rem_euclid(SIDE as i32)) as usize;
        match self.mem.as_ref().get(idx) {
            Some(&b) if occupied(b) => CellState::Occupied,
            Some(&b) if b & SEEN_BIT != 0 => CellState::Free,
            Some(_) => CellState::Unknown,
            None => CellState::Outside,
        }
    }

    /// Ray start for a pose, relative to the current window (`None` before the first scan).
    fn start(&self, p: &CellPose) -> Option<Start> {
        let (lx, ly) = self.window_origin()?;
        Some(Start {
            ox: p.cx.wrapping_sub(lx),
            oy: p.cy.wrapping_sub(ly),
            fx: p.fx,
            fy: p.fy,
            base: (lx & (SIDE as i32 - 1), ly & (SIDE as i32 - 1)),
        })
    }

    /// Moves the window so the robot's block is at block offset `BLOCK_SIDE / 2`, clearing
    /// the cell columns and rows that leave it (everything for a jump of a whole window).
    fn scroll(&mut self, robot_block: (i32, i32)) -> u32 {
        let half = BLOCK_SIDE as i32 / 2;
        let new = (
            robot_block.0.wrapping_sub(half),
            robot_block.1.wrapping_sub(half),
        );
        let Some(grid) = self.mem.as_mut().get_mut(..CELLS) else {
            return 0;
        };
        let old = self.lo.replace(new);
        let Some(old) = old else {
            grid.fill(UNKNOWN);
            return CELLS as u32;
        };
        let (dbx, dby) = (
            i64::from(new.0) - i64::from(old.0),
            i64::from(new.1) - i64::from(old.1),
        );
        if dbx.abs() >= BLOCK_SIDE as i64 || dby.abs() >= BLOCK_SIDE as i64 {
            grid.fill(UNKNOWN);
            return CELLS as u32;
        }
        let mask = SIDE as i32 - 1;
        let b = BLOCK as i32;
        let mut cleared = 0u32;
        // Leaving blocks: old.0 .. new.0 when moving up, new.0 + BLOCK_SIDE .. old.0 +
        // BLOCK_SIDE when moving down; their ring columns are the entering ones.
        let (x0, x1) = if dbx >= 0 {
            (old.0, new.0)
        } else {
            (new.0 + BLOCK_SIDE as i32, old.0 + BLOCK_SIDE as i32)
        };
        for col in x0.wrapping_mul(b)..x1.wrapping_mul(b) {
            let c = (col & mask) as usize;
            for v in grid.iter_mut().skip(c).step_by(SIDE) {
                *v = UNKNOWN;
            }
            cleared += SIDE as u32;
        }
        let (y0, y1) = if dby >= 0 {
            (old.1, new.1)
        } else {
            (new.1 + BLOCK_SIDE as i32, old.1 + BLOCK_SIDE as i32)
        };
        for row in y0.wrapping_mul(b)..y1.wrapping_mul(b) {
            let r = (row & mask) as usize;
            if let Some(line) = grid.get_mut(r * SIDE..(r + 1) * SIDE) {
                line.fill(UNKNOWN);
            }
            cleared += SIDE as u32;
        }
        cleared
    }

    /// Folds one scan taken at `pose` into the map.
    ///
    /// `scan[i]` is the range (m) of beam `i` at `i * 2 pi / scan.len()` CCW from the
    /// heading. Per beam (REP 117): NaN, `-inf` and negative values are skipped; `+inf`
    /// and ranges `>= max_range` are free space up to `max_range`; other ranges are free
    /// space up to the return and a hit in the cell at `range + HIT_EPS`. Rays are cut at
    /// [`RAY_LIMIT`] (a return beyond it counts as no return). Every cell a ray enters,
    /// start and end cell included, becomes seen; each pass-through removes
    /// [`MISS_LOSS`] evidence, then each beam ending in a cell adds [`HIT_GAIN`].
    ///
    /// Before the rays the window scrolls to keep the robot centred. A non-finite pose,
    /// a pose beyond [`POSE_LIMIT`] or a NaN `max_range` changes nothing.
    pub fn update(&mut self, scan: &[f32], pose: Pose2, max_range: f32) {
        self.work.update_cells = 0;
        self.work.cleared_cells = 0;
        let Some(p) = CellPose::new(pose) else {
            return;
        };
        if max_range.is_nan() {
            return;
        }
        let max_range = max_range.clamp(0.0, RAY_LIMIT);
        self.work.cleared_cells = self.scroll(p.block());
        let Some(s) = self.start(&p) else {
            return;
        };
        let Some((grid, rest)) = self.mem.as_mut().split_at_mut_checked(CELLS) else {
            return;
        };
        let Some(ends) = rest.get_mut(BLOCKS..BLOCKS + 2 * BLOCKS) else {
            return;
        };
        let n = scan.len();
        let mut cells = 0u32;
        // Beams in chunks of one scratch list of end cells: all passes of a chunk first,
        // then its hits, so a cell some beam ended in reads occupied whatever the order.
        for (chunk_no, chunk) in scan.chunks(BLOCKS).enumerate() {
            let mut n_ends = 0usize;
            for (k, &r) in chunk.iter().enumerate() {
                let i = chunk_no * BLOCKS + k;
                // NaN fails both comparisons; -inf and negatives are skipped too.
                if r.is_nan() || r < 0.0 {
                    continue;
                }
                let is_hit = r < max_range;
                let (dx, dy) = beam_dir(&p, i, n);
                if is_hit {
                    let limit = (r + HIT_EPS) / CELL;
                    // The previous cell is a pass-through once the ray enters the next.
                    let mut prev: Option<usize> = None;
                    let (c, edge) = walk(&s, dx, dy, limit, |idx, _| {
                        if let Some(v) = prev.and_then(|q| grid.get_mut(q)) {
                            *v = miss(*v);
                        }
                        prev = Some(idx);
                        true
                    });
                    cells += c;
                    match prev {
                        Some(q) if edge.is_none() => {
                            if let Some(e) = ends.get_mut(2 * n_ends..2 * n_ends + 2) {
                                e.copy_from_slice(&(q as u16).to_le_bytes());
                                n_ends += 1;
                            }
                        }
                        Some(q) => {
                            if let Some(v) = grid.get_mut(q) {
                                *v = miss(*v);
                            }
                        }
                        None => {}
                    }
                } else {
                    let (c, _) = walk(&s, dx, dy, max_range / CELL, |idx, _| {
                        if let Some(v) = grid.get_mut(idx) {
                            *v = miss(*v);
                        }
                        true
                    });
                    cells += c;
                }
            }
            for e in ends.chunks_exact(2).take(n_ends) {
                let q = usize::from(u16::from_le_bytes([
                    e.first().copied().unwrap_or(0),
                    e.get(1).copied().unwrap_or(0),
                ]));
                if let Some(v) = grid.get_mut(q) {
                    *v = hit(*v);
                }
            }
        }
        self.work.update_cells = cells;
    }

    /// Fills the encoder channels for `pose` and returns the nearest reachable frontier.
    ///
    /// `unknown` and `frontier` each hold one value per beam (beam `i` of `len` at
    /// `i * 2 pi / len` CCW from the heading); their lengths may differ (each is filled
    /// for its own length). See `docs/mapper.md` for the definitions:
    /// - `unknown[i] = 1 - d / LOOKAHEAD` where `d` is the entry distance of the first
    ///   unknown cell along the beam, 0 when an occupied cell comes first or none is met
    ///   within [`LOOKAHEAD`]. A start outside the window reads 1 (unknown at 0 m).
    /// - `frontier[i] = exp(-wrap(angle_i - bearing)^2 / (2 FRONTIER_SIGMA^2)) /
    ///   (1 + path_length / FRONTIER_DECAY)`, all 0 without a reachable frontier.
    ///
    /// A non-finite or too large pose fills zeros and returns `None`.
    pub fn features(
        &mut self,
        pose: Pose2,
        unknown: &mut [f32],
        frontier: &mut [f32],
    ) -> Option<Frontier> {
        self.work.feature_cells = 0;
        self.work.search_blocks = 0;
        unknown.fill(0.0);
        frontier.fill(0.0);
        let p = CellPose::new(pose)?;
        let Some(s) = self.start(&p) else {
            // No scan yet: everything is unknown, nothing is reachable.
            unknown.fill(1.0);
            return None;
        };
        self.unknown_channel(&p, &s, unknown);
        let found = self.search(&p, pose);
        if let Some(f) = found {
            let height = 1.0 / (1.0 + f.path_length / FRONTIER_DECAY);
            let n = frontier.len();
            let k = 1.0 / (2.0 * FRONTIER_SIGMA * FRONTIER_SIGMA);
            for (i, v) in frontier.iter_mut().enumerate() {
                let a = i as f32 * (TAU / n as f32);
                let d = libm::remainderf(a - f.bearing, TAU);
                *v = height * libm::expf(-d * d * k);
            }
        }
        found
    }

    // Not inlined: one call per step, and it keeps the cost split visible in profiles.
    #[inline(never)]
    fn unknown_channel(&mut self, p: &CellPose, s: &Start, out: &mut [f32]) {
        let Some(grid) = self.mem.as_ref().get(..CELLS) else {
            return;
        };
        let n = out.len();
        let limit = LOOKAHEAD / CELL;
        let mut cells = 0u32;
        for (i, v) in out.iter_mut().enumerate() {
            let (dx, dy) = beam_dir(p, i, n);
            let mut found: Option<f32> = None;
            let (c, edge) = walk(s, dx, dy, limit, |idx, t| {
                let b = grid.get(idx).copied().unwrap_or(UNKNOWN);
                if b == UNKNOWN {
                    found = Some(t);
                    false
                } else {
                    // Seen (non-zero): occupied is the evidence test alone.
                    b & EVIDENCE_MASK < OCCUPIED_AT
                }
            });
            cells += c;
            // Outside the window is unknown (forgotten); rays from a pose near the window's
            // centre never get there (LOOKAHEAD is shorter than the half window).
            let d = found.or(edge);
            *v = d.map_or(0.0, |t| (1.0 - t * CELL / LOOKAHEAD).clamp(0.0, 1.0));
        }
        self.work.feature_cells = cells;
    }

    /// Builds the search blocks from the grid, inflates, and runs the breadth-first search
    /// from the robot's block to the nearest frontier block.
    #[inline(never)]
    fn search(&mut self, p: &CellPose, pose: Pose2) -> Option<Frontier> {
        let (lbx, lby) = self.lo?;
        let (rbx, rby) = p.block();
        let (si, sj) = (
            i64::from(rbx) - i64::from(lbx),
            i64::from(rby) - i64::from(lby),
        );
        let bs = BLOCK_SIDE as i64;
        // The border ring is closed (below), so the robot must be inside it.
        if !(1..bs - 1).contains(&si) || !(1..bs - 1).contains(&sj) {
            return None;
        }
        let start = (sj * bs + si) as usize;
        let (grid, rest) = self.mem.as_mut().split_at_mut_checked(CELLS)?;
        let (blocks, rest) = rest.split_at_mut_checked(BLOCKS)?;
        let queue = rest.get_mut(..2 * BLOCKS)?;
        build_blocks(grid, blocks, (lbx, lby));
        // The queue is free until the search starts: scratch for the inflation.
        inflate(blocks, queue.get_mut(..BLOCKS)?);
        close_border(blocks);

        let traversable = |b: u8| b & (BLK_SEEN | BLK_NEAR) == BLK_SEEN;
        let side = BLOCK_SIDE as i32;
        let put = |queue: &mut [u8], k: usize, v: usize| {
            if let Some(e) = queue.get_mut(2 * k..2 * k + 2) {
                e.copy_from_slice(&(v as u16).to_le_bytes());
            }
        };
        let get = |queue: &[u8], k: usize| -> usize {
            match queue.get(2 * k..2 * k + 2) {
                Some(&[a, b]) => usize::from(u16::from_le_bytes([a, b])),
                _ => 0,
            }
        };
        if let Some(b) = blocks.get_mut(start) {
            *b |= BLK_VISITED;
        }
        put(queue, 0, start);
        let (mut head, mut tail) = (0usize, 1usize);
        // Breadth-first layers: `depth` search steps from the start for the blocks queued
        // before `layer_end`.
        let (mut depth, mut layer_end) = (0u32, 1usize);
        // The previous frontier's block in window indices, and whether `idx` is near it.
        let prev = self.target.map(|(wx, wy)| {
            (
                i64::from(wx) - i64::from(lbx),
                i64::from(wy) - i64::from(lby),
            )
        });
        let near_prev = |idx: usize| {
            prev.is_some_and(|(pi, pj)| {
                let (i, j) = ((idx % BLOCK_SIDE) as i64, (idx / BLOCK_SIDE) as i64);
                (i - pi).abs() <= i64::from(STICK_RADIUS)
                    && (j - pj).abs() <= i64::from(STICK_RADIUS)
            })
        };
        // The nearest frontier and its depth; `found` once the choice is made.
        let mut nearest: Option<(usize, u32)> = None;
        let mut found = None;
        // Each block is queued at most once (the visited bit), so head < tail <= BLOCKS.
        // Every queued block is the start or traversable, so never in the border ring:
        // its eight neighbours are inside the window.
        while head < tail && head < BLOCKS {
            if head == layer_end {
                depth += 1;
                layer_end = tail;
            }
            if nearest.is_some_and(|(_, d)| depth > d + STICK_BLOCKS) {
                break;
            }
            let cur = get(queue, head);
            head += 1;
            let at = |k: usize| {
                let off = STEP_OFFSETS.get(k).copied().unwrap_or(0);
                blocks
                    .get(cur.wrapping_add_signed(off))
                    .copied()
                    .unwrap_or(0)
            };
            // Neighbours in STEPS order: +x, -x, +y, -y, then the diagonals.
            let nb = [at(0), at(1), at(2), at(3), at(4), at(5), at(6), at(7)];
            let [e, w, n, s, ..] = nb;
            if cur != start && (e & w & n & s) & BLK_SEEN == 0 {
                // The previous frontier wins while it is still one and not much farther.
                if near_prev(cur) || (nearest.is_none() && prev.is_none()) {
                    found = Some(cur);
                    break;
                }
                if nearest.is_none() {
                    nearest = Some((cur, depth));
                }
            }
            // No corner cutting: a diagonal step needs both straight neighbours open.
            let (oe, ow, on, os) = (
                traversable(e),
                traversable(w),
                traversable(n),
                traversable(s),
            );
            let allowed = [
                true,
                true,
                true,
                true,
                oe && on,
                oe && os,
                ow && on,
                ow && os,
            ];
            for (k, ((&b, &ok), &off)) in nb
                .iter()
                .zip(allowed.iter())
                .zip(STEP_OFFSETS.iter())
                .enumerate()
            {
                // Traversable and not visited, in one test.
                if !ok || b & (BLK_VISITED | BLK_SEEN | BLK_NEAR) != BLK_SEEN {
                    continue;
                }
                let n = cur.wrapping_add_signed(off);
                if let Some(v) = blocks.get_mut(n) {
                    *v = (*v & !BLK_PARENT_MASK) | BLK_VISITED | ((k as u8) << BLK_PARENT_SHIFT);
                }
                put(queue, tail, n);
                tail += 1;
            }
        }
        self.work.search_blocks = head as u32;
        // The previous frontier was not reached but is still a frontier: hold it.
        if found.is_none() && self.held < HOLD_STEPS {
            let still = prev.and_then(|(pi, pj)| {
                let bs = BLOCK_SIDE as i64;
                if !(1..bs - 1).contains(&pi) || !(1..bs - 1).contains(&pj) {
                    return None;
                }
                let idx = (pj * bs + pi) as usize;
                let b = |k: usize| blocks.get(k).copied().unwrap_or(0);
                let open = [idx + 1, idx - 1, idx + BLOCK_SIDE, idx - BLOCK_SIDE]
                    .iter()
                    .any(|&k| b(k) & BLK_SEEN == 0);
                (b(idx) & BLK_SEEN != 0 && open).then_some(())
            });
            if let (Some(()), Some(last)) = (still, self.last) {
                self.held += 1;
                let world = libm::atan2f(last.aim[1] - pose.y, last.aim[0] - pose.x);
                let bearing = libm::remainderf(world - libm::remainderf(pose.yaw, TAU), TAU);
                let f = Frontier { bearing, ..last };
                self.last = Some(f);
                return Some(f);
            }
        }
        self.held = 0;
        let f = found.or(nearest.map(|(b, _)| b));
        self.target = f.map(|b| {
            (
                lbx.wrapping_add((b % BLOCK_SIDE) as i32),
                lby.wrapping_add((b / BLOCK_SIDE) as i32),
            )
        });
        let f = f?;

        // Walk the parent chain back to the robot: path length and aim point.
        let centre = |idx: usize| -> [f32; 2] {
            let i = (idx % BLOCK_SIDE) as i32;
            let j = (idx / BLOCK_SIDE) as i32;
            let bc = BLOCK as f32 * CELL;
            [
                (lbx.wrapping_add(i)) as f32 * bc + 0.5 * bc,
                (lby.wrapping_add(j)) as f32 * bc + 0.5 * bc,
            ]
        };
        let dist = |c: [f32; 2]| libm::hypotf(c[0] - pose.x, c[1] - pose.y);
        let step_len = BLOCK as f32 * CELL;
        let (mut cur, mut aim, mut len) = (f, f, 0.0f32);
        let mut guard = 0usize;
        while cur != start && guard < BLOCKS {
            guard += 1;
            if dist(centre(cur)) >= AIM_DISTANCE {
                aim = cur;
            }
            let k = usize::from(
                (blocks.get(cur).copied().unwrap_or(0) & BLK_PARENT_MASK) >> BLK_PARENT_SHIFT,
            );
            let (dx, dy) = STEPS.get(k).copied().unwrap_or((0, 0));
            len += if dx != 0 && dy != 0 {
                step_len * SQRT_2
            } else {
                step_len
            };
            let (i, j) = (
                (cur % BLOCK_SIDE) as i32 - dx,
                (cur / BLOCK_SIDE) as i32 - dy,
            );
            if i < 0 || j < 0 || i >= side || j >= side {
                break;
            }
            cur = (j * side + i) as usize;
        }
        let a = centre(aim);
        let world = libm::atan2f(a[1] - pose.y, a[0] - pose.x);
        let bearing = libm::remainderf(world - libm::remainderf(pose.yaw, TAU), TAU);
        let f = Frontier {
            bearing,
            path_length: len,
            aim: a,
            target: centre(f),
        };
        self.last = Some(f);
        Some(f)
    }
}

/// Search block `(i, j)` covers window cells `(2i .. 2i+2, 2j .. 2j+2)`: seen when any of
/// its cells is seen, occupied when any is occupied. The window's low corner is even, so a
/// block's cells are adjacent in the ring too; a block row is two contiguous ring runs.
fn build_blocks(grid: &[u8], blocks: &mut [u8], lo: (i32, i32)) {
    let mask = BLOCK_SIDE as i32 - 1;
    // Ring column of block 0's first cell; blocks from `split` on start at ring column 0.
    let c0 = (lo.0 & mask) as usize * BLOCK;
    let split = BLOCK_SIDE - c0 / BLOCK;
    for (j, brow) in blocks.chunks_exact_mut(BLOCK_SIDE).enumerate() {
        let rj = (lo.1.wrapping_add(j as i32) & mask) as usize * BLOCK;
        let rows = (
            grid.get(rj * SIDE..(rj + 1) * SIDE),
            grid.get((rj + 1) * SIDE..(rj + 2) * SIDE),
        );
        let (Some(row0), Some(row1)) = rows else {
            continue;
        };
        let Some((b_lo, b_hi)) = brow.split_at_mut_checked(split) else {
            continue;
        };
        block_row(b_lo, row0.get(c0..), row1.get(c0..));
        block_row(b_hi, row0.get(..c0), row1.get(..c0));
    }
}

/// One run of blocks from two cell rows, two blocks per 32-bit word (SWAR: the MCU has
/// no vector unit, and this runs over the whole window every step). A byte is seen iff
/// non-zero and occupied iff `byte & 0x0e != 0` (evidence >= 2, see the const assert), and
/// both survive OR-ing the two rows' bytes, so each 16-bit half of the OR tells its block.
#[inline(always)]
fn block_row(out: &mut [u8], r0: Option<&[u8]>, r1: Option<&[u8]>) {
    const _: () = assert!(OCCUPIED_AT == 2 && BLOCK == 2 && EVIDENCE_MAX <= EVIDENCE_MASK);
    let (Some(r0), Some(r1)) = (r0, r1) else {
        return;
    };
    let bits = |seen: u32, half: u32| {
        let occ = seen & 0x0e0e_0e0e;
        (u8::from((seen >> half) & 0xffff != 0) * BLK_SEEN)
            | (u8::from((occ >> half) & 0xffff != 0) * BLK_OCC)
    };
    let word = |c: &[u8]| <[u8; 4]>::try_from(c).map_or(0, u32::from_le_bytes);
    let mut o2 = out.chunks_exact_mut(2);
    let mut a4 = r0.chunks_exact(4);
    let mut b4 = r1.chunks_exact(4);
    for ((o, a), b) in (&mut o2).zip(&mut a4).zip(&mut b4) {
        let seen = word(a) | word(b);
        for (v, half) in o.iter_mut().zip([0, 16]) {
            *v = bits(seen, half);
        }
    }
    // A run may end in half a word (the ring seam is at an even, not a 4-aligned, column).
    let (ra, rb) = (a4.remainder(), b4.remainder());
    if let Some(v) = o2.into_remainder().first_mut() {
        let half = |c: &[u8]| c.iter().rev().fold(0, |w, &x| (w << 8) | u32::from(x));
        *v = bits(half(ra) | half(rb), 0);
    }
}

/// Marks the window's outermost ring of blocks near (not traversable): the window edge
/// acts like a wall for the search, which then never needs coordinate checks. Blocks
/// beyond the edge read as unseen, so a traversable block next to an unseen border block
/// is still a frontier.
fn close_border(blocks: &mut [u8]) {
    let last = BLOCK_SIDE - 1;
    for (j, row) in blocks.chunks_exact_mut(BLOCK_SIDE).enumerate() {
        if j == 0 || j == last {
            row.iter_mut().for_each(|b| *b |= BLK_NEAR);
        } else {
            for k in [0, last] {
                if let Some(b) = row.get_mut(k) {
                    *b |= BLK_NEAR;
                }
            }
        }
    }
}

/// Sets `BLK_NEAR` on every block within [`INFLATE_BLOCKS`] (Chebyshev) of an occupied
/// block, separably: a horizontal OR into `h` (scratch, `BLOCKS` bytes), then a vertical
/// OR of `h` rows into the blocks. Four blocks per 32-bit word (little-endian: byte `i`
/// is bits `8i..8i+8`), neighbours across words carried in from the adjacent words.
fn inflate(blocks: &mut [u8], h: &mut [u8]) {
    const _: () = assert!(INFLATE_BLOCKS == 1 && BLK_OCC == 1 && BLOCK_SIDE.is_multiple_of(4));
    const OCC4: u32 = 0x0101_0101 * BLK_OCC as u32;
    let word = |c: &[u8]| <[u8; 4]>::try_from(c).map_or(0, u32::from_le_bytes);
    for (hrow, brow) in h
        .chunks_exact_mut(BLOCK_SIDE)
        .zip(blocks.chunks_exact(BLOCK_SIDE))
    {
        let words = BLOCK_SIDE / 4;
        for k in 0..words {
            let at = |k: usize| brow.get(4 * k..4 * k + 4).map_or(0, word) & OCC4;
            let w = at(k);
            let prev = if k > 0 { at(k - 1) } else { 0 };
            let next = at(k + 1);
            // Byte i gets bytes i-1 (shift up) and i+1 (shift down) too.
            let v = w | (w << 8) | (prev >> 24) | (w >> 8) | (next << 24);
            if let Some(o) = hrow.get_mut(4 * k..4 * k + 4) {
                o.copy_from_slice(&v.to_le_bytes());
            }
        }
    }
    fn row(h: &[u8], j: usize) -> Option<&[u8]> {
        h.get(j * BLOCK_SIDE..(j + 1) * BLOCK_SIDE)
    }
    for (j, brow) in blocks.chunks_exact_mut(BLOCK_SIDE).enumerate() {
        let above = if j > 0 { row(h, j - 1) } else { None };
        let (mid, below) = (row(h, j), row(h, j + 1));
        for (k, b) in brow.chunks_exact_mut(4).enumerate() {
            let at = |r: Option<&[u8]>| r.and_then(|r| r.get(4 * k..4 * k + 4)).map_or(0, word);
            let near = at(above) | at(mid) | at(below);
            let v = word(b) | (near * u32::from(BLK_NEAR));
            b.copy_from_slice(&v.to_le_bytes());
        }
    }
}

/// The policy's view of one scan: adds `scan` seen from `pose` to `mapper`, then writes the
/// features `[unknown; frontier]` (`2 * scan.len()` values) into `features`. The runtime's
/// step and the trainer's simulator both call this, so the network reads the same numbers
/// on the robot as in training. A `features` of another length is filled with zeros.
pub fn observe<M: AsRef<[u8]> + AsMut<[u8]>>(
    mapper: &mut Mapper<M>,
    scan: &[f32],
    pose: Pose2,
    max_range: f32,
    features: &mut [f32],
) -> Option<Frontier> {
    mapper.update(scan, pose, max_range);
    if features.len() != 2 * scan.len() {
        features.fill(0.0);
        return None;
    }
    let (unknown, frontier) = features.split_at_mut(scan.len());
    mapper.features(pose, unknown, frontier)
}

#[cfg(test)]
#[allow(clippy::indexing_slicing)]
mod tests {
    use super::*;

    #[test]
    fn memory_size_is_documented() {
        assert_eq!(MEM_BYTES, 65536 + 16384 + 32768);
    }

    #[test]
    fn cell_byte_encoding() {
        assert!(!occupied(UNKNOWN));
        assert_eq!(miss(UNKNOWN), SEEN_BIT);
        assert!(occupied(hit(UNKNOWN)));
        assert!(occupied(hit(miss(miss(UNKNOWN)))));
        let mut b = UNKNOWN;
        for _ in 0..10 {
            b = hit(b);
        }
        assert_eq!(b & EVIDENCE_MASK, EVIDENCE_MAX);
        for _ in 0..(EVIDENCE_MAX - OCCUPIED_AT) {
            b = miss(b);
        }
        assert!(occupied(b));
        assert!(!occupied(miss(b)));
    }

    #[test]
    fn walk_visits_start_and_stops_at_limit() {
        let s = Start {
            ox: 10,
            oy: 10,
            fx: 0.5,
            fy: 0.5,
            base: (0, 0),
        };
        let mut seen = [0usize; 8];
        let mut k = 0;
        let (n, reached) = walk(&s, 1.0, 0.0, 3.0, |idx, _| {
            if let Some(v) = seen.get_mut(k) {
                *v = idx;
            }
            k += 1;
            true
        });
        // Entries at 0.5, 1.5, 2.5 are below 3: start plus three cells.
        assert_eq!((n, reached), (4, None));
        assert_eq!(&seen[..4], &[2570, 2571, 2572, 2573]);
    }

    #[test]
    fn swar_blocks_and_inflation_match_plain_loops() {
        let mut x = 0x1234_5678_9abc_def0u64;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut grid = [0u8; CELLS];
        for c in grid.iter_mut() {
            let r = rnd();
            *c = match r % 4 {
                0 => UNKNOWN,
                _ => SEEN_BIT | ((r >> 8) as u8 % (EVIDENCE_MAX + 1)),
            };
        }
        let lo = (37, -5);
        let mut blocks = [0u8; BLOCKS];
        build_blocks(&grid, &mut blocks, lo);
        let cell = |wx: i32, wy: i32| grid[(wy & 255) as usize * SIDE + (wx & 255) as usize];
        for j in 0..BLOCK_SIDE as i32 {
            for i in 0..BLOCK_SIDE as i32 {
                let cs = [(0, 0), (1, 0), (0, 1), (1, 1)]
                    .map(|(a, b)| cell(2 * (lo.0 + i) + a, 2 * (lo.1 + j) + b));
                let want = (u8::from(cs.iter().any(|&c| c != UNKNOWN)) * BLK_SEEN)
                    | (u8::from(cs.iter().any(|&c| occupied(c))) * BLK_OCC);
                assert_eq!(
                    blocks[j as usize * BLOCK_SIDE + i as usize],
                    want,
                    "block {i} {j}"
                );
            }
        }
        let plain = blocks;
        inflate(&mut blocks, &mut [0u8; BLOCKS]);
        for j in 0..BLOCK_SIDE {
            for i in 0..BLOCK_SIDE {
                let near = (j.saturating_sub(1)..=(j + 1).min(BLOCK_SIDE - 1)).any(|jj| {
                    (i.saturating_sub(1)..=(i + 1).min(BLOCK_SIDE - 1))
                        .any(|ii| plain[jj * BLOCK_SIDE + ii] & BLK_OCC != 0)
                });
                let want = plain[j * BLOCK_SIDE + i] | (u8::from(near) * BLK_NEAR);
                assert_eq!(blocks[j * BLOCK_SIDE + i], want, "inflated {i} {j}");
            }
        }
    }

    #[test]
    fn inflation_keeps_a_three_block_gap_open() {
        let mut blocks = [BLK_SEEN; BLOCKS];
        // A wall along row 10 with a gap of blocks 20..23.
        for i in 0..BLOCK_SIDE {
            if !(20..23).contains(&i) {
                blocks[10 * BLOCK_SIDE + i] |= BLK_OCC;
            }
        }
        inflate(&mut blocks, &mut [0u8; BLOCKS]);
        assert_eq!(blocks[10 * BLOCK_SIDE + 21] & BLK_NEAR, 0);
        assert_ne!(blocks[10 * BLOCK_SIDE + 20] & BLK_NEAR, 0);
        assert_ne!(blocks[11 * BLOCK_SIDE + 5] & BLK_NEAR, 0);
        assert_eq!(blocks[12 * BLOCK_SIDE + 5] & BLK_NEAR, 0);
    }
}
