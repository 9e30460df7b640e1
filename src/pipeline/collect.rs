//! Expert datasets (`mxt collect`): per environment, its PPO expert acts
//! (stochastic tanh-Gaussian samples, as the original's data generation)
//! in episodes whose goals are drawn anew at every reset, until the
//! environment has `transitions` recorded steps.
//!
//! Every observation config the distillation may read is derivable: the
//! observation of each requested config (and history) is computed from the
//! simulator state of the same step (`Mtg::observe` on the body states,
//! `qpos`, `qvel`), the way the original regenerates its datasets from the
//! stored physics state (facts 10.2), and written to its own file
//! `OUT/CONFIG[_hH]/ENV.mcap` in the rollout format `mxt train-bc --data
//! mcap:OUT/CONFIG` reads. Those files also carry the body poses of every
//! step (`/poses`), so the trajectories replay in Foxglove.
//!
//! Resumable: a file appears under its final name only when complete
//! (the recorder writes a temporary file and renames it), and an
//! environment whose files all exist is skipped. Deterministic: the goal
//! draws and the action noise of environment `ENV` derive from the seed and
//! the environment's name only.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::ProgressBar;
use mxt_compiler::mtg::State;
use mxt_compiler::scene::Scene;
use mxt_env::{episode_seed, Env};
use mxt_policy::ppo::Expert;
use mxt_policy::Cpu;
use mxt_record::{env_goals, poses, EnvInfo, Outcome, RecordOptions, Recorder, RecordingInfo};
use mxt_sim::rng::Rng;
use rayon::prelude::*;

use super::expert;
use super::preset::ObsSpec;

/// What `collect` needs besides the environments and experts.
#[derive(Clone, Debug)]
pub struct CollectOptions {
    /// Recorded steps per environment.
    pub transitions: u64,
    pub obs: Vec<ObsSpec>,
    pub seed: u64,
    pub episode_length: Option<u32>,
}

/// What happened to one environment.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvCollect {
    pub env: String,
    /// Every file already existed; nothing was simulated.
    pub skipped: bool,
    pub episodes: u64,
    pub transitions: u64,
    /// Episodes that ended by success.
    pub successes: u64,
    pub files: Vec<PathBuf>,
}

/// The dataset file of `env` in observation `spec` under `out`.
pub fn dataset_path(out: &Path, spec: &ObsSpec, env: &str) -> PathBuf {
    out.join(spec.dir_name()).join(format!("{env}.mcap"))
}

/// The seed of environment `env`'s episode sequence under run seed `seed`.
pub fn env_seed(seed: u64, env: &str) -> u64 {
    Rng::derived(seed, &format!("collect-goals-{env}")).next_u64()
}

/// One config's recorder and its frame history.
struct Track {
    spec: ObsSpec,
    rows: usize,
    width: usize,
    rec: Recorder,
    /// Newest first.
    frames: VecDeque<Vec<f64>>,
}

impl Track {
    fn push(&mut self, env: &Env, fill: bool) -> anyhow::Result<Vec<f64>> {
        let state = State { bodies: env.bodies(), qpos: &env.data().qpos, qvel: &env.data().qvel };
        let frame = env.mtg().observe(&self.spec.config, &state)?;
        if fill {
            self.frames = std::iter::repeat_n(frame, self.spec.history).collect();
        } else {
            self.frames.pop_back();
            self.frames.push_front(frame);
        }
        let (w, h) = (self.width, self.spec.history);
        let mut out = vec![0.0; self.rows * w * h];
        for (k, f) in self.frames.iter().enumerate() {
            for r in 0..self.rows {
                out[r * w * h + k * w..r * w * h + (k + 1) * w].copy_from_slice(&f[r * w..(r + 1) * w]);
            }
        }
        Ok(out)
    }
}

