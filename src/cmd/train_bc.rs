//! `mxt train-bc --data SOURCE --model PRESET --steps N --out DIR`: behaviour
//! cloning of an MTG policy on CPU, or on the GPU with `--backend wgpu` (a
//! build with the `gpu` feature) (docs/policy.md). Writes DIR/checkpoint.mxtckpt,
//! DIR/metrics.csv, DIR/loss.png and DIR/summary.json; `--resume` continues
//! from DIR's checkpoint.

use std::io::Write;
use std::path::PathBuf;

use mxt_policy::backend::BackendKind;
use mxt_policy::model::PRESETS;
use mxt_policy::optim::Clip;
use mxt_policy::train::{run as run_bc, RunSpec, RunSummary, SizeOverrides, TrainOptions};
use mxt_policy::CpuTrain;

#[derive(clap::Args)]
pub struct Args {
    /// Training data: `synthetic:ENV1,ENV2,...` (`synthetic` alone: the six default
    /// environments) or `mcap:DIR_OR_FILE` (rollout files of `mxt rollout`, docs/rollouts.md).
    #[arg(long, required_unless_present = "list_models")]
    pub data: Option<String>,
    /// Model preset (`--list-models` prints them).
    #[arg(long, default_value = "transformer-v2")]
    pub model: String,
    /// Total gradient steps (the paper's 100000).
    #[arg(long, default_value_t = 100_000)]
    pub steps: u64,
    /// Output directory.
    #[arg(long, required_unless_present = "list_models")]
    pub out: Option<PathBuf>,
    /// Print the model presets and exit.
    #[arg(long)]
    pub list_models: bool,
    /// Continue from the checkpoint in --out (its data, model and options; --steps is the new total).
    #[arg(long)]
    pub resume: bool,
    /// Observation config other than the preset's (e.g. mtg_v2_base_jv_rp_rr_m).
    #[arg(long)]
    pub obs: Option<String>,
    /// Samples per step.
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 3e-4)]
    pub lr: f64,
    /// Gradient clipping: value:T (element-wise, the original's), norm:T (global norm) or none.
    #[arg(long, default_value = "value:0.1")]
    pub clip: String,
    /// Seed of the weights and the batch stream.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seed of the synthetic data.
    #[arg(long, default_value_t = 0)]
    pub data_seed: u64,
    /// Training samples per environment (synthetic: drawn; mcap: at most this many, evenly spaced).
    #[arg(long, default_value_t = 4096)]
    pub samples_per_env: usize,
    /// Held-out samples per environment (mcap: whole episodes from the end, docs/rollouts.md).
    #[arg(long, default_value_t = 512)]
    pub held_out_per_env: usize,
    /// Held-out evaluation every N steps (0: at the end only).
    #[arg(long, default_value_t = 1000)]
    pub eval_every: u64,
    /// Checkpoint every N steps (0: at the end only).
    #[arg(long, default_value_t = 1000)]
    pub checkpoint_every: u64,
    /// Override the preset's MLP/GNN hidden width.
    #[arg(long)]
    pub hidden: Option<usize>,
    /// Override the preset's layer count.
    #[arg(long)]
    pub layers: Option<usize>,
    /// Override the transformers' d_model.
    #[arg(long)]
    pub d_model: Option<usize>,
    /// Override the transformers' feed-forward width.
    #[arg(long)]
    pub ffn: Option<usize>,
    /// Override the attention head count.
    #[arg(long)]
    pub heads: Option<usize>,
    /// Override the tokenized models' token embedding size.
    #[arg(long)]
    pub token_dim: Option<usize>,
    /// Rows to build the model for (default: the data's largest environment); more lets the policy run on larger bodies than it was trained on.
    #[arg(long)]
    pub max_rows: Option<usize>,
    /// Transformers without the learned position embedding (the paper's "w/o PE" ablation).
    #[arg(long)]
    pub no_position_embedding: bool,
    /// Fine-tune: start from this BC checkpoint's weights and model config (fresh optimizer, step 0; with --resume, a checkpoint already in --out wins).
    #[arg(long)]
    pub init: Option<std::path::PathBuf>,
    /// Backend: ndarray (CPU) or wgpu (GPU; needs a build with `--features gpu`).
    #[arg(long, default_value = "ndarray")]
    pub backend: String,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.list_models {
        // A closed pipe (`| head`) is not an error worth a panic.
        let mut out = std::io::stdout().lock();
        for (name, what) in PRESETS {
            if writeln!(out, "{name:<20} {what}").is_err() {
                break;
            }
        }
        return Ok(());
    }
    let backend = BackendKind::parse(&args.backend)?;
    backend.require()?;
    let (Some(data), Some(out)) = (args.data, args.out) else {
        anyhow::bail!("--data and --out are required");
    };
    let spec = RunSpec {
        data,
        model: args.model,
        obs_config: args.obs,
        sizes: SizeOverrides {
            hidden: args.hidden,
            layers: args.layers,
            d_model: args.d_model,
            ffn: args.ffn,
            heads: args.heads,
            token_dim: args.token_dim,
            max_rows: args.max_rows,
            position_embedding: args.no_position_embedding.then_some(false),
        },
        train_per_env: args.samples_per_env,
        held_out_per_env: args.held_out_per_env,
        data_seed: args.data_seed,
        init: args.init.as_ref().map(|p| p.display().to_string()),
    };
    let mut options = TrainOptions {
        steps: args.steps,
        batch_size: args.batch,
        seed: args.seed,
        eval_every: args.eval_every,
        checkpoint_every: args.checkpoint_every,
        ..Default::default()
    };
    if args.batch == 0 {
        anyhow::bail!("--batch must be positive");
    }
    if !(args.lr > 0.0 && args.lr.is_finite()) {
        anyhow::bail!("--lr must be a positive number, got {}", args.lr);
    }
    options.adam.lr = args.lr;
    options.adam.clip = Clip::parse(&args.clip)?;
    let summary = match backend {
        BackendKind::NdArray => run_bc::<CpuTrain>(&spec, &options, &out, args.resume, !args.quiet, &Default::default())?,
        BackendKind::Wgpu => run_wgpu(&spec, &options, &out, args.resume, !args.quiet)?,
    };
    println!(
        "trained {} ({} parameters) to step {}: train loss {:.5}, held-out loss {:.5}, held-out R2 {:.4} over {} actuated rows, {:.0} train samples/s ({}); wrote {}",
        summary.model.name,
        summary.parameters,
        summary.steps,
        summary.final_train_loss,
        summary.held_out.loss,
        summary.held_out.r2,
        summary.held_out.rows,
        summary.train_samples_per_s,
        backend.name(),
        out.display()
    );
    Ok(())
}

#[cfg(feature = "gpu")]
fn run_wgpu(spec: &RunSpec, options: &TrainOptions, out: &std::path::Path, resume: bool, progress: bool) -> anyhow::Result<RunSummary> {
    let (device, label) = mxt_policy::backend::gpu_device()?;
    eprintln!("wgpu device: {label}");
    Ok(run_bc::<mxt_policy::GpuTrain>(spec, options, out, resume, progress, &device)?)
}

#[cfg(not(feature = "gpu"))]
fn run_wgpu(_: &RunSpec, _: &TrainOptions, _: &std::path::Path, _: bool, _: bool) -> anyhow::Result<RunSummary> {
    BackendKind::Wgpu.require()?;
    anyhow::bail!("the wgpu backend is not built")
}
