//! Episodes of a fixed policy: the final distance (the task's distance at
//! the step that ended the episode, as the original's GoalEvalWrapper), the
//! return and the success rate (episodes that ended by termination).
//!
//! Unlike the original's 1000-step scan, which lets quick episodes restart and
//! count again, each environment contributes its first `ceil(K / num_envs)`
//! episodes and the first `K` of those (by round, then environment) are
//! averaged, so short episodes are not over-represented.

use burn::tensor::backend::Backend;
use burn::tensor::{Tensor, TensorData};
use mxt_compiler::{Error, Result};
use serde::{Deserialize, Serialize};

use super::dist::scale_of;
use super::network::Mlp;
use super::normalizer::Normalizer;
use super::Envs;
use crate::rng::Rng;

/// What an evaluation measured.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    pub episodes: usize,
    pub mean_final_distance: f64,
    pub mean_return: f64,
    /// Fraction of episodes that terminated (reached the task's end) rather than timed out.
    pub success_rate: f64,
    pub mean_length: f64,
}

/// Runs `policy` (flat normalized-or-raw observations in, actions in
/// [-1, 1] out) on `envs` reset with `seed` until `episodes` episodes are
/// collected. `max_steps` bounds the batched steps (an error if reached).
pub fn evaluate_with<E: Envs + ?Sized>(
    envs: &mut E,
    episodes: usize,
    seed: u64,
    max_steps: u64,
    mut policy: impl FnMut(&[f64]) -> Result<Vec<f64>>,
) -> Result<EvalResult> {
    let n = envs.num_envs();
    if n == 0 || episodes == 0 {
        return Err(Error::invalid("evaluate", "needs at least one environment and one episode"));
    }
    let rounds = episodes.div_ceil(n);
    let mut obs = envs.reset(seed)?;
    // per env: (final distance, return, success, length) of its finished episodes
    let mut done: Vec<Vec<(f64, f64, bool, u64)>> = vec![Vec::new(); n];
    let mut ret = vec![0.0; n];
    let mut len = vec![0u64; n];
    let mut steps = 0u64;
    while done.iter().any(|d| d.len() < rounds) {
        if steps >= max_steps {
            return Err(Error::invalid("evaluate", format!("{max_steps} steps did not finish {episodes} episodes")));
        }
        let actions = policy(&obs)?;
        let s = envs.step(&actions)?;
        steps += 1;
        for i in 0..n {
            ret[i] += s.reward[i];
            len[i] += 1;
            if s.done[i] {
                if done[i].len() < rounds {
                    done[i].push((s.distance[i], ret[i], !s.truncated[i], len[i]));
                }
                ret[i] = 0.0;
                len[i] = 0;
            }
        }
        obs = s.obs;
    }
    let picked: Vec<(f64, f64, bool, u64)> = (0..rounds).flat_map(|r| done.iter().map(move |d| d[r])).take(episodes).collect();
    let k = picked.len() as f64;
    Ok(EvalResult {
        episodes: picked.len(),
        mean_final_distance: picked.iter().map(|p| p.0).sum::<f64>() / k,
        mean_return: picked.iter().map(|p| p.1).sum::<f64>() / k,
        success_rate: picked.iter().filter(|p| p.2).count() as f64 / k,
        mean_length: picked.iter().map(|p| p.3 as f64).sum::<f64>() / k,
    })
}

/// A trained policy for inference: the policy network, the observation
/// statistics and the scale floor; what data generation and evaluation use.
#[derive(Clone, Debug)]
pub struct Expert<B: Backend> {
    /// The policy network (loc and raw scale per action).
    pub policy: Mlp<B>,
    pub normalizer: Normalizer,
    pub min_std: f64,
    pub device: B::Device,
}

impl<B: Backend> Expert<B> {
    pub fn obs_dim(&self) -> usize {
        self.normalizer.dim()
    }

    /// Actions per observation row (half the policy network's outputs).
    pub fn action_dim(&self) -> usize {
        self.policy.layers.last().map_or(0, |l| l.weight.dims()[1] / 2)
    }

    /// Actions in (-1, 1) for raw observations (`n x obs_dim`): `tanh(loc)`
    /// when `rng` is `None` (deterministic), else `tanh` of a Gaussian sample.
    pub fn act(&self, obs: &[f64], rng: Option<&mut Rng>) -> Result<Vec<f64>> {
        let d = self.obs_dim();
        if d == 0 || !obs.len().is_multiple_of(d) {
            return Err(Error::invalid("expert actions", format!("{} observations are not rows of {d}", obs.len())));
        }
        let n = obs.len() / d;
        let x = Tensor::<B, 2>::from_data(TensorData::new(self.normalizer.apply(obs), [n, d]), &self.device);
        let out = self.policy.forward(x).into_data().convert::<f32>().to_vec::<f32>().unwrap_or_default();
        let a = out.len() / n.max(1) / 2;
        let mut actions = Vec::with_capacity(n * a);
        let mut rng = rng;
        for row in out.chunks_exact(2 * a) {
            for k in 0..a {
                let loc = f64::from(row[k]);
                let u = match rng.as_deref_mut() {
                    None => loc,
                    Some(r) => loc + scale_of(f64::from(row[a + k]), self.min_std) * r.normal(),
                };
                actions.push(u.tanh());
            }
        }
        Ok(actions)
    }

    /// `episodes` episodes on `envs` (reset with `seed`), deterministic
    /// (`tanh(loc)`) or sampled; at most `max_steps` batched steps.
    pub fn evaluate<E: Envs + ?Sized>(
        &self,
        envs: &mut E,
        episodes: usize,
        seed: u64,
        deterministic: bool,
        max_steps: u64,
    ) -> Result<EvalResult> {
        if envs.obs_dim() != self.obs_dim() {
            return Err(Error::invalid(
                "evaluate",
                format!("the policy reads {} observations, the environment gives {}", self.obs_dim(), envs.obs_dim()),
            ));
        }
        let mut rng = Rng::derived(seed, "ppo-eval-actions");
        evaluate_with(envs, episodes, seed, max_steps, |obs| self.act(obs, if deterministic { None } else { Some(&mut rng) }))
    }
}

/// [`Expert::evaluate`] as a function.
pub fn evaluate<B: Backend, E: Envs + ?Sized>(
    expert: &Expert<B>,
    envs: &mut E,
    episodes: usize,
    seed: u64,
    deterministic: bool,
    max_steps: u64,
) -> Result<EvalResult> {
    expert.evaluate(envs, episodes, seed, deterministic, max_steps)
}
