//! `report.md` of a pipeline run: tables of the experts, datasets,
//! distillation runs and the evaluation, and PNG plots (the experts'
//! learning curves and the BC loss curves, drawn by `mxt_policy::plot`).

use std::fmt::Write as _;

use mxt_compiler::atomic::write_atomic;
use mxt_policy::plot::{write_bar_chart, BarChart};

use super::preset::Preset;
use super::{BcRecord, CollectRecord, ExpertRecord, Layout, PolicyEval};

/// Everything the report shows.
pub struct Inputs<'a> {
    pub preset: &'a Preset,
    pub names: &'a [String],
    /// The evaluation environments of the distilled policies and baselines.
    pub eval_names: &'a [String],
    pub experts: &'a [ExpertRecord],
    pub expert_eval: &'a PolicyEval,
    pub collected: &'a CollectRecord,
    pub bc: &'a [BcRecord],
    pub evals: &'a [PolicyEval],
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// Rows of the division table: (policy group, mean and std over seeds of
/// the normalized final distance, mean success rate, runs).
fn groups(p: &Preset, expert: &PolicyEval, evals: &[PolicyEval]) -> Vec<(String, f64, f64, f64, usize)> {
    let mut rows = Vec::new();
    for m in &p.bc.models {
        let runs: Vec<&PolicyEval> = p.bc.seeds.iter().filter_map(|s| evals.iter().find(|e| e.policy == format!("{m}-s{s}"))).collect();
        let (d, sd) = mean_std(&runs.iter().map(|e| e.normalized_distance()).collect::<Vec<_>>());
        let (sr, _) = mean_std(&runs.iter().map(|e| e.success_rate()).collect::<Vec<_>>());
        rows.push((m.clone(), d, sd, sr, runs.len()));
    }
    // On a zero-shot split the experts exist only for the training environments.
    let label = if p.eval.division.is_some() || !p.eval.envs.is_empty() {
        "expert (PPO, training environments)"
    } else {
        "expert (PPO, per environment)"
    };
    rows.push((label.to_string(), expert.normalized_distance(), 0.0, expert.success_rate(), 1));
    for b in &p.eval.baselines {
        if let Some(e) = evals.iter().find(|e| e.policy == *b) {
            rows.push((b.clone(), e.normalized_distance(), 0.0, e.success_rate(), 1));
        }
    }
    rows
}

/// The summary table printed at the end of a run.
pub fn summary_table(p: &Preset, expert: &PolicyEval, evals: &[PolicyEval]) -> String {
    let rows = groups(p, expert, evals);
    let w = rows.iter().map(|r| r.0.len()).max().unwrap_or(6).max(6);
    let mut s = format!("{:<w$}  {:>22}  {:>8}  {:>4}\n", "policy", "norm. final distance", "success", "runs");
    for (name, d, sd, sr, n) in &rows {
        let dist = if *n > 1 { format!("{d:.4} ± {sd:.4}") } else { format!("{d:.4}") };
        s += &format!("{name:<w$}  {dist:>22}  {sr:>8.3}  {n:>4}\n");
    }
    s
}

fn f(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "–".to_string()
    }
}

