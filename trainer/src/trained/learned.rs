//! `--policy checkpoint:DIR`: the trainer's actor run deterministically in candle, one scan
//! at a time, exactly as the robot runs it (docs/tensor-names.md, "one policy step"):
//! encode, posterior mean, `tanh(actor mean)`, then the GRU update with that action.
//!
//! This is the float reference the exporter checks quantised files against.

use crate::agent::Actor;
use crate::checkpoint::checkpoint_dir;
use crate::checkpoint::Checkpoint;
use crate::config::Config;
use crate::policy::learned::{command, observation, robot_map_for};
use crate::policy::{Policy, PolicyContext, PolicyError};
use crate::sim::{Pose, RobotMap, Scan};
use crate::wm::{RssmState, WorldModel};
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use std::path::Path;
use vxs_runtime::Arch;

/// What one deterministic step computed (for comparisons against the runtime).
#[derive(Clone, Debug)]
pub struct StepTrace {
    /// Embedding `e_t` `[embed]`.
    pub embed: Vec<f32>,
    /// Deterministic state `h_t` the step read `[deter]`.
    pub h: Vec<f32>,
    /// Posterior mean `z_t` `[stoch]`.
    pub z: Vec<f32>,
    /// Normalised action `tanh(mean)` `[action]`.
    pub action: Vec<f32>,
}

/// A trained actor with its world model's encoder and RSSM.
pub struct LearnedPolicy {
    name: String,
    arch: Arch,
    config: Config,
    wm: WorldModel,
    actor: Actor,
    varmap: VarMap,
    state: Option<(RssmState, Tensor)>,
    map: Option<RobotMap>,
}

fn failed(e: impl std::fmt::Display) -> PolicyError {
    PolicyError::Failed(e.to_string())
}

impl LearnedPolicy {
    /// Loads the actor, encoder and RSSM from the checkpoint in `dir` (or `dir/checkpoint`).
    pub fn load(dir: &Path) -> Result<Self, PolicyError> {
        let dev = Device::Cpu;
        let cdir = checkpoint_dir(dir);
        let ck = Checkpoint::load_weights(&cdir, &dev)
            .map_err(|e| failed(format!("{}: {e}", cdir.display())))?;
        if !ck.weights.keys().any(|k| k.starts_with("actor.")) {
            return Err(failed(format!(
                "{}: the checkpoint has no actor (a world-model-only run?)",
                cdir.display()
            )));
        }
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
        let arch = ck.meta.arch;
        let wm = WorldModel::new(&arch, &ck.config.world_model, vb.clone()).map_err(failed)?;
        let ops = crate::wm::conv_op(ck.config.world_model.conv_op);
        let actor = Actor::new(&arch, vb.pp("actor"))
            .map_err(failed)?
            .with_ops(ops);
        ck.apply_weights_subset(&varmap)
            .map_err(|e| failed(format!("{}: {e}", cdir.display())))?;
        let name = format!(
            "checkpoint:{}",
            dir.file_name().unwrap_or_default().to_string_lossy()
        );
        Ok(Self {
            name,
            arch,
            config: ck.config,
            wm,
            actor,
            varmap,
            state: None,
            map: robot_map_for(&arch),
        })
    }

    /// The architecture.
    pub fn arch(&self) -> &Arch {
        &self.arch
    }

    /// The run configuration saved with the checkpoint.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The world model (encoder, RSSM, heads).
    pub fn world_model(&self) -> &WorldModel {
        &self.wm
    }

    /// The actor.
    pub fn actor(&self) -> &Actor {
        &self.actor
    }

    /// Every loaded parameter by name (world model and actor).
    pub fn varmap(&self) -> &VarMap {
        &self.varmap
    }

