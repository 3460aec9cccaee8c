//! Procedurally generated floor plans for training on many maps (see `docs/simulator.md`).
//!
//! [`generate`]`(seed, index)` is a pure function: the same pair always gives the same cells.
//! Four kinds, cycled by `index` so that any four consecutive maps hold one of each:
//! rooms off one or two corridors, a grid of rooms, a maze (with a few open rooms in it) and
//! an open hall with clutter and corner rooms. Rooms are 3-12 m on a side, doors 0.8-2.0 m
//! wide, corridors 1.2-2.5 m wide, maps 15-40 m across; rooms of the first two kinds may be
//! a maze section (narrow grid corridors) instead. Furniture boxes and round pillars keep
//! away from doors and corridors.
//!
//! Every map is checked at the robot radius: the cells where the robot's centre fits
//! (no blocked square closer than 0.3 m) must form one 4-connected region. Clutter that
//! splits it is dropped, newest first; a layout that is split without clutter is drawn
//! again. Free pockets the robot's free space does not touch are filled in, so all free
//! area of a map can be explored.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::map::OccupancyMap;
use super::mapgen::{Canvas, RESOLUTION};

/// Robot radius the connectivity check uses (m), as `RobotConfig::default().radius`.
pub const ROBOT_RADIUS: f64 = 0.3;

/// The layout families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FloorplanKind {
    /// One or two corridors with rows of rooms off them.
    Corridor,
    /// A grid of rooms joined by doors (a spanning tree plus a few loops).
    Rooms,
    /// A maze of narrow grid corridors with a few open rooms merged into it.
    Maze,
    /// An open hall with clutter, partitions and small corner rooms.
    Hall,
}

impl FloorplanKind {
    /// All kinds, in the order [`generate`] cycles through them.
    pub const ALL: [FloorplanKind; 4] = [Self::Corridor, Self::Rooms, Self::Maze, Self::Hall];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Corridor => "corridor",
            Self::Rooms => "rooms",
            Self::Maze => "maze",
            Self::Hall => "hall",
        }
    }
}

/// Ranges (min, max) the generator draws from; all lengths in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorplanConfig {
    /// Overall map extent along each axis.
    pub size: (f64, f64),
    /// Room side.
    pub room: (f64, f64),
    /// Door width.
    pub door: (f64, f64),
    /// Corridor width.
    pub corridor: (f64, f64),
    /// Target pitch of maze cells (the passage is the pitch minus one wall).
    pub maze_pitch: (f64, f64),
    /// Inner wall thickness.
    pub wall: f64,
    /// Outer wall thickness.
    pub border: f64,
    /// Mean clutter items per m^2 of room floor.
    pub clutter: f64,
    /// Probability that a room (at least 5 x 5 m) becomes a maze section.
    pub maze_room: f64,
    /// Robot radius for the connectivity check.
    pub robot_radius: f64,
    /// Kinds, used in turn: map `index` is of kind `kinds[index % kinds.len()]`.
    pub kinds: Vec<FloorplanKind>,
}

impl Default for FloorplanConfig {
    fn default() -> Self {
        Self {
            size: (15.0, 40.0),
            room: (3.0, 12.0),
            door: (0.8, 2.0),
            corridor: (1.2, 2.5),
            maze_pitch: (1.4, 1.8),
            wall: 0.2,
            border: 0.3,
            clutter: 1.0 / 14.0,
            maze_room: 0.2,
            robot_radius: ROBOT_RADIUS,
            kinds: FloorplanKind::ALL.to_vec(),
        }
    }
}

/// A door (or a maze passage): an opening in a straight wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Door {
    /// Centre of the opening, on the wall's centre line (m).
    pub x: f64,
    /// Centre of the opening (m).
    pub y: f64,
    /// The wall runs along x (the opening is measured along x); else along y.
    pub along_x: bool,
    /// Width of the opening (m), a whole number of cells.
    pub width: f64,
    /// A passage between two maze cells (not a door).
    pub passage: bool,
}

/// A generated map and what it was built from.
#[derive(Debug, Clone)]
pub struct Floorplan {
    /// The map (0.05 m cells, origin at (0, 0)), named `gen-IIII`.
    pub map: OccupancyMap,
    /// Its kind.
    pub kind: FloorplanKind,
    /// Rooms (including maze sections, excluding corridors).
    pub rooms: usize,
    /// Doors and maze passages.
    pub doors: Vec<Door>,
    /// Clutter items kept.
    pub clutter: usize,
    /// Layouts drawn until one was connected (1 = the first).
    pub attempts: usize,
}

