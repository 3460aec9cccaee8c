//! Occupancy grids in ROS `map_server` format (YAML + PGM).
//!
//! Cells are stored bottom row first (row 0 at `origin.y`), so a cell index maps to world
//! coordinates without flipping; the PGM's first row is the top of the map, as in ROS.
//! Unknown cells count as obstacles: the robot may only drive where the map says "free".

use std::path::{Path, PathBuf};

use serde::Deserialize;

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
    /// The PGM image is malformed.
    #[error("{path}: invalid PGM image: {msg}")]
    Pgm {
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
        })
    }

    /// Loads a map_server YAML file and the image it points at.
    pub fn load(yaml_path: &Path) -> Result<Self, MapError> {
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
        Self::from_parts(&yaml, yaml_path, &bytes, &img_path)
    }

    /// Builds a map from parsed YAML and the PGM bytes (`*_path` only name things in errors).
    pub fn from_parts(
        yaml: &MapYaml,
        yaml_path: &Path,
        pgm: &[u8],
        pgm_path: &Path,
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
        let img = parse_pgm(pgm).map_err(|msg| MapError::Pgm {
            path: pgm_path.to_path_buf(),
            msg,
        })?;
        let (w, h) = (img.width, img.height);
        let mut blocked = vec![true; w * h];
        for row in 0..h {
            // PGM row 0 is the top of the map.
            let iy = h - 1 - row;
            for ix in 0..w {
                let v = img.pixels[row * w + ix];
                blocked[iy * w + ix] = !pixel_is_free(v, img.maxval, yaml);
            }
        }
        let name = yaml_path.display().to_string();
        Self::from_cells(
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
        })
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

fn pixel_is_free(v: u16, maxval: u16, y: &MapYaml) -> bool {
    if y.mode == MapMode::Raw {
        return v == 0;
    }
    let f = v as f64 / maxval as f64;
    let p = if y.negate == 1 { f } else { 1.0 - f };
    p < y.free_thresh && !(p > y.occupied_thresh)
}

/// A decoded grey image.
struct Pgm {
    width: usize,
    height: usize,
    maxval: u16,
    pixels: Vec<u16>,
}

/// Reads binary (P5) and ASCII (P2) PGM, 8 or 16 bit.
fn parse_pgm(b: &[u8]) -> Result<Pgm, String> {
    if b.len() < 2 || b[0] != b'P' || (b[1] != b'5' && b[1] != b'2') {
        return Err("not a PGM file (expected magic P5 or P2)".into());
    }
    let ascii = b[1] == b'2';
    let mut pos = 2;
    let mut header = [0usize; 3];
    for (k, slot) in header.iter_mut().enumerate() {
        *slot = read_number(b, &mut pos)
            .ok_or_else(|| format!("bad header: missing {}", ["width", "height", "maxval"][k]))?;
    }
    let [width, height, maxval] = header;
    if width == 0 || height == 0 {
        return Err(format!("empty image {width}x{height}"));
    }
    if maxval == 0 || maxval > 65535 {
        return Err(format!("maxval {maxval} out of range 1..=65535"));
    }
    let n = width
        .checked_mul(height)
        .filter(|n| *n < 1 << 28)
        .ok_or("image too large")?;
    let mut pixels = Vec::with_capacity(n);
    if ascii {
        for i in 0..n {
            let v = read_number(b, &mut pos)
                .ok_or_else(|| format!("truncated: {i} of {n} pixels present"))?;
            if v > maxval {
                return Err(format!("pixel {i} = {v} exceeds maxval {maxval}"));
            }
            pixels.push(v as u16);
        }
    } else {
        // Exactly one whitespace byte separates the header from the raster.
        pos += 1;
        let bpp = if maxval > 255 { 2 } else { 1 };
        let data = b.get(pos..).unwrap_or(&[]);
        if data.len() < n * bpp {
            return Err(format!(
                "truncated: {} of {} raster bytes present",
                data.len(),
                n * bpp
            ));
        }
        for i in 0..n {
            let v = if bpp == 1 {
                data[i] as u16
            } else {
                u16::from_be_bytes([data[2 * i], data[2 * i + 1]])
            };
            pixels.push(v.min(maxval as u16));
        }
    }
    Ok(Pgm {
        width,
        height,
        maxval: maxval as u16,
        pixels,
    })
}

/// Skips whitespace and `#` comments, then reads a decimal number.
fn read_number(b: &[u8], pos: &mut usize) -> Option<usize> {
    loop {
        match b.get(*pos)? {
            c if c.is_ascii_whitespace() => *pos += 1,
            b'#' => {
                while *b.get(*pos)? != b'\n' {
                    *pos += 1;
                }
            }
            _ => break,
        }
    }
    let start = *pos;
    while b.get(*pos).is_some_and(|c| c.is_ascii_digit()) {
        *pos += 1;
    }
    std::str::from_utf8(&b[start..*pos]).ok()?.parse().ok()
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
