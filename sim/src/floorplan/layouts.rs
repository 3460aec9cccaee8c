//! The four layouts (corridor, rooms, maze, hall) as plans of rooms, doors and walls, and
//! their furniture.

use super::maze::Maze;
use super::*;

/// Room interiors of one band: `parts` widths from `x0`, walls `t` between them.
pub(super) fn band(x0: f64, parts: &[f64], y0: f64, y1: f64, t: f64, last_edge: f64) -> Vec<Rect> {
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
pub(super) fn door_in(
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

pub(super) fn corridor_plan(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) -> Plan {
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
pub(super) fn maze_room(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng, r: &Rect) -> Option<Maze> {
    let draw = rng.random_bool(cfg.maze_room);
    (draw && r.w() >= 5.0 && r.h() >= 5.0).then(|| {
        let p = rng.random_range(cfg.maze_pitch.0..=cfg.maze_pitch.1);
        Maze::new(*r, p)
    })
}

pub(super) fn finish_room(plan: &mut Plan, rng: &mut ChaCha8Rng, r: Rect, maze: Option<Maze>) {
    plan.rooms += 1;
    match maze {
        Some(m) => {
            m.carve(plan, rng, 0.1, &[], 0.05);
            plan.keep_out.push(r);
        }
        None => plan.furnish.push(r),
    }
}

pub(super) fn rooms_plan(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) -> Plan {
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

pub(super) fn maze_plan(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) -> Plan {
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

pub(super) fn hall_plan(cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) -> Plan {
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

pub(super) fn contains(a: &Rect, b: &Rect) -> bool {
    a.x0 <= b.x0 && a.y0 <= b.y0 && a.x1 >= b.x1 && a.y1 >= b.y1
}

/// Boxes (free-standing or against a wall) and round pillars in the furnishable rooms,
/// clear of keep-out areas, of rooms inside the room (a hall's corner rooms and their walls)
/// and 0.7 m from each other.
pub(super) fn furnish(plan: &mut Plan, cfg: &FloorplanConfig, rng: &mut ChaCha8Rng) {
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
                    let (xs, ys) = (
                        room.x0 + 0.7..=room.x1 - 0.7 - bw,
                        room.y0 + 0.7..=room.y1 - 0.7 - bh,
                    );
                    // The size check above holds in exact arithmetic; rounding can still
                    // leave an empty range when the box fills the room to the last bit.
                    if xs.is_empty() || ys.is_empty() {
                        continue;
                    }
                    (rng.random_range(xs), rng.random_range(ys))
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
