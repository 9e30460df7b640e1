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
//!
//! With [`SimEnvs::with_heading_reward`] it also gets `w x (h_after -
//! h_before) / 2`, `h` the cosine between the root's heading (from its first
//! child body to the root, in the ground plane) and the direction from the
//! root to the first goal (PPO's `heading_reward`). It is potential-based
//! too (potential `w h / 2`), so turning from facing away to facing the goal
//! earns `w`; it is meant for bodies with a front, such as the worm, whose
//! root is one end of a chain and must turn round before it can approach a
//! goal that lies behind it. The step that ends an episode earns no heading
//! bonus (the last state's heading is gone after the auto-reset).

use mxt_compiler::scene::Scene;
use mxt_compiler::{Error, Result};
use mxt_env::{Env, EnvConfig, EnvTask, TaskBatch, VecEnv};
use mxt_sim::physics::Physics;

use super::{EnvStep, Envs};

/// The observation config PPO experts read in the original (`train_ppo_mlp.py`'s default).
pub const PPO_OBS_CONFIG: &str = "amorpheus";

/// A batch of simulated environments seen as [`Envs`].
pub struct SimEnvs {
    vec: Box<dyn TaskBatch>,
    obs_dim: usize,
    action_dim: usize,
    progress_reward: f64,
    /// [`VecEnv::set_fixed_goals`], kept across resets.
    fixed_goals: bool,
    /// Normalized distance of every environment's current state.
    distance: Vec<f64>,
    heading: Option<Heading>,
    /// [`Heading::cosine`] of every environment's current state.
    heading_cos: Vec<f64>,
}

/// The bodies of the heading bonus and its weight.
#[derive(Clone, Copy, Debug)]
struct Heading {
    weight: f64,
    /// The first goal's single target (the root in touch tasks).
    root: usize,
    /// The root's first child body: the heading points from it to the root.
    child: usize,
    goal: usize,
}

impl Heading {
    fn of(env: &EnvTask, weight: f64) -> Result<Heading> {
        let ctx = || format!("heading reward on environment '{}'", env.name());
        let goal = env.goal_specs().first().ok_or_else(|| Error::invalid(ctx(), "the task has no goal"))?;
        let [target] = goal.targets.as_slice() else {
            return Err(Error::invalid(
                ctx(),
                format!(
                    "goal '{}' is measured from {} bodies ({}); a heading needs one (the root, as in touch tasks)",
                    goal.body,
                    goal.targets.len(),
                    goal.targets.join(", ")
                ),
            ));
        };
        let model = env.model();
        let id = |name: &str| model.body_id(name).ok_or_else(|| Error::invalid(ctx(), format!("no body '{name}' in the model")));
        let (root, goal) = (id(target)?, id(&goal.body)?);
        let child = (0..model.body_parentid.len())
            .find(|&b| b != root && model.body_parentid[b] == root)
            .ok_or_else(|| Error::invalid(ctx(), format!("body '{target}' has no child body to take a heading from")))?;
        Ok(Heading { weight, root, child, goal })
    }

    /// The bodies whose positions [`Heading::cosine`] reads, in its order.
    fn bodies(&self) -> [usize; 3] {
        [self.root, self.child, self.goal]
    }

