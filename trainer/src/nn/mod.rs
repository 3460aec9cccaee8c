//! candle-nn-style layers for the world model and agent, one small file per layer.
//!
//! Each layer is a struct holding its tensors with a `forward`, built by a free function from a
//! [`candle_nn::VarBuilder`] under a name prefix. Parameters are created zero and then filled
//! by [`init::he_init`] from our seeded RNG, because candle's own initialisers draw from its
//! unseedable CPU RNG.

pub mod adam;
pub mod conv1d;
pub mod gru;
pub mod init;
pub mod linear;
pub mod mlp;

pub use adam::{Adam, AdamConfig, StepOutcome};
pub use conv1d::{
    conv1d, conv1d_circular, upsample_conv1d_circular, Conv1d, ConvFn, ConvOps, GatesFn, LinearFn,
};
pub use gru::{gru, Gru};
pub use init::he_init;
pub use linear::{linear, Linear};
pub use mlp::{mlp, Mlp};
