//! `mxt parity MODEL.xml...`: runs every pipeline stage in mxt and in MuJoCo
//! (the oracle Python: `$MXT_ORACLE_PYTHON`, else `.venv/bin/python`) on
//! random states and prints stage | field | max rel err | pass.
//!
//! Constraint stages are off in both simulators unless `--with-constraints`
//! is given; then the contacts (stage `collision`) and constraint rows
//! (stage `constraint`) are compared too. qacc then also depends on the
//! constraint solver.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mxt_compiler::mjcf::read_mjcf_file;
use mxt_oracle::client::{find_python, Loaded, Oracle};
use mxt_oracle::table::{format_table, passes, stage_table, TableOptions};

#[derive(clap::Args)]
pub struct Args {
    /// MJCF models.
    #[arg(required = true)]
    pub models: Vec<PathBuf>,
    /// Random states per model.
    #[arg(long, default_value_t = 3)]
    pub states: usize,
    /// Seed of the random states.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Largest relative error that passes.
    #[arg(long, default_value_t = 1e-9)]
    pub tol: f64,
    /// Keep contacts, limits and friction loss enabled, and compare contacts and constraint rows.
    #[arg(long)]
    pub with_constraints: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let python = find_python().map_err(anyhow::Error::msg)?;
    let mut oracle = Oracle::spawn(&python).map_err(anyhow::Error::msg)?;
    eprintln!("oracle: mujoco {} ({})", mxt_oracle::client::MUJOCO_VERSION, python.display());
    let mut failed = 0;
    for path in &args.models {
        failed += parity_one(&mut oracle, path, &args)?;
    }
    if failed > 0 {
        bail!("{failed} field(s) above the tolerance {:e}", args.tol);
    }
    Ok(())
}

fn parity_one(oracle: &mut Oracle, path: &Path, args: &Args) -> anyhow::Result<usize> {
    let scene = read_mjcf_file(path)?;
    let abs = std::fs::canonicalize(path).with_context(|| format!("{}", path.display()))?;
    let mut r = Loaded::load_path(oracle, &abs).map_err(anyhow::Error::msg)?;
    let opts = TableOptions { states: args.states, seed: args.seed, with_constraints: args.with_constraints };
    let label = path.display().to_string();
    let rows = stage_table(&scene, &label, &mut r, &opts).map_err(anyhow::Error::msg)?;
    r.free().map_err(anyhow::Error::msg)?;
    print!("{}", format_table(&label, args.states, &rows, args.tol));
    Ok(rows.iter().filter(|row| !passes(row, args.tol)).count())
}
