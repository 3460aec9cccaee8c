//! IEEE 754 half precision -> f32, for the f16 int4 scales of format version 2.

/// Converts the bit pattern of a finite f16 to the f32 with the same value (exact: every
/// f16 is an f32). Branch-free, about five instructions: the f16's exponent and mantissa
/// bits placed at the bottom of an f32's (`<< 13`) read as an f32 `2^-112` times too small
/// (subnormal f16 become subnormal f32, which the multiply brings back exactly, on the
/// host and on a Cortex-M FPU in its default non-flush-to-zero mode). Infinities and NaN
/// come out as finite garbage; the loader rejects them in scales.
#[inline(always)]
pub fn f16_to_f32(h: u16) -> f32 {
    // Feature `fpu-f16`: the Cortex-M4/M7 FPU converts in hardware (VCVTB, exact, IEEE
    // format: FPSCR.AHP is 0 after reset and nothing sets it), two instructions instead of
    // five. A feature, not a cfg on the target: the inline assembly needs the FPU registers,
    // which rustc only grants with a `target-cpu` that has them (e.g. cortex-m7), and stable
    // Rust does not expose that as a cfg.
    #[cfg(all(target_arch = "arm", feature = "fpu-f16"))]
    {
        let r: f32;
        // SAFETY: register-only FPU instructions, no memory, no flags.
        unsafe {
            core::arch::asm!(
                "vmov {s}, {h}",
                "vcvtb.f32.f16 {s}, {s}",
                h = in(reg) h as u32,
                s = out(sreg) r,
                options(pure, nomem, nostack, preserves_flags),
            );
        }
        r
    }
    #[cfg(not(all(target_arch = "arm", feature = "fpu-f16")))]
    f16_to_f32_soft(h)
}

/// The portable conversion of [`f16_to_f32`].
#[cfg_attr(all(target_arch = "arm", feature = "fpu-f16"), allow(dead_code))]
#[inline(always)]
fn f16_to_f32_soft(h: u16) -> f32 {
    let h = h as u32;
    let bits = ((h & 0x8000) << 16) | ((h & 0x7fff) << 13);
    // 2^112, exactly.
    const SCALE: f32 = f32::from_bits((127 + 112) << 23);
    f32::from_bits(bits) * SCALE
}

/// Nearest f16 bit pattern to `x` (round to nearest even), saturating at the largest
/// finite f16. Host side: the writer's f16 scales.
#[cfg(feature = "std")]
pub fn f32_to_f16(x: f32) -> u16 {
    let bits = x.to_bits();
    let sign = ((bits >> 16) & 0x8000) as u16;
    let a = x.abs();
    if a.is_nan() {
        return sign | 0x7e00;
    }
    if a >= 65520.0 {
        // Rounds past the largest finite f16 (65504): saturate.
        return sign | 0x7bff;
    }
    if a < 6.103_515_6e-5 {
        // Subnormal range: multiples of 2^-24, round half to even.
        let m = a * 16_777_216.0;
        let r = m.round();
        let r = if (r - m).abs() == 0.5 && r % 2.0 != 0.0 {
            r - 1.0
        } else {
            r
        };
        return sign | r as u16;
    }
    let b = a.to_bits();
    let exp = (b >> 23) as i32 - 127 + 15;
    let man = b & 0x7f_ffff;
    let mut h = ((exp as u32) << 10) | (man >> 13);
    let rest = man & 0x1fff;
    if rest > 0x1000 || (rest == 0x1000 && h & 1 == 1) {
        h += 1;
    }
    sign | h as u16
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;

    #[test]
    fn every_finite_f16_round_trips() {
        for h in 0..=u16::MAX {
            if h & 0x7c00 == 0x7c00 {
                continue; // infinities and NaN: not scales
            }
            let f = f16_to_f32(h);
            // Zero keeps its sign bit through both directions.
            assert_eq!(f32_to_f16(f), h, "h = {h:#06x}, f = {f:e}");
        }
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24));
        assert_eq!(f16_to_f32(0x7bff), 65504.0);
    }

    #[test]
    fn rounding_is_to_nearest() {
        // Between 1 and the next f16 (1 + 2^-10): below, at (ties to even) and above half.
        let ulp = 2f32.powi(-10);
        assert_eq!(f32_to_f16(1.0 + 0.4 * ulp), 0x3c00);
        assert_eq!(f32_to_f16(1.0 + 0.5 * ulp), 0x3c00);
        assert_eq!(f32_to_f16(1.0 + 1.5 * ulp), 0x3c02);
        assert_eq!(f32_to_f16(1.0 + 0.6 * ulp), 0x3c01);
        assert_eq!(f32_to_f16(1e9), 0x7bff);
        // Rounding up out of the subnormal range and across an exponent.
        assert_eq!(
            f32_to_f16(f16_to_f32(0x03ff) + 0.75 * 2f32.powi(-24)),
            0x0400
        );
        assert_eq!(f32_to_f16(2.0 - 0.25 * ulp), 0x4000);
    }
}
