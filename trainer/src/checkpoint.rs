//! Checkpoints: a directory holding the weights, optimiser state and replay buffer, committed
//! by one small JSON file.
//!
//! Layout of `DIR/`:
//! - `checkpoint.json`: [`CheckpointMeta`] (format, architecture, preset, counters, RNG
//!   position, optimiser step count, and the name, size and FNV-1a hash of every data file);
//! - `config.toml`: the resolved run configuration;
//! - `model.gN.safetensors` (names of `docs/tensor-names.md`), `optim.gN.safetensors` (`m.*`,
//!   `v.*`), `replay.gN.bin` (optional), where `N` is the save generation.
//!
//! Saving writes the new generation's data files, then replaces `checkpoint.json` by rename,
//! then deletes the older generation: a crash at any point leaves a consistent checkpoint.
//! Loading checks every size and hash, so a truncated or altered file is reported, not used.

use crate::config::{Config, ConfigError};
use crate::nn::Adam;
use crate::replay::{Replay, ReplayError};
use crate::rng::{Rng, RngState};
use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use vxs_runtime::Arch;

/// Version of the checkpoint layout.
pub const FORMAT: u32 = 1;
const META: &str = "checkpoint.json";
const CONFIG: &str = "config.toml";

/// Why a checkpoint cannot be written or used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// A file could not be read or written.
    #[error("checkpoint {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file is damaged, incomplete or not what `checkpoint.json` records.
    #[error("checkpoint {path} is corrupt: {why}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// The checkpoint does not fit the model it is loaded into.
    #[error("checkpoint does not match the model: {0}")]
    Mismatch(String),
    /// The saved configuration is invalid.
    #[error("checkpoint config: {0}")]
    Config(#[from] ConfigError),
    /// The saved replay buffer is invalid.
    #[error("checkpoint replay: {0}")]
    Replay(#[from] ReplayError),
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// The directory holding `checkpoint.json`: `dir` itself or `dir/checkpoint` (a `vxs train`
/// run directory).
pub fn checkpoint_dir(dir: &Path) -> PathBuf {
    if dir.join("checkpoint.json").is_file() {
        dir.to_path_buf()
    } else {
        dir.join("checkpoint")
    }
}

/// Progress counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Environment steps taken.
    pub env_steps: u64,
    /// World-model updates applied.
    pub updates: u64,
    /// Episodes (or episode pieces) added to the replay buffer.
    pub episodes: u64,
    /// Updates skipped because the loss or a gradient was not finite.
    pub nonfinite_skips: u64,
}

/// Size and hash of a data file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileDigest {
    /// File name inside the checkpoint directory.
    pub name: String,
    /// Length in bytes.
    pub bytes: u64,
    /// FNV-1a 64-bit hash, hex.
    pub fnv64: String,
}

/// The contents of `checkpoint.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// [`FORMAT`].
    pub format: u32,
    /// Save generation (names the data files).
    pub generation: u64,
    /// Architecture of the saved model.
    pub arch: Arch,
    /// Preset the run was resolved from.
    pub preset: String,
    /// Progress counters.
    pub counters: Counters,
    /// Position of the run's RNG.
    pub rng: RngState,
    /// Optimiser updates applied (Adam's bias-correction step).
    pub adam_steps: u64,
    /// Weights.
    pub model: FileDigest,
    /// Optimiser moments.
    pub optim: FileDigest,
    /// Replay buffer, if saved.
    pub replay: Option<FileDigest>,
    /// Update counts of further optimisers saved with [`Checkpoint::save_with`] (e.g. the
    /// agent's `actor` and `critic`); their moments share the optim file (parameter names
    /// are disjoint). Empty in world-model-only checkpoints.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub extra_adam_steps: BTreeMap<String, u64>,
    /// Further run state a trainer needs to continue exactly (e.g. the agent's return scale).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extra_state: Option<serde_json::Value>,
}

/// What a run saves.
pub struct SaveRequest<'a> {
    /// The resolved configuration.
    pub config: &'a Config,
    /// All parameters.
    pub varmap: &'a VarMap,
    /// The optimiser.
    pub adam: &'a Adam,
    /// The replay buffer, if it is to be saved.
    pub replay: Option<&'a Replay>,
    /// Progress counters.
    pub counters: Counters,
    /// The run's RNG.
    pub rng: &'a Rng,
}

/// A checkpoint read from disk, verified.
pub struct Checkpoint {
    /// `checkpoint.json`.
    pub meta: CheckpointMeta,
    /// `config.toml`.
    pub config: Config,
    /// Weights by name.
    pub weights: HashMap<String, Tensor>,
    /// Optimiser moments by name.
    pub optim: HashMap<String, Tensor>,
    /// Replay buffer, if saved.
    pub replay: Option<Replay>,
}

fn fnv64(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `dir/name` through a temporary file and a rename.
fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> Result<FileDigest, CheckpointError> {
    let tmp = dir.join(format!(".{name}.tmp"));
    let dst = dir.join(name);
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &dst).map_err(io(&dst))?;
    Ok(FileDigest {
        name: name.into(),
        bytes: bytes.len() as u64,
        fnv64: fnv64(bytes),
    })
}

