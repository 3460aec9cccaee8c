//! The unit tests' random numbers: a 32-bit linear congruential generator (the Numerical
//! Recipes constants), seeded per test, so every run sees the same values.

/// The next state after `s`.
pub(crate) fn step(s: u32) -> u32 {
    s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223)
}

/// The states after `seed`, one per call.
pub(crate) fn lcg(seed: u32) -> impl FnMut() -> u32 {
    let mut s = seed;
    move || {
        s = step(s);
        s
    }
}
