//! `mxt`: compile MxT-Bench environments, import MJCF and unimals, simulate,
//! train and evaluate. Each subcommand lives in `cmd/`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;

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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Compile(args) => cmd::compile::run(args),
        Command::List(args) => cmd::list::run_list(args),
        Command::Divisions => cmd::list::run_divisions(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
