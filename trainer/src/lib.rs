//! vxs-trainer: LiDAR simulator, DREAMer-VXS world model and agent, baselines, evaluation.

pub mod cli;
pub mod metrics;
pub mod ops;
pub mod policy;
pub mod render;
pub mod sim;
