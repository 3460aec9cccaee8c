//! vxs-trainer: LiDAR simulator, DREAMer-VXS world model and agent, baselines, evaluation.

pub mod ops;
