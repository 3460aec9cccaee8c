//! `--policy checkpoint:DIR` for a SAC or TD3 run: the trained encoder and actor, run
//! deterministically (`tanh(mean)` for SAC, `tanh(mu)` for TD3) on one scan at a time. The
//! critics and targets in the checkpoint are not loaded.

use crate::baselines::{detect, Algo, SacActor, Td3Actor};
use crate::checkpoint::checkpoint_dir;
use crate::checkpoint::Checkpoint;
use crate::policy::learned::{command, observation, robot_map_for};
use crate::policy::{Policy, PolicyContext, PolicyError};
use crate::sim::{Pose, RobotMap, Scan};
use crate::wm::{conv_op, Encoder};
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use std::path::Path;
use vxs_runtime::Arch;

enum Head {
    Sac(SacActor),
    Td3(Td3Actor),
}

/// A trained SAC/TD3 actor as a [`Policy`].
pub struct BaselinePolicy {
    name: String,
    algo: Algo,
    arch: Arch,
    enc: Encoder,
    head: Head,
    map: Option<RobotMap>,
}

fn failed(e: impl std::fmt::Display) -> PolicyError {
    PolicyError::Failed(e.to_string())
}

impl BaselinePolicy {
    /// Loads the encoder and actor of the SAC/TD3 checkpoint in `dir` (or `dir/checkpoint`).
    pub fn load(dir: &Path) -> Result<Self, PolicyError> {
        let cdir = checkpoint_dir(dir);
        let algo = detect(dir)
            .ok_or_else(|| failed(format!("{}: not a SAC or TD3 checkpoint", cdir.display())))?;
        let ck = Checkpoint::load_weights(&cdir, &Device::Cpu)
            .map_err(|e| failed(format!("{}: {e}", cdir.display())))?;
        let arch = ck.meta.arch;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu).pp(algo.name());
        let ops = conv_op(ck.config.world_model.conv_op);
        let enc = Encoder::new(&arch, ops, vb.pp("enc")).map_err(failed)?;
        let head = match algo {
            Algo::Sac => {
                Head::Sac(SacActor::new(&arch, &ck.config.sac, vb.pp("actor")).map_err(failed)?)
            }
            Algo::Td3 => Head::Td3(Td3Actor::new(&arch, vb.pp("actor")).map_err(failed)?),
        };
        ck.apply_weights_subset(&varmap)
            .map_err(|e| failed(format!("{}: {e}", cdir.display())))?;
        let name = format!(
            "{}:{}",
            algo.name(),
            dir.file_name().unwrap_or_default().to_string_lossy()
        );
        Ok(Self {
            name,
            algo,
            arch,
            enc,
            head,
            map: robot_map_for(&arch),
        })
    }

    /// Which baseline.
    pub fn algo(&self) -> Algo {
        self.algo
    }

    /// The normalised action `[-1, 1]^2` for a scan in metres seen from the odometry pose
    /// `odom` (needed when the model reads the map).
    pub fn action(&mut self, scan: &[f32], odom: Option<&Pose>) -> candle_core::Result<[f32; 2]> {
        let o = observation(&self.arch, &mut self.map, scan, odom)?;
        let e = self.enc.forward(&Tensor::from_vec(
            o,
            (1, self.arch.obs_len()),
            &Device::Cpu,
        )?)?;
        let a = match &self.head {
            Head::Sac(h) => h.mode(&e)?,
            Head::Td3(h) => h.forward(&e)?,
        };
        let v: Vec<f32> = a.flatten_all()?.to_vec1()?;
        Ok([v[0], v[1]])
    }
}

impl Policy for BaselinePolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn reset(&mut self, _seed: u64) {
        if let Some(m) = self.map.as_mut() {
            m.reset();
        }
    }

    fn act(&mut self, obs: &Scan, ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        let a = self.action(&obs[..], Some(&ctx.odom)).map_err(failed)?;
        Ok(command(&a, &self.arch))
    }
}

/// `checkpoint:DIR` for a SAC or TD3 run as a boxed policy.
pub fn load_policy(dir: &Path) -> Result<Box<dyn Policy>, PolicyError> {
    Ok(Box::new(BaselinePolicy::load(dir)?))
}
