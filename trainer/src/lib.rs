//! vxs-trainer: LiDAR simulator, DREAMer-VXS world model and agent, baselines, evaluation.

pub mod agent;
pub mod bag;
pub mod baselines;
pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod config;
pub mod episode;
pub mod experiment;
pub mod figure;
pub mod interrupt;
pub mod metrics;
pub mod nn;
pub mod ops;
pub mod policy;
pub mod render;
pub mod replay;
pub mod rng;
pub mod run_log;
pub mod sim;
pub mod trained;
pub mod tuning;
pub mod wm;
