//! `mxt policy-parity`: the same weights forward and backward on the ndarray
//! (CPU) and wgpu (GPU) backends. For each model: weights drawn once, copied
//! to both backends as plain f32 arrays; one batch of synthetic samples; the
//! outputs, the BC loss and the gradient of every parameter compared, per
//! tensor, as `max|wgpu - ndarray| / max|ndarray|`. Exits non-zero when any
//! tensor is over the tolerance. docs/policy.md "GPU".

use anyhow::bail;
use mxt_policy::backend::{run_data, BackendKind};
use mxt_policy::batch::HostBatch;
use mxt_policy::checkpoint::export_params;
use mxt_policy::model::{ModelConfig, PRESETS};
use mxt_policy::parity::{forward_backward, ForwardBackward, Parity, DEFAULT_GRAD_FLOOR, DEFAULT_TOLERANCE};
use mxt_policy::rng::Rng;
use mxt_policy::train::{RunSpec, SizeOverrides};
use mxt_policy::{Cpu, CpuTrain};

#[derive(clap::Args)]
pub struct Args {
    /// Model presets, comma-separated (default: every preset).
    #[arg(long, value_delimiter = ',')]
    pub models: Vec<String>,
    /// Samples in the batch (drawn from the six default synthetic environments).
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    /// Largest allowed max|a - b| / max|b| of any output, loss or gradient tensor.
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// Floor of a gradient tensor's scale, as a fraction of the model's largest gradient element
    /// (gradients that are zero in exact arithmetic are rounding noise on both backends).
    #[arg(long, default_value_t = DEFAULT_GRAD_FLOOR)]
    pub grad_floor: f64,
    /// Seed of the weights, the data and the batch.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override the MLP/GNN hidden width.
    #[arg(long)]
    pub hidden: Option<usize>,
    /// Override the transformers' d_model (the feed-forward width becomes 2 d_model).
    #[arg(long)]
    pub d_model: Option<usize>,
    /// Override the layer count.
    #[arg(long)]
    pub layers: Option<usize>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    BackendKind::Wgpu.require()?;
    if args.batch == 0 {
        bail!("--batch must be positive");
    }
    if !(args.tolerance >= 0.0 && args.grad_floor >= 0.0) {
        bail!("--tolerance and --grad-floor must be non-negative numbers");
    }
    let models: Vec<String> =
        if args.models.is_empty() { PRESETS.iter().map(|(n, _)| n.to_string()).collect() } else { args.models.clone() };
    let device = gpu_label()?;
    println!(
        "policy parity: wgpu on {device} against ndarray on the CPU; batch {}, seed {}; \
         per tensor rel = max|wgpu - ndarray| / max|ndarray|, tolerance {:e}; a gradient's scale is at least \
         {:e} x G (G: the model's largest gradient element)",
        args.batch, args.seed, args.tolerance, args.grad_floor
    );
    println!(
        "  {:<17} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>11} {:>11} {:>11}  result",
        "model", "params", "loss", "out rel", "loss rel", "G", "grad|d|", "rel floor0", "rel 1e-3G", "rel floor"
    );
    let mut failed = Vec::new();
    for name in &models {
        let sizes = SizeOverrides {
            hidden: args.hidden,
            layers: args.layers,
            d_model: args.d_model,
            ffn: args.d_model.map(|d| 2 * d),
            ..Default::default()
        };
        let spec = RunSpec {
            data: "synthetic".into(),
            model: name.clone(),
            obs_config: None,
            sizes,
            train_per_env: args.batch.div_ceil(6).max(2),
            held_out_per_env: 0,
            data_seed: args.seed,
            init: None,
        };
        let (config, data) = run_data(&spec)?;
        let mut rng = Rng::derived(args.seed, "parity-batch");
        let idx: Vec<usize> = (0..args.batch).map(|_| rng.below(data.samples.len())).collect();
        let batch = HostBatch::collate(&data, &idx, config.max_rows)?;
        let params = export_params(&config.init::<Cpu>(args.seed, &Default::default())?);
        let reference = forward_backward::<CpuTrain>(&config, &params, &batch, &Default::default())?;
        let candidate = wgpu_forward_backward(&config, &params, &batch)?;
        let mut p = Parity::compare(&candidate, &reference, args.tolerance)?;
        p.grad_floor = args.grad_floor;
        let grad_max_abs = p.grads.iter().map(|d| d.max_abs).fold(0.0, f64::max);
        let (worst, g, rel) = p.worst_grad(args.grad_floor);
        let ok = p.passes();
        println!(
            "  {:<17} {:>8} {:>9.5} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e} {:>11.2e} {:>11.2e} {:>11.2e}  {} (worst: parameter {worst} of {}, {} values, scale {:.2e})",
            config.name,
            params.iter().map(Vec::len).sum::<usize>(),
            reference.loss,
            p.outputs.rel,
            p.loss.rel,
            p.grad_scale,
            grad_max_abs,
            p.worst_grad(0.0).2,
            p.worst_grad(1e-3).2,
            rel,
            if ok { "ok" } else { "OVER" },
            p.grads.len(),
            g.len,
            g.scale
        );
        if !ok {
            failed.push(config.name.clone());
        }
    }
    if !failed.is_empty() {
        bail!("over the tolerance {:e} on wgpu: {}", args.tolerance, failed.join(", "));
    }
    println!("all {} models within {:e}", models.len(), args.tolerance);
    Ok(())
}

#[cfg(feature = "gpu")]
fn gpu_label() -> anyhow::Result<String> {
    Ok(mxt_policy::backend::gpu_device()?.1)
}

#[cfg(feature = "gpu")]
fn wgpu_forward_backward(config: &ModelConfig, params: &[Vec<f32>], batch: &HostBatch) -> anyhow::Result<ForwardBackward> {
    let (device, _) = mxt_policy::backend::gpu_device()?;
    Ok(forward_backward::<mxt_policy::GpuTrain>(config, params, batch, &device)?)
}

#[cfg(not(feature = "gpu"))]
fn gpu_label() -> anyhow::Result<String> {
    BackendKind::Wgpu.require()?;
    bail!("the wgpu backend is not built")
}

#[cfg(not(feature = "gpu"))]
fn wgpu_forward_backward(_: &ModelConfig, _: &[Vec<f32>], _: &HostBatch) -> anyhow::Result<ForwardBackward> {
    BackendKind::Wgpu.require()?;
    bail!("the wgpu backend is not built")
}
