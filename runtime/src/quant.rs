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
    let (scale, inv) = if amax > 0.0 && amax.is_finite() {
        (amax / 127.0, 127.0 / amax)
    } else {
        (0.0, 0.0)
    };
    for (qi, &xi) in q.iter_mut().zip(x) {
        let v = xi * inv;
        // Round half away from zero; `as` saturates and maps NaN to 0.
        *qi = (v + 0.5f32.copysign(v)) as i8;
    }
    scale
}
