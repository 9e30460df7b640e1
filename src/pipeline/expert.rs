//! PPO experts on simulated environments: training (through
//! `mxt_policy::ppo::run`), loading and the normalized-distance evaluation.
//!
//! An expert of environment `ENV` lives in `DIR/ENV/` as `mxt train-expert`
//! leaves it: `expert.mxtppo`, `learning.csv`, `learning.png`,
//! `summary.json`. Experts observe what `mxt train-expert` gives them: the
//! flat MTG observation of [`EXPERT_OBS`] (`amorpheus`, history 1), through
//! `mxt_policy::ppo::sim::SimEnvs`; the run description is the same
//! (`{"env": NAME}`), so either program can resume the other's checkpoint.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mxt_compiler::scene::Scene;
use mxt_env::{Env, EnvConfig};
use mxt_policy::ppo::sim::{SimEnvs, PPO_OBS_CONFIG};
use mxt_policy::ppo::trainer::load_expert;
use mxt_policy::ppo::{Activation, Expert, PpoConfig, RunFiles, RunOptions, RunSummary};
use mxt_policy::{Cpu, CpuTrain};

use super::preset::ExpertStage;
use super::ExpertRecord;

/// The observation config experts read (flat, history 1): `mxt train-expert`'s.
pub const EXPERT_OBS: &str = PPO_OBS_CONFIG;

/// The environment config of experts.
pub fn expert_env_config() -> EnvConfig {
    EnvConfig { obs: EXPERT_OBS.to_string(), history: 1, frame_skip: 0 }
}

/// One environment built for an expert, with the preset's episode length.
pub fn expert_env(scene: &Scene, episode_length: Option<u32>) -> anyhow::Result<Env> {
    let mut env = Env::new(scene, &expert_env_config()).with_context(|| format!("environment '{}'", scene.model))?;
    if let Some(n) = episode_length {
        env.set_episode_length(n);
    }
    Ok(env)
}

/// The PPO preset `name` (`cpu` or `brax`) before any override.
pub fn preset_config(name: &str) -> anyhow::Result<PpoConfig> {
    match name {
        "cpu" => Ok(PpoConfig::cpu()),
        "brax" => Ok(PpoConfig::brax()),
        other => bail!("PPO preset '{other}': expected cpu or brax"),
    }
}

/// The PPO settings of an expert stage (`mxt train-expert` builds a stage from its flags).
pub fn ppo_config(stage: &ExpertStage, seed: u64) -> anyhow::Result<PpoConfig> {
    let mut c = preset_config(&stage.preset)?;
    if let Some(e) = stage.num_envs {
        // Keep the preset's unrolls per environment per update unless the batch size is given.
        let unrolls = c.unrolls_per_update();
        c.num_envs = e;
        if stage.batch_size.is_none() {
            c.batch_size = (e * unrolls / c.num_minibatches).max(1);
        }
    }
    let set = |dst: &mut f64, v: Option<f64>| *dst = v.unwrap_or(*dst);
    c.batch_size = stage.batch_size.unwrap_or(c.batch_size);
    c.num_minibatches = stage.minibatches.unwrap_or(c.num_minibatches);
    set(&mut c.adam.lr, stage.lr);
    c.checkpoint_every = stage.checkpoint_every.unwrap_or(c.checkpoint_every);
    c.eval_every = stage.eval_every.unwrap_or(c.eval_every);
    set(&mut c.progress_reward, stage.progress_reward);
    set(&mut c.heading_reward, stage.heading_reward);
    set(&mut c.reward_scaling, stage.reward_scaling);
    set(&mut c.entropy_cost, stage.entropy_cost);
    set(&mut c.discount, stage.discount);
    c.normalize_advantage |= stage.normalize_advantage;
    c.fixed_goals |= stage.fixed_goals;
    if let Some(h) = &stage.policy_hidden {
        c.policy_hidden = h.clone();
    }
    if let Some(h) = &stage.value_hidden {
        c.value_hidden = h.clone();
    }
    if let Some(a) = &stage.activation {
        c.activation = Activation::parse(a).with_context(|| format!("activation '{a}': expected relu or swish"))?;
    }
    // PPO's periodic evaluations use at most one copy per training environment.
    c.eval_episodes = stage.eval_episodes.min(c.num_envs.max(1));
    c.seed = seed;
    c.total_steps = stage.steps;
    c.validate()?;
    Ok(c)
}

/// The run description stored in an expert's checkpoint (`mxt train-expert`'s).
pub fn run_info(env: &str) -> serde_json::Value {
    serde_json::json!({ "env": env })
}

/// Trains (or resumes) the expert of `scene` in `dir`.
pub fn train(
    scene: &Scene,
    stage: &ExpertStage,
    seed: u64,
    episode_length: Option<u32>,
    dir: &Path,
    progress: bool,
) -> anyhow::Result<RunSummary> {
    let c = ppo_config(stage, seed)?;
    let template = expert_env(scene, episode_length)?;
    let mut envs = SimEnvs::from_envs(vec![template.clone(); c.num_envs])?
        .with_progress_reward(c.progress_reward)
        .with_heading_reward(c.heading_reward)?
        .with_fixed_goals(c.fixed_goals);
    let mut eval = SimEnvs::from_envs(vec![template; c.eval_episodes])?;
    let info = run_info(&scene.model);
    let resume = RunFiles::in_dir(dir).checkpoint.exists();
    let opts = RunOptions { resume, progress, ..Default::default() };
    Ok(mxt_policy::ppo::run::<CpuTrain, _, _>(&mut envs, Some(&mut eval), &c, info, dir, &opts, &Default::default())?)
}

