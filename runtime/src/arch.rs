//! The one description of the DREAMer-VXS network.
//!
//! The trainer builds its candle layers from an [`Arch`], the exporter writes it into the
//! model file, and the runtime sizes its kernels and workspace from it, so the three can
//! never disagree about shapes. Every size is a plain integer so the type is `Copy`,
//! `const`-constructible and serialises compactly with postcard.

use serde::{Deserialize, Serialize};

/// Number of convolution layers in the encoder (fixed by the paper: kernels 5, 5, 3).
pub const ENC_LAYERS: usize = 3;

/// Architecture of a DREAMer-VXS world model and actor.
///
/// Invariants (checked by [`Arch::validate`]):
/// - `beams >= 1`, every channel count, kernel and stride `>= 1`;
/// - each encoder layer's output length is `ceil(len / stride)` with circular padding
///   `kernel / 2` on both sides, so the scan wraps at 360 degrees;
/// - `deter > 0` (the runtime always carries a recurrent state; the "no recurrent state"
///   ablation is trained and evaluated in the trainer only);
/// - `action == 2` (`[v, w]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Arch {
    /// LiDAR beams per scan (360, one per degree).
    pub beams: u16,
    /// Output channels of the three encoder convolutions (32, 64, 128).
    pub enc_channels: [u16; ENC_LAYERS],
    /// Kernel sizes of the three encoder convolutions (5, 5, 3).
    pub enc_kernels: [u8; ENC_LAYERS],
    /// Strides of the three encoder convolutions (2, 2, 1).
    pub enc_strides: [u8; ENC_LAYERS],
    /// Width of the observation embedding `e_t` (256).
    pub embed: u16,
    /// Width of the deterministic recurrent state `h_t` (256).
    pub deter: u16,
    /// Width of the stochastic latent `z_t` (32).
    pub stoch: u16,
    /// Width of the hidden layer of the posterior and prior MLPs (256).
    pub latent_hidden: u16,
    /// Width of each hidden layer of the reward, continue, critic and actor heads (256).
    pub head_hidden: u16,
    /// Number of hidden layers in each head (2).
    pub head_layers: u8,
    /// Action dimension (2: `[v, w]`).
    pub action: u8,
    /// Floor added to `softplus` for the posterior and prior standard deviations (0.1).
    pub latent_min_std: f32,
    /// Floor added to `softplus` for the actor's standard deviation.
    pub actor_min_std: f32,
    /// Largest range the LiDAR reports, in metres; observations are `clamp(r, 0, max) / max`.
    pub max_range: f32,
    /// Largest linear velocity in m/s; the actor's first output in `[-1, 1]` maps to `[0, v_max]`.
    pub v_max: f32,
    /// Largest angular velocity in rad/s; the actor's second output maps to `[-w_max, w_max]`.
    pub w_max: f32,
    /// What the encoder reads: the scan alone, or the scan plus the robot's own map
    /// (`docs/mapper.md`). Files older than format version 3 are scan only.
    #[serde(default)]
    pub inputs: Inputs,
    /// Whether every step caps the forward speed with the collision shield
    /// ([`crate::shield`]) before the action is used. Files older than format version 3
    /// have no shield.
    #[serde(default)]
    pub shield: bool,
}

/// The encoder's input channels, one value per beam each.
///
/// The step fills them in this order; [`Inputs::channels`] of them are stacked channel-major
/// in the trainer (`[C, beams]`) and channels-last in the runtime's first convolution.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Inputs {
    /// One channel: `clamp(range, 0, max_range) / max_range` (the paper's encoder).
    #[default]
    Scan,
    /// Three channels: the scan, then the mapper's `unknown` and `frontier` features
    /// (`docs/mapper.md`). The step needs the robot's odometry pose.
    ScanMap,
}

impl Inputs {
    /// Number of input channels.
    pub const fn channels(self) -> usize {
        match self {
            Inputs::Scan => 1,
            Inputs::ScanMap => 3,
        }
    }

    /// Does the step need the robot's pose (and carry a map)?
    pub const fn needs_pose(self) -> bool {
        matches!(self, Inputs::ScanMap)
    }
}

/// Why an [`Arch`] cannot describe a network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ArchError {
    /// A size that must be at least one is zero.
    ZeroSize,
    /// The action dimension is not 2.
    ActionDim,
    /// A float parameter is not finite or not positive.
    BadFloat,
    /// A size is too large for the runtime's index arithmetic.
    TooLarge,
}

impl Arch {
    /// The paper's network (docs/design.md §5).
    pub const PAPER: Arch = Arch {
        beams: 360,
        enc_channels: [32, 64, 128],
        enc_kernels: [5, 5, 3],
        enc_strides: [2, 2, 1],
        embed: 256,
        deter: 256,
        stoch: 32,
        latent_hidden: 256,
        head_hidden: 256,
        head_layers: 2,
        action: 2,
        latent_min_std: 0.1,
        actor_min_std: 0.1,
        max_range: 5.0,
        v_max: 0.5,
        w_max: 1.0,
        inputs: Inputs::Scan,
        shield: false,
    };

