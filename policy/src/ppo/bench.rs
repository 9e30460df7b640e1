//! The learner's share of PPO timed alone (`mxt bench ppo-update`): updates
//! of the expert networks on rollouts of [`SyntheticEnvs`], whose steps cost
//! next to nothing, so the SGD time of an update is what the simulator's
//! environments would see. The digest of the final parameters tells whether
//! two builds (or two runs) trained bit-identically.

use burn::module::AutodiffModule;
use burn::tensor::backend::AutodiffBackend;
use mxt_compiler::{Error, Result};

use super::trainer::{LossStats, Ppo};
use super::{EnvStep, Envs, PpoConfig};
use crate::checkpoint::export_params;
use crate::rng::Rng;

/// Environments of seeded Gaussian noise: observations ~ N(0, 1), rewards
/// ~ N(0, 0.1^2), episodes of `horizon` steps with staggered starts (so
/// every rollout holds truncations at different times).
#[derive(Clone, Debug)]
pub struct SyntheticEnvs {
    n: usize,
    obs_dim: usize,
    action_dim: usize,
    horizon: u32,
    t: Vec<u32>,
    rng: Rng,
}

impl SyntheticEnvs {
    /// `n` environments of these sizes.
    pub fn new(n: usize, obs_dim: usize, action_dim: usize, horizon: u32) -> SyntheticEnvs {
        SyntheticEnvs { n, obs_dim, action_dim, horizon: horizon.max(1), t: vec![0; n], rng: Rng::new(0) }
    }

    fn noise(&mut self, k: usize, scale: f64) -> Vec<f64> {
        (0..k).map(|_| scale * self.rng.normal()).collect()
    }
}

impl Envs for SyntheticEnvs {
    fn num_envs(&self) -> usize {
        self.n
    }

    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn reset(&mut self, seed: u64) -> Result<Vec<f64>> {
        self.rng = Rng::derived(seed, "synthetic-envs");
        let h = self.horizon;
        self.t.iter_mut().enumerate().for_each(|(e, t)| *t = e as u32 % h);
        Ok(self.noise(self.n * self.obs_dim, 1.0))
    }

    fn step(&mut self, actions: &[f64]) -> Result<EnvStep> {
        if actions.len() != self.n * self.action_dim {
            return Err(Error::invalid("synthetic step", format!("{} actions for {} x {}", actions.len(), self.n, self.action_dim)));
        }
        let h = self.horizon;
        let done: Vec<bool> = self
            .t
            .iter_mut()
            .map(|t| {
                *t += 1;
                let end = *t >= h;
                if end {
                    *t = 0;
                }
                end
            })
            .collect();
        Ok(EnvStep {
            obs: self.noise(self.n * self.obs_dim, 1.0),
            reward: self.noise(self.n, 0.1),
            truncated: done.clone(),
            done,
            distance: vec![0.5; self.n],
        })
    }
}

/// What [`time_updates`] measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateTiming {
    /// Timed updates.
    pub updates: u64,
    /// Seconds in their SGD phase (minibatch steps; the rollout excluded).
    pub sgd_s: f64,
    /// Seconds in their rollouts (policy inference and the synthetic steps).
    pub rollout_s: f64,
    /// Policy samples (sequence steps) through SGD per second:
    /// `update_epochs x num_minibatches x batch_size x unroll_length` per update.
    pub sgd_samples_per_s: f64,
    /// The last update's loss terms.
    pub loss: LossStats,
    /// FNV-1a digest of the final parameters' f32 bits.
    pub digest: u64,
}

/// FNV-1a over the bits of every parameter, in module order.
pub fn params_digest(params: &[Vec<f32>]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for x in params.iter().flatten() {
        for b in x.to_bits().to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// Runs `warmup` untimed and `updates` timed PPO updates of a fresh learner
/// (`config`'s networks, seed and schedule) on [`SyntheticEnvs`] of these sizes.
pub fn time_updates<B: AutodiffBackend>(
    config: PpoConfig,
    obs_dim: usize,
    action_dim: usize,
    warmup: u64,
    updates: u64,
    device: &B::Device,
) -> Result<UpdateTiming> {
    if updates == 0 {
        return Err(Error::invalid("PPO update benchmark", "at least one timed update".to_string()));
    }
    let mut envs = SyntheticEnvs::new(config.num_envs, obs_dim, action_dim, 1000);
    let per_update = (config.update_epochs * config.num_minibatches * config.batch_size * config.unroll_length) as f64;
    let mut ppo = Ppo::<B>::new(config, obs_dim, action_dim, serde_json::json!({"bench": "ppo-update"}), device)?;
    for _ in 0..warmup {
        ppo.train_update(&mut envs)?;
    }
    let (mut sgd_s, mut rollout_s, mut loss) = (0.0, 0.0, LossStats::default());
    for _ in 0..updates {
        let r = ppo.train_update(&mut envs)?;
        sgd_s += r.sgd_s;
        rollout_s += r.rollout_s;
        loss = r.loss;
    }
    let digest = params_digest(&export_params(&ppo.net.valid()));
    Ok(UpdateTiming { updates, sgd_s, rollout_s, sgd_samples_per_s: per_update * updates as f64 / sgd_s.max(1e-12), loss, digest })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthetic_environments_are_seeded_and_stagger_their_episodes() {
        let mut a = SyntheticEnvs::new(3, 2, 1, 2);
        let mut b = a.clone();
        assert_eq!(a.reset(7).unwrap(), b.reset(7).unwrap());
        let s = a.step(&[0.0; 3]).unwrap();
        assert_eq!(s, b.step(&[0.0; 3]).unwrap());
        // Environment e starts at step e % 2: the odd one ends first.
        assert_eq!(s.done, vec![false, true, false]);
        assert_eq!(a.step(&[0.0; 3]).unwrap().done, vec![true, false, true]);
        assert!(a.step(&[0.0; 2]).is_err());
        assert_ne!(a.reset(8).unwrap(), b.reset(7).unwrap());
    }

    #[test]
    fn the_digest_sees_every_bit() {
        let p = vec![vec![1.0f32, 2.0], vec![3.0]];
        let mut q = p.clone();
        q[1][0] = f32::from_bits(3.0f32.to_bits() + 1);
        assert_ne!(params_digest(&p), params_digest(&q));
        assert_eq!(params_digest(&p), params_digest(&p.clone()));
    }
}