/// Map `index` of the generated family `seed` with the default settings.
pub fn generate(seed: u64, index: usize) -> OccupancyMap {
    FloorplanConfig::default().generate(seed, index).map
}

/// Sizes (in cells) of the 4-connected regions of cells where a robot disk of radius
/// `radius` centred on the cell centre overlaps no blocked cell (outside the map counts as
/// blocked; touching is no overlap), largest first. A map the robot can drive all of has
/// exactly one.
pub fn robot_regions(map: &OccupancyMap, radius: f64) -> Vec<usize> {
    let ok = robot_space(
        map.width(),
        map.height(),
        map.resolution(),
        map.cells(),
        radius,
    );
    let (_, mut sizes) = label(map.width(), map.height(), &ok);
    sizes.sort_unstable_by(|a, b| b.cmp(a));
    sizes
}

/// Width (m) of the run of free cells through the door's centre along its wall.
pub fn measure_door(map: &OccupancyMap, d: &Door) -> f64 {
    let (ix, iy) = map.cell_of(d.x, d.y);
    if map.is_blocked(ix, iy) {
        return 0.0;
    }
    let (dx, dy) = if d.along_x { (1, 0) } else { (0, 1) };
    let mut n = 1;
    for s in [-1i64, 1] {
        let (mut x, mut y) = (ix + s * dx, iy + s * dy);
        while !map.is_blocked(x, y) {
            n += 1;
            x += s * dx;
            y += s * dy;
        }
    }
    n as f64 * map.resolution()
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Rect {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

impl Rect {
    fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Self { x0, y0, x1, y1 }
    }
    fn w(&self) -> f64 {
        self.x1 - self.x0
    }
    fn h(&self) -> f64 {
        self.y1 - self.y0
    }
    fn grow(&self, m: f64) -> Self {
        Self::new(self.x0 - m, self.y0 - m, self.x1 + m, self.y1 + m)
    }
    fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Op {
    Free(Rect),
    Wall(Rect),
    Disk(f64, f64, f64),
}

/// A layout before rendering.
#[derive(Default)]
struct Plan {
    w: f64,
    h: f64,
    ops: Vec<Op>,
    clutter: Vec<Op>,
    /// Rooms clutter may go into.
    furnish: Vec<Rect>,
    /// Areas clutter must stay out of (doors, corridors).
    keep_out: Vec<Rect>,
    doors: Vec<Door>,
    rooms: usize,
}

fn snap(v: f64) -> f64 {
    (v / RESOLUTION).round() * RESOLUTION
}

/// Cells whose centres lie in the rect (a rect with snapped corners covers exactly the cells
/// between them).
fn inset(r: Rect) -> Rect {
    let e = 1e-6;
    Rect::new(r.x0 + e, r.y0 + e, r.x1 - e, r.y1 - e)
}

/// `total` split into parts in [lo, hi] (at most `extra` parts more than needed), snapped.
fn split(rng: &mut ChaCha8Rng, total: f64, lo: f64, hi: f64, extra: usize) -> Vec<f64> {
    let nmin = ((total / hi).ceil() as usize).max(1);
    let nmax = ((total / lo).floor() as usize).max(nmin).min(nmin + extra);
    let n = rng.random_range(nmin..=nmax);
    let mut w = vec![total / n as f64; n];
    if n > 1 {
        for _ in 0..4 * n {
            let i = rng.random_range(0..n);
            let j = rng.random_range(0..n);
            if i == j {
                continue;
            }
            let room = (w[i] - lo).min(hi - w[j]).max(0.0);
            let d = rng.random_range(0.0..=1.0) * room;
            w[i] -= d;
            w[j] += d;
        }
    }
    // Snap the running sum so the parts stay on cell boundaries and add up to `total`.
    let mut out = Vec::with_capacity(n);
    let (mut acc, mut prev) = (0.0, 0.0);
    for (k, v) in w.iter().enumerate() {
        acc += v;
        let edge = if k + 1 == n { total } else { snap(acc) };
        out.push(edge - prev);
        prev = edge;
    }
    out
}

impl Plan {
    fn new(w: f64, h: f64) -> Self {
        Self {
            w: snap(w),
            h: snap(h),
            ..Self::default()
        }
    }
    fn free(&mut self, r: Rect) {
        self.ops.push(Op::Free(inset(r)));
    }
    fn wall(&mut self, r: Rect) {
        self.ops.push(Op::Wall(inset(r)));
    }
    /// A door of width `w` centred at `c` (along the wall) in the wall whose centre line is
    /// at `at` (across it), `t` thick. `along_x`: the wall runs along x.
    fn door(&mut self, along_x: bool, at: f64, c: f64, w: f64, t: f64) {
        let w = snap(w);
        let a = snap(c - w / 2.0);
        let (lo, hi) = (
            snap(at - t / 2.0) - RESOLUTION,
            snap(at + t / 2.0) + RESOLUTION,
        );
        let (r, keep) = if along_x {
            (
                Rect::new(a, lo, a + w, hi),
                Rect::new(a - 0.3, at - 1.2, a + w + 0.3, at + 1.2),
            )
        } else {
            (
                Rect::new(lo, a, hi, a + w),
                Rect::new(at - 1.2, a - 0.3, at + 1.2, a + w + 0.3),
            )
        };
        self.free(r);
        self.keep_out.push(keep);
        let mid = a + w / 2.0;
        let (x, y) = if along_x { (mid, at) } else { (at, mid) };
        self.doors.push(Door {
            x,
            y,
            along_x,
            width: w,
            passage: false,
        });
    }
    fn render(&self, clutter: usize) -> Canvas {
        let mut c = Canvas::new(self.w, self.h);
        for op in self.ops.iter().chain(&self.clutter[..clutter]) {
            match *op {
                Op::Free(r) => c.free(r.x0, r.y0, r.x1, r.y1),
                Op::Wall(r) => c.wall(r.x0, r.y0, r.x1, r.y1),
                Op::Disk(x, y, r) => c.disk(x, y, r),
            }
        }
        c
    }
}

/// A random door position on a wall segment [lo, hi] (along the wall) leaving 0.3 m to its
/// ends, or None if the segment is too short for the narrowest door.
fn door_pos(rng: &mut ChaCha8Rng, lo: f64, hi: f64, w: (f64, f64)) -> Option<(f64, f64)> {
    let room = hi - lo - 0.6;
    if room < w.0 {
        return None;
    }
    let width = rng.random_range(w.0..=w.1.min(room));
    let c = rng.random_range(lo + 0.3 + width / 2.0..=hi - 0.3 - width / 2.0);
    Some((c, width))
}

/// A maze filling `r`: `nx x ny` cells, walls `2 hw` thick. Cells inside one of `merge`
/// (cell ranges) become open rooms. Returns walls and passages.
struct Maze {
    r: Rect,
    nx: usize,
    ny: usize,
}

impl Maze {
    fn new(r: Rect, pitch: f64) -> Self {
        let nx = ((r.w() / pitch).round() as usize).max(2);
        let ny = ((r.h() / pitch).round() as usize).max(2);
        Self { r, nx, ny }
    }
    fn gx(&self, i: usize) -> f64 {
        if i == self.nx {
            self.r.x1
        } else {
            snap(self.r.x0 + self.r.w() * i as f64 / self.nx as f64)
        }
    }
    fn gy(&self, j: usize) -> f64 {
        if j == self.ny {
            self.r.y1
        } else {
            snap(self.r.y0 + self.r.h() * j as f64 / self.ny as f64)
        }
    }
    /// Centres of the cells along the bottom (`along_x`) or left edge.
    fn centres(&self, along_x: bool) -> Vec<(f64, f64)> {
        if along_x {
            (0..self.nx).map(|i| (self.gx(i), self.gx(i + 1))).collect()
        } else {
            (0..self.ny).map(|j| (self.gy(j), self.gy(j + 1))).collect()
        }
    }
    fn carve(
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

/// Room interiors of one band: `parts` widths from `x0`, walls `t` between them.
fn band(x0: f64, parts: &[f64], y0: f64, y1: f64, t: f64, last_edge: f64) -> Vec<Rect> {
    let mut x = x0;
    let n = parts.len();
    parts
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let a = if k == 0 { x } else { snap(x + t / 2.0) };
            x += p;
            let b = if k + 1 == n {
                last_edge
            } else {
                snap(x - t / 2.0)
            };
            Rect::new(a, y0, b, y1)
        })
        .collect()
}

/// Door from `room` onto a horizontal wall at `at` (`top`: the wall is above the room).
/// Maze rooms get their door on one of their cells.
fn door_in(
    plan: &mut Plan,
    rng: &mut ChaCha8Rng,
    cfg: &FloorplanConfig,
    room: &Rect,
    maze: Option<&Maze>,
    along_x: bool,
    at: f64,
) {
    let t = cfg.wall;
    let (lo, hi) = if along_x {
        (room.x0, room.x1)
    } else {
        (room.y0, room.y1)
    };
    if let Some(m) = maze {
        let cells = m.centres(along_x);
        let (a, b) = cells[rng.random_range(0..cells.len())];
        let w = (b - a - 2.0 * (t / 2.0) - 0.1).min(cfg.door.1);
        if w >= cfg.door.0 {
            let w = rng.random_range(cfg.door.0..=w);
            plan.door(along_x, at, (a + b) / 2.0, w, t);
            return;
        }
    }
    if let Some((c, w)) = door_pos(rng, lo, hi, cfg.door) {
        plan.door(along_x, at, c, w, t);
    }
}

fn corridor_plan(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) -> Plan {
    let (t, b) = (cfg.wall, cfg.border);
    let w = rng.random_range(cfg.size.0..=cfg.size.1);
    let depth = |rng: &mut ChaCha8Rng| snap(rng.random_range(cfg.room.0..=8.0f64.min(cfg.room.1)));
    let cw = |rng: &mut ChaCha8Rng| snap(rng.random_range(cfg.corridor.0..=cfg.corridor.1));
    // Bands bottom to top: room row, corridor, room row[, corridor, room row].
    let mut rows = vec![depth(rng), depth(rng)];
    let mut corr = vec![cw(rng)];
    let two = rng.random_bool(0.5);
    if two {
        let (d, c) = (depth(rng), cw(rng));
        let h: f64 = rows.iter().sum::<f64>() + d + corr[0] + c + 4.0 * t + 2.0 * b;
        if h <= cfg.size.1 {
            rows.push(d);
            corr.push(c);
        }
    }
    let mut h = 2.0 * b + rows.iter().sum::<f64>() + corr.iter().sum::<f64>();
    h += 2.0 * t * corr.len() as f64;
    let h = h.max(cfg.size.0);
    let mut plan = Plan::new(w, h);
    let (w, h) = (plan.w, plan.h);
    // Stretch the rows to fill the height.
    let slack = h
        - (2.0 * b + rows.iter().sum::<f64>() + corr.iter().sum::<f64>())
        - 2.0 * t * corr.len() as f64;
    let per = slack / rows.len() as f64;
    let mut y = b;
    let mut row_y = vec![];
    let mut corr_y = vec![];
    for (k, d) in rows.iter().enumerate() {
        let y1 = if k + 1 == rows.len() {
            h - b
        } else {
            snap(y + d + per)
        };
        row_y.push((y, y1));
        if k < corr.len() {
            let c0 = y1 + t;
            let c1 = snap(c0 + corr[k]);
            corr_y.push((c0, c1));
            y = c1 + t;
        }
    }
    let vert = two && corr.len() == 2;
    let vw = cw(rng);
    for &(c0, c1) in &corr_y {
        let r = Rect::new(b, c0, w - b, c1);
        plan.free(r);
        plan.keep_out.push(r);
    }
    if vert {
        // The two corridors meet through a vertical one at the left end.
        let r = Rect::new(b, corr_y[0].0, snap(b + vw), corr_y[1].1);
        plan.free(r);
        plan.keep_out.push(r);
    }
    for (k, &(y0, y1)) in row_y.iter().enumerate() {
        let x0 = if vert && k == 1 { snap(b + vw + t) } else { b };
        let parts = split(rng, w - b - x0, cfg.room.0 + t, cfg.room.1 + t, 2);
        let rooms = band(x0, &parts, y0, y1, t, w - b);
        let mut prev: Option<(Rect, bool)> = None;
        for r in rooms {
            let maze = maze_room(cfg, rng, &r);
            plan.free(r);
            // Doors onto the corridor(s) next to this row.
            let below = k.checked_sub(1).map(|c| corr_y[c]);
            let above = (k < corr_y.len()).then(|| corr_y[k]);
            // A middle row opens onto the corridor above, and on half of its rooms also below.
            let both = rng.random_bool(0.5);
            if let Some((_, c1)) = below {
                if above.is_none() || both {
                    door_in(&mut plan, rng, cfg, &r, maze.as_ref(), true, c1 + t / 2.0);
                }
            }
            if let Some((c0, _)) = above {
                door_in(&mut plan, rng, cfg, &r, maze.as_ref(), true, c0 - t / 2.0);
            }
            if let Some((p, p_maze)) = prev {
                if maze.is_none() && !p_maze && rng.random_bool(0.25) {
                    door_in(&mut plan, rng, cfg, &r, None, false, (p.x1 + r.x0) / 2.0);
                }
            }
            let is_maze = maze.is_some();
            finish_room(&mut plan, rng, r, maze);
            prev = Some((r, is_maze));
        }
    }
    plan
}

/// With probability `maze_room`, a maze section for a room of at least 5 x 5 m.
fn maze_room(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng, r: &Rect) -> Option<Maze> {
    let draw = rng.random_bool(cfg.maze_room);
    (draw && r.w() >= 5.0 && r.h() >= 5.0).then(|| {
        let p = rng.random_range(cfg.maze_pitch.0..=cfg.maze_pitch.1);
        Maze::new(*r, p)
    })
}

fn finish_room(plan: &mut Plan, rng: &mut ChaCha8Rng, r: Rect, maze: Option<Maze>) {
    plan.rooms += 1;
    match maze {
        Some(m) => {
            m.carve(plan, rng, 0.1, &[], 0.05);
            plan.keep_out.push(r);
        }
        None => plan.furnish.push(r),
    }
}

fn rooms_plan(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) -> Plan {
    let (t, b) = (cfg.wall, cfg.border);
    let mut plan = Plan::new(
        rng.random_range(cfg.size.0..=cfg.size.1),
        rng.random_range(cfg.size.0..=cfg.size.1),
    );
    let (w, h) = (plan.w, plan.h);
    let cols = split(rng, w - 2.0 * b, cfg.room.0 + t, cfg.room.1 + t, 1);
    let rows = split(rng, h - 2.0 * b, cfg.room.0 + t, cfg.room.1 + t, 1);
    let xs = band(b, &cols, 0.0, 0.0, t, w - b);
    let ys = band(b, &rows, 0.0, 0.0, t, h - b);
    let (nx, ny) = (xs.len(), ys.len());
    let room = |i: usize, j: usize| Rect::new(xs[i].x0, ys[j].x0, xs[i].x1, ys[j].x1);
    // Maze sections, never two side by side (a door must land on a cell of each).
    let mut mazes: Vec<Option<Maze>> = Vec::with_capacity(nx * ny);
    for k in 0..nx * ny {
        let left = k % nx > 0 && mazes[k - 1].is_some();
        let below = k >= nx && mazes[k - nx].is_some();
        let m = maze_room(cfg, rng, &room(k % nx, k / nx));
        mazes.push(if left || below { None } else { m });
    }
    // Spanning tree (random depth-first) plus loops.
    let mut seen = vec![false; nx * ny];
    let mut edges = vec![];
    let mut stack = vec![rng.random_range(0..nx * ny)];
    seen[stack[0]] = true;
    while let Some(&cur) = stack.last() {
        let (x, y) = (cur % nx, cur / nx);
        let mut next = vec![];
        if x + 1 < nx {
            next.push(cur + 1);
        }
        if x > 0 {
            next.push(cur - 1);
        }
        if y + 1 < ny {
            next.push(cur + nx);
        }
        if y > 0 {
            next.push(cur - nx);
        }
        next.retain(|&n| !seen[n]);
        if next.is_empty() {
            stack.pop();
            continue;
        }
        let to = next[rng.random_range(0..next.len())];
        edges.push((cur.min(to), cur.max(to)));
        seen[to] = true;
        stack.push(to);
    }
    for k in 0..nx * ny {
        for n in [k + 1, k + nx] {
            let ok = (n == k + 1 && k % nx + 1 < nx) || (n == k + nx && n < nx * ny);
            if ok && !edges.contains(&(k, n)) && rng.random_bool(0.25) {
                edges.push((k, n));
            }
        }
    }
    for k in 0..nx * ny {
        plan.free(room(k % nx, k / nx));
    }
    for (a, bb) in edges {
        let (ra, rb) = (room(a % nx, a / nx), room(bb % nx, bb / nx));
        // A maze room's door lands on one of its cells (take the maze side when there is one).
        let (r, m) = match (&mazes[a], &mazes[bb]) {
            (Some(m), _) => (ra, Some(m)),
            (None, Some(m)) => (rb, Some(m)),
            _ => (ra, None),
        };
        if bb == a + 1 {
            door_in(&mut plan, rng, cfg, &r, m, false, (ra.x1 + rb.x0) / 2.0);
        } else {
            door_in(&mut plan, rng, cfg, &r, m, true, (ra.y1 + rb.y0) / 2.0);
        }
    }
    for (k, m) in mazes.iter_mut().enumerate() {
        finish_room(&mut plan, rng, room(k % nx, k / nx), m.take());
    }
    plan
}

fn maze_plan(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) -> Plan {
    let b = cfg.border;
    let hi = cfg.size.1.min(30.0);
    let mut plan = Plan::new(
        rng.random_range(cfg.size.0..=hi),
        rng.random_range(cfg.size.0..=hi),
    );
    let inner = Rect::new(b, b, plan.w - b, plan.h - b);
    plan.free(inner);
    let pitch = rng.random_range(cfg.maze_pitch.0..=cfg.maze_pitch.1);
    let m = Maze::new(inner, pitch);
    // A few open rooms (2-4 cells a side, 3 m or more) merged into the maze.
    let mut merge: Vec<(usize, usize, usize, usize)> = vec![];
    for _ in 0..rng.random_range(1..=3) {
        let sx = rng.random_range(2..=4usize.min(m.nx - 1));
        let sy = rng.random_range(2..=4usize.min(m.ny - 1));
        let x0 = rng.random_range(0..=m.nx - sx);
        let y0 = rng.random_range(0..=m.ny - sy);
        let q = (x0, y0, x0 + sx, y0 + sy);
        let clash = merge
            .iter()
            .any(|o| q.0 <= o.2 && o.0 <= q.2 && q.1 <= o.3 && o.1 <= q.3);
        if !clash {
            merge.push(q);
        }
    }
    m.carve(&mut plan, rng, 0.1, &merge, 0.08);
    plan.rooms = merge.len();
    // Clutter only goes into the open rooms, 1 m clear of their edges (where passages open).
    for &(x0, y0, x1, y1) in &merge {
        let r = Rect::new(m.gx(x0), m.gy(y0), m.gx(x1), m.gy(y1));
        plan.furnish.push(r.grow(-1.1));
    }
    plan
}

fn hall_plan(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) -> Plan {
    let (t, b) = (cfg.wall, cfg.border);
    let hi = cfg.size.1.min(30.0);
    let mut plan = Plan::new(
        rng.random_range(cfg.size.0..=hi),
        rng.random_range(cfg.size.0..=hi),
    );
    let (w, h) = (plan.w, plan.h);
    plan.free(Rect::new(b, b, w - b, h - b));
    plan.rooms = 1;
    // Corner rooms: two walls and a door each.
    let mut corners: Vec<Rect> = vec![];
    for corner in 0..4 {
        if !rng.random_bool(0.4) {
            continue;
        }
        let rw = snap(rng.random_range(cfg.room.0..=6.0f64.min(cfg.room.1)));
        let rh = snap(rng.random_range(cfg.room.0..=6.0f64.min(cfg.room.1)));
        let (left, bottom) = (corner % 2 == 0, corner < 2);
        let x0 = if left { b } else { w - b - rw };
        let y0 = if bottom { b } else { h - b - rh };
        let r = Rect::new(x0, y0, x0 + rw, y0 + rh);
        // Vertical wall on the hall side, horizontal wall on the hall side.
        let vx = if left { r.x1 + t / 2.0 } else { r.x0 - t / 2.0 };
        let hy = if bottom {
            r.y1 + t / 2.0
        } else {
            r.y0 - t / 2.0
        };
        let (wy0, wy1) = if bottom {
            (r.y0, r.y1 + t)
        } else {
            (r.y0 - t, r.y1)
        };
        let (wx0, wx1) = if left {
            (r.x0, r.x1 + t)
        } else {
            (r.x0 - t, r.x1)
        };
        plan.wall(Rect::new(
            snap(vx - t / 2.0),
            snap(wy0),
            snap(vx + t / 2.0),
            snap(wy1),
        ));
        plan.wall(Rect::new(
            snap(wx0),
            snap(hy - t / 2.0),
            snap(wx1),
            snap(hy + t / 2.0),
        ));
        if rng.random_bool(0.5) {
            door_in(&mut plan, rng, cfg, &r, None, false, vx);
        } else {
            door_in(&mut plan, rng, cfg, &r, None, true, hy);
        }
        plan.rooms += 1;
        plan.furnish.push(r);
        corners.push(r.grow(t + 1.3));
    }
    // Partitions: walls from the outer wall into the hall, leaving a wide way round.
    for _ in 0..rng.random_range(0..=2) {
        let vertical = rng.random_bool(0.5);
        let (span, across) = if vertical { (h, w) } else { (w, h) };
        let at = snap(rng.random_range(0.3 * across..=0.7 * across));
        let len = snap(rng.random_range(0.3..=0.6) * (span - 2.0 * b));
        let from_low = rng.random_bool(0.5);
        let (s0, s1) = if from_low {
            (b, b + len)
        } else {
            (span - b - len, span - b)
        };
        let r = if vertical {
            Rect::new(at - t / 2.0, s0, at + t / 2.0, s1)
        } else {
            Rect::new(s0, at - t / 2.0, s1, at + t / 2.0)
        };
        if corners.iter().any(|c| c.overlaps(&r)) {
            continue;
        }
        plan.wall(Rect::new(snap(r.x0), snap(r.y0), snap(r.x1), snap(r.y1)));
        plan.keep_out.push(r.grow(1.0));
    }
    // A grid of columns in part of the halls.
    if rng.random_bool(0.5) {
        let pitch = rng.random_range(3.5..=6.0);
        let rad = rng.random_range(0.15..=0.35);
        let mut y = b + pitch;
        while y < h - b - 1.5 {
            let mut x = b + pitch;
            while x < w - b - 1.5 {
                let p = Rect::new(x - rad, y - rad, x + rad, y + rad);
                let clear = !corners.iter().any(|c| c.overlaps(&p))
                    && !plan.keep_out.iter().any(|k| k.overlaps(&p));
                if clear {
                    plan.ops.push(Op::Disk(x, y, rad));
                }
                x += pitch;
            }
            y += pitch;
        }
    }
    plan.furnish.push(Rect::new(b, b, w - b, h - b));
    plan
}

fn contains(a: &Rect, b: &Rect) -> bool {
    a.x0 <= b.x0 && a.y0 <= b.y0 && a.x1 >= b.x1 && a.y1 >= b.y1
}

/// Boxes (free-standing or against a wall) and round pillars in the furnishable rooms,
/// clear of keep-out areas, of rooms inside the room (a hall's corner rooms and their walls)
/// and 0.7 m from each other.
fn furnish(plan: &mut Plan, cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) {
    let mut placed: Vec<Rect> = vec![];
    let rooms = plan.furnish.clone();
    for (k, room) in rooms.iter().enumerate() {
        let inner: Vec<Rect> = rooms
            .iter()
            .enumerate()
            .filter(|(j, o)| *j != k && contains(room, o))
            .map(|(_, o)| o.grow(cfg.wall + 0.7))
            .collect();
        if room.w() < 1.5 || room.h() < 1.5 {
            continue;
        }
        let mean = room.w() * room.h() * cfg.clutter;
        let n = (mean * rng.random_range(0.3..=1.7)).round() as usize;
        for _ in 0..n.min(14) {
            for _try in 0..20 {
                let pillar = rng.random_bool(0.35);
                let (bw, bh) = if pillar {
                    let r = rng.random_range(0.15..=0.45);
                    (2.0 * r, 2.0 * r)
                } else {
                    (
                        snap(rng.random_range(0.4..=1.8)),
                        snap(rng.random_range(0.4..=1.4)),
                    )
                };
                if bw + 1.4 > room.w() || bh + 1.4 > room.h() {
                    continue;
                }
                // Against a wall (boxes only, half of them) or 0.7 m clear of the walls.
                let against = !pillar && rng.random_bool(0.5);
                let (x0, y0) = if against {
                    match rng.random_range(0..4) {
                        0 => (rng.random_range(room.x0..=room.x1 - bw), room.y0),
                        1 => (rng.random_range(room.x0..=room.x1 - bw), room.y1 - bh),
                        2 => (room.x0, rng.random_range(room.y0..=room.y1 - bh)),
                        _ => (room.x1 - bw, rng.random_range(room.y0..=room.y1 - bh)),
                    }
                } else {
                    (
                        rng.random_range(room.x0 + 0.7..=room.x1 - 0.7 - bw),
                        rng.random_range(room.y0 + 0.7..=room.y1 - 0.7 - bh),
                    )
                };
                let (x0, y0) = (snap(x0), snap(y0));
                let r = Rect::new(x0, y0, x0 + bw, y0 + bh);
                let blocked = plan.keep_out.iter().any(|o| o.overlaps(&r))
                    || inner.iter().any(|o| o.overlaps(&r))
                    || placed.iter().any(|o| o.grow(0.7).overlaps(&r));
                if blocked {
                    continue;
                }
                placed.push(r);
                if pillar {
                    let c = (x0 + bw / 2.0, y0 + bh / 2.0);
                    plan.clutter.push(Op::Disk(c.0, c.1, bw / 2.0));
                } else {
                    plan.clutter.push(Op::Wall(inset(r)));
                }
                break;
            }
        }
    }
}

/// 4-neighbour labels (0 = not in `ok`, else region id + 1) and region sizes.
fn label(w: usize, h: usize, ok: &[bool]) -> (Vec<u32>, Vec<usize>) {
    let mut lab = vec![0u32; w * h];
    let mut sizes = vec![];
    let mut stack = vec![];
    for s in 0..w * h {
        if !ok[s] || lab[s] != 0 {
            continue;
        }
        let id = sizes.len() as u32 + 1;
        lab[s] = id;
        stack.push(s);
        let mut n = 0;
        while let Some(c) = stack.pop() {
            n += 1;
            let (x, y) = (c % w, c / w);
            let mut visit = |d: usize| {
                if ok[d] && lab[d] == 0 {
                    lab[d] = id;
                    stack.push(d);
                }
            };
            if x > 0 {
                visit(c - 1);
            }
            if x + 1 < w {
                visit(c + 1);
            }
            if y > 0 {
                visit(c - w);
            }
            if y + 1 < h {
                visit(c + w);
            }
        }
        sizes.push(n);
    }
    (lab, sizes)
}

/// Cells whose centre is at least `r` from every blocked square and from the map's edge.
fn robot_space(w: usize, h: usize, res: f64, blocked: &[bool], r: f64) -> Vec<bool> {
    let rc = r / res;
    let mut ok: Vec<bool> = blocked.iter().map(|b| !b).collect();
    for y in 0..h {
        for x in 0..w {
            // Centre to the map edge: (x + 0.5) cells.
            let near = |i: usize, n: usize| (i as f64 + 0.5) < rc || ((n - i) as f64 - 0.5) < rc;
            if near(x, w) || near(y, h) {
                ok[y * w + x] = false;
            }
        }
    }
    let k = rc.ceil() as i64 + 1;
    let mut offsets = vec![];
    for dy in -k..=k {
        for dx in -k..=k {
            let gx = (dx.abs() as f64 - 0.5).max(0.0);
            let gy = (dy.abs() as f64 - 0.5).max(0.0);
            if gx * gx + gy * gy < rc * rc {
                offsets.push((dx, dy));
            }
        }
    }
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if !blocked[i] {
                continue;
            }
            // Only blocked cells with a free 4-neighbour can be the nearest to a free cell.
            let boundary = (x > 0 && !blocked[i - 1])
                || (x + 1 < w && !blocked[i + 1])
                || (y > 0 && !blocked[i - w])
                || (y + 1 < h && !blocked[i + w]);
            if !boundary {
                continue;
            }
            for &(dx, dy) in &offsets {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                    ok[ny as usize * w + nx as usize] = false;
                }
            }
        }
    }
    ok
}

