//! Per-map data shared by every environment on that map (read-only, behind an `Arc`).

use std::sync::Arc;

use super::explored::ExploredGrid;
use super::lidar::Lidar;
use super::map::{OccupancyMap, StartRegion};

/// The robot radius the start region is inflated by (the default robot's).
const ROBOT_RADIUS: f64 = 0.3;

/// Why a world cannot host the robot.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// No cell leaves the required clearance around the robot's start.
    #[error("{map}: no free space for the robot: no cell has {clearance} m clearance")]
    NoFreeSpace {
        /// The map's name / file.
        map: String,
        /// The clearance asked for (m).
        clearance: f64,
    },
}

/// A map plus what is precomputed from it.
#[derive(Debug)]
pub struct World {
    map: Arc<OccupancyMap>,
    lidar: Lidar,
    explored_template: ExploredGrid,
    clearance: Vec<f32>,
    start_cells: Vec<u32>,
    start_clearance: f64,
}

impl World {
    /// Precomputes the ray caster, the clearance field and the start cells (cells whose
    /// centre is provably at least `start_clearance` m from anything blocked).
    pub fn new(map: Arc<OccupancyMap>, start_clearance: f64) -> Result<Self, WorldError> {
        let explored_template = ExploredGrid::new(&map);
        let clearance = chamfer(&map);
        let lidar = Lidar::new(&map, &explored_template, &clearance);
        // Conservative: the 8-neighbour chamfer overestimates the Euclidean centre-to-centre
        // distance by at most 8.24%, and a blocked square is at most res/sqrt(2) closer than
        // its centre, so every start cell's centre has the full clearance.
        let slack = map.resolution() * std::f64::consts::FRAC_1_SQRT_2;
        let start_cells: Vec<u32> = clearance
            .iter()
            .enumerate()
            .filter(|(_, c)| **c as f64 / 1.0824 - slack >= start_clearance)
            .map(|(i, _)| i as u32)
            .collect();
        let start_cells = match map.start_region() {
            StartRegion::Any => start_cells,
            StartRegion::Largest => {
                let region = largest_region(&map, &clearance, ROBOT_RADIUS);
                start_cells
                    .into_iter()
                    .filter(|&i| region[i as usize])
                    .collect()
            }
        };
        if start_cells.is_empty() {
            return Err(WorldError::NoFreeSpace {
                map: map.name().to_string(),
                clearance: start_clearance,
            });
        }
        Ok(Self {
            map,
            lidar,
            explored_template,
            clearance,
            start_cells,
            start_clearance,
        })
    }
    /// The map.
    pub fn map(&self) -> &Arc<OccupancyMap> {
        &self.map
    }
    /// The ray caster.
    pub fn lidar(&self) -> &Lidar {
        &self.lidar
    }
    /// An empty explored grid for this map.
    pub fn new_explored(&self) -> ExploredGrid {
        self.explored_template.clone()
    }
    /// Per map cell: approximate distance (m) from its centre to the nearest blocked cell
    /// centre (8-neighbour chamfer, never below the Euclidean value; 0 on blocked cells).
    pub fn clearance(&self) -> &[f32] {
        &self.clearance
    }
    /// Candidate start cells (indices into the map).
    pub fn start_cells(&self) -> &[u32] {
        &self.start_cells
    }
    /// Clearance required at the start (m).
    pub fn start_clearance(&self) -> f64 {
        self.start_clearance
    }
}

/// The largest 8-connected set of cells whose centre is provably at least `r` from anything
/// blocked (the start cells' bound: chamfer / 1.0824 - res / sqrt(2)).
fn largest_region(map: &OccupancyMap, clearance: &[f32], r: f64) -> Vec<bool> {
    let (w, h) = (map.width(), map.height());
    let slack = map.resolution() * std::f64::consts::FRAC_1_SQRT_2;
    let ok = |i: usize| clearance[i] as f64 / 1.0824 - slack >= r;
    let mut label = vec![u32::MAX; w * h];
    let (mut best, mut best_size) = (u32::MAX, 0usize);
    let mut stack = Vec::new();
    let mut next = 0u32;
    for s in 0..w * h {
        if !ok(s) || label[s] != u32::MAX {
            continue;
        }
        label[s] = next;
        stack.push(s);
        let mut size = 0;
        while let Some(i) = stack.pop() {
            size += 1;
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if ok(j) && label[j] == u32::MAX {
                        label[j] = next;
                        stack.push(j);
                    }
                }
            }
        }
        if size > best_size {
            (best, best_size) = (next, size);
        }
        next += 1;
    }
    label.iter().map(|l| *l == best).collect()
}

/// Two-pass 8-neighbour chamfer distance to the nearest blocked cell (outside = blocked).
fn chamfer(map: &OccupancyMap) -> Vec<f32> {
    let (w, h) = (map.width(), map.height());
    let res = map.resolution() as f32;
    let d1 = res;
    let d2 = res * std::f32::consts::SQRT_2;
    let mut d: Vec<f32> = map
        .cells()
        .iter()
        .map(|b| if *b { 0.0 } else { f32::INFINITY })
        .collect();
    let edge = |i: usize, j: usize| -> f32 {
        // Distance to the blocked ring just outside the map.
        let m = i.min(j).min(w - 1 - i).min(h - 1 - j) + 1;
        m as f32 * res
    };
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            let mut v = d[k].min(edge(i, j));
            if i > 0 {
                v = v.min(d[k - 1] + d1);
            }
            if j > 0 {
                v = v.min(d[k - w] + d1);
                if i > 0 {
                    v = v.min(d[k - w - 1] + d2);
                }
                if i + 1 < w {
                    v = v.min(d[k - w + 1] + d2);
                }
            }
            d[k] = v;
        }
    }
    for j in (0..h).rev() {
        for i in (0..w).rev() {
            let k = j * w + i;
            let mut v = d[k];
            if i + 1 < w {
                v = v.min(d[k + 1] + d1);
            }
            if j + 1 < h {
                v = v.min(d[k + w] + d1);
                if i + 1 < w {
                    v = v.min(d[k + w + 1] + d2);
                }
                if i > 0 {
                    v = v.min(d[k + w - 1] + d2);
                }
            }
            d[k] = v;
        }
    }
    d
}