    /// Cosine between the root's heading and the direction to the goal, in
    /// the ground plane (0 when either is degenerate), from the positions of
    /// [`Heading::bodies`].
    fn cosine(p: &[mxt_compiler::scene::Vec3]) -> f64 {
        let (root, child, goal) = (p[0], p[1], p[2]);
        let (hx, hy) = (root[0] - child[0], root[1] - child[1]);
        let (gx, gy) = (goal[0] - root[0], goal[1] - root[1]);
        let norm = (hx * hx + hy * hy).sqrt() * (gx * gx + gy * gy).sqrt();
        if norm > 1e-9 {
            (hx * gx + hy * gy) / norm
        } else {
            0.0
        }
    }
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
        let vec = VecEnv::from_envs(envs, 0)?;
        SimEnvs::from_vec_env(vec)
    }

    /// `n` copies of `scene` observed with `cfg`, over `physics` (any backend
    /// of the batched-physics seam, e.g. the GPU's), whose world `i` must be
    /// of the scene's model.
    pub fn with_physics(scene: &Scene, cfg: &EnvConfig, physics: Box<dyn Physics>) -> Result<SimEnvs> {
        let task = EnvTask::new(scene, cfg)?;
        let vec = VecEnv::with_physics(vec![task; physics.nworld()], physics, 0)?;
        SimEnvs::from_vec_env(vec)
    }

    fn from_vec_env(vec: VecEnv) -> Result<SimEnvs> {
        SimEnvs::from_batch(Box::new(vec))
    }

    /// Any batch with auto-reset: a [`VecEnv`], or the device task runtime
    /// (`mxt_gpu_env::GpuVecEnv`), which keeps observations, rewards and
    /// episode ends on the GPU and hands the learner their host copies.
    pub fn from_batch(vec: Box<dyn TaskBatch>) -> Result<SimEnvs> {
        let envs = vec.tasks();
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
        let distance = vec.normalized_distances()?;
        Ok(SimEnvs { vec, obs_dim, action_dim, progress_reward: 0.0, fixed_goals: false, distance, heading: None, heading_cos: Vec::new() })
    }

    /// Adds `w x (d_before - d_after)` (normalized distance) to every step's reward.
    pub fn with_progress_reward(mut self, w: f64) -> SimEnvs {
        self.progress_reward = w;
        self
    }

    /// With `fixed`, every environment replays the goal of its first
    /// episode after each auto-reset (PPO's `fixed_goals`, the original's
    /// protocol); a [`Envs::reset`] with a new seed draws new first goals.
    pub fn with_fixed_goals(mut self, fixed: bool) -> SimEnvs {
        self.fixed_goals = fixed;
        self.vec.set_fixed_goals(fixed);
        self
    }

    /// Adds `w x (h_after - h_before) / 2` (root heading cosine, module
    /// docs) to every step's reward; `w = 0` turns it off. An error when the
    /// task's first goal is not measured from one body that has a child.
    pub fn with_heading_reward(mut self, w: f64) -> Result<SimEnvs> {
        self.heading = if w == 0.0 { None } else { Some(Heading::of(&self.vec.tasks()[0], w)?) };
        self.heading_cos = self.heading_cosines()?;
        Ok(self)
    }

    fn heading_cosines(&self) -> Result<Vec<f64>> {
        let Some(h) = self.heading else { return Ok(Vec::new()) };
        Ok(self.vec.xipos_of(&h.bodies())?.chunks_exact(3).map(Heading::cosine).collect())
    }

    /// The simulator batch.
    pub fn batch(&self) -> &dyn TaskBatch {
        self.vec.as_ref()
    }

    fn flat_obs(&self) -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(self.vec.tasks().len() * self.obs_dim);
        self.vec.flat_obs(&mut out)?;
        Ok(out)
    }
}

impl Envs for SimEnvs {
    fn num_envs(&self) -> usize {
        self.vec.tasks().len()
    }

    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn episode_length(&self) -> Option<u64> {
        self.vec.tasks().iter().map(|e| u64::from(e.episode_length())).max()
    }

    fn reset(&mut self, seed: u64) -> Result<Vec<f64>> {
        // A reset restores the model's reference state (mj_resetData), so
        // the batch's current state does not matter.
        self.vec.set_fixed_goals(self.fixed_goals);
        self.vec.reseed(seed)?;
        self.distance = self.vec.normalized_distances()?;
        self.heading_cos = self.heading_cosines()?;
        self.flat_obs()
    }

    fn step(&mut self, actions: &[f64]) -> Result<EnvStep> {
        let (n, a) = (self.num_envs(), self.action_dim);
        if actions.len() != n * a {
            return Err(Error::invalid("PPO environments", format!("{} actions for {n} environments of {a}", actions.len())));
        }
        let steps = self.vec.step_flat(actions)?;
        let mut out = EnvStep {
            obs: self.flat_obs()?,
            reward: vec![0.0; n],
            done: vec![false; n],
            truncated: vec![false; n],
            distance: vec![0.0; n],
        };
        let current = self.vec.normalized_distances()?;
        let cosines = self.heading_cosines()?;
        for (i, s) in steps.iter().enumerate() {
            let ended = self.vec.ended()[i].as_ref();
            out.done[i] = ended.is_some() || s.terminated || s.truncated;
            out.truncated[i] = out.done[i] && !s.terminated;
            let now = current[i];
            out.distance[i] = ended.map_or(now, |end| end.normalized_distance);
            // A diverged step has no meaningful distance; it earns no progress.
            let progress = if out.distance[i].is_finite() { self.distance[i] - out.distance[i] } else { 0.0 };
            out.reward[i] = s.reward + self.progress_reward * progress;
            self.distance[i] = now;
            if let Some(h) = self.heading {
                let cos = cosines[i];
                // A diverged step always ends its episode, so it earns nothing here either.
                if !out.done[i] {
                    out.reward[i] += h.weight * (cos - self.heading_cos[i]) / 2.0;
                }
                self.heading_cos[i] = cos;
            }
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
        let mut before: Vec<f64> = shaped.batch().normalized_distances().unwrap();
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
            before = shaped.batch().normalized_distances().unwrap();
        }
        assert!(moved > 0.0, "the actions never changed the distance, so the test checks nothing");
        assert!(ends >= 4, "expected episode ends within 20 steps of 6-step episodes, saw {ends}");
    }

