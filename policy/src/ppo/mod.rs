//! PPO experts as in Brax v1 (facts section 9.1): an MLP actor-critic with a
//! tanh-squashed Gaussian policy, GAE, the clipped surrogate, value loss and
//! entropy bonus, running observation normalization, element-wise gradient
//! clipping, resumable checkpoints and a learning curve. docs/ppo.md lists
//! the hyperparameters and where they differ from Brax.
//!
//! PPO talks to environments only through [`Envs`] (a batch of environments
//! with flat observations), so it runs on the toy tasks of [`toy`] as well
//! as on the simulator's environments.
//!
//! - [`bench`]: PPO updates timed on synthetic rollouts (`mxt bench ppo-update`).
//! - [`dist`]: the tanh-Gaussian (Brax's `NormalTanhDistribution`).
//! - [`network`]: the actor-critic MLPs.
//! - [`normalizer`]: running observation statistics.
//! - [`gae`]: generalized advantage estimation with Brax's masks.
//! - [`trainer`]: rollouts, updates, checkpoints, `run` (what `mxt train-expert` calls).
//! - [`eval`]: episodes of a fixed policy and their final distances.
//! - [`toy`]: a 2-D point mass that must reach a random goal.
//! - [`sim`]: the simulator's `VecEnv` as [`Envs`].

pub mod bench;
pub mod dist;
pub mod eval;
pub mod gae;
pub mod network;
pub mod normalizer;
pub mod policy_file;
pub mod sim;
pub mod toy;
pub mod trainer;

use mxt_compiler::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::optim::{AdamConfig, Clip};

pub use eval::{evaluate, evaluate_with, EvalResult, Expert};
pub use network::Activation;
pub use trainer::{run, Ppo, RunFiles, RunOptions, RunSummary};

/// What one batched step returns, one entry per environment.
///
/// An environment whose episode ended (`done`) has already been reset:
/// its `obs` rows are the first observation of the next episode, while
/// `reward` and `distance` belong to the step that ended the episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EnvStep {
    /// `num_envs * obs_dim`, row-major.
    pub obs: Vec<f64>,
    pub reward: Vec<f64>,
    /// The episode ended at this step (terminated or truncated).
    pub done: Vec<bool>,
    /// The episode ended because of the time limit, not the task
    /// (Brax's `truncation`); implies `done`.
    pub truncated: Vec<bool>,
    /// The task's distance to its goal after this step (the evaluation metric).
    pub distance: Vec<f64>,
}

/// A batch of environments with flat observations and auto-reset.
///
/// Implementations must be deterministic: the same `reset` seed followed by
/// the same actions gives the same steps. PPO's bit-identical resume relies
/// on that and on nothing else (it re-resets the batch at checkpoint
/// boundaries instead of saving environment state).
pub trait Envs {
    fn num_envs(&self) -> usize;
    fn obs_dim(&self) -> usize;
    /// Actions per environment, each in [-1, 1].
    fn action_dim(&self) -> usize;
    /// The longest episode, in steps, when episodes are bounded. PPO uses it
    /// to refuse a checkpoint period that would re-reset the batch before
    /// any episode could run its course.
    fn episode_length(&self) -> Option<u64> {
        None
    }
    /// Starts a new episode in every environment; returns `num_envs * obs_dim` observations.
    fn reset(&mut self, seed: u64) -> Result<Vec<f64>>;
    /// Applies `actions` (`num_envs * action_dim`, row-major) to every environment.
    fn step(&mut self, actions: &[f64]) -> Result<EnvStep>;
}

/// Every PPO setting (stored in checkpoints).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PpoConfig {
    /// Parallel environments (the original's 2048).
    pub num_envs: usize,
    /// Steps per unroll (sequence) (5).
    pub unroll_length: usize,
    /// Sequences per minibatch (1024).
    pub batch_size: usize,
    /// Minibatches per epoch (32); one update collects
    /// `batch_size * num_minibatches` sequences.
    pub num_minibatches: usize,
    /// Passes over one update's data (4).
    pub update_epochs: usize,
    pub discount: f64,
    pub gae_lambda: f64,
    /// PPO clip epsilon (0.3).
    pub clip_epsilon: f64,
    /// Weight of the mean squared value error (0.25 = Brax's 0.5 x 0.5).
    pub value_cost: f64,
    pub entropy_cost: f64,
    /// Rewards are multiplied by this in the loss (1.0).
    pub reward_scaling: f64,
    /// Running mean/std normalization of observations.
    pub normalize_observations: bool,
    /// Standardize advantages per minibatch (newer Brax; off in the original).
    pub normalize_advantage: bool,
    /// Weight of the progress bonus the simulated environments add to the
    /// task reward (`SimEnvs`): `w x (d_before - d_after)` per step, with `d`
    /// the paper's normalized distance, so approaching a goal from `d_max` to
    /// `d_min` earns `w` in total whatever the task's scale. It is
    /// potential-based shaping (Ng et al. 1999, potential `-w d`), which keeps
    /// the task's optimal behaviour; 0 is the original's reward. docs/ppo.md
    /// says why experts use it.
    #[serde(default)]
    pub progress_reward: f64,
    /// Weight of the heading bonus (`SimEnvs::with_heading_reward`):
    /// `w x (h_after - h_before) / 2` per step, `h` the cosine between the
    /// root's heading and the direction to the goal, so turning from facing
    /// away to facing the goal earns `w`. Potential-based like
    /// `progress_reward`; for bodies with a front (the worm). 0: off.
    #[serde(default)]
    pub heading_reward: f64,
    /// The original's goal protocol (facts 15.5): every training environment
    /// keeps the goal of its first episode for the whole run, so training
    /// sees `num_envs` goals in all. The caller applies it to the
    /// environments (`SimEnvs::with_fixed_goals`); the learner then re-resets
    /// them at checkpoint boundaries with the same seed, which redraws
    /// nothing. Off: a new goal at every reset (docs/fidelity.md).
    #[serde(default)]
    pub fixed_goals: bool,
    /// Adam and gradient clipping (lr 3e-4, element-wise clip 0.1).
    pub adam: AdamConfig,
    /// Policy MLP hidden sizes (the original's `ppo_mlp.py`: 256, 256).
    pub policy_hidden: Vec<usize>,
    /// Value MLP hidden sizes (the original's: 256, 256).
    pub value_hidden: Vec<usize>,
    /// Nonlinearity of both MLPs (the original's ReLU). Checkpoints written
    /// before it was recorded were trained with Brax's default, swish.
    #[serde(default = "Activation::legacy")]
    pub activation: Activation,
    /// Added to softplus(scale) (Brax's `min_std`, 0.001).
    pub min_std: f64,
    pub seed: u64,
    /// Environment steps to train for; training stops after the first update
    /// that reaches it.
    pub total_steps: u64,
    /// Checkpoint every this many updates; the environments are re-reset at
    /// the same boundaries (0: only at the end).
    pub checkpoint_every: u64,
    /// Deterministic evaluation every this many updates (0: only at the end).
    pub eval_every: u64,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
}

