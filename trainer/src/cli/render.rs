//! `vxs render`: one episode to a PNG.

use std::path::PathBuf;

use clap::Args;

use super::{CliError, EnvArgs, HygieneArgs};
use crate::episode::run_episode;
use crate::metrics::Summary;
use crate::render::render_png;
use crate::trained::policy_from_spec;

/// Arguments of `vxs render`.
#[derive(Debug, Clone, Args)]
pub struct RenderArgs {
    /// The world and its perturbations.
    #[command(flatten)]
    pub env: EnvArgs,
    /// Policy: random, wall or frontier.
    #[arg(long, default_value = "frontier")]
    pub policy: String,
    /// Episode seed (start pose, obstacles, noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output PNG.
    #[arg(long, default_value = "episode.png", value_name = "FILE.png")]
    pub out: PathBuf,
    /// Clean-up of a --map file.
    #[command(flatten)]
    pub hygiene: HygieneArgs,
}

/// Runs `vxs render`.
pub fn run(a: &RenderArgs) -> Result<(), CliError> {
    let mut env = a.env.build_with(&a.hygiene.hygiene())?;
    let mut policy = policy_from_spec(&a.policy)?;
    let (m, t) = run_episode(&mut env, policy.as_mut(), a.seed)?;
    let counts: Vec<u32> = env
        .explored()
        .explored()
        .iter()
        .map(|e| *e as u32)
        .collect();
    render_png(&a.out, env.map(), env.explored(), &counts, 1, &[t])?;
    let s = Summary::new(vec![m]);
    println!(
        "{}",
        s.markdown(&format!("{} on {}", policy.name(), a.env.label()))
    );
    println!("wrote {}", a.out.display());
    Ok(())
}
