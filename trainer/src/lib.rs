//! vxs-trainer: LiDAR simulator, DREAMer-VXS world model and agent, baselines, evaluation.

pub mod checkpoint;
pub mod config;
pub mod nn;
pub mod replay;
pub mod rng;
pub mod wm;
