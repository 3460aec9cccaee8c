//! The efficiency suite: learning curves from the runs' `log.jsonl`, random walk on each
//! run's own evaluation episodes, `efficiency.md` / `.json` / `.png`.

use std::path::PathBuf;

use super::runner::Runner;
use super::{err, io};
use crate::cli::CliError;
use crate::experiment::{self as ex, AgentSpec, Curve, Learner, Suite};
use crate::sim::BuiltinEnv;

impl Runner<'_> {
    /// Random walk's mean return on the episodes the periodic evaluations of run
    /// `spec`/`seed` use (its training env, one episode per seed, as `vxs eval --policy
    /// random --episodes 1 --seed S` runs it), and those seeds.
    fn random_walk_on_eval_episodes(
        &self,
        spec: &'static AgentSpec,
        seed: u64,
    ) -> Result<(f64, Vec<u64>), CliError> {
        let targs = self.train_request(spec, seed).args(false);
        let cfg = crate::cli::train::fresh_config(&targs)?;
        let seeds = if spec.base == Learner::Dreamer {
            crate::agent::train::eval_episode_seeds(cfg.seed, cfg.agent.eval_episodes)
        } else {
            crate::baselines::train::eval_episode_seeds(cfg.off_policy.eval_episodes)
        };
        let mut env = targs.env.build()?;
        let mut walk = crate::trained::policy_from_spec("random")?;
        let mut sum = 0.0;
        for &s in &seeds {
            sum += crate::cli::eval::run_episode(&mut env, walk.as_mut(), s)?
                .0
                .ret;
        }
        Ok((sum / seeds.len() as f64, seeds))
    }

    pub fn efficiency_suite(&mut self) -> Result<(), CliError> {
        let specs = self.train_suite(Suite::Efficiency)?;
        let target = match self.a.target_return {
            Some(t) => Some((t, "--target-return".to_string())),
            None => self
                .explorer_row("random", BuiltinEnv::Complex, None)?
                .map(|r| {
                    (
                        r.stats.ret.mean,
                        format!(
                            "random walk's mean test return on Complex ({} episodes)",
                            r.stats.episodes
                        ),
                    )
                }),
        };
        let mut curves: Vec<Curve> = vec![];
        let mut rw_seeds = serde_json::Map::new();
        let mut queued_any = false;
        for s in &specs {
            let mut seeds = vec![];
            let (runs, queued) = self.runs_of(s)?;
            queued_any |= !queued.is_empty();
            if queued_any {
                continue;
            }
            for r in runs {
                let log = PathBuf::from(&r.dir).join("log.jsonl");
                let text = std::fs::read_to_string(&log).map_err(io(&log))?;
                let (rw, eps) = self.random_walk_on_eval_episodes(s, r.seed)?;
                rw_seeds.insert(r.name.clone(), eps.into());
                seeds.push(ex::SeedEvals {
                    seed: r.seed,
                    points: ex::parse_eval_log(&text),
                    random_walk: Some(rw),
                });
            }
            if !seeds.is_empty() {
                if let Some((t, _)) = &target {
                    curves.push(Curve::new(s.name, s.label, seeds, *t));
                }
            }
        }
        let Some((target, source)) = target.filter(|_| !queued_any) else {
            // Waiting for jobs: `finish` says so and writes nothing.
            return self.finish(Suite::Efficiency, "", "", "", &specs, Default::default());
        };
        let intro = format!(
            "Target return {target:.1} ({source}). Curves: the periodic evaluations each run logs \
             during training (`kind: eval` in its log.jsonl: deterministic policy on Complex, on \
             the run's own evaluation episodes, `agent.eval_every` / `off_policy.eval_every` \
             apart with that many episodes: these differ between DREAMer-VXS and SAC/TD3, and \
             some episodes are far easier than others). So each run's evaluation episodes are \
             also replayed with random walk (`vxs eval --policy random --episodes 1 --seed S` \
             for each seed S in the JSON's `random_walk_seeds`): the second table and the lower \
             panel compare every agent with random walk on the episodes it was evaluated on. \
             \"Env steps to reach\" is the first evaluation at or above the target.\n\n"
        );
        let table = format!(
            "{}\n![return against env steps](efficiency.png)\n",
            ex::efficiency_markdown(&curves, target)
        );
        let png = self.a.out.join("efficiency.png");
        ex::efficiency_png(&curves, target, &format!("target {target:.1}"), &png).map_err(err)?;
        let mut x = serde_json::Map::new();
        x.insert("target_return".into(), target.into());
        x.insert("target_source".into(), source.into());
        x.insert("random_walk_seeds".into(), rw_seeds.into());
        x.insert("figure".into(), png.display().to_string().into());
        x.insert(
            "curves".into(),
            serde_json::to_value(&curves).unwrap_or_default(),
        );
        self.finish(
            Suite::Efficiency,
            "Sample efficiency",
            &intro,
            &table,
            &specs,
            x,
        )
    }
}
