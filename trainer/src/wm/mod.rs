//! The DREAMer-VXS world model (docs/design.md §5): conv encoder, RSSM, decoder, reward and
//! continue heads, with dreamerv3-like verbs (`initial`, `observe`, `imagine`, `loss`) and
//! recurrent state passed in and out explicitly.

pub mod batch;
pub mod carry;
pub mod collect;
pub mod decoder;
pub mod dist;
pub mod encoder;
pub mod plot;
pub mod rssm;
pub mod synthetic;
pub mod train;
pub mod world_model;

pub use batch::{env_observations, normalise_action, preprocess_range, push_observation, Batch};
pub use decoder::Decoder;
pub use encoder::Encoder;
pub use rssm::{Latent, Observed, Rssm, RssmState};
pub use train::{TrainError, TransitionSource, UpdateReport, WmTrainer};
pub use world_model::{Imagined, LossOutput, WorldModel, WM_PREFIXES};

use crate::config::ConvOp;
use crate::nn::ConvOps;
use candle_core::{Result, Tensor};

fn elu_fast(x: &Tensor) -> Result<Tensor> {
    crate::ops::elu::elu(x, 1.0)
}

/// The world model's hot ops chosen by `WorldModelConfig::conv_op`.
pub fn conv_op(op: ConvOp) -> ConvOps {
    match op {
        ConvOp::Plain => ConvOps::PLAIN,
        // faer-backed CustomOps with hand-written backward (docs/training-speed.md).
        ConvOp::Fast => ConvOps {
            conv: crate::ops::conv1d::conv1d_circular,
            upsample_conv: crate::ops::conv1d::upsample_conv1d_circular,
            elu: elu_fast,
            gru_gates: crate::ops::gru::gru_gates,
            linear: crate::ops::linear::linear,
            linear_elu: crate::ops::linear::linear_elu,
        },
    }
}
