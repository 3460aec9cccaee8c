//! Training on many maps: a [`MapPool`] is a list of named worlds; every episode draws its
//! map (and whether it has moving obstacles) from its episode seed, so the same seed gives
//! the same map and the same episode. A one-map pool without moving-obstacle episodes is
//! exactly the single-map environment.
//!
//! A pool comes from a [`PoolSpec`]: N generated floor plans ([`super::floorplan`], built
//! in memory from a seed), directories of map_server YAML files, explicit YAML files, or a
//! mix. By default the spec holds out the four built-in maps: a map with the same cells as
//! one of them is dropped with a warning, so evaluations on them measure generalisation.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::builtin::{BuiltinEnv, DYNAMIC_OBSTACLES};
use super::env::{Env, EnvConfig, START_CLEARANCE};
use super::floorplan::FloorplanConfig;
use super::map::{MapError, OccupancyMap};
use super::seed::episode_seed;
use super::world::{World, WorldError};

/// Why a pool could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PoolError {
    /// A map file.
    #[error(transparent)]
    Map(#[from] MapError),
    /// A map the robot cannot use.
    #[error(transparent)]
    World(#[from] WorldError),
    /// A directory could not be listed.
    #[error("{path}: {source}")]
    Io {
        /// The directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Nothing left to train on.
    #[error("empty map pool: {0}")]
    Empty(String),
    /// A bad setting.
    #[error("map pool: {0}")]
    Invalid(String),
}

/// What a pool is made of; serialisable so a resumed run rebuilds the same pool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoolSpec {
    /// Number of generated floor plans (`gen-0000` ...).
    pub generated: usize,
    /// Seed of the generated floor plans.
    pub map_seed: u64,
    /// Directories (every `*.yaml` in them, sorted by name) and YAML files, in order.
    pub maps: Vec<PathBuf>,
    /// Fraction of episodes with `dynamic_obstacles` moving obstacles.
    pub dynamic_fraction: f64,
    /// Moving obstacles in those episodes.
    pub dynamic_obstacles: usize,
    /// Drop (with a warning) maps with the same cells as a built-in map.
    pub hold_out_builtin: bool,
}

/// Share of pool episodes with moving obstacles unless a spec says otherwise (the command
/// line's `--dynamic-fraction` default).
pub const DYNAMIC_FRACTION: f64 = 0.25;

impl Default for PoolSpec {
    fn default() -> Self {
        Self {
            generated: 0,
            map_seed: 0,
            maps: vec![],
            dynamic_fraction: DYNAMIC_FRACTION,
            dynamic_obstacles: DYNAMIC_OBSTACLES,
            hold_out_builtin: true,
        }
    }
}

impl PoolSpec {
    /// Builds the pool; maps dropped as held out are reported on stderr and in
    /// [`MapPool::dropped`].
    pub fn build(&self) -> Result<MapPool, PoolError> {
        if !(0.0..=1.0).contains(&self.dynamic_fraction) {
            return Err(PoolError::Invalid(format!(
                "dynamic fraction must be in [0, 1], got {}",
                self.dynamic_fraction
            )));
        }
        let mut maps: Vec<OccupancyMap> = vec![];
        for p in &self.maps {
            for f in yaml_files(p)? {
                let mut m = OccupancyMap::load(&f)?;
                let name = f
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| f.display().to_string());
                m.set_name(&name);
                maps.push(m);
            }
        }
        let cfg = FloorplanConfig::default();
        let generated: Vec<OccupancyMap> = (0..self.generated)
            .into_par_iter()
            .map(|i| cfg.generate(self.map_seed, i).map)
            .collect();
        maps.splice(0..0, generated);
        let mut dropped = vec![];
        if self.hold_out_builtin {
            let builtins = builtin_maps();
            maps.retain(|m| match builtin_match(m, &builtins) {
                Some(b) => {
                    eprintln!(
                        "WARNING: map pool: dropping {}: it has the same cells as the built-in \
                         map `{}`, which is held out of training",
                        m.name(),
                        b.name()
                    );
                    dropped.push(format!("{} (= {})", m.name(), b.name()));
                    false
                }
                None => true,
            });
        }
        if maps.is_empty() {
            return Err(PoolError::Empty(if dropped.is_empty() {
                "no maps given".into()
            } else {
                format!("every map was held out: {}", dropped.join(", "))
            }));
        }
        let worlds = maps
            .into_par_iter()
            .map(|m| {
                let name = m.name().to_string();
                World::new(Arc::new(m), START_CLEARANCE).map(|w| (name, Arc::new(w)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut pool = MapPool::new(worlds)?;
        pool.dynamic_fraction = self.dynamic_fraction;
        pool.dynamic_obstacles = self.dynamic_obstacles;
        pool.dropped = dropped;
        Ok(pool)
    }
}

/// `p` itself if it is a file, else the `*.yaml` / `*.yml` files in it, sorted.
fn yaml_files(p: &Path) -> Result<Vec<PathBuf>, PoolError> {
    if !p.is_dir() {
        return Ok(vec![p.to_path_buf()]);
    }
    let io = |source| PoolError::Io {
        path: p.to_path_buf(),
        source,
    };
    let mut out = vec![];
    for e in std::fs::read_dir(p).map_err(io)? {
        let f = e.map_err(io)?.path();
        let ext = f.extension().and_then(|e| e.to_str()).unwrap_or("");
        if f.is_file() && (ext == "yaml" || ext == "yml") {
            out.push(f);
        }
    }
    out.sort();
    if out.is_empty() {
        return Err(PoolError::Empty(format!(
            "{}: no .yaml map files in the directory",
            p.display()
        )));
    }
    Ok(out)
}

/// The built-in maps (Dynamic shares Complex's cells).
fn builtin_maps() -> Vec<(BuiltinEnv, OccupancyMap)> {
    BuiltinEnv::ALL
        .into_iter()
        .filter_map(|b| b.load_map().ok().map(|m| (b, m)))
        .collect()
}

fn builtin_match(m: &OccupancyMap, builtins: &[(BuiltinEnv, OccupancyMap)]) -> Option<BuiltinEnv> {
    builtins
        .iter()
        .find(|(_, b)| b.width() == m.width() && b.height() == m.height() && b.cells() == m.cells())
        .map(|(e, _)| *e)
}

/// The built-in map with exactly the same cells as `m` (size and every cell), if any.
pub fn same_as_builtin(m: &OccupancyMap) -> Option<BuiltinEnv> {
    builtin_match(m, &builtin_maps())
}

/// FNV-1a 64 of a map's size and cells, as 16 hex digits (the same cells give the same
/// hash whatever the file, name or origin).
pub fn map_hash(m: &OccupancyMap) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |b: u8| {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    for b in (m.width() as u64)
        .to_le_bytes()
        .into_iter()
        .chain((m.height() as u64).to_le_bytes())
    {
        eat(b);
    }
    for &c in m.cells() {
        eat(c as u8);
    }
    format!("{h:016x}")
}

/// One map of a pool.
#[derive(Debug, Clone)]
pub struct PoolMap {
    /// Its name (`gen-0003`, a file stem, or the world's map name).
    pub name: String,
    /// [`map_hash`] of its cells.
    pub hash: String,
    /// The shared world.
    pub world: Arc<World>,
}

/// Named worlds episodes draw their map from; cheap to clone (the worlds are shared).
#[derive(Debug, Clone)]
pub struct MapPool {
    maps: Vec<PoolMap>,
    dynamic_fraction: f64,
    dynamic_obstacles: usize,
    dropped: Vec<String>,
}

impl MapPool {
    /// A pool of `maps` (at least one), no moving-obstacle episodes.
    pub fn new(maps: Vec<(String, Arc<World>)>) -> Result<Self, PoolError> {
        if maps.is_empty() {
            return Err(PoolError::Empty("no maps given".into()));
        }
        Ok(Self {
            maps: maps
                .into_iter()
                .map(|(name, world)| PoolMap {
                    hash: map_hash(world.map()),
                    name,
                    world,
                })
                .collect(),
            dynamic_fraction: 0.0,
            dynamic_obstacles: DYNAMIC_OBSTACLES,
            dropped: vec![],
        })
    }
    /// The one-map pool: every episode exactly as on `world` alone.
    pub fn single(world: Arc<World>) -> Self {
        let name = world.map().name().to_string();
        Self::new(vec![(name, world)]).expect("one map")
    }
    /// The same maps with a fraction of episodes (drawn from their seeds) getting `count`
    /// moving obstacles.
    pub fn with_dynamic(mut self, fraction: f64, count: usize) -> Self {
        self.dynamic_fraction = fraction.clamp(0.0, 1.0);
        self.dynamic_obstacles = count;
        self
    }
    /// Number of maps.
    pub fn len(&self) -> usize {
        self.maps.len()
    }
    /// Never true (a pool has at least one map).
    pub fn is_empty(&self) -> bool {
        self.maps.is_empty()
    }
    /// The maps.
    pub fn maps(&self) -> &[PoolMap] {
        &self.maps
    }
    /// World `i`.
    pub fn world(&self, i: usize) -> &Arc<World> {
        &self.maps[i].world
    }
    /// Fraction of episodes with moving obstacles.
    pub fn dynamic_fraction(&self) -> f64 {
        self.dynamic_fraction
    }
    /// Maps the spec dropped because they equal a held-out built-in map.
    pub fn dropped(&self) -> &[String] {
        &self.dropped
    }
    /// Index of the map the episode with seed `seed` runs on.
    pub fn pick(&self, seed: u64) -> usize {
        if self.maps.len() == 1 {
            return 0;
        }
        (episode_seed(seed ^ 0x6d61_705f_706f_6f6c, usize::MAX - 1, 0) % self.maps.len() as u64)
            as usize
    }
    /// Does the episode with seed `seed` get moving obstacles?
    pub fn is_dynamic(&self, seed: u64) -> bool {
        if self.dynamic_fraction <= 0.0 {
            return false;
        }
        let u = episode_seed(seed ^ 0x6479_6e61_6d69_6321, usize::MAX - 2, 0) >> 11;
        (u as f64 / (1u64 << 53) as f64) < self.dynamic_fraction
    }
    /// Puts `env` on the map of episode `seed` with that episode's obstacles (`base`'s
    /// count, or the pool's dynamic count when the episode is dynamic); call before
    /// `env.reset(seed)`.
    pub fn prepare(&self, env: &mut Env, base: &EnvConfig, seed: u64) {
        env.set_world(self.world(self.pick(seed)).clone());
        let mut oc = base.obstacles;
        if self.is_dynamic(seed) {
            oc.count = self.dynamic_obstacles;
        }
        env.set_obstacles(oc);
    }
    /// Name of the map of episode `seed`.
    pub fn name_of(&self, seed: u64) -> &str {
        &self.maps[self.pick(seed)].name
    }
    /// What the pool holds, for `train_maps.json`: name, cell hash, size and free area of
    /// every map, the moving-obstacle settings and the held-out maps dropped.
    pub fn manifest(&self) -> serde_json::Value {
        let maps: Vec<serde_json::Value> = self
            .maps
            .iter()
            .map(|m| {
                let map = m.world.map();
                let res = map.resolution();
                serde_json::json!({
                    "name": m.name,
                    "hash": m.hash,
                    "width_m": map.width() as f64 * res,
                    "height_m": map.height() as f64 * res,
                    "free_m2": map.free_area(),
                })
            })
            .collect();
        serde_json::json!({
            "maps": maps,
            "dynamic_fraction": self.dynamic_fraction,
            "dynamic_obstacles": self.dynamic_obstacles,
            "dropped_held_out": self.dropped,
        })
    }
}

impl From<Arc<World>> for MapPool {
    fn from(w: Arc<World>) -> Self {
        Self::single(w)
    }
}

impl From<&Arc<World>> for MapPool {
    fn from(w: &Arc<World>) -> Self {
        Self::single(w.clone())
    }
}

impl From<&MapPool> for MapPool {
    fn from(p: &MapPool) -> Self {
        p.clone()
    }
}
