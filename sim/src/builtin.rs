//! The four built-in environments. Their maps ship as map_server files in `sim/maps/`
//! (embedded in the binary, parsed by the same loader as user maps).

use std::path::Path;
use std::str::FromStr;

use super::map::{parse_yaml, MapError, OccupancyMap};

/// The maps made by SLAM on real robots that ship with this crate's source, `maps/real/`
/// (sources and licences in its README). They are files, not embedded.
pub const REAL_MAPS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/maps/real");

/// Moving obstacles on the Dynamic map.
pub const DYNAMIC_OBSTACLES: usize = 6;

/// A built-in environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuiltinEnv {
    /// 20 x 20 m, open, few obstacles.
    Simple,
    /// 30 x 30 m, rooms joined by narrow corridors (the training map).
    Complex,
    /// 25 x 30 m maze with dead ends (never trained on).
    Maze,
    /// Complex + moving obstacles.
    Dynamic,
}

impl BuiltinEnv {
    /// All of them.
    pub const ALL: [BuiltinEnv; 4] = [Self::Simple, Self::Complex, Self::Maze, Self::Dynamic];

    /// Lower-case name (`simple`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Self::Simple => "simple",
            Self::Complex => "complex",
            Self::Maze => "maze",
            Self::Dynamic => "dynamic",
        }
    }
    /// Moving obstacles this environment has.
    pub fn obstacles(self) -> usize {
        if self == Self::Dynamic {
            DYNAMIC_OBSTACLES
        } else {
            0
        }
    }
    /// The embedded YAML and PGM (file names as in `sim/maps/`).
    fn files(self) -> (&'static str, &'static str, &'static [u8]) {
        match self {
            Self::Simple => (
                "simple.yaml",
                include_str!("../maps/simple.yaml"),
                include_bytes!("../maps/simple.pgm"),
            ),
            Self::Complex => (
                "complex.yaml",
                include_str!("../maps/complex.yaml"),
                include_bytes!("../maps/complex.pgm"),
            ),
            Self::Maze => (
                "maze.yaml",
                include_str!("../maps/maze.yaml"),
                include_bytes!("../maps/maze.pgm"),
            ),
            Self::Dynamic => (
                "dynamic.yaml",
                include_str!("../maps/dynamic.yaml"),
                include_bytes!("../maps/complex.pgm"),
            ),
        }
    }
    /// Parses the embedded map.
    pub fn load_map(self) -> Result<OccupancyMap, MapError> {
        let (yname, ytext, pgm) = self.files();
        let ypath = Path::new("builtin").join(yname);
        let y = parse_yaml(ytext, &ypath)?;
        let ipath = Path::new("builtin").join(&y.image);
        let mut map = OccupancyMap::from_parts(&y, &ypath, pgm, &ipath)?;
        map.set_name(self.name());
        Ok(map)
    }
}

impl FromStr for BuiltinEnv {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|e| e.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("unknown env '{s}' (expected simple, complex, maze or dynamic)"))
    }
}
