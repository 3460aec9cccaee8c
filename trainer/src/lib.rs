//! vxs-trainer: DREAMer-VXS world model and agent, baselines, evaluation.
//!
//! The simulator and the exploration metrics are the crate `vxs-sim` (no neural-network
//! dependencies), re-exported here as [`sim`] and [`metrics`].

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
pub mod nn;
pub mod ops;
pub mod policy;
pub mod render;
pub mod replay;
pub mod rng;
pub mod run_log;
pub mod trained;
pub mod tuning;
pub mod wm;

pub use vxs_sim as sim;
pub use vxs_sim::metrics;