/// Blocks the free cells not connected (through free cells) to the robot's region; returns
/// false if the robot's space is split or empty.
fn seal(c: &mut Canvas, r: f64) -> bool {
    let (w, h) = (c.w, c.h);
    let ok = robot_space(w, h, RESOLUTION, &c.blocked, r);
    let (lab, sizes) = label(w, h, &ok);
    if sizes.len() != 1 {
        return false;
    }
    let free: Vec<bool> = c.blocked.iter().map(|b| !b).collect();
    let (flab, _) = label(w, h, &free);
    let seed = lab.iter().position(|&l| l == 1).expect("one region");
    let keep = flab[seed];
    for (b, l) in c.blocked.iter_mut().zip(&flab) {
        if *l != keep {
            *b = true;
        }
    }
    true
}

impl FloorplanConfig {
    /// Map `index` of the family `seed`: same pair, same cells.
    pub fn generate(&self, seed: u64, index: usize) -> Floorplan {
        let kind = self.kinds[index % self.kinds.len().max(1)];
        let name = format!("gen-{index:04}");
        for attempt in 0..64u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(index as u64);
            rng.set_word_pos(attempt as u128 * (1 << 40));
            let mut plan = match kind {
                FloorplanKind::Corridor => corridor_plan(self, &mut rng),
                FloorplanKind::Rooms => rooms_plan(self, &mut rng),
                FloorplanKind::Maze => maze_plan(self, &mut rng),
                FloorplanKind::Hall => hall_plan(self, &mut rng),
            };
            furnish(&mut plan, self, &mut rng);
            // Drop clutter, newest first, until the robot's space is one region.
            let mut n = plan.clutter.len();
            loop {
                let mut c = plan.render(n);
                if seal(&mut c, self.robot_radius) {
                    return Floorplan {
                        map: c.finish(&name),
                        kind,
                        rooms: plan.rooms,
                        doors: plan.doors,
                        clutter: n,
                        attempts: attempt as usize + 1,
                    };
                }
                if n == 0 {
                    break;
                }
                n -= 1;
            }
        }
        panic!("floor plan {seed}/{index}: no connected layout in 64 attempts");
    }
}
