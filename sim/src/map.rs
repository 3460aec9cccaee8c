//! Occupancy grids in ROS `map_server` format (YAML + PGM, PPM or PNG).
//!
//! Cells are stored bottom row first (row 0 at `origin.y`), so a cell index maps to world
//! coordinates without flipping; the PGM's first row is the top of the map, as in ROS.
//! Unknown cells count as obstacles by default: the robot may only drive where the map says
//! "free". [`MapHygiene`] cleans SLAM maps on loading (speckle removal, what unknown cells
//! are, where episodes may start); its default changes nothing.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::map_image::decode;

/// Why a map could not be loaded. Every variant names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The file could not be read.
    #[error("{path}: cannot read map file: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The YAML is malformed or misses a required key.
    #[error("{path}: invalid map YAML: {msg}")]
    Yaml {
        /// The YAML file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// The image is malformed or not PGM, PPM or PNG.
    #[error("{path}: invalid map image: {msg}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// The map parses but cannot be used (bad resolution, thresholds, too small...).
    #[error("{path}: unusable map: {msg}")]
    Invalid {
        /// The YAML (or image) file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
}

/// How pixel values become occupancy (`mode:` key of map_server).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MapMode {
    /// Free, occupied or unknown by the two thresholds (the default).
    #[default]
    Trinary,
    /// Like trinary for our purposes: values between the thresholds are not free.
    Scale,
    /// Pixel value is the occupancy in percent (0 free, 100 occupied, other values unknown).
    Raw,
}

/// The keys of a map_server YAML file.
#[derive(Debug, Clone, Deserialize)]
pub struct MapYaml {
    /// Image path, relative to the YAML file unless absolute.
    pub image: String,
    /// Metres per cell.
    pub resolution: f64,
    /// `[x, y, yaw]` of the lower-left cell's corner; yaw must be 0.
    pub origin: Vec<f64>,
    /// Invert the pixel meaning (0 or 1).
    #[serde(default)]
    pub negate: i64,
    /// Occupancy probability above which a cell is occupied.
    #[serde(default = "default_occ")]
    pub occupied_thresh: f64,
    /// Occupancy probability below which a cell is free.
    #[serde(default = "default_free")]
    pub free_thresh: f64,
    /// Interpretation mode.
    #[serde(default)]
    pub mode: MapMode,
}

fn default_occ() -> f64 {
    0.65
}
fn default_free() -> f64 {
    0.196
}

/// A 2-D occupancy grid: `true` = blocked (occupied or unknown).
#[derive(Debug, Clone)]
pub struct OccupancyMap {
    name: String,
    width: usize,
    height: usize,
    resolution: f64,
    origin: [f64; 2],
    blocked: Vec<bool>,
    free_cells: usize,
    start_region: StartRegion,
}

