//! `mxt collect --division NAME --experts DIR --transitions N --out DIR [--obs CONFIGS]`:
//! expert datasets for distillation (docs/pipeline.md). Per environment its
//! PPO expert (`DIR/ENV/expert.mxtppo`, as `mxt train-expert --out DIR/ENV`
//! leaves it, or else its inference-only `DIR/ENV/policy.mxtexp`) acts with sampled actions, goals redrawn at every reset, until
//! N steps are recorded; each observation config goes to
//! `OUT/CONFIG[_hH]/ENV.mcap`, which `mxt train-bc --data mcap:OUT/CONFIG`
//! reads. A finished environment's files are skipped on a rerun.

use std::path::PathBuf;

use anyhow::bail;
use mxt_unimal::EnvResolver;

use crate::pipeline::collect::{collect_all, CollectOptions};
use crate::pipeline::preset::ObsSpec;

#[derive(clap::Args)]
pub struct Args {
    /// Division whose environments to record (`mxt divisions`).
    #[arg(long, required_unless_present = "envs")]
    pub division: Option<String>,
    /// Catalogue environments instead of a division.
    #[arg(long, num_args = 1.., conflicts_with = "division")]
    pub envs: Vec<String>,
    /// Directory of the experts: one `ENV/expert.mxtppo` (or `ENV/policy.mxtexp`) per environment.
    #[arg(long)]
    pub experts: PathBuf,
    /// Recorded steps per environment (the paper's 12k).
    #[arg(long, default_value_t = 12_000)]
    pub transitions: u64,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Observation configs to record, comma separated, each `CONFIG` or `CONFIG:HISTORY`
    /// (default: what the BC presets read: mtg_v2_base_m, mtg_v1_base_m, mtg_v2_base_m:3).
    #[arg(long, value_delimiter = ',', default_value = "mtg_v2_base_m,mtg_v1_base_m,mtg_v2_base_m:3")]
    pub obs: Vec<String>,
    /// Seed of the goal draws and the action noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Control steps per episode (default: the task's, 1000).
    #[arg(long)]
    pub episode_length: Option<u32>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.transitions == 0 {
        bail!("--transitions must be positive");
    }
    if args.episode_length == Some(0) {
        bail!("--episode-length must be positive");
    }
    let envs = EnvResolver::load()?;
    let names = envs.names(args.division.as_deref(), &args.envs)?;
    let mut obs = args.obs.iter().map(|o| ObsSpec::parse(o)).collect::<anyhow::Result<Vec<_>>>()?;
    obs.sort();
    obs.dedup();
    let scenes = envs.scenes(&names)?;
    let opts = CollectOptions { transitions: args.transitions, obs, seed: args.seed, episode_length: args.episode_length };
    let bar =
        if args.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(args.transitions * scenes.len() as u64) };
    let done = collect_all(&scenes, &args.experts, &opts, &args.out, &bar)?;
    bar.finish_and_clear();
    let w = done.iter().map(|d| d.env.len()).max().unwrap_or(11).max(11);
    println!("{:<w$}  {:>8}  {:>11}  {:>9}", "environment", "episodes", "transitions", "successes");
    for d in &done {
        if d.skipped {
            println!("{:<w$}  {:>8}  {:>11}  {:>9}", d.env, "-", "(exists)", "-");
        } else {
            println!("{:<w$}  {:>8}  {:>11}  {:>9}", d.env, d.episodes, d.transitions, d.successes);
        }
    }
    let recorded = done.iter().filter(|d| !d.skipped).count();
    println!(
        "recorded {recorded} environments ({} already there) in {} observation configs into {}",
        done.len() - recorded,
        opts.obs.len(),
        args.out.display()
    );
    Ok(())
}
