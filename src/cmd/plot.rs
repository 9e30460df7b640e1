//! `mxt plot DIR...`: redraws the chart of each training run directory from
//! its CSV: a PPO run's `learning.csv` to `learning.png`, a BC run's
//! `metrics.csv` to `loss.png` (the same charts the trainings write).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mxt_policy::plot::write_line_chart;

#[derive(clap::Args)]
pub struct Args {
    /// Run directories (of `mxt train-expert` or `mxt train-bc`).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Chart title (default: the training kind and the directory's name).
    #[arg(long)]
    pub title: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    for dir in &args.dirs {
        let out = redraw(dir, args.title.as_deref()).with_context(|| format!("redrawing the chart of {}", dir.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

fn redraw(dir: &Path, title: Option<&str>) -> anyhow::Result<PathBuf> {
    let name = dir.canonicalize().ok().and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned())).unwrap_or_default();
    let (ppo_csv, bc_csv) = (dir.join("learning.csv"), dir.join("metrics.csv"));
    let (mut chart, out) = if ppo_csv.is_file() {
        let rows = mxt_policy::ppo::trainer::read_metrics(&ppo_csv, u64::MAX)?;
        (mxt_policy::ppo::trainer::learning_chart(&serde_json::json!({ "env": name }), &rows), dir.join("learning.png"))
    } else if bc_csv.is_file() {
        let rows = mxt_policy::train::read_metrics(&bc_csv, u64::MAX)?;
        let mut chart = mxt_policy::train::loss_chart(&rows);
        chart.title = format!("{}: {name}", chart.title);
        (chart, dir.join("loss.png"))
    } else {
        bail!("{} holds neither learning.csv (PPO) nor metrics.csv (BC)", dir.display());
    };
    if let Some(t) = title {
        chart.title = t.to_string();
    }
    write_line_chart(&out, &chart)?;
    Ok(out)
}