impl OccupancyMap {
    /// Builds a map from cells (row 0 = bottom, `true` = blocked). For tests and generators.
    pub fn from_cells(
        name: &str,
        width: usize,
        height: usize,
        resolution: f64,
        origin: [f64; 2],
        blocked: Vec<bool>,
    ) -> Result<Self, MapError> {
        let path = PathBuf::from(name);
        if width == 0 || height == 0 || blocked.len() != width * height {
            return Err(MapError::Invalid {
                path,
                msg: format!("{width}x{height} grid with {} cells", blocked.len()),
            });
        }
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(MapError::Invalid {
                path,
                msg: format!("resolution must be a positive number, got {resolution}"),
            });
        }
        if !(origin[0].is_finite() && origin[1].is_finite()) {
            return Err(MapError::Invalid {
                path,
                msg: "origin must be finite".into(),
            });
        }
        let free_cells = blocked.iter().filter(|b| !**b).count();
        if free_cells == 0 {
            return Err(MapError::Invalid {
                path,
                msg: "the map has no free cells".into(),
            });
        }
        Ok(Self {
            name: name.to_string(),
            width,
            height,
            resolution,
            origin,
            blocked,
            free_cells,
            start_region: StartRegion::Any,
        })
    }

    /// Loads a map_server YAML file and the image it points at (PGM, PPM or PNG; the path
    /// is relative to the YAML file unless absolute).
    pub fn load(yaml_path: &Path) -> Result<Self, MapError> {
        Self::load_with(yaml_path, &MapHygiene::default())
    }

    /// [`OccupancyMap::load`] with map hygiene applied to the cells.
    pub fn load_with(yaml_path: &Path, hygiene: &MapHygiene) -> Result<Self, MapError> {
        let text = std::fs::read_to_string(yaml_path).map_err(|source| MapError::Io {
            path: yaml_path.to_path_buf(),
            source,
        })?;
        let yaml = parse_yaml(&text, yaml_path)?;
        let img = Path::new(&yaml.image);
        let img_path = if img.is_absolute() {
            img.to_path_buf()
        } else {
            yaml_path.parent().unwrap_or(Path::new(".")).join(img)
        };
        let bytes = std::fs::read(&img_path).map_err(|source| MapError::Io {
            path: img_path.clone(),
            source,
        })?;
        Self::from_parts_with(&yaml, yaml_path, &bytes, &img_path, hygiene)
    }

    /// Builds a map from parsed YAML and the image bytes (`*_path` only name things in
    /// errors).
    pub fn from_parts(
        yaml: &MapYaml,
        yaml_path: &Path,
        pgm: &[u8],
        pgm_path: &Path,
    ) -> Result<Self, MapError> {
        Self::from_parts_with(yaml, yaml_path, pgm, pgm_path, &MapHygiene::default())
    }

    /// [`OccupancyMap::from_parts`] with map hygiene applied to the cells.
    pub fn from_parts_with(
        yaml: &MapYaml,
        yaml_path: &Path,
        pgm: &[u8],
        pgm_path: &Path,
        hygiene: &MapHygiene,
    ) -> Result<Self, MapError> {
        let bad = |msg: String| MapError::Invalid {
            path: yaml_path.to_path_buf(),
            msg,
        };
        if yaml.origin.len() < 2 || yaml.origin.len() > 3 {
            return Err(bad(format!(
                "origin must be [x, y, yaw], got {} numbers",
                yaml.origin.len()
            )));
        }
        if yaml.origin.len() == 3 && yaml.origin[2].abs() > 1e-9 {
            return Err(bad(
                "rotated maps (origin yaw != 0) are not supported".into()
            ));
        }
        if !(0.0..=1.0).contains(&yaml.free_thresh)
            || !(0.0..=1.0).contains(&yaml.occupied_thresh)
            || yaml.free_thresh > yaml.occupied_thresh
        {
            return Err(bad(format!(
                "need 0 <= free_thresh ({}) <= occupied_thresh ({}) <= 1",
                yaml.free_thresh, yaml.occupied_thresh
            )));
        }
        if yaml.negate != 0 && yaml.negate != 1 {
            return Err(bad(format!("negate must be 0 or 1, got {}", yaml.negate)));
        }
        let img = decode(pgm).map_err(|msg| MapError::Image {
            path: pgm_path.to_path_buf(),
            msg,
        })?;
        let (w, h) = (img.width, img.height);
        let mut class = vec![Cell::Unknown; w * h];
        for row in 0..h {
            // Image row 0 is the top of the map.
            let iy = h - 1 - row;
            for ix in 0..w {
                let i = row * w + ix;
                class[iy * w + ix] = classify(img.grey[i], img.transparent[i], img.maxval, yaml);
            }
        }
        hygiene.apply(&mut class, w, h);
        let blocked = class.iter().map(|c| *c != Cell::Free).collect();
        let name = yaml_path.display().to_string();
        let mut map = Self::from_cells(
            &name,
            w,
            h,
            yaml.resolution,
            [yaml.origin[0], yaml.origin[1]],
            blocked,
        )
        .map_err(|e| match e {
            MapError::Invalid { msg, .. } => bad(msg),
            other => other,
        })?;
        map.start_region = hygiene.start_region;
        Ok(map)
    }

    /// Where episodes on this map may start (set by [`MapHygiene::start_region`]).
    pub fn start_region(&self) -> StartRegion {
        self.start_region
    }
    /// Sets where episodes on this map may start.
    pub fn set_start_region(&mut self, r: StartRegion) {
        self.start_region = r;
    }
    /// Renames the map (built-ins use their short name).
    pub fn set_name(&mut self, name: &str) {
        self.name = name.to_string();
    }
    /// The name (file path or built-in name) the map was loaded from.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Cells along x.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Cells along y.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Metres per cell.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    /// World coordinates of the lower-left corner of cell (0, 0).
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }
    /// Blocked flags, row 0 = bottom.
    pub fn cells(&self) -> &[bool] {
        &self.blocked
    }
    /// Free area in m^2.
    pub fn free_area(&self) -> f64 {
        self.free_cells as f64 * self.resolution * self.resolution
    }
    /// Is cell (ix, iy) blocked? Outside the map counts as blocked.
    pub fn is_blocked(&self, ix: i64, iy: i64) -> bool {
        if ix < 0 || iy < 0 || ix >= self.width as i64 || iy >= self.height as i64 {
            return true;
        }
        self.blocked[iy as usize * self.width + ix as usize]
    }
    /// Cell containing the world point (may be outside the map).
    pub fn cell_of(&self, x: f64, y: f64) -> (i64, i64) {
        (
            ((x - self.origin[0]) / self.resolution).floor() as i64,
            ((y - self.origin[1]) / self.resolution).floor() as i64,
        )
    }
    /// Smallest distance from (x, y) to a blocked cell, looked for within `r` metres;
    /// returns `r` when nothing blocked is that close. Cells are exact squares.
    pub fn clearance_within(&self, x: f64, y: f64, r: f64) -> f64 {
        let res = self.resolution;
        let (ox, oy) = (self.origin[0], self.origin[1]);
        let x0 = ((x - r - ox) / res).floor() as i64;
        let x1 = ((x + r - ox) / res).floor() as i64;
        let y0 = ((y - r - oy) / res).floor() as i64;
        let y1 = ((y + r - oy) / res).floor() as i64;
        let mut best = r * r;
        for iy in y0..=y1 {
            for ix in x0..=x1 {
                if !self.is_blocked(ix, iy) {
                    continue;
                }
                let cx0 = ox + ix as f64 * res;
                let cy0 = oy + iy as f64 * res;
                let dx = (cx0 - x).max(0.0).max(x - (cx0 + res));
                let dy = (cy0 - y).max(0.0).max(y - (cy0 + res));
                best = best.min(dx * dx + dy * dy);
            }
        }
        best.sqrt()
    }
    /// Does a disk of radius `r` at (x, y) overlap a blocked cell? Touching is not overlap.
    pub fn disk_collides(&self, x: f64, y: f64, r: f64) -> bool {
        self.clearance_within(x, y, r) < r
    }
}

