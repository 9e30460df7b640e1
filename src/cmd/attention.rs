//! `mxt attention ENV --policy CHECKPOINT --out DIR`: runs one episode of a
//! Transformer checkpoint (`mxt train-bc`) and draws its attention along the
//! rollout, as in the paper's attention analysis (its appendix "Why MTG
//! works well"): per layer, the query x key maps (mean over heads) at
//! `--snapshots` moments from left to right (`layer_K.png`), and the
//! attention each row receives at every step (`layer_K_over_time.png`);
//! the numbers behind both go to `attention.json` (docs/policy.md).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mxt_env::{episode_seed, Env, EnvConfig};
use mxt_policy::graph::EnvGraph;
use mxt_policy::infer::{AttentionMaps, Inference};
use mxt_policy::plot::{write_heatmap_strip, HeatmapStrip};
use mxt_policy::Cpu;
use mxt_unimal::EnvResolver;
use serde::Serialize;

#[derive(clap::Args)]
pub struct Args {
    /// Environment name (`mxt list`).
    pub env: String,
    /// A Transformer checkpoint (`mxt train-bc` output, `checkpoint.mxtckpt`).
    #[arg(long)]
    pub policy: PathBuf,
    /// Output directory (made when missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Control steps to run (default: the task's episode length); the rollout
    /// stops earlier when the episode ends.
    #[arg(long)]
    pub steps: Option<u32>,
    /// Moments of the rollout drawn left to right in `layer_K.png`, evenly
    /// spaced from the first step to the last.
    #[arg(long, default_value_t = 6)]
    pub snapshots: usize,
    /// Seed of the episode's reset (`episode_seed(seed, 0, 0)`, as `mxt render`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// What `attention.json` holds.
#[derive(Serialize)]
struct Report {
    env: String,
    policy: String,
    model: String,
    obs_config: String,
    /// Control steps run.
    steps: usize,
    /// One label per observation row: its MTG node, with the joint when the node has several rows.
    labels: Vec<String>,
    snapshot_steps: Vec<usize>,
    layers: Vec<LayerReport>,
}

#[derive(Serialize)]
struct LayerReport {
    heads: usize,
    /// Per snapshot, `rows x rows` (query-major) weights averaged over heads.
    snapshots: Vec<Vec<f32>>,
    /// Per step, the attention each key row receives: the mean over query rows and heads.
    received: Vec<Vec<f32>>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.snapshots == 0 {
        bail!("--snapshots must be at least 1");
    }
    if args.steps == Some(0) {
        bail!("--steps must be at least 1");
    }
    let path = args.policy.display().to_string();
    if !args.policy.exists() {
        bail!("--policy {path}: no such checkpoint");
    }
    let inference = Inference::<Cpu>::load(&args.policy, &Default::default()).with_context(|| format!("loading policy {path}"))?;
    let kind = &inference.config.name;
    let resolver = EnvResolver::load()?;
    let scene = resolver.scene(&args.env)?;
    let cfg = EnvConfig { obs: inference.config.obs_config.clone(), history: inference.config.history.max(1), frame_skip: 0 };
    let mut env = Env::new(&scene, &cfg).with_context(|| format!("building environment {}", args.env))?;
    if let Some(n) = args.steps {
        env.set_episode_length(n);
    }
    let graph = inference.graph(env.mtg())?;
    let labels = row_labels(&env, &graph);
    let layers = rollout(&mut env, &inference, &graph, args.seed).with_context(|| format!("rolling out {path} on {}", args.env))?;
    match layers.first() {
        Some(first) if !first.weights.is_empty() => {
            if first.rows != labels.len() {
                bail!("policy {path}: attention over {} rows; environment {} has {} observation rows", first.rows, args.env, labels.len());
            }
        }
        _ => bail!("policy {path} is a {kind} model, which has no attention; attention maps need a Transformer checkpoint"),
    }
    let report = summarize(&args, kind, &inference.config.obs_config, labels, &layers);
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    for (k, layer) in report.layers.iter().enumerate() {
        draw_layer(&args.out, &report, k, layer)?;
    }
    let json = serde_json::to_vec_pretty(&report)?;
    let file = args.out.join("attention.json");
    mxt_compiler::atomic::write_atomic(&file, &json).with_context(|| format!("writing {}", file.display()))?;
    println!(
        "{}: {} steps, {} layers, {} rows -> {}",
        args.env,
        report.steps,
        report.layers.len(),
        report.labels.len(),
        args.out.display()
    );
    Ok(())
}

/// The attention maps of every step of one episode, the policy acting.
fn rollout(env: &mut Env, inference: &Inference<Cpu>, graph: &EnvGraph, seed: u64) -> anyhow::Result<Vec<AttentionMaps>> {
    env.reset(episode_seed(seed, 0, 0));
    let mut obs = Vec::new();
    let mut steps = Vec::new();
    loop {
        env.obs_f32_into(&mut obs);
        let (mut actions, mut maps) = inference.act_with_attention(&[(graph, obs.as_slice())])?;
        let action: Vec<f64> = actions.pop().unwrap_or_default().into_iter().map(f64::from).collect();
        steps.extend(maps.pop());
        let step = env.step(&action)?;
        if let Some(bad) = step.instability {
            eprintln!("warning: the simulation diverged at step {} ({bad}); the maps end there", steps.len());
        }
        if step.terminated || step.truncated {
            return Ok(steps);
        }
    }
}

/// Observation-row labels: the node's name, and the joint's where the node has several rows.
fn row_labels(env: &Env, graph: &EnvGraph) -> Vec<String> {
    let mtg = env.mtg();
    let node_of = |r: usize| mtg.rows[r].node;
    graph
        .mtg_rows
        .iter()
        .map(|&r| {
            let node = node_of(r);
            let name = &mtg.nodes[node].name;
            let shared = graph.mtg_rows.iter().filter(|&&o| node_of(o) == node).count() > 1;
            match (&mtg.rows[r].joint, shared) {
                (Some(j), true) => format!("{name}:{j}"),
                (None, true) => format!("{name}:{}", mtg.rows[r].dof.map_or("-".to_string(), |d| d.to_string())),
                _ => name.clone(),
            }
        })
        .collect()
}

/// Steps `0 .. t` picked `k` times, evenly from the first to the last.
fn snapshot_steps(t: usize, k: usize) -> Vec<usize> {
    let k = k.min(t).max(1);
    if k == 1 {
        return vec![0];
    }
    (0..k).map(|i| (i * (t - 1) + (k - 1) / 2) / (k - 1)).collect()
}

fn summarize(args: &Args, model: &str, obs: &str, labels: Vec<String>, steps: &[AttentionMaps]) -> Report {
    let n = labels.len();
    let picks = snapshot_steps(steps.len(), args.snapshots);
    let head_mean = |m: &AttentionMaps, layer: usize| -> Vec<f32> {
        let heads = &m.weights[layer];
        (0..n * n).map(|i| heads.iter().map(|h| h[i]).sum::<f32>() / heads.len() as f32).collect()
    };
    let layers = (0..steps[0].weights.len())
        .map(|layer| {
            let received = steps
                .iter()
                .map(|s| {
                    let w = head_mean(s, layer);
                    (0..n).map(|key| (0..n).map(|q| w[q * n + key]).sum::<f32>() / n as f32).collect()
                })
                .collect();
            LayerReport {
                heads: steps[0].weights[layer].len(),
                snapshots: picks.iter().map(|&t| head_mean(&steps[t], layer)).collect(),
                received,
            }
        })
        .collect();
    Report {
        env: args.env.clone(),
        policy: args.policy.display().to_string(),
        model: model.to_string(),
        obs_config: obs.to_string(),
        steps: steps.len(),
        labels,
        snapshot_steps: picks,
        layers,
    }
}

fn draw_layer(dir: &Path, r: &Report, k: usize, layer: &LayerReport) -> anyhow::Result<()> {
    let n = r.labels.len();
    let widen = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
    let snapshots = HeatmapStrip {
        title: format!("{} - {} attention, layer {} (mean of {} heads)", r.env, r.model, k + 1, layer.heads),
        row_desc: "query row".into(),
        col_desc: "key row".into(),
        row_labels: r.labels.clone(),
        col_labels: r.labels.clone(),
        panels: r.snapshot_steps.iter().zip(&layer.snapshots).map(|(t, w)| (format!("step {t}"), widen(w))).collect(),
        range: (0.0, 1.0),
        scale_label: "weight".into(),
    };
    let file = dir.join(format!("layer_{}.png", k + 1));
    write_heatmap_strip(&file, &snapshots).with_context(|| format!("writing {}", file.display()))?;
    // Key rows down, steps across: the attention a row receives over time.
    let t = layer.received.len();
    let mut grid = vec![0.0; n * t];
    for (s, col) in layer.received.iter().enumerate() {
        for (key, &v) in col.iter().enumerate() {
            grid[key * t + s] = f64::from(v);
        }
    }
    let hi = grid.iter().copied().fold(1.0 / n as f64, f64::max);
    let over_time = HeatmapStrip {
        title: format!("{} - attention received per row, layer {} (mean over queries and heads)", r.env, k + 1),
        row_desc: "key row".into(),
        col_desc: "control step".into(),
        row_labels: r.labels.clone(),
        col_labels: (0..t).map(|s| s.to_string()).collect(),
        panels: vec![(format!("{t} steps"), grid)],
        range: (0.0, hi),
        scale_label: "weight".into(),
    };
    let file = dir.join(format!("layer_{}_over_time.png", k + 1));
    write_heatmap_strip(&file, &over_time).with_context(|| format!("writing {}", file.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::snapshot_steps;

    #[test]
    fn snapshots_span_the_rollout_from_first_to_last_step() {
        assert_eq!(snapshot_steps(1000, 6), vec![0, 200, 400, 599, 799, 999]);
        assert_eq!(snapshot_steps(3, 6), vec![0, 1, 2]);
        assert_eq!(snapshot_steps(10, 1), vec![0]);
        assert_eq!(snapshot_steps(2, 2), vec![0, 1]);
    }
}
