//! One export: checkpoint -> model file bytes -> loaded back by vxs-runtime -> checked
//! against the float policy on calibration sequences.

use crate::calibration::{from_mcap, from_replay, rollouts, RolloutSpec, Sequence};
use crate::convert::{read_checkpoint, writer, HeadSet};
use crate::error::ExportError;
use crate::inspect::mcu_lines;
use crate::memory::McuEstimate;
use crate::plan::{precision_name, PrecisionPlan};
use crate::verify::{verify, Verification};
use std::fmt::Write as _;
use std::path::Path;
use vxs_runtime::{AlignedBytes, Model};
use vxs_trainer::trained::LearnedPolicy;

/// Where the calibration sequences come from.
#[derive(Clone, Debug)]
pub enum CalibrationSource {
    /// Fresh simulator rollouts.
    Sim(RolloutSpec),
    /// The checkpoint's replay buffer: up to this many scans per sequence.
    Replay {
        /// Sequences.
        sequences: usize,
        /// Scans per sequence at most.
        steps: usize,
    },
    /// The LaserScans of a ROS 2 bag (MCAP), cut into consecutive sequences.
    Mcap {
        /// The bag.
        path: std::path::PathBuf,
        /// Its LaserScan topic.
        topic: String,
        /// Sequences at most.
        sequences: usize,
        /// Scans per sequence.
        steps: usize,
    },
}

/// The result of [`export`].
pub struct Exported {
    /// The model file.
    pub bytes: Vec<u8>,
    /// The plan used.
    pub plan: PrecisionPlan,
    /// MCU figures.
    pub mcu: McuEstimate,
    /// The check against the float policy (`None` with zero calibration sequences).
    pub verification: Option<Verification>,
}

/// Exports the checkpoint in `dir` with `plan` and `heads`, then verifies the file.
pub fn export(
    dir: &Path,
    plan: &PrecisionPlan,
    heads: HeadSet,
    calibration: &CalibrationSource,
) -> Result<Exported, ExportError> {
    let src = read_checkpoint(dir, heads)?;
    for name in plan.overrides.keys() {
        if !src.tensors.iter().any(|(n, s, _)| n == name && s.len() > 1) {
            return Err(ExportError::Usage(format!(
                "--keep {name}: not a weight matrix of this file"
            )));
        }
    }
    let bytes = writer(&src, plan)?.to_bytes()?;
    let aligned = AlignedBytes::from_slice(&bytes);
    let model = Model::from_bytes(&aligned).map_err(|err| ExportError::Model {
        what: "the file just written".into(),
        err,
    })?;
    let mcu = McuEstimate::new(&model, bytes.len());
    let seqs: Vec<Sequence> = match calibration {
        CalibrationSource::Sim(spec) if spec.sequences > 0 => rollouts(spec)?,
        CalibrationSource::Replay { sequences, steps } if *sequences > 0 => {
            from_replay(&src.dir, *sequences, *steps)?
        }
        CalibrationSource::Mcap {
            path,
            topic,
            sequences,
            steps,
        } if *sequences > 0 => {
            from_mcap(path, topic, model.arch().beams as usize, *sequences, *steps)?
        }
        _ => Vec::new(),
    };
    let verification = if seqs.is_empty() {
        None
    } else {
        let mut float = LearnedPolicy::load(&src.dir)?;
        Some(verify(&mut float, &bytes, &seqs)?)
    };
    Ok(Exported {
        bytes,
        plan: plan.clone(),
        mcu,
        verification,
    })
}

fn fmt_e(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else {
        format!("{v:.2e}")
    }
}

/// The report `vxs-export` prints.
pub fn report(e: &Exported) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "precision {}: {} bytes",
        precision_name(e.plan.base),
        e.bytes.len()
    );
    if e.plan.overrides.is_empty() {
        let _ = writeln!(s, "every weight matrix at {}", precision_name(e.plan.base));
    } else {
        let _ = writeln!(s, "kept at another precision:");
        for (name, (p, why)) in &e.plan.overrides {
            let _ = writeln!(s, "  {name}: {} ({why})", precision_name(*p));
        }
    }
    let _ = write!(s, "{}", mcu_lines(&e.mcu));
    let Some(v) = &e.verification else {
        let _ = writeln!(s, "not verified (--calibration 0)");
        return s;
    };
    let _ = writeln!(
        s,
        "verified against the float policy (candle) on {} sequences, {} steps:",
        v.sequences, v.steps
    );
    let _ = writeln!(
        s,
        "| output | max abs err | rel max | rel RMS |\n|---|---|---|---|"
    );
    for (name, l) in v.layers() {
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} |",
            fmt_e(l.max_abs),
            fmt_e(l.rel_max()),
            fmt_e(l.rel_rms())
        );
    }
    let c = &v.command;
    let _ = writeln!(
        s,
        "action error: v max {} m/s, RMS {} m/s; w max {} rad/s, RMS {} rad/s; {:.2} % of steps differ by > 5 % of the range",
        fmt_e(c.max_v),
        fmt_e(c.rms_v()),
        fmt_e(c.max_w),
        fmt_e(c.rms_w()),
        100.0 * c.frac_over_5pct()
    );
    let d = &v.drift;
    let mut line = String::from("recurrent state drift (rel RMS of h by step):");
    for (a, b) in [(1, 10), (10, 50), (50, 100), (100, 200), (200, usize::MAX)] {
        if let Some(r) = d.rel_rms(a, b) {
            let hi = if b == usize::MAX {
                d.len().to_string()
            } else {
                b.to_string()
            };
            let _ = write!(line, " [{a},{hi}) {}", fmt_e(r));
        }
    }
    let _ = writeln!(s, "{line}");
    if d.len() < 100 {
        let _ = writeln!(
            s,
            "note: the longest sequence has {} steps (< 100): drift beyond it is not measured",
            d.len()
        );
    }
    s
}
