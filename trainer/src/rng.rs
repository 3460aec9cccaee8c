//! The trainer's one source of randomness.
//!
//! candle's CPU RNG cannot be seeded (docs/design.md §9), so every random number the trainer
//! uses (weight init, latent noise, replay sampling) comes from a seeded ChaCha8 generator and
//! reaches candle through `Tensor::from_vec`. Its exact position can be saved and restored,
//! which is what makes `--resume` continue bit for bit.

use candle_core::{Device, Result, Shape, Tensor};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// The trainer's random number generator.
pub type Rng = rand_chacha::ChaCha8Rng;

/// A generator seeded from a 64-bit seed.
pub fn seeded(seed: u64) -> Rng {
    Rng::seed_from_u64(seed)
}

/// A tensor of standard-normal samples with the given shape, drawn from `rng`.
pub fn normal(rng: &mut Rng, shape: impl Into<Shape>, device: &Device) -> Result<Tensor> {
    let shape = shape.into();
    let n = shape.elem_count();
    let v: Vec<f32> = (0..n).map(|_| StandardNormal.sample(rng)).collect();
    Tensor::from_vec(v, shape, device)
}

/// The exact position of an [`Rng`], serialisable into a checkpoint.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    /// The 32-byte ChaCha key, hex encoded.
    pub seed_hex: String,
    /// The ChaCha stream number.
    pub stream: u64,
    /// The position in the stream, in 32-bit words.
    pub word_pos: u128,
}

impl RngState {
    /// Captures the position of `rng`.
    pub fn capture(rng: &Rng) -> Self {
        let seed = rng.get_seed();
        let seed_hex = seed.iter().map(|b| format!("{b:02x}")).collect();
        Self {
            seed_hex,
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos(),
        }
    }

    /// Rebuilds the generator at the captured position; `None` if the key is malformed.
    pub fn restore(&self) -> Option<Rng> {
        let hex = self.seed_hex.as_bytes();
        if hex.len() != 64 {
            return None;
        }
        let mut seed = [0u8; 32];
        for (i, b) in seed.iter_mut().enumerate() {
            let s = std::str::from_utf8(&hex[2 * i..2 * i + 2]).ok()?;
            *b = u8::from_str_radix(s, 16).ok()?;
        }
        let mut rng = Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos);
        Some(rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn state_round_trip_continues_the_stream() {
        let mut a = seeded(7);
        for _ in 0..13 {
            let _: u32 = a.random();
        }
        let mut b = RngState::capture(&a).restore().unwrap();
        let xs: Vec<u64> = (0..5).map(|_| a.random()).collect();
        let ys: Vec<u64> = (0..5).map(|_| b.random()).collect();
        assert_eq!(xs, ys);
    }

    #[test]
    fn malformed_state_is_rejected() {
        let mut s = RngState::capture(&seeded(1));
        s.seed_hex.pop();
        assert!(s.restore().is_none());
    }
}
