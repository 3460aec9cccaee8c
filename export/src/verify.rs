//! The exported file against the float model: both run open loop on the same scan
//! sequences, each with its own recurrent state fed by its own actions (as on the robot).
//!
//! Relative errors, per layer output `x` (embedding `e`, recurrent state `h` read by the
//! step, posterior mean `z`, normalised action `a`), over every element of every step:
//! - `rel_max = max |x_file - x_float| / max |x_float|`;
//! - `rel_rms = sqrt(sum (x_file - x_float)^2 / sum x_float^2)`.
//!
//! Action errors are in robot units: `|dv| = |da0| / 2 * v_max` m/s, `|dw| = |da1| * w_max`
//! rad/s. A step "differs by more than 5 %" when either command differs by more than 5 % of
//! its range (`|da_i| > 0.1` on the normalised `[-1, 1]`).

use crate::calibration::Sequence;
use crate::error::ExportError;
use vxs_runtime::{AlignedBytes, Arch, Model, Policy};
use vxs_trainer::policy::runtime::pose2;
use vxs_trainer::policy::Policy as _;
use vxs_trainer::trained::LearnedPolicy;

/// Error statistics of one layer output.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LayerError {
    /// Largest absolute difference.
    pub max_abs: f64,
    /// Largest absolute float value.
    pub max_ref: f64,
    /// Sum of squared differences.
    pub sq_err: f64,
    /// Sum of squared float values.
    pub sq_ref: f64,
    /// Number of values compared.
    pub count: usize,
}

impl LayerError {
    fn add(&mut self, file: &[f32], float: &[f32]) {
        for (&a, &b) in file.iter().zip(float) {
            let d = (a as f64 - b as f64).abs();
            self.max_abs = self.max_abs.max(d);
            self.max_ref = self.max_ref.max((b as f64).abs());
            self.sq_err += d * d;
            self.sq_ref += b as f64 * b as f64;
            self.count += 1;
        }
        if file.len() != float.len() {
            // A length mismatch is a bug in the exporter: make it impossible to miss.
            self.max_abs = f64::INFINITY;
        }
    }

    /// `max |diff| / max |float|` (0 when both are 0).
    pub fn rel_max(&self) -> f64 {
        ratio(self.max_abs, self.max_ref)
    }

    /// `rms(diff) / rms(float)` (0 when both are 0).
    pub fn rel_rms(&self) -> f64 {
        ratio(self.sq_err, self.sq_ref).sqrt()
    }
}

fn ratio(a: f64, b: f64) -> f64 {
    if a == 0.0 {
        0.0
    } else if b == 0.0 {
        f64::INFINITY
    } else {
        a / b
    }
}

/// Action errors in robot units.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ActionError {
    /// Largest `|dv|` in m/s.
    pub max_v: f64,
    /// Largest `|dw|` in rad/s.
    pub max_w: f64,
    /// Sum of `dv^2`.
    pub sq_v: f64,
    /// Sum of `dw^2`.
    pub sq_w: f64,
    /// Steps on which either command differs by more than 5 % of its range.
    pub over_5pct: usize,
    /// Steps compared.
    pub steps: usize,
}

impl ActionError {
    /// RMS of `dv` in m/s.
    pub fn rms_v(&self) -> f64 {
        (self.sq_v / self.steps.max(1) as f64).sqrt()
    }

    /// RMS of `dw` in rad/s.
    pub fn rms_w(&self) -> f64 {
        (self.sq_w / self.steps.max(1) as f64).sqrt()
    }

    /// Fraction of steps differing by more than 5 % of the range.
    pub fn frac_over_5pct(&self) -> f64 {
        self.over_5pct as f64 / self.steps.max(1) as f64
    }

    /// Adds one step's normalised actions.
    pub fn add(&mut self, file: [f32; 2], float: [f32; 2], arch: &Arch) {
        let da0 = (file[0] as f64 - float[0] as f64).abs();
        let da1 = (file[1] as f64 - float[1] as f64).abs();
        let dv = da0 * 0.5 * arch.v_max as f64;
        let dw = da1 * arch.w_max as f64;
        self.max_v = self.max_v.max(dv);
        self.max_w = self.max_w.max(dw);
        self.sq_v += dv * dv;
        self.sq_w += dw * dw;
        self.over_5pct += usize::from(differs_5pct(file, float));
        self.steps += 1;
    }
}

/// Does either normalised action component differ by more than 5 % of its range (0.1)?
pub fn differs_5pct(a: [f32; 2], b: [f32; 2]) -> bool {
    (a[0] - b[0]).abs() > 0.1 || (a[1] - b[1]).abs() > 0.1
}

/// How the recurrent state's error evolves along the sequences.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Drift {
    /// Per step index `t`: sum of squared `h` differences over sequences.
    pub sq_err: Vec<f64>,
    /// Per step index: sum of squared float `h`.
    pub sq_ref: Vec<f64>,
    /// Per step index: largest absolute `h` difference.
    pub max_abs: Vec<f64>,
}

impl Drift {
    fn add(&mut self, t: usize, file: &[f32], float: &[f32]) {
        if self.sq_err.len() <= t {
            self.sq_err.resize(t + 1, 0.0);
            self.sq_ref.resize(t + 1, 0.0);
            self.max_abs.resize(t + 1, 0.0);
        }
        for (&a, &b) in file.iter().zip(float) {
            let d = a as f64 - b as f64;
            self.sq_err[t] += d * d;
            self.sq_ref[t] += b as f64 * b as f64;
            self.max_abs[t] = self.max_abs[t].max(d.abs());
        }
    }

