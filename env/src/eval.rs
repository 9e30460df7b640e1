//! Evaluation: the paper's normalized final distance and the success rate.
//!
//! The paper (eq. `normalized_dist`) averages, over morphologies and tasks,
//! the expectation over goals of `sum_i (d_i(s_T) - d_min_i) / (d_max_i - d_min_i)`,
//! where `s_T` is the last state of the episode, `d_min_i` the success
//! threshold and `d_max_i` the scene's average initial distance of goal `i`.
//! Here one episode gives one such sum ([`Env::normalized_distance`] at its
//! last state); an environment's value is the mean over its episodes; a
//! division's is the mean over its environments (each weighs the same).
//! Values are not clipped (the paper's range [0, 1] is a typical range, not a bound).
//!
//! The goals are a fixed set per environment and seed: episode k of
//! environment E plays goal k of E's set, drawn from [`goal_seed`]`(seed,
//! E, k)`, so every policy, division and batch layout sees the same goals
//! (docs/fidelity.md "Goals").

use rayon::prelude::*;

use mxt_compiler::{Error, Result};

use super::{goal_seed, Env, Instability};

/// A policy over several environments at once: one action (ctrl order) per environment.
pub type BatchPolicy<'a> = dyn FnMut(&[&Env]) -> Result<Vec<Vec<f64>>> + 'a;

/// One evaluated episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeResult {
    pub seed: u64,
    pub length: u32,
    pub episode_return: f64,
    pub success: bool,
    /// Per goal, the distance at the last state.
    pub final_distances: Vec<f64>,
    /// The paper's per-episode term at the last state.
    pub normalized_distance: f64,
    /// Set when the simulation diverged; the distances are then those of the
    /// last finite state, and the episode counts as a failure.
    pub instability: Option<Instability>,
}

/// The results of one environment.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvEval {
    pub env: String,
    pub episodes: Vec<EpisodeResult>,
}

impl EnvEval {
    /// Mean normalized final distance over the episodes.
    pub fn normalized_distance(&self) -> f64 {
        mean(self.episodes.iter().map(|e| e.normalized_distance))
    }

    /// Fraction of successful episodes.
    pub fn success_rate(&self) -> f64 {
        mean(self.episodes.iter().map(|e| if e.success { 1.0 } else { 0.0 }))
    }

    /// Mean episode return.
    pub fn mean_return(&self) -> f64 {
        mean(self.episodes.iter().map(|e| e.episode_return))
    }

    /// Mean final distance of goal slot `i`.
    pub fn final_distance(&self, i: usize) -> f64 {
        mean(self.episodes.iter().filter_map(|e| e.final_distances.get(i).copied()))
    }
}

/// The results of a division (a named list of environments).
#[derive(Clone, Debug, PartialEq)]
pub struct DivisionEval {
    pub name: String,
    pub envs: Vec<EnvEval>,
}

impl DivisionEval {
    /// The paper's metric: the mean over environments of their mean normalized final distance.
    pub fn normalized_distance(&self) -> f64 {
        mean(self.envs.iter().map(EnvEval::normalized_distance))
    }

    /// Mean over environments of their success rates.
    pub fn success_rate(&self) -> f64 {
        mean(self.envs.iter().map(EnvEval::success_rate))
    }

    /// Episodes in all.
    pub fn episodes(&self) -> usize {
        self.envs.iter().map(|e| e.episodes.len()).sum()
    }
}