    /// One deterministic step on a scan in metres seen from the odometry pose `odom`
    /// (needed when the model reads the map, ignored otherwise): returns the normalised
    /// action and what the step computed. The first step after [`Policy::reset`] starts
    /// from `h = 0` and an empty map.
    pub fn step_trace(
        &mut self,
        scan: &[f32],
        odom: Option<&Pose>,
    ) -> candle_core::Result<StepTrace> {
        let o = observation(&self.arch, &mut self.map, scan, odom)?;
        let scan_obs = self
            .arch
            .shield
            .then(|| o[..self.arch.beams as usize].to_vec());
        let dev = self.wm.device().clone();
        let o = Tensor::from_vec(o, (1, self.arch.obs_len()), &dev)?;
        let e = self.wm.encode(&o)?;
        let rssm = self.wm.rssm();
        let h = match &self.state {
            None => self.wm.initial(1)?.h,
            Some((prev, a)) => rssm.deter_step(prev, a)?,
        };
        let z = rssm.posterior(&h, &e)?.mean;
        let state = RssmState { h, z };
        let mut a = self.actor.mode(&state.feat()?)?;
        if let Some(scan_obs) = scan_obs {
            let v = a.flatten_all()?.to_vec1::<f32>()?;
            let capped = vxs_runtime::shield::apply(&scan_obs, [v[0], v[1]], &self.arch);
            a = Tensor::from_vec(capped.to_vec(), (1, 2), &dev)?;
        }
        let row = |t: &Tensor| -> candle_core::Result<Vec<f32>> { t.flatten_all()?.to_vec1() };
        let trace = StepTrace {
            embed: row(&e)?,
            h: row(&state.h)?,
            z: row(&state.z)?,
            action: row(&a)?,
        };
        self.state = Some((state, a));
        Ok(trace)
    }
}

impl Policy for LearnedPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn reset(&mut self, _seed: u64) {
        self.state = None;
        if let Some(m) = self.map.as_mut() {
            m.reset();
        }
    }

    fn act(&mut self, obs: &Scan, ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        let t = self.step_trace(&obs[..], Some(&ctx.odom)).map_err(failed)?;
        Ok(command(&t.action, &self.arch))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checkpoint::{Counters, SaveRequest};
    use crate::nn::{he_init, Adam};
    use crate::rng::seeded;

    #[test]
    fn loads_a_saved_actor_and_replays_the_same_actions_after_reset() {
        let dev = Device::Cpu;
        let config = Config::preset("debug").unwrap();
        let arch = config.arch;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
        WorldModel::new(&arch, &config.world_model, vb.clone()).unwrap();
        Actor::new(&arch, vb.pp("actor")).unwrap();
        crate::agent::Critic::new(&arch, vb.pp("critic")).unwrap();
        let mut rng = seeded(5);
        he_init(&varmap, &mut rng).unwrap();
        let adam = Adam::new(&varmap, config.world_model.adam).unwrap();
        let dir = std::env::temp_dir().join(format!("vxs-learned-{}", std::process::id()));
        let ck = dir.join("checkpoint");
        std::fs::create_dir_all(&ck).unwrap();
        Checkpoint::save(
            &ck,
            &SaveRequest {
                config: &config,
                varmap: &varmap,
                adam: &adam,
                replay: None,
                counters: Counters::default(),
                rng: &rng,
            },
        )
        .unwrap();
        let mut p = LearnedPolicy::load(&dir).unwrap();
        let scans: Vec<Vec<f32>> = (0..5)
            .map(|k| {
                (0..360)
                    .map(|i| 0.5 + ((i * 7 + k * 13) % 45) as f32 * 0.1)
                    .collect()
            })
            .collect();
        let run = |p: &mut LearnedPolicy| -> Vec<Vec<f32>> {
            p.reset(0);
            scans
                .iter()
                .map(|s| p.step_trace(s, None).unwrap().action)
                .collect()
        };
        let a = run(&mut p);
        let b = run(&mut p);
        assert_eq!(a, b);
        assert!(a.iter().flatten().all(|x| x.is_finite() && x.abs() <= 1.0));
        // The recurrent state matters: the same scan after different histories differs.
        p.reset(0);
        let first = p.step_trace(&scans[4], None).unwrap().action;
        assert_ne!(first, a[4]);
        assert!(p.step_trace(&[1.0; 10], None).is_err());
        let _ = std::fs::remove_dir_all(&dir);

        // A world-model-only checkpoint is refused with a clear message.
        let wm_only = VarMap::new();
        WorldModel::new(
            &arch,
            &config.world_model,
            VarBuilder::from_varmap(&wm_only, DType::F32, &dev),
        )
        .unwrap();
        let adam = Adam::new(&wm_only, config.world_model.adam).unwrap();
        std::fs::create_dir_all(&dir).unwrap();
        Checkpoint::save(
            &dir,
            &SaveRequest {
                config: &config,
                varmap: &wm_only,
                adam: &adam,
                replay: None,
                counters: Counters::default(),
                rng: &rng,
            },
        )
        .unwrap();
        let err = LearnedPolicy::load(&dir).err().unwrap().to_string();
        assert!(err.contains("no actor"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
