//! Frontier exploration (Yamauchi 1997) on the explored grid.
//!
//! A frontier cell is an explored, entirely free cell with an unexplored 4-neighbour.
//! Frontier cells are grouped (8-connected); groups smaller than `min_frontier` cells are
//! ignored. Dijkstra over explored free cells with enough clearance (8-connected, no corner
//! cutting, a cost that grows near walls) finds the nearest cell within two cells of a
//! frontier; pure pursuit follows the path within the robot's limits, yielding to moving
//! obstacles (privileged: their positions come from the context). Goals reached
//! without the frontier clearing are blacklisted, so the planner cannot get stuck on them.
//!
//! Built for SLAM maps as well as drawn ones: path cells need the robot radius plus a margin
//! of clearance at their centre (isolated speckle beside the path does not block it), the
//! speed check looks only at the corridor the robot sweeps, and the planner runs on the
//! 0.1 m explored grid whatever the map's resolution. When no frontier is left, or none is
//! reachable, the explorer turns in place (its 360-degree scan sees nothing new) until the
//! episode ends, and [`Policy::finished_at`] reports the step this started.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, VecDeque};

use super::{free_ahead, free_towards, Policy, PolicyContext, PolicyError};
use crate::sim::robot::wrap_angle;
use crate::sim::{ExploredGrid, Scan, World};

/// The frontier-exploration baseline.
#[derive(Debug, Clone)]
pub struct FrontierExplorer {
    /// Replan after this many steps even if the path is not finished.
    pub replan_every: usize,
    /// Smallest frontier group (cells) worth visiting.
    pub min_frontier: usize,
    /// Clearance (m) below which path cells cost more (up to 4x next to this value, 7x at
    /// `hard_clearance`): paths keep to the middle of corridors.
    pub min_clearance: f32,
    /// Clearance (m) from a cell centre to the nearest blocked cell's edge needed to be on
    /// a path at all: the robot radius and 2 cm, so the robot passes through doors as
    /// narrow as 0.64 m and between isolated speckle obstacles.
    pub hard_clearance: f32,
    /// Pure-pursuit look-ahead (m).
    pub lookahead: f64,
    cell_clear: Vec<f32>,
    /// `hard_clearance` as a centre-to-centre clearance (plus half a map cell).
    hard_centre: f32,
    cache_key: (usize, usize, usize),
    blacklist: Vec<bool>,
    path: Vec<[f64; 2]>,
    path_idx: usize,
    since_plan: usize,
    goal: Option<usize>,
    progress: ([f64; 2], usize),
    dist: Vec<f32>,
    parent: Vec<u32>,
    goal_mask: Vec<bool>,
    exhausted_at: Option<usize>,
}

impl Default for FrontierExplorer {
    fn default() -> Self {
        Self {
            replan_every: 10,
            min_frontier: 4,
            min_clearance: 0.4,
            hard_clearance: 0.32,
            lookahead: 0.5,
            cell_clear: Vec::new(),
            hard_centre: 0.0,
            cache_key: (0, 0, 0),
            blacklist: Vec::new(),
            path: Vec::new(),
            path_idx: 0,
            since_plan: 0,
            goal: None,
            progress: ([0.0; 2], 0),
            dist: Vec::new(),
            parent: Vec::new(),
            goal_mask: Vec::new(),
            exhausted_at: None,
        }
    }
}

#[derive(PartialEq)]
struct Node(f32, u32);
impl Eq for Node {}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

