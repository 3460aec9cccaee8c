//! The runtime's one error type.

use crate::arch::ArchError;

/// Why a model file could not be loaded or a step could not run.
///
/// Small and `Copy` so an MCU can match on it without formatting anything.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// The byte slice ends before the structure it must hold.
    Truncated,
    /// The file does not start with [`crate::format::MAGIC`].
    BadMagic,
    /// The file's format version (the value) is not one this runtime reads
    /// ([`crate::format::FORMAT_VERSION`] to [`crate::format::LATEST_FORMAT_VERSION`]).
    Version(u32),
    /// The CRC-32 at the end of the file does not match its contents.
    Crc,
    /// The postcard header does not decode, or has bytes left over.
    Header,
    /// The architecture in the header is invalid or unsupported by the runtime.
    Arch(ArchError),
    /// A tensor the architecture needs is not in the table.
    MissingTensor,
    /// The table names a tensor the architecture does not have, or names one twice.
    UnexpectedTensor,
    /// A tensor's shape disagrees with the architecture.
    TensorShape,
    /// A tensor's precision is not allowed for it (biases and scales are always f32), or
    /// needs a newer format version than the file declares.
    TensorPrecision,
    /// A tensor's byte range or scale range is outside the payload or has the wrong length.
    TensorBounds,
    /// An f32 block is not 4-byte aligned in memory (see `docs/model-format.md`).
    Misaligned,
    /// A weight, bias or scale is NaN or infinite.
    NonFiniteWeight,
    /// The workspace slice is shorter than [`crate::Model::workspace_len`] (or a mapper's
    /// memory shorter than [`crate::mapper::MEM_BYTES`]).
    WorkspaceTooSmall,
    /// The scan does not hold exactly `arch.beams` ranges.
    ScanLength,
    /// A LaserScan's angles are not finite, or its increment is zero.
    BadLaserScan,
    /// The requested output needs a head (prior, reward, continue) the file does not have.
    MissingHead,
    /// The model reads the robot's map ([`crate::arch::Inputs::ScanMap`]) and the step was
    /// given no pose.
    PoseRequired,
    /// The network produced a NaN or infinite action (only possible with extreme weights);
    /// the recurrent state is reset so the next step starts clean.
    NonFiniteOutput,
}

impl From<ArchError> for Error {
    fn from(e: ArchError) -> Self {
        Error::Arch(e)
    }
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        use crate::format::{FORMAT_VERSION, LATEST_FORMAT_VERSION};
        match self {
            Error::Version(v) => write!(
                f,
                "model file format version {v}; this runtime reads versions {FORMAT_VERSION} to {LATEST_FORMAT_VERSION}"
            ),
            Error::PoseRequired => f.write_str("the model reads the robot's map: the step needs the odometry pose"),
            other => core::fmt::Debug::fmt(other, f),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for Error {}
