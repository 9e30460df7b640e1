//! `mxt`: compile MxT-Bench environments, import MJCF and unimals, simulate,
//! train and evaluate. Each subcommand lives in `cmd/`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;
mod pipeline;

#[derive(Parser)]
#[command(name = "mxt", version, about = "Morphology-task generalization in continuous control")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Compile environments to MJCF, URDF and MTG schema files.
    Compile(cmd::compile::Args),
    /// Print environment names, one per line.
    List(cmd::list::ListArgs),
    /// Print the division names, one per line.
    Divisions,
    /// Read MJCF models and write re-emitted MJCF and MTG schema files.
    Import(cmd::import::Args),
    /// Import MetaMorph unimal MJCF files: write each agent's MJCF and MTG schema.
    ImportUnimal(cmd::import_unimal::Args),
    /// Run the forward dynamics on one state (CPU or GPU) and print or write MuJoCo-named fields.
    Forward(cmd::forward::Args),
    /// Step one or many worlds of a model under seeded random controls (CPU or GPU).
    Step(cmd::step::Args),
    /// Compare every pipeline stage with the MuJoCo oracle and print a table.
    Parity(cmd::parity::Args),
    /// Benchmarks against peers measured in the same run (`bench compile`, `bench step`, `bench gpu`, ...).
    Bench(cmd::bench::Args),
    /// The same policy weights forward and backward on ndarray (CPU) and wgpu (GPU); `gpu` feature.
    PolicyParity(cmd::policy_parity::Args),
    /// Behaviour cloning of an MTG policy (CPU, or GPU with `--backend wgpu`): checkpoints, metrics CSV, loss curve.
    TrainBc(Box<cmd::train_bc::Args>),
    /// Train a PPO expert for one environment or a division's (CPU or GPU): resumable checkpoints, learning curves CSV + PNG.
    TrainExpert(Box<cmd::train_expert::Args>),
    /// Run episodes under a policy and record them to an MCAP file (Foxglove, datasets).
    Rollout(Box<cmd::rollout::Args>),
    /// Draw an environment under a policy (or a recorded rollout) into a GIF, MP4 or PNG frames, headless.
    Render(Box<cmd::render::Args>),
    /// Attention maps of a Transformer checkpoint along one rollout: PNG heatmaps per layer and attention.json.
    Attention(cmd::attention::Args),
    /// Evaluate a policy on a division: normalized final distance and success rate per environment.
    Eval(cmd::eval::Args),
    /// Redraw the chart of training run directories from their CSV (learning.png, loss.png).
    Plot(cmd::plot::Args),
    /// Record expert datasets of a division for distillation (one MCAP file per environment and observation config).
    Collect(Box<cmd::collect::Args>),
    /// The whole protocol, resumable: compile, experts, datasets, distillation, evaluation, report.md.
    Pipeline(cmd::pipeline::Args),
}

fn main() -> ExitCode {
    // Bad arguments end like every other error: `error:` and exit code 1
    // (clap's own default is 2); `--help` and `--version` print and succeed.
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::FAILURE } else { ExitCode::SUCCESS };
        }
    };
    // A panic is a bug in mxt, never an answer to bad input: say so.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        default_hook(info);
        eprintln!("error: internal error in mxt (a bug: please report it with the command and its input files)");
    }));
    let result = match cli.command {
        Command::Compile(args) => cmd::compile::run(args),
        Command::List(args) => cmd::list::run_list(args),
        Command::Divisions => cmd::list::run_divisions(),
        Command::Import(args) => cmd::import::run(args),
        Command::ImportUnimal(args) => cmd::import_unimal::run(args),
        Command::Forward(args) => cmd::forward::run(args),
        Command::Step(args) => cmd::step::run(args),
        Command::Parity(args) => cmd::parity::run(args),
        Command::Bench(args) => cmd::bench::run(args),
        Command::PolicyParity(args) => cmd::policy_parity::run(args),
        Command::TrainBc(args) => cmd::train_bc::run(*args),
        Command::TrainExpert(args) => cmd::train_expert::run(*args),
        Command::Rollout(args) => cmd::rollout::run(*args),
        Command::Render(args) => cmd::render::run(*args),
        Command::Attention(args) => cmd::attention::run(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Plot(args) => cmd::plot::run(args),
        Command::Collect(args) => cmd::collect::run(*args),
        Command::Pipeline(args) => cmd::pipeline::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
