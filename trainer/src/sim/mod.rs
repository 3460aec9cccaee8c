//! The LiDAR exploration simulator of docs/design.md §1.
//!
//! [`World`] holds what is shared per map (grid, ray caster, start cells); [`Env`] is one
//! robot with Gymnasium-style `reset(seed)` / `step(action)`; [`VecEnv`] steps many in
//! parallel. See `docs/simulator.md`.

pub mod builtin;
pub mod env;
pub mod explored;
pub mod floorplan;
pub mod lidar;
pub mod map;
pub mod map_image;
pub mod mapgen;
pub mod obstacles;
pub mod pool;
pub mod reward;
pub mod robot;
pub mod robot_map;
pub mod seed;
pub mod vec_env;
pub mod world;

pub use builtin::BuiltinEnv;
pub use env::{Env, EnvConfig, EnvError, Info, Step, START_CLEARANCE};
pub use explored::ExploredGrid;
pub use floorplan::{FloorplanConfig, FloorplanKind};
pub use lidar::{Circle, Lidar, Scan, MAX_RANGE, NUM_BEAMS};
pub use map::{MapError, MapHygiene, OccupancyMap, StartRegion, UnknownAs};
pub use obstacles::ObstacleConfig;
pub use pool::{MapPool, PoolError, PoolSpec};
pub use reward::RewardTerms;
pub use robot::{Pose, RobotConfig};
pub use robot_map::RobotMap;
pub use seed::episode_seed;
pub use vec_env::{VecEnv, VecStep};
pub use world::{World, WorldError};
