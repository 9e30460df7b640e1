//! Rollout recording: episodes of environments written to MCAP files that
//! Foxglove opens as they are, and read back exactly (docs/rollouts.md).
//!
//! A file holds one or more environments; each has one channel per topic
//! ([`schema::TOPICS`]): `/poses` (`foxglove.FrameTransforms`, one transform
//! per body), `/observation` (the MTG observation), `/action`, `/reward`
//! (reward, success, terminated, truncated) and `/goal` (episode start: seed,
//! goal positions). Messages are JSON with JSON Schemas; metadata records
//! carry the environment's MTG, observation config and seeds. Datasets for
//! distillation are the same files, with many episodes and environments.
//!
//! [`Recorder`] writes (atomically: nothing appears under the final name
//! before [`Recorder::finish`]); [`RolloutReader`] reads and checks every
//! byte (the MCAP data and summary CRCs) before it parses anything.

pub mod reader;
pub mod schema;
pub mod writer;

pub use reader::{Episode, Frame, RolloutReader, StepRecord};
pub use schema::ObsEncoding;
pub use writer::{RecordOptions, Recorder};

use mxt_compiler::Result;

use mxt_sim::{Data, Model};

/// The pose of one body: MuJoCo's `xpos` and `xquat` (w, x, y, z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub pos: [f64; 3],
    /// w, x, y, z (MuJoCo's order; `/poses` writes x, y, z, w).
    pub quat: [f64; 4],
}

/// A goal of an episode: its name and world position.
#[derive(Clone, Debug, PartialEq)]
pub struct Goal {
    pub name: String,
    pub pos: [f64; 3],
}

/// What a step did (the environment's step result).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Outcome {
    pub reward: f64,
    pub success: bool,
    pub terminated: bool,
    pub truncated: bool,
}

/// File-wide facts (metadata record `mxt.recording`).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct RecordingInfo {
    /// The policy that acted (`zero`, `random`, a checkpoint path, `expert:...`).
    pub policy: String,
    /// The run's seed.
    pub seed: u64,
    /// `mxt` version that wrote the file (filled by the recorder when empty).
    pub mxt_version: String,
}

/// One environment of a file (metadata record `mxt.env`).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct EnvInfo {
    pub name: String,
    /// `Mtg::to_json` of the environment.
    pub mtg_json: String,
    /// Observation config (MTG layout name).
    pub obs_config: String,
    /// Frames per row of an observation.
    pub history: usize,
    /// Physics steps per environment step.
    pub frame_skip: u32,
    /// Seconds of simulated time per environment step (timestep x frame_skip).
    pub control_dt: f64,
    /// The environment's seed (its episodes' reset seeds follow from it).
    pub seed: u64,
    /// Observation rows.
    pub rows: usize,
    /// Columns of one frame of one row; an observation is `rows x (history x width)`.
    pub width: usize,
    /// Actuators (MuJoCo `nu`).
    pub action_dim: usize,
    /// Names of the bodies in `/poses` (MuJoCo body order, world excluded).
    pub bodies: Vec<String>,
}

impl EnvInfo {
    /// Values per observation.
    pub fn obs_len(&self) -> usize {
        self.rows * self.history * self.width
    }
}

/// Body names of `m` for [`EnvInfo::bodies`]: every body but the world, an
/// unnamed one as `body<ID>`.
pub fn body_names(m: &Model) -> Vec<String> {
    (1..m.nbody).map(|b| m.names_body.get(b).filter(|n| !n.is_empty()).cloned().unwrap_or_else(|| format!("body{b}"))).collect()
}

/// The poses of every body but the world (after kinematics).
pub fn poses(m: &Model, d: &Data) -> Vec<Pose> {
    (1..m.nbody)
        .map(|b| Pose {
            pos: [d.xpos[3 * b], d.xpos[3 * b + 1], d.xpos[3 * b + 2]],
            quat: [d.xquat[4 * b], d.xquat[4 * b + 1], d.xquat[4 * b + 2], d.xquat[4 * b + 3]],
        })
        .collect()
}

/// Recording straight from a [`mxt_env::Env`].
impl EnvInfo {
    /// The description of `env`, whose episodes start from seeds derived from `seed`.
    pub fn of_env(env: &mxt_env::Env, seed: u64) -> EnvInfo {
        let m = env.model();
        EnvInfo {
            name: env.name().to_string(),
            mtg_json: env.mtg().to_json(),
            obs_config: env.config().obs.clone(),
            history: env.config().history,
            frame_skip: env.frame_skip(),
            control_dt: m.opt.timestep * env.frame_skip() as f64,
            seed,
            rows: env.rows(),
            width: env.width(),
            action_dim: env.action_dim(),
            bodies: body_names(m),
        }
    }
}

impl From<&mxt_env::Step> for Outcome {
    fn from(s: &mxt_env::Step) -> Outcome {
        Outcome { reward: s.reward, success: s.success, terminated: s.terminated, truncated: s.truncated }
    }
}

/// The goals of `env` at its current state: the goal body's name and position, in slot order.
pub fn env_goals(env: &mxt_env::Env) -> Vec<Goal> {
    env.goal_specs().iter().zip(env.goals()).map(|(g, pos)| Goal { name: g.body.clone(), pos }).collect()
}

impl Recorder {
    /// [`Recorder::observe`] of `env`'s current observation and body poses.
    pub fn observe_env(&mut self, index: usize, env: &mxt_env::Env) -> Result<()> {
        self.observe(index, env.obs(), &poses(env.model(), env.data()))
    }
}

/// What [`record_episodes`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RolloutStats {
    /// Control steps recorded.
    pub steps: u64,
    /// Steps that reached success (each ends its episode).
    pub successes: u64,
    /// Episodes that ended because the simulation diverged.
    pub diverged: u64,
}

/// The policy of [`record_episodes`]: environment index and environment in,
/// action (ctrl order) out.
pub type Act<'a, E> = dyn FnMut(usize, &mxt_env::Env) -> std::result::Result<Vec<f64>, E> + 'a;

/// Records `episodes` episodes of every environment of `envs` (added to
/// `rec` in that order, environment `i` at index `i`): episode-major, as
/// `mxt rollout` writes them, episode k of environment i reset with
/// `episode_seed(seed, i, k)`. `act(i, env)` chooses environment i's action
/// from its current observation; `diverged(instability, k)` hears of an
/// episode k that ends in a divergence (it is recorded as it ended).
pub fn record_episodes<E: From<mxt_compiler::Error>>(
    rec: &mut Recorder,
    envs: &mut [mxt_env::Env],
    episodes: u64,
    seed: u64,
    act: &mut Act<'_, E>,
    diverged: &mut dyn FnMut(&mxt_env::Instability, u64),
) -> std::result::Result<RolloutStats, E> {
    let mut stats = RolloutStats::default();
    for k in 0..episodes {
        for (i, env) in envs.iter_mut().enumerate() {
            let s = mxt_env::episode_seed(seed, i, k);
            env.reset(s);
            rec.begin_episode(i, s, &env_goals(env))?;
            loop {
                rec.observe_env(i, env)?;
                if env.is_done() {
                    break;
                }
                let action = act(i, env)?;
                let step = env.step(&action)?;
                rec.act(i, &action, &Outcome::from(&step))?;
                stats.steps += 1;
                stats.successes += u64::from(step.success);
                if let Some(bad) = &step.instability {
                    stats.diverged += 1;
                    diverged(bad, k);
                }
            }
            rec.end_episode(i)?;
        }
    }
    Ok(stats)
}

#[cfg(test)]
mod tests;