/// Parses map_server YAML text (`path` only names the file in errors).
pub fn parse_yaml(text: &str, path: &Path) -> Result<MapYaml, MapError> {
    serde_yaml::from_str(text).map_err(|e| MapError::Yaml {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })
}

/// What a map cell is before hygiene turns it into free or blocked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Cell {
    Free,
    Occupied,
    Unknown,
}

/// map_server's reading of one pixel (`v` on `0..=maxval`, the mean of its colour channels).
/// Trinary: free below `free_thresh`, occupied above `occupied_thresh`, else unknown. Scale:
/// values between the thresholds are partly occupied (not free, not unknown) and transparent
/// pixels are unknown. Raw: the value is the occupancy in percent (0 free, 100 occupied).
fn classify(v: f32, transparent: bool, maxval: u16, y: &MapYaml) -> Cell {
    if y.mode == MapMode::Raw {
        return match v.round() as i64 {
            0 => Cell::Free,
            100 => Cell::Occupied,
            _ => Cell::Unknown,
        };
    }
    let f = v as f64 / maxval as f64;
    let p = if y.negate == 1 { f } else { 1.0 - f };
    if p > y.occupied_thresh {
        Cell::Occupied
    } else if p < y.free_thresh && !(transparent && y.mode == MapMode::Scale) {
        // free_thresh <= occupied_thresh (checked), so a free pixel is never occupied.
        Cell::Free
    } else if y.mode == MapMode::Scale && !transparent {
        Cell::Occupied
    } else {
        Cell::Unknown
    }
}

/// Encodes blocked cells as a P5 PGM the way `map_saver` does (254 free, 0 occupied).
pub fn encode_pgm(map: &OccupancyMap) -> Vec<u8> {
    let (w, h) = (map.width, map.height);
    let mut out = format!("P5\n# dreamer-vxs {}\n{w} {h}\n255\n", map.name).into_bytes();
    for row in 0..h {
        let iy = h - 1 - row;
        out.extend(
            map.blocked[iy * w..(iy + 1) * w]
                .iter()
                .map(|&b| if b { 0u8 } else { 254u8 }),
        );
    }
    out
}

/// The YAML that goes with [`encode_pgm`].
pub fn encode_yaml(image: &str, map: &OccupancyMap) -> String {
    format!(
        "image: {image}\nresolution: {}\norigin: [{:.3}, {:.3}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n",
        map.resolution, map.origin[0], map.origin[1]
    )
}