    /// Relative RMS error of `h` over step indices `from..to` (clipped to the data).
    pub fn rel_rms(&self, from: usize, to: usize) -> Option<f64> {
        let to = to.min(self.sq_err.len());
        if from >= to {
            return None;
        }
        let e: f64 = self.sq_err[from..to].iter().sum();
        let r: f64 = self.sq_ref[from..to].iter().sum();
        Some(ratio(e, r).sqrt())
    }

    /// Largest absolute error of `h` over step indices `from..to`.
    pub fn max_abs(&self, from: usize, to: usize) -> Option<f64> {
        let to = to.min(self.max_abs.len());
        (from < to).then(|| self.max_abs[from..to].iter().cloned().fold(0.0, f64::max))
    }

    /// Number of step indices seen (the longest sequence).
    pub fn len(&self) -> usize {
        self.sq_err.len()
    }

    /// No steps seen.
    pub fn is_empty(&self) -> bool {
        self.sq_err.is_empty()
    }
}

/// The result of one verification run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Verification {
    /// Embedding `e`.
    pub embed: LayerError,
    /// Recurrent state `h` read by each step.
    pub h: LayerError,
    /// Posterior mean `z`.
    pub z: LayerError,
    /// Normalised action.
    pub action: LayerError,
    /// Commands in m/s and rad/s.
    pub command: ActionError,
    /// Error of `h` by step index.
    pub drift: Drift,
    /// Sequences run.
    pub sequences: usize,
    /// Steps run in total.
    pub steps: usize,
}

impl Verification {
    /// The four layer outputs with their names.
    pub fn layers(&self) -> [(&'static str, &LayerError); 4] {
        [
            ("embed e", &self.embed),
            ("state h", &self.h),
            ("latent z", &self.z),
            ("action a", &self.action),
        ]
    }

    /// The largest relative max error over the four layers.
    pub fn worst_rel_max(&self) -> f64 {
        self.layers()
            .iter()
            .map(|(_, l)| l.rel_max())
            .fold(0.0, f64::max)
    }
}

/// Runs `float` and the model file `bytes` through vxs-runtime on every sequence and compares
/// them step by step.
pub fn verify(
    float: &mut LearnedPolicy,
    bytes: &[u8],
    sequences: &[Sequence],
) -> Result<Verification, ExportError> {
    let aligned = AlignedBytes::from_slice(bytes);
    let model = Model::from_bytes(&aligned).map_err(|err| ExportError::Model {
        what: "exported file".into(),
        err,
    })?;
    let arch = *model.arch();
    if arch != *float.arch() {
        return Err(ExportError::Usage(
            "the model file and the checkpoint have different architectures".into(),
        ));
    }
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut rt = Policy::new(&model, &mut ws).map_err(|err| ExportError::Model {
        what: "workspace".into(),
        err,
    })?;
    let mut v = Verification::default();
    for seq in sequences {
        float.reset(0);
        rt.reset();
        for (t, scan) in seq.iter().enumerate() {
            let h_before = rt.deter().to_vec();
            // Calibration sequences hold scans only; a map model reads them along a
            // synthetic slow drive (the same poses for both sides). `compare` checks the
            // closed loop with the simulator's odometry.
            let odom = synthetic_odom(t);
            let want = float.step_trace(scan, Some(&odom))?;
            let got = rt
                .step(scan, Some(&pose2(&odom)))
                .map_err(|err| ExportError::Model {
                    what: format!("step {t}"),
                    err,
                })?;
            v.embed.add(rt.embedding(), &want.embed);
            v.h.add(&h_before, &want.h);
            v.z.add(rt.latent(), &want.z);
            v.action.add(&got.normalized, &want.action);
            let fa = [
                want.action.first().copied().unwrap_or(0.0),
                want.action.get(1).copied().unwrap_or(0.0),
            ];
            v.command.add(got.normalized, fa, &arch);
            v.drift.add(t, &h_before, &want.h);
            v.steps += 1;
        }
        v.sequences += 1;
    }
    Ok(v)
}

/// The odometry pose of step `t` on the synthetic drive `verify` feeds map models: 5 cm
/// forward per step, turning 0.01 rad per step.
fn synthetic_odom(t: usize) -> vxs_trainer::sim::Pose {
    let mut p = vxs_trainer::sim::Pose::default();
    for _ in 0..t {
        p = p.integrate(0.5, 0.1, 0.1);
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_errors_and_command_units() {
        let mut l = LayerError::default();
        l.add(&[1.0, 2.0, -1.0], &[1.0, 2.5, -2.0]);
        assert!((l.max_abs - 1.0).abs() < 1e-12);
        assert!((l.rel_max() - 0.4).abs() < 1e-12); // 1 / 2.5
                                                    // sqrt((0 + 0.25 + 1) / (1 + 6.25 + 4))
        assert!((l.rel_rms() - (1.25f64 / 11.25).sqrt()).abs() < 1e-12);
        assert_eq!(LayerError::default().rel_max(), 0.0);

        let arch = Arch::TINY; // v_max 0.5, w_max 1
        let mut c = ActionError::default();
        c.add([0.2, 0.0], [0.0, 0.05], &arch);
        assert!((c.max_v - 0.05).abs() < 1e-7, "{}", c.max_v);
        assert!((c.max_w - 0.05).abs() < 1e-7);
        assert_eq!(c.over_5pct, 1); // 0.2 > 0.1 on a0
        c.add([0.0, 0.0], [0.09, -0.09], &arch);
        assert_eq!(c.over_5pct, 1);
        assert!((c.frac_over_5pct() - 0.5).abs() < 1e-12);

        let mut d = Drift::default();
        d.add(0, &[0.0], &[0.0]);
        d.add(3, &[1.1], &[1.0]);
        assert_eq!(d.len(), 4);
        assert!((d.rel_rms(1, 10).unwrap() - 0.1).abs() < 1e-6);
        assert_eq!(d.rel_rms(10, 20), None);
    }
}
