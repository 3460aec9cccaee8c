//! vxs-runtime: runs an exported DREAMer-VXS exploration policy on the robot.
//!
//! `#![no_std]`, no allocation inside a step, no panic on any input. See `docs/` for the
//! model-file format and the equations as implemented.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]

pub mod arch;

pub use arch::{Arch, ArchError};
