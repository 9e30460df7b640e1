//! `mxt bench policy`: behaviour-cloning training throughput (samples per
//! second) of one model, by default the MTG transformer v2 at the paper's
//! size and batch 256, on every backend this build has (ndarray on the CPU;
//! wgpu on the GPU with `--features gpu`). docs/policy.md "GPU".

use anyhow::bail;
use mxt_policy::backend::{measure_throughput, run_data, BackendKind, Throughput};
use mxt_policy::checkpoint::export_params;
use mxt_policy::dataset::Dataset;
use mxt_policy::model::ModelConfig;
use mxt_policy::train::{RunSpec, SizeOverrides, TrainOptions};
use mxt_policy::CpuTrain;

#[derive(clap::Args)]
pub struct Args {
    /// Backends to time, comma-separated (default: every backend this build has).
    #[arg(long, value_delimiter = ',')]
    pub backends: Vec<String>,
    /// Model preset.
    #[arg(long, default_value = "transformer-v2")]
    pub model: String,
    /// Training data (as `mxt train-bc --data`).
    #[arg(long, default_value = "synthetic")]
    pub data: String,
    /// Samples per step.
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
    /// Untimed steps first (kernel compilation, autotuning, caches).
    #[arg(long, default_value_t = 5)]
    pub warmup: u64,
    /// Timed steps.
    #[arg(long, default_value_t = 30)]
    pub steps: u64,
    /// Synthetic training samples per environment.
    #[arg(long, default_value_t = 512)]
    pub samples_per_env: usize,
    /// Seed of the weights, the batches and the data.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override the transformers' d_model.
    #[arg(long)]
    pub d_model: Option<usize>,
    /// Override the layer count.
    #[arg(long)]
    pub layers: Option<usize>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let backends = BackendKind::selected(&args.backends)?;
    if args.batch == 0 || args.steps == 0 {
        bail!("--batch and --steps must be positive");
    }
    let spec = RunSpec {
        data: args.data.clone(),
        model: args.model.clone(),
        obs_config: None,
        sizes: SizeOverrides { d_model: args.d_model, layers: args.layers, ..Default::default() },
        train_per_env: args.samples_per_env,
        held_out_per_env: 0,
        data_seed: args.seed,
        init: None,
    };
    let (config, data) = run_data(&spec)?;
    let options = TrainOptions { batch_size: args.batch, seed: args.seed, ..Default::default() };
    let parameters: usize = export_params(&config.init::<mxt_policy::Cpu>(args.seed, &Default::default())?).iter().map(Vec::len).sum();
    println!(
        "policy training benchmark: {} ({parameters} parameters; d_model {}, {} layers, ffn {}, {} heads; {} rows of {} columns), \
         batch {}, {} warm-up + {} timed steps, {} samples of {} environments",
        config.name,
        config.d_model,
        config.layers,
        config.ffn,
        config.heads,
        config.max_rows,
        config.width,
        args.batch,
        args.warmup,
        args.steps,
        data.samples.len(),
        data.envs.len()
    );
    for b in backends {
        let (label, t) = time_backend(b, &config, &options, &data, args.warmup, args.steps)?;
        println!(
            "  {:<8} {:>10.0} train samples/s  ({} steps in {:.3} s, last loss {:.5})  on {label}",
            b.name(),
            t.samples_per_s,
            t.steps,
            t.seconds,
            t.last_loss
        );
    }
    Ok(())
}

/// The CPU backend's description: burn-ndarray's `multi-threads` runs
/// matmuls on rayon's pool, so the thread count is part of the figure.
pub fn cpu_label() -> String {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    format!("CPU (ndarray f32, {} threads; {cores} cores present)", rayon::current_num_threads())
}

/// The device's description and the throughput on backend `b`.
fn time_backend(
    b: BackendKind,
    config: &ModelConfig,
    options: &TrainOptions,
    data: &Dataset,
    warmup: u64,
    steps: u64,
) -> anyhow::Result<(String, Throughput)> {
    match b {
        BackendKind::NdArray => {
            let label = cpu_label();
            Ok((label, measure_throughput::<CpuTrain>(config, options, data, warmup, steps, &Default::default())?))
        }
        BackendKind::Wgpu => time_wgpu(config, options, data, warmup, steps),
    }
}

#[cfg(feature = "gpu")]
fn time_wgpu(
    config: &ModelConfig,
    options: &TrainOptions,
    data: &Dataset,
    warmup: u64,
    steps: u64,
) -> anyhow::Result<(String, Throughput)> {
    let (device, label) = mxt_policy::backend::gpu_device()?;
    Ok((label, measure_throughput::<mxt_policy::GpuTrain>(config, options, data, warmup, steps, &device)?))
}

#[cfg(not(feature = "gpu"))]
fn time_wgpu(_: &ModelConfig, _: &TrainOptions, _: &Dataset, _: u64, _: u64) -> anyhow::Result<(String, Throughput)> {
    BackendKind::Wgpu.require()?;
    bail!("the wgpu backend is not built")
}
