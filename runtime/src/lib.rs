//! vxs-runtime: runs an exported DREAMer-VXS exploration policy on the robot.
//!
//! Why it looks the way it does: the same code must run on a Linux host and on a Cortex-M7
//! with a fixed 10 Hz budget, so it is `no_std`, never allocates in a step (the caller hands
//! in one workspace slice, sized by [`workspace_len`]; the one allocation is an x86-64 `std`
//! host's copy of the int4 layers for the AVX2 kernel, made with the policy:
//! [`Policy::heap_bytes`]), never panics on any input (malformed files
//! and NaN scans are errors or defined results), and does the same work every step.
//! Weights are borrowed from the model file's bytes; `docs/model-format.md` describes the
//! file byte by byte and `docs/runtime.md` the design and invariants.
//!
//! ```ignore
//! let model = Model::from_bytes(bytes)?;
//! let mut ws = vec![0.0f32; model.workspace_len()];
//! let mut policy = Policy::new(&model, &mut ws)?;
//! let action = policy.step(&scan_360_metres, Some(&odom_pose))?;
//! ```
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]

#[cfg(feature = "std")]
extern crate std;

mod activation;
pub mod arch;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod avx2;
mod conv;
mod crc;
/// The integer matrix-vector kernels (feature `kernels`: public for kernel benchmarks such
/// as the MCU demo's `kernels` image; a policy never needs them directly).
#[cfg(feature = "kernels")]
pub mod dsp;
#[cfg(not(feature = "kernels"))]
mod dsp;
mod error;
pub mod format;
mod gru;
mod half;
mod kernels;
/// The f32 dot product in the one order every f32 kernel uses (feature `kernels`: public
/// for the MCU demo's `kernels` image, which checks its Cortex-M assembly).
#[cfg(feature = "kernels")]
pub mod lanes;
#[cfg(not(feature = "kernels"))]
mod lanes;
mod layout;
#[cfg(test)]
mod lcg;
mod linear;
pub mod mapper;
mod mlp;
mod model;
#[cfg(target_arch = "aarch64")]
mod neon;
mod policy;
mod quant;
mod scales;
mod scan;
mod scratch;
pub mod shield;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod tiled_i4;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod vnni;
#[cfg(feature = "std")]
pub mod writer;

pub use arch::{Arch, ArchError, Inputs};
pub use crc::crc32;
pub use error::Error;
pub use format::{Heads, Precision};
pub use kernels::Kernels;
pub use layout::workspace_len;
pub use mapper::{CellState, Frontier, Mapper, Pose2};
pub use model::Model;
pub use policy::{Action, Imagined, Policy, StepReport};
pub use scan::{observe, LaserScan};
#[cfg(feature = "std")]
pub use writer::{tensor_specs, AlignedBytes, ModelWriter, WriteError};

/// Embeds a model file with the 16-byte alignment [`Model::from_bytes`] needs for its
/// in-place f32 reads; evaluates to a `&'static [u8]`.
///
/// ```ignore
/// static MODEL: &[u8] = vxs_runtime::include_model!("../policy.vxs");
/// ```
#[macro_export]
macro_rules! include_model {
    ($path:expr) => {{
        #[repr(C, align(16))]
        struct Aligned<B: ?Sized>(B);
        static ALIGNED: &Aligned<[u8]> = &Aligned(*include_bytes!($path));
        &ALIGNED.0
    }};
}
