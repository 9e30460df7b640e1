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
use mxt_oracle::parity::{compare_constraints, compare_model, compare_stages, random_state};
use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};
use serde_json::json;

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
    let mut scene = read_mjcf_file(path)?;
    let abs = std::fs::canonicalize(path).with_context(|| format!("{}", path.display()))?;
    let mut r = Loaded::load_path(oracle, &abs).map_err(anyhow::Error::msg)?;
    if !args.with_constraints {
        scene.option.flags.contact = false;
        scene.option.flags.limit = false;
        scene.option.flags.frictionloss = false;
        r.request(json!({"cmd": "set_option", "disable": ["contact", "limit", "frictionloss"]})).map_err(anyhow::Error::msg)?;
    }
    let model = Model::from_scene(&scene).with_context(|| format!("building the model of {}", path.display()))?;
    let mut data = Data::new(&model);
    // Worst error per (stage, field), in pipeline order.
    let mut worst: Vec<((&'static str, &'static str), f64)> = Vec::new();
    let mut add = |rows: Vec<mxt_oracle::parity::Row>| {
        for row in rows {
            let key = (row.stage, row.field);
            let k = match worst.iter().position(|(k, _)| *k == key) {
                Some(k) => k,
                None => {
                    worst.push((key, 0.0));
                    worst.len() - 1
                }
            };
            if row.max_rel_err > worst[k].1 || row.max_rel_err.is_nan() {
                worst[k].1 = row.max_rel_err;
            }
        }
    };
    add(compare_model(&model, &mut r).map_err(anyhow::Error::msg)?);
    let mut rng = Rng::new(args.seed);
    for _ in 0..args.states {
        let state = random_state(&model, &mut rng);
        add(compare_stages(&model, &mut data, &mut r, &state).map_err(anyhow::Error::msg)?);
        if args.with_constraints {
            add(compare_constraints(&model, &mut data, &mut r, &state).map_err(anyhow::Error::msg)?);
        }
    }
    r.free().map_err(anyhow::Error::msg)?;

    println!("{} ({} states)", path.display(), args.states);
    println!("{:<16} | {:<20} | {:>11} | pass", "stage", "field", "max rel err");
    let mut failed = 0;
    for ((stage, field), e) in &worst {
        let pass = *e <= args.tol;
        failed += usize::from(!pass);
        println!("{stage:<16} | {field:<20} | {e:>11.3e} | {}", if pass { "yes" } else { "NO" });
    }
    Ok(failed)
}