impl FrontierExplorer {
    /// Per explored cell: the map clearance at its centre (the smallest over the one, two
    /// or four map cells nearest the centre).
    fn ensure_cache(&mut self, world: &World, e: &ExploredGrid) {
        let key = (world as *const World as usize, e.width(), e.height());
        if key == self.cache_key {
            return;
        }
        let map = world.map();
        let k = e.k();
        let mut cc = vec![0f32; e.width() * e.height()];
        for (cy, row) in cc.chunks_mut(e.width()).enumerate() {
            for (cx, c) in row.iter_mut().enumerate() {
                let mut m = f32::INFINITY;
                for iy in cy * k + (k - 1) / 2..=cy * k + k / 2 {
                    for ix in cx * k + (k - 1) / 2..=cx * k + k / 2 {
                        let v = if ix < map.width() && iy < map.height() {
                            world.clearance()[iy * map.width() + ix]
                        } else {
                            0.0
                        };
                        m = m.min(v);
                    }
                }
                *c = m;
            }
        }
        self.cell_clear = cc;
        self.hard_centre = self.hard_clearance + 0.5 * map.resolution() as f32;
        self.cache_key = key;
        self.blacklist = vec![false; e.width() * e.height()];
    }

    fn known_free(e: &ExploredGrid, i: usize) -> bool {
        e.explored()[i] && e.is_all_free(i)
    }

