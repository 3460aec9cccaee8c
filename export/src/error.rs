//! The exporter's error type.

use std::path::PathBuf;

/// Why an export, an inspection or a comparison could not be done.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The checkpoint directory has no `checkpoint.json`.
    #[error("no checkpoint at {0} (expected checkpoint.json there or in its checkpoint/ folder)")]
    MissingCheckpoint(PathBuf),
    /// The checkpoint exists but cannot be read (truncated, modified, bad config).
    #[error(transparent)]
    Checkpoint(#[from] vxs_trainer::checkpoint::CheckpointError),
    /// The checkpoint's network is not one the runtime can run.
    #[error("unsupported architecture: {0}")]
    Unsupported(String),
    /// A weight the runtime needs is missing or has the wrong shape.
    #[error("checkpoint weights do not match the architecture: {0}")]
    Weights(String),
    /// The runtime's writer refused the tensors.
    #[error("model file could not be written: {0}")]
    Write(#[from] vxs_runtime::WriteError),
    /// The runtime refused a model file.
    #[error("{what}: the runtime rejects the model file: {err:?}")]
    Model {
        /// Which file or stage.
        what: String,
        /// The runtime's reason.
        err: vxs_runtime::Error,
    },
    /// The float reference policy failed.
    #[error(transparent)]
    Policy(#[from] vxs_trainer::policy::PolicyError),
    /// The simulator failed (building the environment or running an episode).
    #[error(transparent)]
    Episode(#[from] vxs_trainer::episode::EpisodeError),
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// A file could not be read or written.
    #[error("{path}: {err}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (not a `source`: the message already shows it).
        err: std::io::Error,
    },
    /// A command-line value is not valid.
    #[error("{0}")]
    Usage(String),
}

/// Wraps an I/O error with its path.
pub fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> ExportError + '_ {
    move |err| ExportError::Io {
        path: path.to_path_buf(),
        err,
    }
}
