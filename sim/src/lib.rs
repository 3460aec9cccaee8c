//! vxs-sim: the 2D LiDAR exploration simulator of DREAMer-VXS (docs/design.md §1) and the
//! exploration metrics of §3, without the trainer's neural-network stack.
//!
//! [`World`] holds what is shared per map (grid, ray caster, start cells); [`Env`] is one
//! robot with Gymnasium-style `reset(seed)` / `step(action)`; [`VecEnv`] steps many in
//! parallel; [`metrics`] turns episodes into the paper's numbers. Maps come from
//! [`BuiltinEnv`] (simple / complex / maze / dynamic, embedded), map_server files
//! ([`OccupancyMap::load`]), the floor-plan generator ([`floorplan`]) or a [`MapPool`].
//! See `docs/simulator.md`.
//!
//! ```
//! use std::sync::Arc;
//! use vxs_sim::{BuiltinEnv, Env, EnvConfig, World, START_CLEARANCE};
//!
//! let map = Arc::new(BuiltinEnv::Simple.load_map().unwrap());
//! let world = Arc::new(World::new(map, START_CLEARANCE).unwrap());
//! let mut env = Env::new(world, EnvConfig::default()).unwrap();
//! let scan = env.reset(7).unwrap();
//! assert_eq!(scan.len(), vxs_sim::NUM_BEAMS);
//! let step = env.step([0.3, 0.0]).unwrap(); // [v m/s, w rad/s], clamped to the limits
//! assert!(step.info.coverage > 0.0);
//! ```

pub mod builtin;
pub mod env;
pub mod explored;
pub mod floorplan;
pub mod lidar;
pub mod map;
pub mod map_image;
pub mod mapgen;
pub mod metrics;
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
