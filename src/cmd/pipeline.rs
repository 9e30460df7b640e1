//! `mxt pipeline --preset tiny|proficient|paper|FILE.toml [--out DIR] [--resume] [--stop-after STAGE]`:
//! compile, train experts, evaluate them, collect datasets, distill, evaluate
//! the distilled policies and the baselines, write DIR/report.md
//! (docs/pipeline.md). Every stage is resumable.

use std::path::PathBuf;

use crate::pipeline::preset::Preset;
use crate::pipeline::{run as run_pipeline, RunOptions, STAGES};

#[derive(clap::Args)]
pub struct Args {
    /// A built-in preset (assets/pipeline/*.toml: tiny, proficient, paper, zero_shot_morph, zero_shot_task, ood, finetune_morph, position_embedding, node_features, tokenized, unimal, push_task, push_ood) or the path of a preset file.
    #[arg(long)]
    pub preset: String,
    /// Run directory (default: out/pipeline-PRESET).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in --out: finished stages and items are kept.
    #[arg(long)]
    pub resume: bool,
    /// Stop once this stage is done: compile, experts, expert-eval, collect, distill, eval or report.
    #[arg(long)]
    pub stop_after: Option<String>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let preset = Preset::load(&args.preset)?;
    let out = args.out.unwrap_or_else(|| PathBuf::from(format!("out/pipeline-{}", preset.name)));
    let opts = RunOptions { out: out.clone(), resume: args.resume, stop_after: args.stop_after, progress: !args.quiet };
    let t0 = std::time::Instant::now();
    let outcome = run_pipeline(&preset, &opts)?;
    if let Some(t) = &outcome.table {
        print!("{t}");
    }
    match &outcome.report {
        Some(r) => println!("pipeline '{}' finished in {:.1} s; report: {}", preset.name, t0.elapsed().as_secs_f64(), r.display()),
        None => println!(
            "pipeline '{}' stopped after stage {} ({:.1} s); continue with --resume --out {} (stages: {})",
            preset.name,
            outcome.stopped_after,
            t0.elapsed().as_secs_f64(),
            out.display(),
            STAGES.join(", ")
        ),
    }
    Ok(())
}
