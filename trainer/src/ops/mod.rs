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

/// The f32 values of a contiguous CPU storage, or an error naming the problem (every fused
/// op takes contiguous f32 inputs; the wrappers call `contiguous()` first).
pub(crate) fn slice<'a>(
    s: &'a candle_core::CpuStorage,
    l: &candle_core::Layout,
) -> candle_core::Result<&'a [f32]> {
    let candle_core::CpuStorage::F32(v) = s else {
        candle_core::bail!("fused ops support f32 only");
    };
    match l.contiguous_offsets() {
        Some((a, b)) => v
            .get(a..b)
            .ok_or_else(|| candle_core::Error::msg("fused op: layout outside its storage")),
        None => candle_core::bail!("fused ops need contiguous inputs"),
    }
}
