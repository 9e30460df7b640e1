//! `mxt rollout ENV... --policy zero|random|CHECKPOINT --episodes K --out FILE.mcap`:
//! runs episodes of environments under a policy and records them to one MCAP
//! file (docs/rollouts.md) that Foxglove opens and `mxt train-bc --data
//! mcap:FILE` reads. The file appears only when every episode is written.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mxt_env::{Env, EnvConfig};
use mxt_policy::graph::EnvGraph;
use mxt_policy::infer::Inference;
use mxt_policy::Cpu;
use mxt_record::{record_episodes, EnvInfo, ObsEncoding, RecordOptions, Recorder, RecordingInfo, RolloutStats};
use mxt_sim::rng::Rng;
use mxt_unimal::EnvResolver;

#[derive(clap::Args)]
pub struct Args {
    /// Environment names (`mxt list`); several go into one file (a dataset).
    #[arg(required = true)]
    pub envs: Vec<String>,
    /// `zero` (all controls 0), `random` (uniform in each actuator's ctrlrange,
    /// [-1, 1] when unlimited) or the path of a checkpoint (`mxt train-bc`).
    #[arg(long, default_value = "zero")]
    pub policy: String,
    /// Episodes per environment.
    #[arg(long, default_value_t = 1)]
    pub episodes: u64,
    /// Output file (`.mcap`).
    #[arg(long)]
    pub out: PathBuf,
    /// Observation config (default: the checkpoint's, else mtg_v2_base_m).
    #[arg(long)]
    pub obs: Option<String>,
    /// Frames per observation row (default: the checkpoint's, else 1).
    #[arg(long)]
    pub history: Option<usize>,
    /// Seed: episode k of environment i resets with `episode_seed(seed, i, k)`; `random` draws from it too.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Control steps per episode (default: the task's, 1000).
    #[arg(long)]
    pub episode_length: Option<u32>,
    /// `/observation` values as `base64` (little-endian f64, compact) or `json` (numbers, plottable in Foxglove).
    #[arg(long, default_value = "base64")]
    pub obs_encoding: String,
}

/// What acts.
enum Policy {
    Zero,
    Random(Rng),
    Checkpoint { inference: Box<Inference<Cpu>>, graphs: Vec<EnvGraph> },
}

impl Policy {
    fn act(&mut self, index: usize, env: &Env, buf: &mut Vec<f32>) -> anyhow::Result<Vec<f64>> {
        Ok(match self {
            Policy::Zero => vec![0.0; env.action_dim()],
            Policy::Random(rng) => env
                .ctrl_range()
                .iter()
                .map(|r| match r {
                    Some([lo, hi]) => rng.range(*lo, *hi),
                    None => rng.range(-1.0, 1.0),
                })
                .collect(),
            Policy::Checkpoint { inference, graphs } => {
                env.obs_f32_into(buf);
                let out = inference.act(&[(&graphs[index], buf.as_slice())])?;
                out.into_iter().next().unwrap_or_default().into_iter().map(f64::from).collect()
            }
        })
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let encoding =
        ObsEncoding::parse(&args.obs_encoding).with_context(|| format!("--obs-encoding '{}': use base64 or json", args.obs_encoding))?;
    let checkpoint = match args.policy.as_str() {
        "zero" | "random" => None,
        path => {
            let p = Path::new(path);
            if !p.exists() {
                bail!("--policy '{path}': not zero, random or an existing checkpoint file");
            }
            Some(Inference::<Cpu>::load(p, &Default::default())?)
        }
    };
    let (obs, history) = match &checkpoint {
        Some(inf) => {
            let c = &inf.config;
            if args.obs.as_ref().is_some_and(|o| *o != c.obs_config) || args.history.is_some_and(|h| h != c.history) {
                bail!("the checkpoint reads {} with history {}; --obs/--history ask for something else", c.obs_config, c.history);
            }
            (c.obs_config.clone(), c.history)
        }
        None => (args.obs.clone().unwrap_or_else(|| EnvConfig::default().obs), args.history.unwrap_or(1)),
    };
    let cfg = EnvConfig { obs, history, frame_skip: 0 };
    let resolver = EnvResolver::load()?;
    let mut envs = Vec::with_capacity(args.envs.len());
    for name in &args.envs {
        let scene = resolver.scene(name)?;
        let mut env = Env::new(&scene, &cfg).with_context(|| format!("environment '{name}'"))?;
        if let Some(n) = args.episode_length {
            env.set_episode_length(n);
        }
        envs.push(env);
    }
    let mut policy = match checkpoint {
        None if args.policy == "zero" => Policy::Zero,
        None => Policy::Random(Rng::new(args.seed)),
        Some(inference) => {
            let graphs = envs.iter().map(|e| inference.graph(e.mtg())).collect::<mxt_compiler::Result<Vec<_>>>()?;
            Policy::Checkpoint { inference: Box::new(inference), graphs }
        }
    };
    let info = RecordingInfo { policy: args.policy.clone(), seed: args.seed, mxt_version: env!("CARGO_PKG_VERSION").to_string() };
    let mut rec = Recorder::create(&args.out, &info, RecordOptions { obs_encoding: encoding, uncompressed: false })?;
    for e in &envs {
        rec.add_env(&EnvInfo::of_env(e, args.seed))?;
    }
    let mut buf = Vec::new();
    let stats =
        record_episodes(&mut rec, &mut envs, args.episodes, args.seed, &mut |i, env| policy.act(i, env, &mut buf), &mut |bad, k| {
            eprintln!("warning: {bad}; episode {k} ends there")
        })?;
    let RolloutStats { steps, successes, diverged } = stats;
    let path = rec.finish()?;
    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    println!(
        "recorded {} episodes of {} environments ({steps} steps, {successes} successful, {diverged} diverged) with policy {} into {} ({bytes} bytes)",
        args.episodes,
        envs.len(),
        args.policy,
        path.display()
    );
    Ok(())
}