    /// A tiny network with the same structure, for tests that must run in seconds.
    pub const TINY: Arch = Arch {
        beams: 360,
        enc_channels: [4, 8, 8],
        enc_kernels: [5, 5, 3],
        enc_strides: [2, 2, 1],
        embed: 16,
        deter: 16,
        stoch: 4,
        latent_hidden: 16,
        head_hidden: 16,
        head_layers: 2,
        action: 2,
        latent_min_std: 0.1,
        actor_min_std: 0.1,
        max_range: 5.0,
        v_max: 0.5,
        w_max: 1.0,
        inputs: Inputs::Scan,
        shield: false,
    };

    /// Output length of encoder layer `i` (0-based); `beams` for `i == usize::MAX` is not
    /// supported, call [`Arch::enc_len_in`] for the input length.
    pub const fn enc_len_out(&self, i: usize) -> usize {
        let mut len = self.beams as usize;
        let mut j = 0;
        while j <= i && j < ENC_LAYERS {
            let s = self.enc_strides[j] as usize;
            len = if s == 0 { 0 } else { len.div_ceil(s) };
            j += 1;
        }
        len
    }

    /// Input length of encoder layer `i` (0-based).
    pub const fn enc_len_in(&self, i: usize) -> usize {
        if i == 0 {
            self.beams as usize
        } else {
            self.enc_len_out(i - 1)
        }
    }

    /// Input channels of encoder layer `i` (the first reads [`Inputs::channels`]).
    pub const fn enc_in_channels(&self, i: usize) -> usize {
        if i == 0 {
            self.inputs.channels()
        } else {
            self.enc_channels[i - 1] as usize
        }
    }

    /// Values of one observation: [`Inputs::channels`] x `beams`.
    pub const fn obs_len(&self) -> usize {
        self.inputs.channels() * self.beams as usize
    }

    /// Length of the flattened encoder output (128 x 90 = 11520 for the paper).
    pub const fn enc_flat(&self) -> usize {
        self.enc_len_out(ENC_LAYERS - 1) * self.enc_channels[ENC_LAYERS - 1] as usize
    }

    /// Width of the model state `s_t = [h_t; z_t]` that the heads read.
    pub const fn state(&self) -> usize {
        self.deter as usize + self.stoch as usize
    }

    /// Checks the invariants listed on [`Arch`].
    pub fn validate(&self) -> Result<(), ArchError> {
        let sizes = [
            self.beams,
            self.enc_channels[0],
            self.enc_channels[1],
            self.enc_channels[2],
            self.embed,
            self.deter,
            self.stoch,
            self.latent_hidden,
            self.head_hidden,
            self.enc_kernels[0] as u16,
            self.enc_kernels[1] as u16,
            self.enc_kernels[2] as u16,
            self.enc_strides[0] as u16,
            self.enc_strides[1] as u16,
            self.enc_strides[2] as u16,
            self.head_layers as u16,
        ];
        if sizes.contains(&0) {
            return Err(ArchError::ZeroSize);
        }
        if self.action != 2 {
            return Err(ArchError::ActionDim);
        }
        let floats = [self.max_range, self.v_max, self.w_max];
        if floats.iter().any(|f| !f.is_finite() || *f <= 0.0) {
            return Err(ArchError::BadFloat);
        }
        let mins = [self.latent_min_std, self.actor_min_std];
        if mins.iter().any(|f| !f.is_finite() || *f < 0.0) {
            return Err(ArchError::BadFloat);
        }
        // Keep every tensor well inside u32 element counts.
        if self.enc_flat() > 1 << 20 || self.head_layers > 8 {
            return Err(ArchError::TooLarge);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_lengths_match_spec() {
        let a = Arch::PAPER;
        assert_eq!(a.enc_len_out(0), 180);
        assert_eq!(a.enc_len_out(1), 90);
        assert_eq!(a.enc_len_out(2), 90);
        assert_eq!(a.enc_flat(), 11520);
        assert_eq!(a.state(), 288);
        assert_eq!(a.validate(), Ok(()));
        assert_eq!(Arch::TINY.validate(), Ok(()));
    }

    #[test]
    fn rejects_zero_and_bad_floats() {
        let mut a = Arch::PAPER;
        a.deter = 0;
        assert_eq!(a.validate(), Err(ArchError::ZeroSize));
        let mut a = Arch::PAPER;
        a.v_max = f32::NAN;
        assert_eq!(a.validate(), Err(ArchError::BadFloat));
        let mut a = Arch::PAPER;
        a.action = 3;
        assert_eq!(a.validate(), Err(ArchError::ActionDim));
    }
}
