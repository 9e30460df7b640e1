//! [`Envs`] over the simulator's [`VecEnv`]: the flat MTG observation of
//! each environment (`Env::flat_obs`, row-major rows of the config's layout)
//! and ctrl-order actions. All environments of one batch must have the same
//! observation and action sizes (the MLP's input and output are fixed), so
//! a batch is normally one scene replicated.
//!
//! `distance` is the paper's normalized distance (`Env::normalized_distance`,
//! at the episode's last state when the step ended it). A diverged
//! simulation ends its episode as truncated (no bootstrap through it, no
//! advantage for it). `reset(seed)` rebuilds the [`VecEnv`] under that seed,
//! so the episode seeds after a reset depend on the seed only, not on how
//! many episodes ran before (what bit-identical resume needs).
//!
//! With [`SimEnvs::with_progress_reward`] each step's reward also gets
//! `w x (d_before - d_after)` in normalized distance (PPO's
//! `progress_reward`); at an episode's end `d_after` is its last state's.

use mxt_compiler::scene::Scene;
use mxt_compiler::{Error, Result};
use mxt_sim::env::{Env, EnvConfig, VecEnv};

use super::{EnvStep, Envs};

/// The observation config PPO experts read in the original (`train_ppo_mlp.py`'s default).
pub const PPO_OBS_CONFIG: &str = "amorpheus";

/// A batch of simulated environments seen as [`Envs`].
pub struct SimEnvs {
    vec: VecEnv,
    obs_dim: usize,
    action_dim: usize,
    actions: Vec<Vec<f64>>,
    progress_reward: f64,
    /// Normalized distance of every environment's current state.
    distance: Vec<f64>,
}

impl SimEnvs {
    /// `n` copies of `scene` observed with `cfg`.
    pub fn new(scene: &Scene, cfg: &EnvConfig, n: usize) -> Result<SimEnvs> {
        if n == 0 {
            return Err(Error::invalid(format!("environment '{}'", scene.model), "needs at least one environment"));
        }
        let env = Env::new(scene, cfg)?;
        SimEnvs::from_envs(vec![env; n])
    }

    /// Already built environments (same observation and action sizes).
    pub fn from_envs(envs: Vec<Env>) -> Result<SimEnvs> {
        let first = envs.first().ok_or_else(|| Error::invalid("PPO environments", "no environments"))?;
        let (obs_dim, action_dim) = (first.flat_obs().len(), first.action_dim());
        if let Some(e) = envs.iter().find(|e| e.flat_obs().len() != obs_dim || e.action_dim() != action_dim) {
            return Err(Error::invalid(
                "PPO environments",
                format!(
                    "environment '{}' has {} observations and {} actions, the first {obs_dim} and {action_dim}; an MLP expert needs one size",
                    e.name(),
                    e.flat_obs().len(),
                    e.action_dim()
                ),
            ));
        }
        let n = envs.len();
        let vec = VecEnv::from_envs(envs, 0)?;
        let distance = vec.envs().iter().map(Env::normalized_distance).collect();
        Ok(SimEnvs { vec, obs_dim, action_dim, actions: vec![vec![0.0; action_dim]; n], progress_reward: 0.0, distance })
    }

    /// Adds `w x (d_before - d_after)` (normalized distance) to every step's reward.
    pub fn with_progress_reward(mut self, w: f64) -> SimEnvs {
        self.progress_reward = w;
        self
    }

    /// The simulator batch.
    pub fn vec_env(&self) -> &VecEnv {
        &self.vec
    }

    fn flat_obs(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.vec.len() * self.obs_dim);
        for e in self.vec.envs() {
            out.extend_from_slice(e.flat_obs());
        }
        out
    }
}

impl Envs for SimEnvs {
    fn num_envs(&self) -> usize {
        self.vec.len()
    }

    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn episode_length(&self) -> Option<u64> {
        self.vec.envs().iter().map(|e| u64::from(e.episode_length())).max()
    }

    fn reset(&mut self, seed: u64) -> Result<Vec<f64>> {
        // Env::reset restores the model's reference state, so the clones'
        // current state does not matter.
        self.vec = VecEnv::from_envs(self.vec.envs().to_vec(), seed)?;
        self.distance = self.vec.envs().iter().map(Env::normalized_distance).collect();
        Ok(self.flat_obs())
    }

    fn step(&mut self, actions: &[f64]) -> Result<EnvStep> {
        let (n, a) = (self.vec.len(), self.action_dim);
        if actions.len() != n * a {
            return Err(Error::invalid("PPO environments", format!("{} actions for {n} environments of {a}", actions.len())));
        }
        for (dst, src) in self.actions.iter_mut().zip(actions.chunks_exact(a)) {
            dst.copy_from_slice(src);
        }
        let steps = self.vec.step(&self.actions)?.to_vec();
        let mut out =
            EnvStep { obs: self.flat_obs(), reward: vec![0.0; n], done: vec![false; n], truncated: vec![false; n], distance: vec![0.0; n] };
        for (i, s) in steps.iter().enumerate() {
            let ended = self.vec.ended()[i].as_ref();
            out.done[i] = ended.is_some() || s.terminated || s.truncated;
            out.truncated[i] = out.done[i] && !s.terminated;
            let now = self.vec.env(i).normalized_distance();
            out.distance[i] = ended.map_or(now, |end| end.normalized_distance);
            // A diverged step has no meaningful distance; it earns no progress.
            let progress = if out.distance[i].is_finite() { self.distance[i] - out.distance[i] } else { 0.0 };
            out.reward[i] = s.reward + self.progress_reward * progress;
            self.distance[i] = now;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn envs(w: f64) -> SimEnvs {
        let scene = mxt_compiler::compose::compile_env("ant_touch_4").expect("catalogue env");
        let cfg = EnvConfig { obs: PPO_OBS_CONFIG.to_string(), history: 1, frame_skip: 0 };
        // Short episodes, so that the bonus is also checked across auto-resets.
        let mut env = Env::new(&scene, &cfg).expect("env");
        env.set_episode_length(6);
        SimEnvs::from_envs(vec![env; 2]).expect("envs").with_progress_reward(w)
    }

    #[test]
    fn progress_bonus_is_the_weighted_drop_in_normalized_distance() {
        let (mut plain, mut shaped) = (envs(0.0), envs(50.0));
        plain.reset(7).unwrap();
        shaped.reset(7).unwrap();
        let mut before: Vec<f64> = shaped.vec_env().envs().iter().map(Env::normalized_distance).collect();
        let actions: Vec<f64> = (0..2 * plain.action_dim()).map(|k| ((k as f64) * 0.7).sin()).collect();
        let (mut moved, mut ends) = (0.0, 0);
        for _ in 0..20 {
            let a = plain.step(&actions).unwrap();
            let b = shaped.step(&actions).unwrap();
            assert_eq!(a.obs, b.obs, "shaping must not change the dynamics");
            for (i, &was) in before.iter().enumerate() {
                let gained = was - b.distance[i];
                assert!((b.reward[i] - a.reward[i] - 50.0 * gained).abs() < 1e-12, "env {i}: bonus is not 50 x {gained}");
                moved += gained.abs();
                ends += usize::from(b.done[i]);
            }
            before = shaped.vec_env().envs().iter().map(Env::normalized_distance).collect();
        }
        assert!(moved > 0.0, "the actions never changed the distance, so the test checks nothing");
        assert!(ends >= 4, "expected episode ends within 20 steps of 6-step episodes, saw {ends}");
    }
}