/// Writes `plots/*.png` and `report.md` (atomically).
pub fn write(dir: &Layout, r: &Inputs<'_>) -> anyhow::Result<()> {
    let p = r.preset;
    let plots = dir.plots();
    let mut md = String::new();
    let _ = writeln!(md, "# mxt pipeline report: preset `{}`\n", p.name);
    if !p.description.is_empty() {
        let _ = writeln!(md, "{}\n", p.description);
    }
    let describe = |division: &Option<String>, names: &[String]| match division {
        Some(d) => format!("division `{d}` ({} environments)", names.len()),
        None => format!("{} environments: {}", names.len(), names.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ")),
    };
    let mut envs_what = describe(&p.division, r.names);
    if r.eval_names != r.names {
        envs_what =
            format!("training on {envs_what}; distilled policies and baselines evaluated on {}", describe(&p.eval.division, r.eval_names));
    }
    let _ = writeln!(
        md,
        "Environments: {envs_what}. Seed {}. Episode length: {}. Metric: the paper's normalized final distance \
         (mean over episodes, then over environments; lower is better; 0 = at the success threshold, 1 = as far as the average start).\n",
        p.seed,
        p.episode_length.map_or("the task's (1000)".to_string(), |n| n.to_string())
    );

    let _ = writeln!(md, "## Experts (PPO)\n");
    match &p.expert.kept {
        Some(k) => {
            let _ = writeln!(
                md,
                "Kept experts from `{k}`, used as they are (their own training settings are in each `experts/ENV/summary.json`); \
                 evaluation: {} deterministic episodes per environment.\n",
                p.expert.eval_episodes
            );
        }
        None => {
            let _ = writeln!(
                md,
                "{} env steps per expert, preset `{}`; evaluation: {} deterministic episodes per environment.\n",
                p.expert.steps, p.expert.preset, p.expert.eval_episodes
            );
        }
    }
    let _ = writeln!(
        md,
        "| environment | env steps | training time (s) | wall time of this run (s) | env steps/s in rollouts | norm. final distance | success rate |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|");
    for x in r.experts {
        let e = r.expert_eval.envs.iter().find(|e| e.env == x.env);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {}{} | {} | {} | {} |",
            x.env,
            x.env_steps,
            f(x.train_s, 0),
            f(x.wall_s, 1),
            if x.kept.is_some() {
                " (kept: its training run)"
            } else if x.resumed {
                " (resumed)"
            } else {
                ""
            },
            f(x.env_steps_per_s, 0),
            e.map_or("–".into(), |e| f(e.normalized_distance, 4)),
            e.map_or("–".into(), |e| f(e.success_rate, 3)),
        );
    }
    let _ = writeln!(
        md,
        "\nTraining time: rollouts and updates of every update in the expert's learning.csv, across resumed runs (evaluations excluded).\n"
    );
    let _ = writeln!(md, "\nLearning curves (final distance of training episodes in blue, of deterministic evaluations in red, log scale, against env steps):\n");
    for x in r.experts {
        let src = dir.experts().join(&x.env).join("learning.png");
        if x.kept.is_some() && !src.is_file() {
            let _ = writeln!(md, "({}: the kept expert has no learning curve)", x.env);
            continue;
        }
        let dst = plots.join(format!("expert_{}.png", x.env));
        copy_plot(&src, &dst)?;
        let _ = writeln!(md, "![{}](plots/expert_{}.png)", x.env, x.env);
    }

    let _ = writeln!(md, "\n## Datasets\n");
    let _ = writeln!(
        md,
        "{} transitions per environment, stochastic expert actions, goals redrawn at every reset; observation configs: {}.\n",
        p.collect.transitions,
        r.collected.obs.iter().map(|o| format!("`{o}`")).collect::<Vec<_>>().join(", ")
    );
    let _ = writeln!(md, "| environment | episodes | transitions | successful episodes |");
    let _ = writeln!(md, "|---|---:|---:|---:|");
    for (env, eps, tr, ok) in &r.collected.envs {
        if *tr == 0 {
            let _ = writeln!(md, "| {env} | (earlier run) | (earlier run) | (earlier run) |");
        } else {
            let _ = writeln!(md, "| {env} | {eps} | {tr} | {ok} |");
        }
    }

    let _ = writeln!(md, "\n## Distillation (behaviour cloning)\n");
    let _ = writeln!(md, "{} steps, batch {}, learning rate {}.\n", p.bc.steps, p.bc.batch, p.bc.lr);
    let _ = writeln!(md, "| model | seed | parameters | final train loss | held-out loss | held-out R² | wall time (s) | samples/s |");
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|");
    for b in r.bc {
        let s = &b.summary;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            b.model,
            b.seed,
            s.parameters,
            f(s.final_train_loss, 5),
            f(s.held_out.loss, 5),
            f(s.held_out.r2, 4),
            f(b.wall_s, 1),
            f(s.train_samples_per_s, 0)
        );
    }
    let _ = writeln!(md, "\nBC loss curves (training loss blue, held-out loss red, log scale, against steps):\n");
    for b in r.bc {
        let name = format!("{}-s{}", b.model, b.seed);
        copy_plot(&dir.bc_run(&b.model, b.seed).join("loss.png"), &plots.join(format!("bc_{name}.png")))?;
        let _ = writeln!(md, "![{name}](plots/bc_{name}.png)");
    }

    let _ = writeln!(md, "\n## Evaluation\n");
    let _ = writeln!(
        md,
        "{} episodes per environment (distilled policies and baselines), goal seed {}: \
         `mxt eval --envs ... --policy FILE --episodes {} --seed {}` plays the same goals.\n",
        p.eval.episodes,
        super::eval_seed(p.seed),
        p.eval.episodes,
        super::eval_seed(p.seed)
    );
    let (paper_head, paper_rule) = if p.paper.is_some() { (" paper |", "---:|") } else { ("", "") };
    if let Some(paper) = &p.paper {
        let _ = writeln!(
            md,
            "The paper's column is copied from Furuta et al. (ICLR 2023), {}. Its budget: 100k BC steps of batch 256, \
                 4 seeds, its own experts and simulator (Brax); this run: {} BC steps of batch {}, {} seed(s){}.\n",
            paper.table,
            p.bc.steps,
            p.bc.batch,
            p.bc.seeds.len(),
            if p.bc.steps < 100_000 || p.bc.batch < 256 || p.bc.seeds.len() < 4 { ", smaller than the paper's" } else { "" }
        );
    }
    let _ = writeln!(md, "| policy | norm. final distance (mean ± std over seeds) |{paper_head} success rate | runs |");
    let _ = writeln!(md, "|---|---:|{paper_rule}---:|---:|");
    for (name, d, sd, sr, n) in groups(p, r.expert_eval, r.evals) {
        let dist = if n > 1 { format!("{} ± {}", f(d, 4), f(sd, 4)) } else { f(d, 4) };
        let theirs = match &p.paper {
            None => String::new(),
            Some(paper) => match (paper.values.get(&name), paper.std.get(&name)) {
                (Some(v), Some(s)) => format!(" {} ± {} |", f(*v, 4), f(*s, 2)),
                (Some(v), None) => format!(" {} |", f(*v, 4)),
                _ => " – |".to_string(),
            },
        };
        let _ = writeln!(md, "| {name} | {dist} |{theirs} {} | {n} |", f(sr, 3));
    }
    let _ = writeln!(md, "\nPer environment (normalized final distance):\n");
    let cols: Vec<&PolicyEval> = std::iter::once(r.expert_eval).chain(r.evals.iter()).collect();
    let _ = writeln!(md, "| environment | {} |", cols.iter().map(|c| c.policy.as_str()).collect::<Vec<_>>().join(" | "));
    let _ = writeln!(md, "|---|{}", "---:|".repeat(cols.len()));
    let mut rows: Vec<&String> = r.names.iter().collect();
    rows.extend(r.eval_names.iter().filter(|n| !r.names.contains(n)));
    for n in rows {
        let cells: Vec<String> =
            cols.iter().map(|c| c.envs.iter().find(|e| e.env == *n).map_or("–".to_string(), |e| f(e.normalized_distance, 4))).collect();
        let _ = writeln!(md, "| {n} | {} |", cells.join(" | "));
    }
    let bars = BarChart {
        title: "Division: normalized final distance per policy".into(),
        y_label: "normalized final distance (lower is better)".into(),
        bars: cols.iter().map(|c| (c.policy.clone(), c.normalized_distance())).collect(),
    };
    write_bar_chart(&plots.join("division.png"), &bars)?;
    let _ = writeln!(
        md,
        "\n![division](plots/division.png)\n\nDivision normalized final distance per policy, in the column order of the table above.\n"
    );
    write_atomic(&dir.report(), md.as_bytes())?;
    Ok(())
}

/// Copies a run's plot into `plots/` (atomically).
fn copy_plot(src: &std::path::Path, dst: &std::path::Path) -> anyhow::Result<()> {
    let bytes = std::fs::read(src).map_err(|e| anyhow::anyhow!("reading {}: {e}", src.display()))?;
    write_atomic(dst, &bytes)?;
    Ok(())
}
