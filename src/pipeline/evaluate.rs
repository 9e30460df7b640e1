//! Division evaluation for the pipeline: policies (experts, distilled
//! checkpoints, `random`, `zero`) on many environments at once, each
//! environment split over a few copies so that its episodes run in parallel.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Context;
use mxt_policy::graph::EnvGraph;
use mxt_policy::infer::Inference;
use mxt_policy::ppo::trainer::{is_ppo_checkpoint, load_expert};
use mxt_policy::ppo::Expert;
use mxt_policy::{Cpu, CpuTrain};

use super::expert::expert_env_config;
use mxt_env::eval::{evaluate_batched_seeded, EnvEval};
use mxt_env::goal_seed;
use mxt_env::{Env, EnvConfig};
use mxt_sim::rng::Rng;

/// Copies per environment at most (the episodes of one environment run on them in lockstep).
pub const MAX_COPIES: usize = 16;

/// The largest divisor of `episodes` not above `MAX_COPIES`.
fn copies(episodes: usize) -> usize {
    (1..=MAX_COPIES.min(episodes.max(1))).rev().find(|c| episodes.is_multiple_of(*c)).unwrap_or(1)
}

/// A batch policy: one action vector per environment.
pub type BatchPolicy<'a> = dyn FnMut(&[&Env]) -> mxt_compiler::Result<Vec<Vec<f64>>> + 'a;

/// `episodes` episodes of every environment of `envs` under `policy`: goals
/// 0 to `episodes - 1` of each environment's evaluation goal set
/// (`mxt_env::goal_seed`), whatever the copies. Environment `i` runs on `c`
/// copies (`c` divides `episodes`); copy `j` plays goals `j, j + c, ...`;
/// the result lists them in goal order. Deterministic for a deterministic policy.
pub fn evaluate_envs(
    envs: &[Env],
    episodes: usize,
    seed: u64,
    policy: &mut BatchPolicy<'_>,
    progress: &mut dyn FnMut(usize),
) -> anyhow::Result<Vec<EnvEval>> {
    let c = copies(episodes);
    let mut all: Vec<Env> = envs.iter().flat_map(|e| std::iter::repeat_n(e.clone(), c)).collect();
    let names: Vec<&str> = envs.iter().map(|e| e.name()).collect();
    let seeds = |w: usize, k: u64| goal_seed(seed, names[w / c], k * c as u64 + (w % c) as u64);
    let results = evaluate_batched_seeded(&mut all, policy, episodes / c, &seeds, progress)?;
    Ok(envs
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let mine = &results[i * c..(i + 1) * c];
            let episodes = (0..episodes / c).flat_map(|k| mine.iter().map(move |r| r.episodes[k].clone())).collect();
            EnvEval { env: e.name().to_string(), episodes }
        })
        .collect())
}

/// A policy the evaluation stage runs.
pub enum Policy {
    Zero,
    /// Uniform in each actuator's ctrlrange ([-1, 1] when unlimited).
    Random(Rng),
    Checkpoint {
        inference: Box<Inference<Cpu>>,
        graphs: HashMap<String, EnvGraph>,
    },
    /// A PPO expert (`mxt train-expert`), deterministic (`tanh(loc)`), on
    /// the flat observation it was trained on.
    Expert(Box<Expert<Cpu>>),
}

impl Policy {
    /// `zero`, `random` (seeded), a `mxt train-bc` checkpoint or a PPO
    /// expert (`expert.mxtppo`, told apart by its header).
    pub fn named(name: &str, seed: u64) -> anyhow::Result<Policy> {
        Ok(match name {
            "zero" => Policy::Zero,
            "random" => Policy::Random(Rng::derived(seed, "pipeline-random-policy")),
            path if is_ppo_checkpoint(Path::new(path)) => {
                let expert =
                    load_expert::<CpuTrain>(Path::new(path), &Default::default()).with_context(|| format!("loading expert {path}"))?;
                Policy::Expert(Box::new(expert))
            }
            path => {
                let inference =
                    Inference::<Cpu>::load(Path::new(path), &Default::default()).with_context(|| format!("loading policy {path}"))?;
                Policy::Checkpoint { inference: Box::new(inference), graphs: HashMap::new() }
            }
        })
    }

