//! Fast CPU training ops: candle `CustomOp`s whose forward and backward run as faer matmuls
//! or fused loops on both cores, each with a plain-candle reference (`*_plain`) that the
//! tests compare against. See `docs/training-speed.md`.

pub mod conv1d;
pub mod conv_vae;
pub mod elu;
pub mod gru;
pub mod linear;
pub(crate) mod math;

pub use conv1d::{
    conv1d_circular, conv1d_circular_plain, upsample_conv1d_circular,
    upsample_conv1d_circular_plain,
};
pub use elu::{elu, elu_plain};
pub use gru::{gru_gates, gru_gates_plain};
pub use linear::{linear, linear_elu, linear_elu_plain, linear_plain};

/// The f32 values of a contiguous CPU storage, or an error naming the problem (every fused
/// op takes contiguous f32 inputs; the wrappers call `contiguous()` first).
pub(crate) fn slice<'a>(
    s: &'a candle_core::CpuStorage,
    l: &candle_core::Layout,
) -> candle_core::Result<&'a [f32]> {
    let candle_core::CpuStorage::F32(v) = s else {
        candle_core::bail!("fused ops support f32 only");
    };
    let r = contiguous_range(l, v.len())?;
    Ok(&v[r])
}

/// [`slice`] for writing: the f32 values of a contiguous CPU storage an in-place op updates.
pub(crate) fn slice_mut<'a>(
    s: &'a mut candle_core::CpuStorage,
    l: &candle_core::Layout,
) -> candle_core::Result<&'a mut [f32]> {
    let candle_core::CpuStorage::F32(v) = s else {
        candle_core::bail!("fused ops support f32 only");
    };
    let r = contiguous_range(l, v.len())?;
    Ok(&mut v[r])
}

/// The range of a storage of `len` values that contiguous layout `l` covers (checked, so
/// indexing with it cannot panic).
fn contiguous_range(
    l: &candle_core::Layout,
    len: usize,
) -> candle_core::Result<std::ops::Range<usize>> {
    match l.contiguous_offsets() {
        Some((a, b)) if a <= b && b <= len => Ok(a..b),
        Some(_) => candle_core::bail!("fused op: layout outside its storage"),
        None => candle_core::bail!("fused ops need contiguous inputs"),
    }
}

/// Shared by the fused ops' tests.
#[cfg(test)]
pub(crate) mod testing {
    use candle_core::{Device, Tensor};

    /// A `dims` tensor of values uniform in `[-scale / 2, scale / 2)` from a seeded LCG.
    pub fn tensor(dims: &[usize], seed: u32, scale: f32) -> Tensor {
        let n: usize = dims.iter().product();
        let mut s = seed;
        let v: Vec<f32> = (0..n)
            .map(|_| {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                ((s >> 8) as f32 / (1u32 << 24) as f32 - 0.5) * scale
            })
            .collect();
        Tensor::from_vec(v, dims, &Device::Cpu).unwrap()
    }

    /// `max |a - b|` over all elements.
    pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    }
}