fn tensors_bytes(map: &HashMap<String, Tensor>) -> Result<Vec<u8>, CheckpointError> {
    let views: Vec<(String, Tensor)> = map.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    safetensors::serialize(views, None)
        .map_err(|e| CheckpointError::Candle(candle_core::Error::wrap(e)))
}

fn read_verified(dir: &Path, d: &FileDigest) -> Result<Vec<u8>, CheckpointError> {
    let path = dir.join(&d.name);
    if d.name.contains('/') || d.name.contains("..") {
        return Err(CheckpointError::Corrupt {
            path,
            why: "bad file name".into(),
        });
    }
    let bytes = std::fs::read(&path).map_err(io(&path))?;
    if bytes.len() as u64 != d.bytes || fnv64(&bytes) != d.fnv64 {
        return Err(CheckpointError::Corrupt {
            path,
            why: format!("size or hash differs from {META} (truncated or modified)"),
        });
    }
    Ok(bytes)
}

fn var_tensors(varmap: &VarMap) -> Result<HashMap<String, Tensor>, CheckpointError> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::msg("poisoned varmap"))?;
    Ok(data
        .iter()
        .map(|(k, v)| (k.clone(), v.as_detached_tensor()))
        .collect())
}

impl Checkpoint {
    /// Reads only `DIR/checkpoint.json`.
    pub fn read_meta(dir: &Path) -> Result<CheckpointMeta, CheckpointError> {
        let path = dir.join(META);
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let meta: CheckpointMeta =
            serde_json::from_str(&text).map_err(|e| CheckpointError::Corrupt {
                path: path.clone(),
                why: e.to_string(),
            })?;
        if meta.format != FORMAT {
            return Err(CheckpointError::Corrupt {
                path,
                why: format!("format {} (this build reads {FORMAT})", meta.format),
            });
        }
        Ok(meta)
    }

    /// Saves a checkpoint into `dir` (created if missing), atomically.
    pub fn save(dir: &Path, req: &SaveRequest) -> Result<CheckpointMeta, CheckpointError> {
        Self::save_with(dir, req, &[], None)
    }

