//! Which precision each weight matrix gets, and which stay wider than the file's precision.
//!
//! Default rules (biases and scales are always f32 in the format):
//! - `enc.conv0.weight` stays **f32** in int8 and int4 files. Its rows are one input channel
//!   times a 5-tap kernel, so an integer layer would first quantise the raw scan itself to 8
//!   bits (one step = `max |o| / 127`, about 4 cm at 5 m), and int4's 32-wide groups would
//!   pad each 5-weight row to 32, costing as many bytes as f32. It is 0.02 % of the paper
//!   network's weights.
//! - `actor.out.weight` stays **f32**: it maps straight to the command (4 rows), costs 4 KB in
//!   the paper network, and every error in it is an action error.
//! - In int4 files, `gru.weight_ih` and `gru.weight_hh` stay **int8**: an error in the
//!   recurrence is fed back every step, so it compounds (the drift figures of `vxs-export`
//!   show it); int8 costs about 0.08 MB more than int4 on the paper network.

use std::collections::BTreeMap;
use vxs_runtime::Precision;

/// Parses `f32`, `int8`, `int4` (groups of 32, f32 scales) or `int4g64` (groups of 64, f16
/// scales; format version 2, the one paper-size file that fits a 2 MiB flash part).
pub fn parse_precision(s: &str) -> Result<Precision, String> {
    match s {
        "f32" => Ok(Precision::F32),
        "int8" => Ok(Precision::Int8),
        "int4" => Ok(Precision::Int4),
        "int4g64" => Ok(Precision::Int4G64),
        _ => Err(format!(
            "unknown precision '{s}' (expected f32, int8, int4 or int4g64)"
        )),
    }
}

/// The short name of a precision.
pub fn precision_name(p: Precision) -> &'static str {
    match p {
        Precision::F32 => "f32",
        Precision::Int8 => "int8",
        Precision::Int4 => "int4",
        Precision::Int4G64 => "int4g64",
        _ => "?",
    }
}

/// Bits per weight, for ordering precisions from narrow to wide.
fn bits(p: Precision) -> u32 {
    match p {
        Precision::Int4 | Precision::Int4G64 => 4,
        Precision::Int8 => 8,
        _ => 32,
    }
}

/// A precision per weight matrix: `base` unless overridden.
#[derive(Clone, Debug, PartialEq)]
pub struct PrecisionPlan {
    /// The file's precision (`--precision`).
    pub base: Precision,
    /// Weight matrices kept at another precision, with the reason.
    pub overrides: BTreeMap<String, (Precision, String)>,
}

impl PrecisionPlan {
    /// Every weight at `base`, nothing kept wider (`--no-keep`).
    pub fn uniform(base: Precision) -> Self {
        Self {
            base,
            overrides: BTreeMap::new(),
        }
    }

    /// `base` with the default rules of this module.
    pub fn with_defaults(base: Precision) -> Self {
        let mut p = Self::uniform(base);
        let mut keep = |name: &str, prec: Precision, why: &str| {
            if bits(prec) > bits(base) {
                p.overrides.insert(name.into(), (prec, why.into()));
            }
        };
        keep(
            "enc.conv0.weight",
            Precision::F32,
            "reads the raw scan: an integer layer would quantise the ranges to 8 bits first; 5 weights per row",
        );
        keep(
            "actor.out.weight",
            Precision::F32,
            "maps straight to the command; 2 x action rows, negligible size",
        );
        for g in ["gru.weight_ih", "gru.weight_hh"] {
            keep(
                g,
                Precision::Int8,
                "recurrence: its error is fed back every step and compounds",
            );
        }
        p
    }

    /// Adds an override `NAME=PRECISION` (from `--keep`).
    pub fn keep(&mut self, spec: &str) -> Result<(), String> {
        let (name, prec) = spec
            .split_once('=')
            .ok_or_else(|| format!("--keep expects NAME=PRECISION, got '{spec}'"))?;
        if !name.ends_with(".weight") && !name.starts_with("gru.weight_") {
            return Err(format!(
                "--keep {name}: only weight matrices have a precision (biases are always f32)"
            ));
        }
        let p = parse_precision(prec)?;
        self.overrides
            .insert(name.to_string(), (p, "requested with --keep".into()));
        Ok(())
    }

    /// The precision of weight matrix `name`.
    pub fn precision_of(&self, name: &str) -> Precision {
        self.overrides.get(name).map(|o| o.0).unwrap_or(self.base)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_only_widen_and_keep_parses() {
        assert!(PrecisionPlan::with_defaults(Precision::F32)
            .overrides
            .is_empty());
        let p8 = PrecisionPlan::with_defaults(Precision::Int8);
        assert_eq!(p8.precision_of("enc.conv0.weight"), Precision::F32);
        assert_eq!(p8.precision_of("gru.weight_hh"), Precision::Int8);
        assert_eq!(p8.precision_of("enc.fc.weight"), Precision::Int8);
        let p4 = PrecisionPlan::with_defaults(Precision::Int4);
        assert_eq!(p4.precision_of("gru.weight_ih"), Precision::Int8);
        assert_eq!(p4.precision_of("enc.fc.weight"), Precision::Int4);
        let mut u = PrecisionPlan::uniform(Precision::Int4);
        assert_eq!(u.precision_of("enc.conv0.weight"), Precision::Int4);
        u.keep("enc.fc.weight=int8").unwrap();
        assert_eq!(u.precision_of("enc.fc.weight"), Precision::Int8);
        assert!(u.keep("enc.fc.weight").is_err());
        assert!(u.keep("enc.fc.weight=int3").is_err());
        assert!(u.keep("gru.bias_ih=f32").is_err());
        assert_eq!(parse_precision("int4"), Ok(Precision::Int4));
        assert_eq!(parse_precision("int4g64"), Ok(Precision::Int4G64));
        assert_eq!(precision_name(Precision::Int8), "int8");
    }
}
