//! Checkpoint -> `ModelWriter`: picks the tensors the runtime needs by their names in
//! `docs/tensor-names.md`, checks their shapes against the checkpoint's `Arch`, and chooses a
//! precision per weight matrix. Layout conversion and quantisation are the writer's job.

use crate::error::ExportError;
use crate::plan::PrecisionPlan;
use candle_core::{DType, Device};
use std::path::{Path, PathBuf};
use vxs_runtime::{tensor_specs, Arch, Heads, ModelWriter};
use vxs_trainer::checkpoint::checkpoint_dir;
use vxs_trainer::checkpoint::Checkpoint;
use vxs_trainer::config::Config;

/// Which optional heads go into the file (`--heads`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeadSet {
    /// Encoder, posterior, GRU and actor only: the smallest file.
    Policy,
    /// Plus the prior, for the surprise signal.
    PolicyPrior,
    /// Plus prior, reward and continue heads, for surprise and the imagined look-ahead.
    All,
}

impl HeadSet {
    /// The runtime's flags.
    pub fn heads(self) -> Heads {
        match self {
            HeadSet::Policy => Heads::NONE,
            HeadSet::PolicyPrior => Heads {
                prior: true,
                ..Heads::NONE
            },
            HeadSet::All => Heads::ALL,
        }
    }
}

impl std::str::FromStr for HeadSet {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "policy" => Ok(HeadSet::Policy),
            "policy+prior" => Ok(HeadSet::PolicyPrior),
            "all" => Ok(HeadSet::All),
            _ => Err(format!(
                "unknown heads '{s}' (expected policy, policy+prior or all)"
            )),
        }
    }
}

/// A checkpoint's weights, gathered for export.
pub struct Source {
    /// The directory holding `checkpoint.json`.
    pub dir: PathBuf,
    /// The run configuration saved with it.
    pub config: Config,
    /// Every weight the file needs, PyTorch layout, flattened, in `tensor_specs` order.
    pub tensors: Vec<(String, Vec<usize>, Vec<f32>)>,
    /// The optional heads.
    pub heads: Heads,
}

impl Source {
    /// The network.
    pub fn arch(&self) -> &Arch {
        &self.config.arch
    }
}

/// Reads the checkpoint in `dir` (or `dir/checkpoint`) and collects what a file with `heads`
/// needs. Refuses architectures the runtime cannot run: the no-recurrent-state ablation (the
/// runtime always runs the GRU), and the prior of the deterministic ablation (whose std is
/// fixed at 1, while the runtime's surprise uses `softplus(.) + min_std`).
pub fn read_checkpoint(dir: &Path, heads: HeadSet) -> Result<Source, ExportError> {
    let cdir = checkpoint_dir(dir);
    if !cdir.join("checkpoint.json").is_file() {
        return Err(ExportError::MissingCheckpoint(dir.to_path_buf()));
    }
    let ck = Checkpoint::load_weights(&cdir, &Device::Cpu)?;
    let wm = &ck.config.world_model;
    if wm.no_recurrent {
        return Err(ExportError::Unsupported(
            "the checkpoint is the no-recurrent-state ablation (h = MLP(z, a), `trans.*`); \
             the runtime only runs the GRU recurrence"
                .into(),
        ));
    }
    let heads = heads.heads();
    if wm.deterministic && heads.prior {
        return Err(ExportError::Unsupported(
            "the deterministic ablation fixes the latent std at 1, so the runtime's surprise \
             (softplus std) would be wrong; export with --heads policy"
                .into(),
        ));
    }
    let arch = ck.meta.arch;
    arch.validate()
        .map_err(|e| ExportError::Unsupported(format!("{e:?}")))?;
    if arch.enc_kernels.iter().any(|k| k % 2 == 0) {
        return Err(ExportError::Unsupported(
            "even encoder kernels (the runtime's circular conv needs odd kernels)".into(),
        ));
    }
    if !ck.weights.keys().any(|k| k.starts_with("actor.")) {
        return Err(ExportError::Weights(
            "the checkpoint has no actor (a world-model-only run?)".into(),
        ));
    }
    let mut tensors = Vec::new();
    for (name, shape) in tensor_specs(&arch, heads) {
        let t = ck
            .weights
            .get(&name)
            .ok_or_else(|| ExportError::Weights(format!("no weight `{name}`")))?;
        if t.dims() != shape.as_slice() {
            return Err(ExportError::Weights(format!(
                "`{name}` has shape {:?}, the architecture needs {shape:?}",
                t.dims()
            )));
        }
        let data: Vec<f32> = t.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(ExportError::Weights(format!(
                "`{name}` holds a non-finite value at index {i} (a diverged run?)"
            )));
        }
        tensors.push((name, shape, data));
    }
    Ok(Source {
        dir: cdir,
        config: ck.config,
        tensors,
        heads,
    })
}

/// A writer holding `src`'s tensors at the precisions of `plan`.
pub fn writer(src: &Source, plan: &PrecisionPlan) -> Result<ModelWriter, ExportError> {
    let mut w = ModelWriter::new(*src.arch(), src.heads)?;
    w.set_precision(plan.base);
    for (name, shape, data) in &src.tensors {
        w.insert(name, shape, data.clone())?;
        if shape.len() > 1 {
            w.set_tensor_precision(name, plan.precision_of(name));
        }
    }
    Ok(w)
}