/// The summary table of `mxt eval` (and `mxt.evaluate` in Python): one line
/// per environment, then the division's means; `policy` names what acted.
pub fn table(d: &DivisionEval, policy: &str) -> String {
    let w = d.envs.iter().map(|e| e.env.len()).max().unwrap_or(0).max(11);
    let mut s = format!(
        "{:<w$}  {:>8}  {:>12}  {:>8}  {:>11}  {:>8}\n",
        "environment", "episodes", "norm. dist.", "success", "mean return", "unstable"
    );
    for e in &d.envs {
        let unstable = e.episodes.iter().filter(|x| x.instability.is_some()).count();
        s += &format!(
            "{:<w$}  {:>8}  {:>12.4}  {:>8.3}  {:>11.3}  {:>8}\n",
            e.env,
            e.episodes.len(),
            e.normalized_distance(),
            e.success_rate(),
            e.mean_return(),
            unstable
        );
    }
    s += &format!(
        "division {} ({} environments, {} episodes, policy {policy}): normalized final distance {:.4}, success rate {:.3}\n",
        d.name,
        d.envs.len(),
        d.episodes(),
        d.normalized_distance(),
        d.success_rate()
    );
    s
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// Runs `episodes` episodes of every environment with `policy` (called with
/// the environment after each observation; it returns the action in ctrl
/// order). Episode k of environment E plays goal k of its set (`goal_seed(seed, E, k)`).
pub fn evaluate(envs: &mut [Env], policy: &mut dyn FnMut(&Env) -> Vec<f64>, episodes: usize, seed: u64) -> Result<Vec<EnvEval>> {
    let mut batched = |active: &[&Env]| -> Result<Vec<Vec<f64>>> { Ok(active.iter().map(|e| policy(e)).collect()) };
    evaluate_batched(envs, &mut batched, episodes, seed, &mut |_| {})
}

/// [`evaluate`] with all environments in lockstep: `policy` gets every
/// environment whose episodes are not finished (in index order) and returns
/// one action each; physics runs in parallel (rayon). `progress` is called
/// with the number of episodes finished in each control step. With a
/// deterministic policy the results equal [`evaluate`]'s.
pub fn evaluate_batched(
    envs: &mut [Env],
    policy: &mut BatchPolicy<'_>,
    episodes: usize,
    seed: u64,
    progress: &mut dyn FnMut(usize),
) -> Result<Vec<EnvEval>> {
    let names: Vec<String> = envs.iter().map(|e| e.name().to_string()).collect();
    evaluate_batched_seeded(envs, policy, episodes, &|i, k| goal_seed(seed, &names[i], k), progress)
}

/// [`evaluate_batched`] with the reset seed of episode `k` of environment
/// `i` given by `seeds(i, k)` (e.g. copies of one environment splitting its
/// goal set).
pub fn evaluate_batched_seeded(
    envs: &mut [Env],
    policy: &mut BatchPolicy<'_>,
    episodes: usize,
    seeds: &(dyn Fn(usize, u64) -> u64 + Sync),
    progress: &mut dyn FnMut(usize),
) -> Result<Vec<EnvEval>> {
    let n = envs.len();
    let mut results: Vec<EnvEval> =
        envs.iter().map(|e| EnvEval { env: e.name().to_string(), episodes: Vec::with_capacity(episodes) }).collect();
    if episodes == 0 {
        return Ok(results);
    }
    for (i, e) in envs.iter_mut().enumerate() {
        e.reset(seeds(i, 0));
    }
    let mut active: Vec<usize> = (0..n).collect();
    while !active.is_empty() {
        let actions = {
            let view: Vec<&Env> = active.iter().map(|&i| &envs[i]).collect();
            policy(&view)?
        };
        if actions.len() != active.len() {
            return Err(Error::invalid(
                "evaluation",
                format!("the policy returned {} actions for {} environments", actions.len(), active.len()),
            ));
        }
        let mut slots: Vec<(usize, &mut Env, &mut EnvEval)> = envs
            .iter_mut()
            .zip(results.iter_mut())
            .enumerate()
            .filter(|(i, _)| active.binary_search(i).is_ok())
            .map(|(i, (e, r))| (i, e, r))
            .collect();
        // Per slot: (an episode ended, the environment has all its episodes).
        let outcome: Vec<Result<(bool, bool)>> = slots
            .par_iter_mut()
            .zip(actions.par_iter())
            .map(|((i, env, res), action)| {
                let step = env.step(action)?;
                if !env.is_done() {
                    return Ok((false, false));
                }
                res.episodes.push(EpisodeResult {
                    seed: env.seed(),
                    length: env.steps(),
                    episode_return: env.episode_return(),
                    success: step.success,
                    final_distances: env.distances(),
                    normalized_distance: env.normalized_distance(),
                    instability: step.instability,
                });
                let k = res.episodes.len();
                if k < episodes {
                    env.reset(seeds(*i, k as u64));
                    Ok((true, false))
                } else {
                    Ok((true, true))
                }
            })
            .collect();
        drop(slots);
        let mut ended = 0;
        let mut still = Vec::with_capacity(active.len());
        // The first error in environment order, whatever thread met it.
        for (&i, o) in active.iter().zip(outcome) {
            let (episode_ended, all_done) = o?;
            ended += usize::from(episode_ended);
            if !all_done {
                still.push(i);
            }
        }
        if ended > 0 {
            progress(ended);
        }
        active = still;
    }
    Ok(results)
}