/// The file the expert of `env` under `experts` loads from: its training
/// checkpoint `ENV/expert.mxtppo`, or, when there is none, its
/// inference-only `ENV/policy.mxtexp` (the files kept in docs/experts/).
pub fn expert_file(experts: &Path, env: &str) -> PathBuf {
    let files = RunFiles::in_dir(&experts.join(env));
    if files.checkpoint.is_file() {
        files.checkpoint
    } else {
        files.policy
    }
}

/// Loads the expert of `env` from [`expert_file`].
pub fn load(experts: &Path, env: &str) -> anyhow::Result<Expert<Cpu>> {
    let path = expert_file(experts, env);
    if !path.is_file() {
        let files = RunFiles::in_dir(&experts.join(env));
        bail!(
            "no expert for '{env}': neither {} nor {} exists (train it with `mxt train-expert {env} --out {}`)",
            files.checkpoint.display(),
            files.policy.display(),
            experts.join(env).display()
        );
    }
    let info = mxt_policy::ppo::trainer::expert_run_info(&path)?;
    if info != run_info(env) {
        bail!("{}: the checkpoint trains {info}, not the expert of '{env}'", path.display());
    }
    Ok(load_expert::<CpuTrain>(&path, &Default::default())?)
}

/// Takes the kept expert of `env` from `kept` (`KEPT/ENV/`, as
/// `mxt train-expert` or docs/experts/ leave it) into the run's expert
/// directory `dir`: its policy file (checked to be the expert of `env`) and,
/// when present, its `summary.json` and learning curve (`learning.csv`,
/// `learning.png`). Every file is copied atomically; nothing is trained.
/// The record has the training figures of the kept run.
pub fn adopt_kept(kept_dir: &str, env: &str, dir: &Path) -> anyhow::Result<ExpertRecord> {
    let kept = Path::new(kept_dir);
    let from = kept.join(env);
    let src = RunFiles::in_dir(&from);
    let policy = expert_file(kept, env);
    if !policy.is_file() {
        bail!(
            "expert.kept '{}': no kept expert for '{env}' (neither {} nor {} exists; relative paths are taken from the current directory)",
            kept.display(),
            src.checkpoint.display(),
            src.policy.display()
        );
    }
    // Refuses the expert of another environment before anything is copied.
    load(kept, env)?;
    let summary: Option<RunSummary> = match std::fs::read_to_string(&src.summary) {
        Ok(text) => Some(
            serde_json::from_str(&text).with_context(|| format!("{}: not a summary.json of `mxt train-expert`", src.summary.display()))?,
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(e).with_context(|| format!("reading {}", src.summary.display())),
    };
    let rows = mxt_policy::ppo::trainer::read_metrics(&src.metrics, summary.as_ref().map_or(u64::MAX, |s| s.updates))?;
    let dst = RunFiles::in_dir(dir);
    let copy = |a: &Path, b: &Path| -> anyhow::Result<()> {
        let bytes = std::fs::read(a).with_context(|| format!("reading {}", a.display()))?;
        mxt_compiler::atomic::write_atomic(b, &bytes)?;
        Ok(())
    };
    for (a, b) in [(&src.metrics, &dst.metrics), (&src.plot, &dst.plot), (&src.summary, &dst.summary)] {
        if a.is_file() {
            copy(a, b)?;
        }
    }
    // The policy file goes last: its presence is what later stages load.
    let target = if policy == src.checkpoint { &dst.checkpoint } else { &dst.policy };
    copy(&policy, target)?;
    // Without a summary (some kept runs were continued by hand), the learning curve tells the steps.
    let last = rows.last();
    Ok(ExpertRecord {
        env: env.to_string(),
        env_steps: summary.as_ref().map_or(last.map_or(0, |r| r.env_steps), |s| s.env_steps),
        updates: summary.as_ref().map_or(last.map_or(0, |r| r.update), |s| s.updates),
        wall_s: summary.as_ref().map_or(f64::NAN, |s| s.wall_s),
        env_steps_per_s: 0.0,
        sgd_s: 0.0,
        resumed: false,
        train_s: 0.0,
        kept: Some(kept_dir.to_string()),
    }
    .timed(&rows, summary.as_ref().map_or(f64::NAN, |s| s.rollout_steps_per_s)))
}

/// Deterministic actions of the experts (by environment name) for `view`.
pub fn expert_actions(experts: &std::collections::HashMap<String, Expert<Cpu>>, view: &[&Env]) -> mxt_compiler::Result<Vec<Vec<f64>>> {
    view.iter()
        .map(|e| {
            let x = experts
                .get(e.name())
                .ok_or_else(|| mxt_compiler::Error::invalid("expert evaluation", format!("no expert for '{}'", e.name())))?;
            x.act(e.flat_obs(), None)
        })
        .collect()
}