impl PpoConfig {
    /// The original's settings (facts 9.1) on its 2048 environments.
    pub fn brax() -> PpoConfig {
        PpoConfig {
            num_envs: 2048,
            unroll_length: 5,
            batch_size: 1024,
            num_minibatches: 32,
            update_epochs: 4,
            discount: 0.97,
            gae_lambda: 0.95,
            clip_epsilon: 0.3,
            value_cost: 0.25,
            entropy_cost: 1e-2,
            reward_scaling: 1.0,
            normalize_observations: true,
            normalize_advantage: false,
            progress_reward: 0.0,
            heading_reward: 0.0,
            fixed_goals: false,
            adam: AdamConfig { lr: 3e-4, beta1: 0.9, beta2: 0.999, eps: 1e-8, clip: Clip::Value(0.1) },
            policy_hidden: vec![256; 2],
            value_hidden: vec![256; 2],
            activation: Activation::Relu,
            min_std: 1e-3,
            seed: 0,
            total_steps: 100_000_000,
            checkpoint_every: 10,
            eval_every: 30,
            eval_episodes: 128,
        }
    }

    /// The CPU adaptation (docs/ppo.md): the same per-environment schedule
    /// (16 unrolls of 5 steps per environment per update, 4 epochs) on 128
    /// environments with 8 minibatches of 256 sequences, so an update is
    /// 10,240 environment steps and 32 gradient steps instead of 163,840 and
    /// 128; 32 evaluation episodes instead of 128 (each is up to 1000 steps).
    pub fn cpu() -> PpoConfig {
        PpoConfig {
            num_envs: 128,
            batch_size: 256,
            num_minibatches: 8,
            total_steps: 10_000_000,
            checkpoint_every: 20,
            eval_every: 50,
            eval_episodes: 32,
            ..Self::brax()
        }
    }

    /// Sequences collected per update.
    pub fn sequences_per_update(&self) -> usize {
        self.batch_size * self.num_minibatches
    }

    /// Unrolls of `unroll_length` steps each environment makes per update.
    pub fn unrolls_per_update(&self) -> usize {
        self.sequences_per_update() / self.num_envs.max(1)
    }

    /// Environment steps per update.
    pub fn steps_per_update(&self) -> u64 {
        (self.sequences_per_update() * self.unroll_length) as u64
    }

    /// Steps each environment makes per update.
    pub fn steps_per_env_per_update(&self) -> u64 {
        (self.unrolls_per_update() * self.unroll_length) as u64
    }

    /// Steps each environment runs between two re-resets (at checkpoint
    /// boundaries); `None` when only the end checkpoints.
    pub fn steps_between_resets(&self) -> Option<u64> {
        (self.checkpoint_every > 0).then(|| self.checkpoint_every * self.steps_per_env_per_update())
    }

    /// Updates needed to reach `total_steps`.
    pub fn total_updates(&self) -> u64 {
        self.total_steps.div_ceil(self.steps_per_update().max(1))
    }

    /// Checks the settings fit together.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::invalid("PPO config", m));
        if self.num_envs == 0 || self.unroll_length == 0 || self.batch_size == 0 || self.num_minibatches == 0 || self.update_epochs == 0 {
            return bad("num_envs, unroll_length, batch_size, num_minibatches and update_epochs must be positive".into());
        }
        if !self.sequences_per_update().is_multiple_of(self.num_envs) {
            return bad(format!(
                "batch_size x num_minibatches ({}) must be a multiple of num_envs ({})",
                self.sequences_per_update(),
                self.num_envs
            ));
        }
        if !(0.0..=1.0).contains(&self.discount) || !(0.0..=1.0).contains(&self.gae_lambda) {
            return bad("discount and gae_lambda must lie in [0, 1]".into());
        }
        // Written so that NaN fails the check too.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let not_positive = !(self.clip_epsilon > 0.0) || !(self.min_std > 0.0) || !(self.adam.lr > 0.0);
        if not_positive {
            return bad("clip_epsilon, min_std and the learning rate must be positive".into());
        }
        if ![self.progress_reward, self.heading_reward, self.reward_scaling, self.entropy_cost].iter().all(|v| v.is_finite()) {
            return bad("progress_reward, heading_reward, reward_scaling and entropy_cost must be finite".into());
        }
        if self.eval_episodes == 0 {
            return bad("eval_episodes must be positive".into());
        }
        Ok(())
    }
}
