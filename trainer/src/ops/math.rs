//! Vectorisable `expm1`, sigmoid and tanh for the fused ops. libm's `expf` / `tanhf` are
//! scalar calls; in the fused GRU they took a sixth of a behaviour update.

/// Runs `f` compiled for AVX2 when the CPU has it, as is otherwise. The trainer is built for
/// baseline x86-64, where LLVM vectorises the fused loops only 4-wide (SSE2); inlined into
/// an AVX2 function they run 8-wide. The results are bit-identical: Rust never contracts
/// `a * b + c` into an FMA, so both copies do the same IEEE operations.
///
/// Two things keep a loop inside `f` scalar, both checked in the disassembly: a closure
/// LLVM declines to inline into the AVX2 copy (mark it `#[inline(always)]`), and a scalar
/// read through a captured reference, which may alias the output (pass it by value to an
/// `#[inline(always)]` loop function).
#[inline(always)]
pub(crate) fn vectorised<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked on the line above).
        return unsafe { avx2(f) };
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// `exp(x) - 1` for `x <= 0`, written so the compiler vectorises it. Relative error below
/// 3.5e-7 (3 ulp) on `[-88, 0]`, tested against f64; below -88 it returns -1.
#[inline(always)]
pub(crate) fn expm1_nonpositive(x: f32) -> f32 {
    // Not `max`: NaN must stay NaN (training counts and skips non-finite updates).
    let x = if x < -88.0 { -88.0 } else { x };
    // Near 0, exp(x) - 1 would cancel: Taylor series to x^7 (error < x^8/8! < 2e-8 rel).
    let t = x
        * (1.0
            + x * (0.5
                + x * (1.0 / 6.0
                    + x * (1.0 / 24.0
                        + x * (1.0 / 120.0 + x * (1.0 / 720.0 + x * (1.0 / 5040.0)))))));
    // Elsewhere there is no cancellation to fear. Both are computed and one is selected:
    // with a branch here LLVM keeps the loops that call this scalar.
    let e = exp_nonpositive(x) - 1.0;
    if x > -0.35 {
        t
    } else {
        e
    }
}

/// `e^x` for `x <= 0` (0 below -88): `2^k e^r` with `|r| <= ln2 / 2` (Cody-Waite split of
/// ln 2) and a degree-6 polynomial for `e^r`. Round to nearest with the 1.5 * 2^23 trick
/// (vectorises without SSE4.1's roundps); k is then the low mantissa bits of `kr` (an
/// `as i32` cast would saturate, which costs compares and selects per element and stops
/// vectorisation).
#[inline(always)]
pub(crate) fn exp_nonpositive(x: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-88.0, 0.0);
    let kr = x * std::f32::consts::LOG2_E + ROUND;
    let kf = kr - ROUND;
    let r = x - kf * 0.693_145_75 - kf * 1.428_606_8e-6;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let k = (kr.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    p * f32::from_bits(((k + 127).max(0) as u32) << 23)
}

/// `1 / (1 + e^-x)` from `e = exp(-|x|)`: `1 / (1 + e)` for `x >= 0`, `e / (1 + e)` below,
/// so neither side overflows or cancels. NaN gives NaN.
#[inline(always)]
pub(crate) fn sigmoid(x: f32) -> f32 {
    let e = exp_nonpositive(-x.abs());
    let d = 1.0 / (1.0 + e);
    if x >= 0.0 {
        d
    } else {
        e * d
    }
}

/// `tanh(x) = -m / (2 + m)` with `m = expm1(-2|x|)`, sign restored; full relative precision
/// near 0 (no `1 - e` cancellation).
#[inline(always)]
pub(crate) fn tanh(x: f32) -> f32 {
    let m = expm1_nonpositive(-2.0 * x.abs());
    (-m / (2.0 + m)).copysign(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm1_is_accurate_on_the_negative_axis() {
        let mut worst = 0f64;
        for i in 0..=2_000_000 {
            let x = -(i as f32) * 5e-5; // 0 .. -100
            let want = (x as f64).exp_m1();
            let got = expm1_nonpositive(x) as f64;
            let rel = if want == 0.0 {
                got.abs()
            } else {
                ((got - want) / want).abs()
            };
            worst = worst.max(rel);
        }
        for &x in &[-1e-30f32, -1e-7, -0.349_99, -0.350_01, -87.9, -88.0, -1e30] {
            let want = (x.max(-88.0) as f64).exp_m1();
            let got = expm1_nonpositive(x) as f64;
            worst = worst.max(((got - want) / want).abs());
        }
        assert!(worst < 3.5e-7, "worst relative error {worst:e}");
    }

    #[test]
    fn sigmoid_and_tanh_are_accurate() {
        let (mut ws, mut wt) = (0f64, 0f64);
        for i in -400_000..=400_000 {
            let x = i as f32 * 1e-4; // -40 .. 40
            let xd = x as f64;
            let s = 1.0 / (1.0 + (-xd).exp());
            ws = ws.max(((sigmoid(x) as f64 - s) / s).abs());
            let t = xd.tanh();
            if t != 0.0 {
                wt = wt.max(((tanh(x) as f64 - t) / t).abs());
            }
        }
        for x in [-1e-30f32, 1e-7, -1e-7, 1e30, -1e30] {
            let t = (x as f64).tanh();
            wt = wt.max(((tanh(x) as f64 - t) / t).abs());
        }
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(sigmoid(0.0), 0.5);
        for f in [sigmoid, tanh, expm1_nonpositive, exp_nonpositive] {
            assert!(f(f32::NAN).is_nan(), "NaN must propagate");
        }
        assert!(ws < 1e-6, "sigmoid worst relative error {ws:e}");
        assert!(wt < 1e-6, "tanh worst relative error {wt:e}");
    }
}
