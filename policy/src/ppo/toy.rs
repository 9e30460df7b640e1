//! A toy continuous-control task for testing PPO on the CPU in seconds: a
//! 2-D point mass starting at the origin must reach a goal drawn uniformly
//! from the disk of radius 1.
//!
//! Action: a velocity command in [-1, 1]^2; per step `p = p + 0.1 a`, so a
//! goal at distance 1 takes 10 steps at full speed. (A damped double
//! integrator was tried first: with Brax's hyperparameters PPO needs far more
//! than a test's budget of steps to learn to brake, see docs/ppo.md.)
//! Observation: position and goal - position (4 numbers). Reward: minus the distance after the step. The episode
//! terminates (success) when the distance drops below [`SUCCESS_RADIUS`]
//! and is truncated after `horizon` steps. Each environment draws its goals
//! from its own generator, seeded by `reset`.

use mxt_compiler::{Error, Result};

use super::{EnvStep, Envs};
use crate::rng::Rng;

/// Success distance: reaching it ends the episode.
pub const SUCCESS_RADIUS: f64 = 0.1;

#[derive(Clone, Debug)]
struct Mass {
    pos: [f64; 2],
    goal: [f64; 2],
    t: u32,
    rng: Rng,
}

impl Mass {
    fn start(&mut self) {
        let r = self.rng.uniform().sqrt();
        let phi = self.rng.range(0.0, 2.0 * std::f64::consts::PI);
        self.goal = [r * phi.cos(), r * phi.sin()];
        self.pos = [0.0; 2];
        self.t = 0;
    }

    fn distance(&self) -> f64 {
        (self.goal[0] - self.pos[0]).hypot(self.goal[1] - self.pos[1])
    }

    fn observe(&self, out: &mut Vec<f64>) {
        out.extend_from_slice(&[self.pos[0], self.pos[1], self.goal[0] - self.pos[0], self.goal[1] - self.pos[1]]);
    }
}

/// A batch of point masses.
#[derive(Clone, Debug)]
pub struct PointMass {
    masses: Vec<Mass>,
    /// Steps after which an episode is truncated.
    pub horizon: u32,
}

impl PointMass {
    /// `n` environments with episodes of at most `horizon` steps.
    pub fn new(n: usize, horizon: u32) -> PointMass {
        let m = Mass { pos: [0.0; 2], goal: [0.0; 2], t: 0, rng: Rng::new(0) };
        PointMass { masses: vec![m; n], horizon }
    }

    fn obs(&self) -> Vec<f64> {
        let mut o = Vec::with_capacity(self.masses.len() * 4);
        for m in &self.masses {
            m.observe(&mut o);
        }
        o
    }
}

impl Envs for PointMass {
    fn num_envs(&self) -> usize {
        self.masses.len()
    }

    fn obs_dim(&self) -> usize {
        4
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn episode_length(&self) -> Option<u64> {
        Some(u64::from(self.horizon))
    }

    fn reset(&mut self, seed: u64) -> Result<Vec<f64>> {
        for (i, m) in self.masses.iter_mut().enumerate() {
            m.rng = Rng::derived(seed, &format!("point-mass-{i}"));
            m.start();
        }
        Ok(self.obs())
    }

    fn step(&mut self, actions: &[f64]) -> Result<EnvStep> {
        let n = self.masses.len();
        if actions.len() != 2 * n {
            return Err(Error::invalid("point mass step", format!("{} actions for {n} environments of 2", actions.len())));
        }
        let mut out =
            EnvStep { obs: Vec::new(), reward: vec![0.0; n], done: vec![false; n], truncated: vec![false; n], distance: vec![0.0; n] };
        for (i, m) in self.masses.iter_mut().enumerate() {
            for k in 0..2 {
                let a = actions[2 * i + k].clamp(-1.0, 1.0);
                m.pos[k] += 0.1 * a;
            }
            m.t += 1;
            let d = m.distance();
            out.reward[i] = -d;
            out.distance[i] = d;
            let success = d < SUCCESS_RADIUS;
            let timeout = m.t >= self.horizon;
            out.done[i] = success || timeout;
            out.truncated[i] = timeout && !success;
            if out.done[i] {
                m.start();
            }
        }
        out.obs = self.obs();
        Ok(out)
    }
}
