//! Fast CPU training ops: candle `CustomOp`s whose forward and backward run as faer matmuls
//! or fused loops on both cores, each with a plain-candle reference (`*_plain`) that the
//! tests compare against. See `docs/training-speed.md`.

pub mod conv1d;
pub mod conv_vae;
pub mod elu;
pub mod gru;
pub mod linear;
mod math;

pub use conv1d::{
    conv1d_circular, conv1d_circular_plain, upsample_conv1d_circular,
    upsample_conv1d_circular_plain,
};
pub use elu::{elu, elu_plain};
pub use gru::{gru_gates, gru_gates_plain};
pub use linear::{linear, linear_plain};
