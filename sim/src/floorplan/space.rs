//! The robot's free space on a drawn map: connected regions at the robot radius, and
//! sealing pockets it cannot reach.

use super::*;

/// 4-neighbour labels (0 = not in `ok`, else region id + 1) and region sizes.
pub(super) fn label(w: usize, h: usize, ok: &[bool]) -> (Vec<u32>, Vec<usize>) {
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
            for d in crate::map::neighbours4(c, w, h) {
                if ok[d] && lab[d] == 0 {
                    lab[d] = id;
                    stack.push(d);
                }
            }
        }
        sizes.push(n);
    }
    (lab, sizes)
}

/// Cells whose centre is at least `r` from every blocked square and from the map's edge.
pub(super) fn robot_space(w: usize, h: usize, res: f64, blocked: &[bool], r: f64) -> Vec<bool> {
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
pub(super) fn seal(c: &mut Canvas, r: f64) -> bool {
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
