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

mod layouts;
mod maze;
mod space;

use layouts::*;
use space::*;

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
