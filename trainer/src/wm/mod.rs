//! The DREAMer-VXS world model (SPEC section 3): conv encoder, RSSM, decoder, reward and
//! continue heads, with dreamerv3-like verbs (`initial`, `observe`, `imagine`, `loss`) and
//! recurrent state passed in and out explicitly.

pub mod batch;
pub mod collect;
pub mod decoder;
pub mod dist;
pub mod encoder;
pub mod plot;
pub mod rssm;
pub mod synthetic;
pub mod train;
pub mod world_model;

pub use batch::{normalise_action, preprocess_range, Batch};
pub use decoder::Decoder;
pub use encoder::Encoder;
pub use rssm::{Latent, Observed, Rssm, RssmState};
pub use train::{TrainError, TransitionSource, UpdateReport, WmTrainer};
pub use world_model::{Imagined, LossOutput, WorldModel, WM_PREFIXES};

use crate::nn::{conv1d_circular, ConvFn};
use candle_core::Result;

/// The convolution implementation named by `WorldModelConfig::conv_op`.
pub fn conv_op(name: &str) -> Result<ConvFn> {
    match name {
        "plain" => Ok(conv1d_circular),
        // faer-backed CustomOp with hand-written backward (docs/training-speed.md).
        "fast" => Ok(crate::ops::conv1d::conv1d_circular),
        other => candle_core::bail!("unknown conv_op `{other}` (known: plain, fast)"),
    }
}