/// What unknown cells (grey in a SLAM map) become.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum UnknownAs {
    /// Blocked, like walls (map_server's and the default reading: drive only where known free).
    #[default]
    Obstacle,
    /// Free: the robot may drive through every unknown cell, also outside the building.
    Free,
    /// Free where an unknown region is enclosed (does not reach the image border), such as a
    /// grey gap inside a room; unknown space reaching the border stays blocked.
    Enclosed,
}

/// Where episodes may start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum StartRegion {
    /// Any cell with the start clearance (the default).
    #[default]
    Any,
    /// Only cells in the largest region the robot can drive in (free space inflated by the
    /// robot radius, 8-connected): no starts in pockets cut off by speckle or ray artifacts.
    Largest,
}

/// Clean-up of a SLAM map on loading. The default changes nothing (the built-in maps and
/// every map loaded without options read exactly as map_server reads them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MapHygiene {
    /// Remove speckle: an 8-connected blob of occupied (or unknown) cells of at most this
    /// many cells whose every neighbour is free becomes free. 0 = off.
    pub despeckle: usize,
    /// What unknown cells become.
    pub unknown: UnknownAs,
    /// Where episodes may start.
    pub start_region: StartRegion,
}

impl MapHygiene {
    /// Is this the no-op default?
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Applies speckle removal, then the unknown-cell rule, to cells (row 0 = bottom).
    pub(crate) fn apply(&self, class: &mut [Cell], w: usize, h: usize) {
        if self.despeckle > 0 {
            for kind in [Cell::Occupied, Cell::Unknown] {
                remove_blobs(class, w, h, kind, self.despeckle);
            }
        }
        match self.unknown {
            UnknownAs::Obstacle => {}
            UnknownAs::Free => {
                for c in class.iter_mut().filter(|c| **c == Cell::Unknown) {
                    *c = Cell::Free;
                }
            }
            UnknownAs::Enclosed => free_enclosed_unknown(class, w, h),
        }
    }
}

/// Offsets `(dx, dy)` of a grid cell's 8 neighbours, the 4 straight ones first.
pub const N8: [(isize, isize); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// Turns 8-connected blobs of `kind` with at most `max` cells and only free neighbours
/// (none on the image border) into free cells.
fn remove_blobs(class: &mut [Cell], w: usize, h: usize, kind: Cell, max: usize) {
    let mut seen = vec![false; w * h];
    let mut blob = Vec::new();
    let mut stack = Vec::new();
    for s in 0..w * h {
        if class[s] != kind || seen[s] {
            continue;
        }
        blob.clear();
        seen[s] = true;
        stack.push(s);
        let mut removable = true;
        while let Some(i) = stack.pop() {
            blob.push(i);
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for (dx, dy) in N8 {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                    removable = false;
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if class[j] == kind {
                    if !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                } else if class[j] != Cell::Free {
                    removable = false;
                }
            }
        }
        if removable && blob.len() <= max {
            for &i in &blob {
                class[i] = Cell::Free;
            }
        }
    }
}

/// The 4-neighbours of cell `c` of a row-major `w x h` grid: left, right, above, below (the
/// order every flood fill here visits them in).
pub(crate) fn neighbours4(c: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (x, y) = (c % w, c / w);
    [
        (x > 0).then(|| c - 1),
        (x + 1 < w).then(|| c + 1),
        (y > 0).then(|| c - w),
        (y + 1 < h).then(|| c + w),
    ]
    .into_iter()
    .flatten()
}

/// Frees the 4-connected unknown regions that do not touch the image border.
fn free_enclosed_unknown(class: &mut [Cell], w: usize, h: usize) {
    let mut outside = vec![false; w * h];
    let mut stack: Vec<usize> = (0..w * h)
        .filter(|&i| {
            let (x, y) = (i % w, i / w);
            (x == 0 || y == 0 || x + 1 == w || y + 1 == h) && class[i] == Cell::Unknown
        })
        .collect();
    for &i in &stack {
        outside[i] = true;
    }
    while let Some(i) = stack.pop() {
        for j in neighbours4(i, w, h) {
            if class[j] == Cell::Unknown && !outside[j] {
                outside[j] = true;
                stack.push(j);
            }
        }
    }
    for (c, o) in class.iter_mut().zip(&outside) {
        if *c == Cell::Unknown && !o {
            *c = Cell::Free;
        }
    }
}