    /// The environment config the policy reads (`fallback` for zero and random).
    pub fn env_config(&self, fallback: &EnvConfig) -> EnvConfig {
        match self {
            Policy::Checkpoint { inference, .. } => {
                EnvConfig { obs: inference.config.obs_config.clone(), history: inference.config.history.max(1), frame_skip: 0 }
            }
            Policy::Expert(_) => expert_env_config(),
            _ => fallback.clone(),
        }
    }

    /// Actions (ctrl order) for each environment of `envs`.
    pub fn act(&mut self, envs: &[&Env]) -> mxt_compiler::Result<Vec<Vec<f64>>> {
        match self {
            Policy::Zero => Ok(envs.iter().map(|e| vec![0.0; e.action_dim()]).collect()),
            Policy::Random(rng) => Ok(envs
                .iter()
                .map(|e| {
                    e.ctrl_range()
                        .iter()
                        .map(|r| match r {
                            Some([lo, hi]) => rng.range(*lo, *hi),
                            None => rng.range(-1.0, 1.0),
                        })
                        .collect()
                })
                .collect()),
            Policy::Checkpoint { inference, graphs } => {
                for e in envs {
                    if !graphs.contains_key(e.name()) {
                        graphs.insert(e.name().to_string(), inference.graph(e.mtg())?);
                    }
                }
                let obs: Vec<Vec<f32>> = envs
                    .iter()
                    .map(|e| {
                        let mut v = Vec::new();
                        e.obs_f32_into(&mut v);
                        v
                    })
                    .collect();
                let items: Vec<(&EnvGraph, &[f32])> = envs.iter().zip(&obs).map(|(e, o)| (&graphs[e.name()], o.as_slice())).collect();
                Ok(inference.act(&items)?.into_iter().map(|a| a.into_iter().map(f64::from).collect()).collect())
            }
            Policy::Expert(expert) => {
                // One batched forward pass for all copies.
                let mut obs = Vec::with_capacity(envs.len() * expert.obs_dim());
                for e in envs {
                    if e.flat_obs().len() != expert.obs_dim() || e.action_dim() != expert.action_dim() {
                        return Err(mxt_compiler::Error::invalid(
                            format!("environment '{}'", e.name()),
                            format!(
                                "{} observations and {} actions; the expert was trained on {} and {}",
                                e.flat_obs().len(),
                                e.action_dim(),
                                expert.obs_dim(),
                                expert.action_dim()
                            ),
                        ));
                    }
                    obs.extend_from_slice(e.flat_obs());
                }
                let actions = expert.act(&obs, None)?;
                Ok(actions.chunks_exact(expert.action_dim()).map(<[f64]>::to_vec).collect())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{copies, evaluate_envs};
    use mxt_env::{Env, EnvConfig};

    /// However many copies play an environment's episodes, they are goals 0..K of its set.
    #[test]
    fn copies_play_the_environments_goal_set_in_order() {
        let mut env = Env::new(&mxt_compiler::compose::compile_env("ant_reach_3").unwrap(), &EnvConfig::default()).unwrap();
        env.set_episode_length(2);
        let mut zero = |v: &[&Env]| -> mxt_compiler::Result<Vec<Vec<f64>>> { Ok(v.iter().map(|e| vec![0.0; e.action_dim()]).collect()) };
        let split = evaluate_envs(std::slice::from_ref(&env), 6, 3, &mut zero, &mut |_| {}).unwrap();
        assert_eq!(copies(6), 6);
        let mut one = [env];
        let direct = mxt_env::eval::evaluate_batched(&mut one, &mut zero, 6, 3, &mut |_| {}).unwrap();
        assert_eq!(split, direct);
    }

    #[test]
    fn copies_divide_the_episodes() {
        assert_eq!(copies(64), 16);
        assert_eq!(copies(12), 12);
        assert_eq!(copies(17), 1);
        assert_eq!(copies(1), 1);
        assert_eq!(copies(40), 10);
    }
}
