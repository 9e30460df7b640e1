//! `mxt bench ppo-update`: SGD throughput of PPO updates of the expert
//! networks (the learner's share of `mxt train-expert`) on every backend
//! this build has, on synthetic rollouts of an environment's sizes.
//! docs/ppo.md "Update speed".

use anyhow::bail;
use mxt_env::EnvConfig;
use mxt_policy::backend::BackendKind;
use mxt_policy::ppo::bench::{time_updates, UpdateTiming};
use mxt_policy::ppo::sim::{SimEnvs, PPO_OBS_CONFIG};
use mxt_policy::ppo::{Envs, PpoConfig};
use mxt_policy::CpuTrain;

#[derive(clap::Args)]
pub struct Args {
    /// Backends to time, comma-separated (default: every backend this build has).
    #[arg(long, value_delimiter = ',')]
    pub backends: Vec<String>,
    /// Hyperparameter preset (as `mxt train-expert --preset`): brax (2048
    /// environments, 32 minibatches of 1024 sequences, 4 epochs) or cpu.
    #[arg(long, default_value = "brax")]
    pub preset: String,
    /// Environment whose observation and action sizes the synthetic rollouts take.
    #[arg(long, default_value = "ant_reach_4")]
    pub env: String,
    /// Untimed updates first (kernel compilation, autotuning, caches).
    #[arg(long, default_value_t = 1)]
    pub warmup: u64,
    /// Timed updates.
    #[arg(long, default_value_t = 2)]
    pub updates: u64,
    /// Seed of the weights and the synthetic rollouts.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let backends = BackendKind::selected(&args.backends)?;
    if args.updates == 0 {
        bail!("--updates must be positive");
    }
    let mut config = crate::pipeline::expert::preset_config(&args.preset)?;
    config.seed = args.seed;
    let scene = mxt_unimal::env_scene(&args.env)?;
    let cfg = EnvConfig { obs: PPO_OBS_CONFIG.to_string(), history: 1, frame_skip: 0 };
    let probe = SimEnvs::new(&scene, &cfg, 1)?;
    let (obs_dim, action_dim) = (probe.obs_dim(), probe.action_dim());
    let steps = config.update_epochs * config.num_minibatches;
    println!(
        "PPO update benchmark: preset {} ({} environments x {} steps per update; {} epochs x {} minibatches of {} sequences = {steps} \
         SGD steps), policy {:?} and value {:?} {:?} MLPs on {} observations and {} actions ({}), {} warm-up + {} timed updates",
        args.preset,
        config.num_envs,
        config.steps_per_env_per_update(),
        config.update_epochs,
        config.num_minibatches,
        config.batch_size,
        config.policy_hidden,
        config.value_hidden,
        config.activation,
        obs_dim,
        action_dim,
        args.env,
        args.warmup,
        args.updates
    );
    for b in backends {
        let (label, t) = time_backend(b, &config, obs_dim, action_dim, args.warmup, args.updates)?;
        println!(
            "  {:<8} {:>10.0} SGD samples/s  ({:.3} s per update's SGD, {:.3} s per rollout; policy loss {:.6}, params digest {:016x})  on {label}",
            b.name(),
            t.sgd_samples_per_s,
            t.sgd_s / t.updates as f64,
            t.rollout_s / t.updates as f64,
            t.loss.policy_loss,
            t.digest
        );
    }
    Ok(())
}

fn time_backend(
    b: BackendKind,
    config: &PpoConfig,
    obs_dim: usize,
    action_dim: usize,
    warmup: u64,
    updates: u64,
) -> anyhow::Result<(String, UpdateTiming)> {
    match b {
        BackendKind::NdArray => {
            let label = super::policy_bench::cpu_label();
            Ok((label, time_updates::<CpuTrain>(config.clone(), obs_dim, action_dim, warmup, updates, &Default::default())?))
        }
        BackendKind::Wgpu => time_wgpu(config, obs_dim, action_dim, warmup, updates),
    }
}

#[cfg(feature = "gpu")]
fn time_wgpu(config: &PpoConfig, obs_dim: usize, action_dim: usize, warmup: u64, updates: u64) -> anyhow::Result<(String, UpdateTiming)> {
    let (device, label) = mxt_policy::backend::gpu_device()?;
    Ok((label, time_updates::<mxt_policy::GpuTrain>(config.clone(), obs_dim, action_dim, warmup, updates, &device)?))
}

#[cfg(not(feature = "gpu"))]
fn time_wgpu(_: &PpoConfig, _: usize, _: usize, _: u64, _: u64) -> anyhow::Result<(String, UpdateTiming)> {
    BackendKind::Wgpu.require()?;
    bail!("the wgpu backend is not built")
}
