//! `mxt eval --division NAME --policy zero|random|CHECKPOINT [--episodes K]`:
//! runs a policy on every environment of a division (or `--envs`) and prints
//! per environment the paper's normalized final distance, the success rate
//! and the mean return, then the division's means (docs/env.md).
//!
//! A checkpoint (`mxt train-bc` output) is run on the CPU (burn ndarray) with
//! its own observation config and history; a PPO expert (`expert.mxtppo`, or
//! its inference-only `policy.mxtexp`)
//! deterministically on the flat observation it was trained on; `zero` and
//! `random` (uniform in each actuator's ctrlrange) read `--obs`.

use std::path::PathBuf;

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use mxt_env::eval::{self, DivisionEval};
use mxt_env::{Env, EnvConfig};
use mxt_sim::rng::Rng;
use mxt_unimal::EnvResolver;

use crate::pipeline::evaluate::Policy;

#[derive(clap::Args)]
pub struct Args {
    /// Division to evaluate (`mxt divisions`).
    #[arg(long, required_unless_present = "envs")]
    pub division: Option<String>,
    /// Catalogue environments to evaluate instead of a division.
    #[arg(long, num_args = 1.., conflicts_with = "division")]
    pub envs: Vec<String>,
    /// `zero`, `random`, or the path of a policy checkpoint.
    #[arg(long)]
    pub policy: String,
    /// Episodes per environment.
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Seed of the goal draws (and of the random policy).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Observation config for `zero` and `random` (a checkpoint brings its own).
    #[arg(long, default_value = "mtg_v2_base_m")]
    pub obs: String,
    /// Control steps per episode (default: the task's, 1000).
    #[arg(long)]
    pub episode_length: Option<u32>,
    /// Also write one CSV row per episode: its seed, length, success,
    /// normalized and per-goal distances, and where each goal started.
    #[arg(long)]
    pub episodes_csv: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let resolver = EnvResolver::load()?;
    let names = resolver.names(args.division.as_deref(), &args.envs)?;
    let name = args.division.clone().unwrap_or_else(|| "(given environments)".to_string());
    let mut policy = match args.policy.as_str() {
        "zero" => Policy::Zero,
        "random" => Policy::Random(Rng::new(args.seed)),
        path => {
            if !PathBuf::from(path).exists() {
                bail!("--policy {path}: no such checkpoint (or use zero / random)");
            }
            Policy::named(path, args.seed)?
        }
    };
    let cfg = policy.env_config(&EnvConfig { obs: args.obs.clone(), ..EnvConfig::default() });
    let mut envs = Vec::with_capacity(names.len());
    for n in &names {
        let scene = resolver.scene(n)?;
        let mut env = Env::new(&scene, &cfg).with_context(|| format!("building environment {n}"))?;
        if let Some(len) = args.episode_length {
            env.set_episode_length(len);
        }
        envs.push(env);
    }
    let total = (envs.len() * args.episodes) as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} episodes ({eta} left)")
            .context("progress bar template")?
            .progress_chars("=> "),
    );
    let mut act = |view: &[&Env]| policy.act(view);
    let results = eval::evaluate_batched(&mut envs, &mut act, args.episodes, args.seed, &mut |k| bar.inc(k as u64))?;
    bar.finish_and_clear();
    if let Some(path) = &args.episodes_csv {
        let csv = episodes_csv(&mut envs, &results);
        mxt_compiler::atomic::write_atomic(path, csv.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    }
    let division = DivisionEval { name, envs: results };
    print!("{}", eval::table(&division, &args.policy));
    Ok(())
}

/// One row per episode (`--episodes-csv`). The goals' starting positions
/// and distances come from resetting the environment with the episode's
/// seed, which replays its draw.
fn episodes_csv(envs: &mut [Env], results: &[eval::EnvEval]) -> String {
    let slots = envs.iter().map(|e| e.goal_specs().len()).max().unwrap_or(0);
    let mut s = String::from("env,episode,seed,length,success,normalized_distance,return,unstable");
    for k in 0..slots {
        s += &format!(",initial_distance_{k},final_distance_{k},goal_x_{k},goal_y_{k}");
    }
    s.push('\n');
    for (env, r) in envs.iter_mut().zip(results) {
        for (i, ep) in r.episodes.iter().enumerate() {
            env.reset(ep.seed);
            let (start, goals) = (env.distances(), env.goals());
            s += &format!(
                "{},{i},{},{},{},{},{},{}",
                r.env,
                ep.seed,
                ep.length,
                u8::from(ep.success),
                ep.normalized_distance,
                ep.episode_return,
                u8::from(ep.instability.is_some())
            );
            for k in 0..slots {
                match (start.get(k), ep.final_distances.get(k), goals.get(k)) {
                    (Some(d0), Some(d1), Some(g)) => s += &format!(",{d0},{d1},{},{}", g[0], g[1]),
                    _ => s += ",,,,",
                }
            }
            s.push('\n');
        }
    }
    s
}