    #[test]
    fn heading_bonus_is_the_weighted_gain_in_heading_cosine() {
        let scene = mxt_compiler::compose::compile_env("worm_touch_4").expect("catalogue env");
        let cfg = EnvConfig { obs: PPO_OBS_CONFIG.to_string(), history: 1, frame_skip: 0 };
        let mut env = Env::new(&scene, &cfg).expect("env");
        env.set_episode_length(8);
        let mut plain = SimEnvs::from_envs(vec![env.clone(); 2]).unwrap();
        let mut shaped = SimEnvs::from_envs(vec![env; 2]).unwrap().with_heading_reward(40.0).unwrap();
        let h = shaped.heading.expect("heading on");
        // The worm's root is torso_0 and its heading points away from torso_1.
        assert_eq!(shaped.batch().tasks()[0].model().body_id("torso_0"), Some(h.root));
        assert_eq!(shaped.batch().tasks()[0].model().body_id("torso_1"), Some(h.child));
        plain.reset(3).unwrap();
        shaped.reset(3).unwrap();
        let cosines = |e: &SimEnvs| -> Vec<f64> { e.batch().xipos_of(&h.bodies()).unwrap().chunks_exact(3).map(Heading::cosine).collect() };
        let mut before = cosines(&shaped);
        let (mut turned, mut ends) = (0.0, 0);
        for k in 0..30 {
            let actions: Vec<f64> = (0..2 * plain.action_dim()).map(|j| ((j + k) as f64 * 0.9).sin()).collect();
            let a = plain.step(&actions).unwrap();
            let b = shaped.step(&actions).unwrap();
            assert_eq!(a.obs, b.obs, "shaping must not change the dynamics");
            let now = cosines(&shaped);
            for i in 0..2 {
                let bonus = b.reward[i] - a.reward[i];
                if b.done[i] {
                    assert_eq!(bonus, 0.0, "the step that ends an episode earns no heading bonus");
                    ends += 1;
                } else {
                    assert!((bonus - 20.0 * (now[i] - before[i])).abs() < 1e-12, "env {i} step {k}: bonus {bonus}");
                    turned += (now[i] - before[i]).abs();
                }
            }
            before = now;
        }
        assert!(turned > 1e-3, "the actions never turned the worm, so the test checks nothing");
        assert!(ends >= 4, "expected episode ends, saw {ends}");
    }

    /// Over any batch of the seam (here a CPU one made apart), the same
    /// steps as the default batch; and a reset with a new seed after some
    /// steps gives the episodes of a batch built fresh with that seed.
    #[test]
    fn any_physics_batch_and_reseeding_give_the_same_steps() {
        let scene = mxt_compiler::compose::compile_env("ant_touch_4").expect("catalogue env");
        let cfg = EnvConfig { obs: PPO_OBS_CONFIG.to_string(), history: 1, frame_skip: 0 };
        let model = std::sync::Arc::new(mxt_sim::Model::from_scene(&scene).expect("model"));
        let mut a = SimEnvs::new(&scene, &cfg, 2).unwrap();
        let mut b = SimEnvs::with_physics(&scene, &cfg, Box::new(mxt_sim::CpuPhysics::new(model, 2).unwrap())).unwrap();
        assert_eq!(a.reset(5).unwrap(), b.reset(5).unwrap());
        let actions: Vec<f64> = (0..2 * a.action_dim()).map(|k| ((k as f64) * 0.3).cos()).collect();
        for _ in 0..3 {
            assert_eq!(a.step(&actions).unwrap(), b.step(&actions).unwrap());
        }
        let mut fresh = SimEnvs::new(&scene, &cfg, 2).unwrap();
        assert_eq!(b.reset(9).unwrap(), fresh.reset(9).unwrap());
        for _ in 0..3 {
            assert_eq!(b.step(&actions).unwrap(), fresh.step(&actions).unwrap());
        }
    }

    #[test]
    fn heading_needs_a_goal_measured_from_one_body() {
        let scene = mxt_compiler::compose::compile_env("ant_reach_4").expect("catalogue env");
        let cfg = EnvConfig { obs: PPO_OBS_CONFIG.to_string(), history: 1, frame_skip: 0 };
        let err = SimEnvs::new(&scene, &cfg, 1).unwrap().with_heading_reward(10.0).err().expect("reach goals are measured from every foot");
        let msg = err.to_string();
        assert!(msg.contains("ant_reach_4") && msg.contains("heading needs one"), "{msg}");
        assert!(SimEnvs::new(&scene, &cfg, 1).unwrap().with_heading_reward(0.0).is_ok(), "weight 0 is off");
    }
}
