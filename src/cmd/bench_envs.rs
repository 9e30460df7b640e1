//! `mxt bench envs`: control steps per second of a `VecEnv` of mixed
//! environments (every procedural morphology family and task family), with
//! seeded random actions, on one thread and on all of rayon's threads
//! (`mxt_env::bench::measure`).

use anyhow::{bail, Context};
use mxt_compiler::catalogue::Catalogue;
use mxt_compiler::compose;
use mxt_env::bench::{self, MIX};
use mxt_env::EnvConfig;

#[derive(clap::Args)]
pub struct EnvsArgs {
    /// Environments in the batch.
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    /// Timed control steps (each is `frame_skip` = 10 physics steps per environment).
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Observation config.
    #[arg(long, default_value = "mtg_v2_base_m")]
    pub obs: String,
}

pub fn run(args: EnvsArgs) -> anyhow::Result<()> {
    if args.batch == 0 || args.steps == 0 {
        bail!("--batch and --steps must be at least 1");
    }
    let catalogue = Catalogue::load()?;
    let scenes = bench::mix(args.batch)
        .into_iter()
        .map(|n| compose::compile_env_in(&catalogue, n).with_context(|| format!("compiling {n}")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let cfg = EnvConfig { obs: args.obs.clone(), ..EnvConfig::default() };
    let threads = rayon::current_num_threads();
    println!(
        "env benchmark: {} environments ({} kinds: {}), {} control steps, frame skip 10, {}",
        args.batch,
        MIX.len().min(args.batch),
        MIX[..MIX.len().min(args.batch)].join(", "),
        args.steps,
        cfg.obs
    );
    let mut counts = vec![1];
    if threads > 1 {
        counts.push(threads);
    }
    for n in counts {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().context("thread pool")?;
        let t = pool.install(|| bench::measure(&scenes, &cfg, args.steps, 0))?;
        println!(
            "  {n:>2} thread(s): {:>10.0} env steps/s ({:>11.0} physics steps/s, {} auto-resets, {:.2} s)",
            t.env_steps_per_s, t.physics_steps_per_s, t.resets, t.seconds
        );
    }
    Ok(())
}