    /// [`Checkpoint::save`] plus further named optimisers (over parameters disjoint from
    /// `req.adam`'s) and trainer state, restored by [`Checkpoint::apply_optim_named`] and
    /// read back from [`CheckpointMeta::extra_state`].
    pub fn save_with(
        dir: &Path,
        req: &SaveRequest,
        extra: &[(&str, &Adam)],
        extra_state: Option<serde_json::Value>,
    ) -> Result<CheckpointMeta, CheckpointError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let mut moments = req.adam.state();
        let mut extra_adam_steps = BTreeMap::new();
        for (name, adam) in extra {
            for (k, v) in adam.state() {
                if moments.insert(k.clone(), v).is_some() {
                    return Err(CheckpointError::Mismatch(format!(
                        "optimiser `{name}` shares parameter moments `{k}` with another"
                    )));
                }
            }
            extra_adam_steps.insert(name.to_string(), adam.steps());
        }
        let generation = Self::read_meta(dir).map(|m| m.generation + 1).unwrap_or(1);
        let model = write_atomic(
            dir,
            &format!("model.g{generation}.safetensors"),
            &tensors_bytes(&var_tensors(req.varmap)?)?,
        )?;
        let optim = write_atomic(
            dir,
            &format!("optim.g{generation}.safetensors"),
            &tensors_bytes(&moments)?,
        )?;
        let replay = match req.replay {
            Some(r) => {
                let name = format!("replay.g{generation}.bin");
                let tmp = dir.join(format!(".{name}.tmp"));
                r.save(&tmp)?;
                let bytes = std::fs::read(&tmp).map_err(io(&tmp))?;
                std::fs::rename(&tmp, dir.join(&name)).map_err(io(dir))?;
                Some(FileDigest {
                    name,
                    bytes: bytes.len() as u64,
                    fnv64: fnv64(&bytes),
                })
            }
            None => None,
        };
        write_atomic(dir, CONFIG, req.config.to_toml().as_bytes())?;
        let meta = CheckpointMeta {
            format: FORMAT,
            generation,
            arch: req.config.arch,
            preset: req.config.preset.clone(),
            counters: req.counters,
            rng: RngState::capture(req.rng),
            adam_steps: req.adam.steps(),
            model,
            optim,
            replay,
            extra_adam_steps,
            extra_state,
        };
        let json = serde_json::to_string_pretty(&meta).map_err(candle_core::Error::wrap)?;
        write_atomic(dir, META, json.as_bytes())?;
        // The new generation is committed; older data files are garbage now.
        let keep: Vec<&str> = [Some(&meta.model), Some(&meta.optim), meta.replay.as_ref()]
            .into_iter()
            .flatten()
            .map(|d| d.name.as_str())
            .collect();
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let n = e.file_name().to_string_lossy().to_string();
                let ours = ["model.g", "optim.g", "replay.g"]
                    .iter()
                    .any(|p| n.starts_with(p));
                if ours && !keep.contains(&n.as_str()) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        Ok(meta)
    }

    /// Loads and verifies the checkpoint in `dir`.
    pub fn load(dir: &Path, device: &Device) -> Result<Self, CheckpointError> {
        Self::load_parts(dir, device, true)
    }

    /// Loads and verifies only what inference needs: `checkpoint.json`, `config.toml` and
    /// the weights (`optim` is left empty, `replay` is `None`).
    pub fn load_weights(dir: &Path, device: &Device) -> Result<Self, CheckpointError> {
        Self::load_parts(dir, device, false)
    }

    fn load_parts(dir: &Path, device: &Device, all: bool) -> Result<Self, CheckpointError> {
        let meta = Self::read_meta(dir)?;
        let cpath = dir.join(CONFIG);
        let config = Config::from_toml(&std::fs::read_to_string(&cpath).map_err(io(&cpath))?)?;
        if config.arch != meta.arch {
            return Err(CheckpointError::Mismatch(format!(
                "{CONFIG} and {META} disagree on the architecture"
            )));
        }
        let st = |d: &FileDigest| -> Result<HashMap<String, Tensor>, CheckpointError> {
            let bytes = read_verified(dir, d)?;
            candle_core::safetensors::load_buffer(&bytes, device).map_err(|e| {
                CheckpointError::Corrupt {
                    path: dir.join(&d.name),
                    why: e.to_string(),
                }
            })
        };
        let weights = st(&meta.model)?;
        if !all {
            return Ok(Self {
                meta,
                config,
                weights,
                optim: HashMap::new(),
                replay: None,
            });
        }
        let optim = st(&meta.optim)?;
        let replay = match &meta.replay {
            Some(d) => {
                read_verified(dir, d)?;
                Some(Replay::load(&dir.join(&d.name))?)
            }
            None => None,
        };
        Ok(Self {
            meta,
            config,
            weights,
            optim,
            replay,
        })
    }

    /// Copies the saved weights into `varmap`; every variable must be present with the same
    /// shape, and the checkpoint must hold no others.
    pub fn apply_weights(&self, varmap: &VarMap) -> Result<(), CheckpointError> {
        self.set_weights(varmap, false)
    }

    /// Copies the saved weights into every variable of `varmap` (shapes must match); saved
    /// weights the var map does not have are ignored (e.g. the critic when only the policy
    /// is built).
    pub fn apply_weights_subset(&self, varmap: &VarMap) -> Result<(), CheckpointError> {
        self.set_weights(varmap, true)
    }

    /// Checks every variable (and, unless `allow_extra`, that nothing else was saved)
    /// before changing any, so a mismatch leaves `varmap` as it was.
    fn set_weights(&self, varmap: &VarMap, allow_extra: bool) -> Result<(), CheckpointError> {
        let data = varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::msg("poisoned varmap"))?;
        for (name, var) in data.iter() {
            let t = self
                .weights
                .get(name)
                .ok_or_else(|| CheckpointError::Mismatch(format!("no weight `{name}`")))?;
            if t.shape() != var.shape() {
                return Err(CheckpointError::Mismatch(format!(
                    "weight `{name}` has shape {:?}, the model needs {:?}",
                    t.dims(),
                    var.dims()
                )));
            }
        }
        if !allow_extra {
            if let Some(extra) = self.weights.keys().find(|k| !data.contains_key(*k)) {
                return Err(CheckpointError::Mismatch(format!(
                    "unexpected weight `{extra}`"
                )));
            }
        }
        for (name, var) in data.iter() {
            var.set(&self.weights[name])?;
        }
        Ok(())
    }

    /// Restores the optimiser moments and step count.
    pub fn apply_optim(&self, adam: &mut Adam) -> Result<(), CheckpointError> {
        adam.load_state(&self.optim, self.meta.adam_steps)
            .map_err(|e| CheckpointError::Mismatch(e.to_string()))
    }

    /// Restores the moments and step count of the further optimiser `name` saved by
    /// [`Checkpoint::save_with`]; a checkpoint without it (e.g. world-model-only) is refused.
    pub fn apply_optim_named(&self, name: &str, adam: &mut Adam) -> Result<(), CheckpointError> {
        let steps = self.meta.extra_adam_steps.get(name).ok_or_else(|| {
            CheckpointError::Mismatch(format!(
                "no `{name}` optimiser state (a world-model-only checkpoint?)"
            ))
        })?;
        adam.load_state(&self.optim, *steps)
            .map_err(|e| CheckpointError::Mismatch(e.to_string()))
    }

    /// The run's RNG at the saved position.
    pub fn rng(&self) -> Result<Rng, CheckpointError> {
        self.meta
            .rng
            .restore()
            .ok_or_else(|| CheckpointError::Corrupt {
                path: PathBuf::from(META),
                why: "bad rng state".into(),
            })
    }

    /// The saved data files with their digests, for tools that read them directly.
    pub fn files(&self) -> BTreeMap<&str, &FileDigest> {
        let mut m = BTreeMap::new();
        m.insert("model", &self.meta.model);
        m.insert("optim", &self.meta.optim);
        if let Some(r) = &self.meta.replay {
            m.insert("replay", r);
        }
        m
    }
}
