//! Symmetric int8 quantisation of activations, done once per layer input.
//!
//! One scale for the whole input vector (`max |x| / 127`) keeps the inner loops pure integer;
//! the hidden state itself always stays f32.

/// Quantises `x` into `q` (same length) and returns the scale `s` with `x ~= q * s`.
///
/// Work does not depend on the values: one max pass and one rounding pass. An all-zero or
/// non-finite maximum yields scale 0 and all-zero `q` (the layer then outputs its bias).
pub fn quantize(x: &[f32], q: &mut [i8]) -> f32 {
    let amax = x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let (scale, inv) = scale_of(amax);
    for (qi, &xi) in q.iter_mut().zip(x) {
        *qi = round_q(xi * inv);
    }
    scale
}

/// `(scale, 1 / scale)` for the largest magnitude `amax`: `(amax / 127, 127 / amax)`, or
/// `(0, 0)` when `amax` is zero or not finite.
#[inline(always)]
pub(crate) fn scale_of(amax: f32) -> (f32, f32) {
    if amax > 0.0 && amax.is_finite() {
        (amax / 127.0, 127.0 / amax)
    } else {
        (0.0, 0.0)
    }
}

/// One scaled value `v = x / scale` to int8.
#[inline(always)]
pub(crate) fn round_q(v: f32) -> i8 {
    // Round half away from zero; `as` saturates and maps NaN to 0. Through i32 and an
    // integer clamp this is exactly `as i8`, in fewer instructions on the Cortex-M
    // (`VCVT` saturates to i32 and maps NaN to 0 by itself, the clamp is one `SSAT`).
    ((v + 0.5f32.copysign(v)) as i32).clamp(-128, 127) as i8
}
