//! vxs-export: a trainer checkpoint -> a model file for `vxs-runtime`, checked against the
//! float policy.
//!
//! The pipeline reads top to bottom: [`convert::read_checkpoint`] gathers the tensors of
//! `docs/tensor-names.md` and refuses networks the runtime cannot run; a
//! [`plan::PrecisionPlan`] picks a precision per weight matrix (some stay wider, see
//! [`plan`]); the runtime's `ModelWriter` re-lays out and quantises; [`verify::verify`] loads
//! the file back with `vxs-runtime` and runs it next to the float policy in candle on
//! calibration sequences ([`calibration`]); [`inspect::inspect`] describes any file;
//! [`compare::compare`] runs the closed-loop comparison. `docs/deployment.md` is the
//! integrator's guide.

pub mod calibration;
pub mod compare;
pub mod convert;
pub mod error;
pub mod export;
pub mod inspect;
pub mod memory;
pub mod plan;
pub mod verify;

pub use convert::HeadSet;
pub use error::ExportError;
pub use export::{export, report, CalibrationSource, Exported};
pub use inspect::{inspect, Inspection};
pub use plan::{parse_precision, PrecisionPlan};
pub use verify::Verification;
