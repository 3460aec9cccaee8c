//! Scalar activations over libm, written so their work does not depend on the sign of `x`.

/// ELU with alpha 1. `expm1` is evaluated for every input so the cost is value-independent.
#[inline]
pub fn elu(x: f32) -> f32 {
    let neg = libm::expm1f(x.min(0.0));
    if x > 0.0 {
        x
    } else {
        neg
    }
}

/// ELU over a slice, in place.
pub fn elu_inplace(xs: &mut [f32]) {
    for x in xs {
        *x = elu(*x);
    }
}

/// Hyperbolic tangent.
#[inline]
pub fn tanh(x: f32) -> f32 {
    libm::tanhf(x)
}

/// Logistic sigmoid, stable for large `|x|`.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    // 1 / (1 + e^-x) written through tanh: no overflow for any finite x.
    0.5 * (1.0 + libm::tanhf(0.5 * x))
}

/// `ln(1 + e^x)` in the overflow-free form `max(x, 0) + ln(1 + e^-|x|)`.
#[inline]
pub fn softplus(x: f32) -> f32 {
    x.max(0.0) + libm::log1pf(libm::expf(-x.abs()))
}