/// Records the datasets of one environment (the files missing under `out`).
pub fn collect_env(
    scene: &Scene,
    expert: &Expert<Cpu>,
    policy_label: &str,
    opts: &CollectOptions,
    out: &Path,
    bar: &ProgressBar,
) -> anyhow::Result<EnvCollect> {
    let name = scene.model.clone();
    let missing: Vec<&ObsSpec> = opts.obs.iter().filter(|s| !dataset_path(out, s, &name).is_file()).collect();
    let files: Vec<PathBuf> = opts.obs.iter().map(|s| dataset_path(out, s, &name)).collect();
    if missing.is_empty() {
        bar.inc(opts.transitions);
        return Ok(EnvCollect { env: name, skipped: true, episodes: 0, transitions: 0, successes: 0, files });
    }
    let mut env = expert::expert_env(scene, opts.episode_length)?;
    if expert.obs_dim() != env.flat_obs().len() {
        anyhow::bail!("the expert of '{name}' reads {} observations; the environment gives {}", expert.obs_dim(), env.flat_obs().len());
    }
    let seed = env_seed(opts.seed, &name);
    let info = RecordingInfo { policy: policy_label.to_string(), seed: opts.seed, mxt_version: String::new() };
    let mut tracks = Vec::with_capacity(missing.len());
    for spec in missing {
        let layout = env.mtg().layout(&spec.config)?;
        let (rows, width) = (layout.row_count, layout.width);
        let mut rec = Recorder::create(&dataset_path(out, spec, &name), &info, RecordOptions::default())?;
        let mut env_info = EnvInfo::of_env(&env, seed);
        env_info.obs_config = spec.config.clone();
        env_info.history = spec.history;
        env_info.rows = rows;
        env_info.width = width;
        rec.add_env(&env_info)?;
        tracks.push(Track { spec: spec.clone(), rows, width, rec, frames: VecDeque::new() });
    }
    let mut noise = Rng::derived(opts.seed, &format!("collect-actions-{name}"));
    let (mut transitions, mut episodes, mut successes) = (0u64, 0u64, 0u64);
    while transitions < opts.transitions {
        let ep_seed = episode_seed(seed, 0, episodes);
        env.reset(ep_seed);
        let goals = env_goals(&env);
        for t in &mut tracks {
            t.rec.begin_episode(0, ep_seed, &goals)?;
        }
        let mut fill = true;
        loop {
            let pose = poses(env.model(), env.data());
            for t in &mut tracks {
                let obs = t.push(&env, fill)?;
                t.rec.observe(0, &obs, &pose)?;
            }
            fill = false;
            if env.is_done() || transitions >= opts.transitions {
                break;
            }
            let action = expert.act(env.flat_obs(), Some(&mut noise))?;
            let step = env.step(&action)?;
            let outcome = Outcome::from(&step);
            for t in &mut tracks {
                t.rec.act(0, &action, &outcome)?;
            }
            transitions += 1;
            successes += u64::from(step.success);
            bar.inc(1);
        }
        for t in &mut tracks {
            t.rec.end_episode(0)?;
        }
        episodes += 1;
    }
    for t in tracks {
        t.rec.finish().with_context(|| format!("finishing the {} dataset of {name}", t.spec.dir_name()))?;
    }
    Ok(EnvCollect { env: name, skipped: false, episodes, transitions, successes, files })
}

/// Records the datasets of every environment of `scenes` (in parallel),
/// each with its expert from `experts/ENV/`.
pub fn collect_all(
    scenes: &[Scene],
    experts: &Path,
    opts: &CollectOptions,
    out: &Path,
    bar: &ProgressBar,
) -> anyhow::Result<Vec<EnvCollect>> {
    scenes
        .par_iter()
        .map(|scene| {
            let name = &scene.model;
            let done = opts.obs.iter().all(|s| dataset_path(out, s, name).is_file());
            if done {
                bar.inc(opts.transitions);
                let files = opts.obs.iter().map(|s| dataset_path(out, s, name)).collect();
                return Ok(EnvCollect { env: name.clone(), skipped: true, episodes: 0, transitions: 0, successes: 0, files });
            }
            let x = expert::load(experts, name)?;
            let label = format!("expert:{}", expert::expert_file(experts, name).display());
            collect_env(scene, &x, &label, opts, out, bar).with_context(|| format!("collecting '{name}'"))
        })
        .collect()
}
