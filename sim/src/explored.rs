//! The explored-area grid (0.1 m cells): a cell is explored once a beam passes through or
//! ends in it. Area is counted as the *free* area inside explored cells, so coverage is
//! explored free area / free area of the map and never exceeds 1.

use super::map::OccupancyMap;

/// Target edge of an explored cell in metres (docs/design.md §1).
pub const EXPLORED_CELL: f64 = 0.1;

/// Explored cells over a map. Each cell is `k x k` map cells, `k = max(1, round(0.1 / res))`,
/// i.e. exactly 0.1 m on the built-in 0.05 m maps.
#[derive(Debug, Clone)]
pub struct ExploredGrid {
    k: usize,
    width: usize,
    height: usize,
    cell: f64,
    origin: [f64; 2],
    explored: Vec<bool>,
    free_area: Vec<f32>,
    explored_m2: f64,
    total_free: f64,
}

impl ExploredGrid {
    /// An all-unexplored grid over `map`.
    pub fn new(map: &OccupancyMap) -> Self {
        let res = map.resolution();
        let k = ((EXPLORED_CELL / res).round() as usize).max(1);
        let width = map.width().div_ceil(k);
        let height = map.height().div_ceil(k);
        let mut free_area = vec![0f32; width * height];
        let a = (res * res) as f32;
        for iy in 0..map.height() {
            for ix in 0..map.width() {
                if !map.cells()[iy * map.width() + ix] {
                    free_area[(iy / k) * width + ix / k] += a;
                }
            }
        }
        Self {
            k,
            width,
            height,
            cell: res * k as f64,
            origin: map.origin(),
            explored: vec![false; width * height],
            free_area,
            explored_m2: 0.0,
            total_free: map.free_area(),
        }
    }
    /// Forgets everything (episode start).
    pub fn clear(&mut self) {
        self.explored.fill(false);
        self.explored_m2 = 0.0;
    }
    /// Map cells per explored cell along each axis.
    pub fn k(&self) -> usize {
        self.k
    }
    /// Cells along x.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Cells along y.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Cell edge in metres.
    pub fn cell_size(&self) -> f64 {
        self.cell
    }
    /// World position of the lower-left corner of cell (0, 0).
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }
    /// Explored flags, row 0 = bottom.
    pub fn explored(&self) -> &[bool] {
        &self.explored
    }
    /// Free area (m^2) inside each cell, whether explored or not (the map's truth).
    pub fn free_area(&self) -> &[f32] {
        &self.free_area
    }
    /// Is the cell entirely free space (no blocked map cell inside)?
    pub fn is_all_free(&self, idx: usize) -> bool {
        (self.free_area[idx] as f64) >= 0.999 * self.cell * self.cell
    }
    /// Explored free area in m^2.
    pub fn explored_m2(&self) -> f64 {
        self.explored_m2
    }
    /// Explored free area / free area of the map.
    pub fn coverage(&self) -> f64 {
        self.explored_m2 / self.total_free
    }
    /// Cell containing a world point, if inside the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let fx = ((x - self.origin[0]) / self.cell).floor();
        let fy = ((y - self.origin[1]) / self.cell).floor();
        if fx < 0.0 || fy < 0.0 || fx >= self.width as f64 || fy >= self.height as f64 {
            return None;
        }
        Some((fx as usize, fy as usize))
    }
    /// Centre of cell (cx, cy) in world coordinates.
    pub fn centre(&self, cx: usize, cy: usize) -> [f64; 2] {
        [
            self.origin[0] + (cx as f64 + 0.5) * self.cell,
            self.origin[1] + (cy as f64 + 0.5) * self.cell,
        ]
    }
    /// Marks cell `idx` explored; returns the free area newly explored (0 if seen before).
    #[inline(always)]
    pub fn mark(&mut self, idx: usize) -> f64 {
        // SAFETY-free fast path: indices come from the ray caster's tables, always in range.
        if self.explored[idx] {
            return 0.0;
        }
        self.explored[idx] = true;
        let a = self.free_area[idx] as f64;
        self.explored_m2 += a;
        a
    }
}