    /// Marks `goal_mask`; returns whether any frontier is left.
    fn frontiers(&mut self, e: &ExploredGrid) -> bool {
        let (w, h) = (e.width(), e.height());
        let n = w * h;
        let mut is_f = vec![false; n];
        for cy in 0..h {
            for cx in 0..w {
                let i = cy * w + cx;
                if self.blacklist[i] || !Self::known_free(e, i) {
                    continue;
                }
                let unexplored = |x: usize, y: usize| !e.explored()[y * w + x];
                is_f[i] = (cx > 0 && unexplored(cx - 1, cy))
                    || (cx + 1 < w && unexplored(cx + 1, cy))
                    || (cy > 0 && unexplored(cx, cy - 1))
                    || (cy + 1 < h && unexplored(cx, cy + 1));
            }
        }
        self.goal_mask.clear();
        self.goal_mask.resize(n, false);
        let mut seen = vec![false; n];
        let mut any = false;
        let mut group = Vec::new();
        let mut q = VecDeque::new();
        for s in 0..n {
            if !is_f[s] || seen[s] {
                continue;
            }
            group.clear();
            seen[s] = true;
            q.push_back(s);
            while let Some(i) = q.pop_front() {
                group.push(i);
                let (cx, cy) = ((i % w) as isize, (i / w) as isize);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (x, y) = (cx + dx, cy + dy);
                        if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
                            continue;
                        }
                        let j = y as usize * w + x as usize;
                        if is_f[j] && !seen[j] {
                            seen[j] = true;
                            q.push_back(j);
                        }
                    }
                }
            }
            if group.len() < self.min_frontier {
                continue;
            }
            any = true;
            for &i in &group {
                let (cx, cy) = ((i % w) as isize, (i / w) as isize);
                for dy in -2..=2 {
                    for dx in -2..=2 {
                        let (x, y) = (cx + dx, cy + dy);
                        if x >= 0 && y >= 0 && x < w as isize && y < h as isize {
                            self.goal_mask[y as usize * w + x as usize] = true;
                        }
                    }
                }
            }
        }
        any
    }

    /// Seen, and the robot fits at its centre with the margin (speckle inside the cell
    /// does not matter as long as it is `hard_clearance` away from the centre).
    fn traversable(&self, e: &ExploredGrid, i: usize) -> bool {
        e.explored()[i] && self.cell_clear[i] >= self.hard_centre
    }

    /// Blacklists frontier cells within `r` cells of cell `c`.
    fn blacklist_near(&mut self, e: &ExploredGrid, c: usize, r: isize) {
        let (w, h) = (e.width() as isize, e.height() as isize);
        let (cx, cy) = ((c as isize) % w, (c as isize) / w);
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (cx + dx, cy + dy);
                if x >= 0 && y >= 0 && x < w && y < h {
                    self.blacklist[(y * w + x) as usize] = true;
                }
            }
        }
    }

    /// Dijkstra to the nearest goal cell; fills `path`. Returns false if none is reachable.
    fn plan(&mut self, e: &ExploredGrid, start: usize) -> bool {
        let (w, h) = (e.width(), e.height());
        let n = w * h;
        self.dist.clear();
        self.dist.resize(n, f32::INFINITY);
        self.parent.clear();
        self.parent.resize(n, u32::MAX);
        let cell = e.cell_size() as f32;
        let mut heap = BinaryHeap::new();
        self.dist[start] = 0.0;
        heap.push(Node(0.0, start as u32));
        while let Some(Node(d, i)) = heap.pop() {
            let i = i as usize;
            if d > self.dist[i] {
                continue;
            }
            if self.goal_mask[i] && self.traversable(e, i) && !self.blacklist[i] {
                if d < 0.3 {
                    // Already there and it did not clear: give up on this frontier.
                    self.blacklist_near(e, i, 3);
                    self.goal_mask[i] = false;
                } else {
                    self.goal = Some(i);
                    self.path.clear();
                    let mut c = i;
                    while c != start && c != u32::MAX as usize {
                        self.path.push(e.centre(c % w, c / w));
                        c = self.parent[c] as usize;
                    }
                    self.path.reverse();
                    self.path_idx = 0;
                    return true;
                }
            }
            let (cx, cy) = ((i % w) as isize, (i / w) as isize);
            for (dx, dy) in crate::sim::map::N8 {
                let (x, y) = (cx + dx, cy + dy);
                if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
                    continue;
                }
                let j = y as usize * w + x as usize;
                if !self.traversable(e, j) {
                    continue;
                }
                let diag = dx != 0 && dy != 0;
                if diag
                    && (!self.traversable(e, cy as usize * w + x as usize)
                        || !self.traversable(e, y as usize * w + cx as usize))
                {
                    continue;
                }
                let len = if diag {
                    cell * std::f32::consts::SQRT_2
                } else {
                    cell
                };
                // Prefer the middle of corridors: up to 4x cost at `min_clearance`, 7x at
                // `hard_clearance`.
                let c = self.cell_clear[j];
                let near = (1.0 - (c - self.min_clearance) / 0.5).clamp(0.0, 1.0);
                let tight = ((self.min_clearance - c)
                    / (self.min_clearance - self.hard_centre).max(1e-3))
                .clamp(0.0, 1.0);
                let nd = d + len * (1.0 + 3.0 * near + 3.0 * tight);
                if nd < self.dist[j] {
                    self.dist[j] = nd;
                    self.parent[j] = i as u32;
                    heap.push(Node(nd, j as u32));
                }
            }
        }
        self.path.clear();
        self.goal = None;
        false
    }

    fn follow(&mut self, obs: &Scan, ctx: &PolicyContext<'_>) -> [f32; 2] {
        let p = ctx.pose;
        let here = [p.x, p.y];
        let d = |a: [f64; 2]| (a[0] - here[0]).hypot(a[1] - here[1]);
        // Advance along the path to the closest point in a short window.
        let end = (self.path_idx + 20).min(self.path.len());
        if let Some((j, _)) = (self.path_idx..end)
            .map(|j| (j, d(self.path[j])))
            .min_by(|a, b| a.1.total_cmp(&b.1))
        {
            self.path_idx = j;
        }
        // Free straight travel before the robot (plus 2 cm) touches a return.
        let radius = ctx.robot.radius + 0.02;
        let gap = free_ahead(obs, radius);
        // Close to obstacles, aim at a nearer path point: the straight line to a far one
        // cuts the corner the path goes round.
        let look = if gap < 0.3 {
            self.lookahead * 0.5
        } else {
            self.lookahead
        };
        let target = self.path[self.path_idx..]
            .iter()
            .copied()
            .find(|q| d(*q) >= look)
            .unwrap_or(*self.path.last().expect("path not empty"));
        let mut alpha = wrap_angle((target[1] - p.y).atan2(target[0] - p.x) - p.theta);
        // Squeezed against an obstacle the path passes (pure pursuit drifts off the path):
        // steer for the free heading nearest the target's bearing.
        let want = alpha.to_degrees().round() as i32;
        if free_towards(obs, radius, want) < 0.1 {
            if let Some(h) = (1..=18)
                .flat_map(|k| [want - 5 * k, want + 5 * k])
                .find(|h| free_towards(obs, radius, *h) >= 0.2)
            {
                alpha = wrap_angle((h as f64).to_radians());
            }
        }
        let w = (2.0 * alpha).clamp(-ctx.robot.w_max, ctx.robot.w_max);
        let mut v = if alpha.abs() > 0.8 {
            0.0
        } else {
            ctx.robot.v_max * alpha.cos()
        };
        // Never drive into what the scan shows in the swept corridor (one step of travel
        // plus 2 cm to spare), and slow down when it is near.
        v = v.min(((gap - 0.02) / ctx.robot.dt).max(0.0));
        if gap < 0.35 {
            v = v.min(0.15);
        }
        let front = gap + radius;
        // Moving obstacles do not give way: wait and turn from one closing in ahead,
        // drive on at full speed from one behind (they are slower than the robot).
        let mut w = w;
        for o in ctx.obstacles {
            let gap = (o.x - p.x).hypot(o.y - p.y) - o.r - ctx.robot.radius;
            if gap > 0.7 {
                continue;
            }
            let bearing = wrap_angle((o.y - p.y).atan2(o.x - p.x) - p.theta);
            if bearing.abs() < 1.2 {
                v = 0.0;
                w = if bearing > 0.0 {
                    -ctx.robot.w_max
                } else {
                    ctx.robot.w_max
                };
            } else if front > 0.8 {
                v = ctx.robot.v_max;
            }
        }
        [v as f32, w as f32]
    }
}

