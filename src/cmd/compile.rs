//! `mxt compile ENV... --out DIR` / `--all`.

use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Environment names from the catalogue (`mxt list`).
    pub envs: Vec<String>,
    /// Compile every catalogue environment.
    #[arg(long)]
    pub all: bool,
    /// Output directory.
    #[arg(long, default_value = "out/compiled")]
    pub out: PathBuf,
}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("compile: not implemented yet")
}