impl Policy for FrontierExplorer {
    fn name(&self) -> String {
        "frontier".into()
    }
    fn reset(&mut self, _seed: u64) {
        self.blacklist.fill(false);
        self.path.clear();
        self.goal = None;
        self.since_plan = 0;
        self.progress = ([f64::NAN; 2], 0);
        self.exhausted_at = None;
    }
    fn finished_at(&self) -> Option<usize> {
        self.exhausted_at
    }
    fn act(&mut self, obs: &Scan, ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        let e = ctx.explored;
        self.ensure_cache(ctx.world, e);
        let p = ctx.pose;
        let Some((cx, cy)) = e.cell_of(p.x, p.y) else {
            return Err(PolicyError::Failed("robot is outside the map".into()));
        };
        let start = cy * e.width() + cx;
        // Stuck (no progress for 40 steps while following a path): drop that goal.
        let (last, since) = self.progress;
        if (p.x - last[0]).hypot(p.y - last[1]) > 0.2 || last[0].is_nan() {
            self.progress = ([p.x, p.y], 0);
        } else {
            self.progress.1 = since + 1;
            if self.progress.1 > 40 {
                if let Some(g) = self.goal {
                    self.blacklist_near(e, g, 3);
                }
                self.path.clear();
                self.progress = ([p.x, p.y], 0);
            }
        }
        if let Some(g) = self.goal {
            let gc = e.centre(g % e.width(), g / e.width());
            if (gc[0] - p.x).hypot(gc[1] - p.y) < 0.25 {
                self.path.clear();
            }
        }
        self.since_plan += 1;
        if self.path.is_empty() || self.since_plan >= self.replan_every {
            self.since_plan = 0;
            let any = self.frontiers(e);
            if !any || !self.plan(e, start) {
                // Nothing left to explore (or reachable): turn in place and look around.
                self.exhausted_at.get_or_insert(ctx.step);
                return Ok([0.0, 0.5]);
            }
            self.exhausted_at = None;
            if self.path.is_empty() {
                return Ok([0.0, 0.5]);
            }
        }
        Ok(self.follow(obs, ctx))
    }
}
