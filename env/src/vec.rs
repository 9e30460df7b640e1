//! [`VecEnv`]: many environments (mixed morphologies and tasks) over one
//! batched [`Physics`], with auto-reset.
//!
//! Each control step: every task turns its action into controls, the batch
//! writes them and takes `frame_skip` checked steps of every world, recomputes
//! the kinematics, and every task reads its world's arrays from flat buffers
//! (rayon over tasks). Ended episodes are reset at once: the batch resets those
//! worlds, writes their new starts and observes them.
//!
//! Determinism: episode k of environment i always starts from
//! [`episode_seed`]`(seed, i, k)`, and worlds and tasks are independent, so
//! results do not depend on the thread count or on how rayon splits the work.

use rayon::prelude::*;

use mxt_compiler::scene::{Scene, Vec3};
use mxt_compiler::{Error, Result};
use mxt_sim::physics::{Field, Physics};
use mxt_sim::CpuPhysics;

use super::{Env, EnvConfig, EnvTask, Instability, Step, WorldView};

/// The arrays a task reads after a step, in [`WorldView`] order.
const VIEW_FIELDS: [Field; 6] = [Field::Qpos, Field::Qvel, Field::Xipos, Field::Xquat, Field::Cvel, Field::SubtreeCom];
/// The state fields a reset writes, in [`super::WorldStart`] order.
const START_FIELDS: [Field; 4] = [Field::Qpos, Field::Qvel, Field::MocapPos, Field::MocapQuat];

/// The reset seed of episode `episode` of environment `index` under `seed`.
pub fn episode_seed(seed: u64, index: usize, episode: u64) -> u64 {
    mixed_seed(seed, index as u64, episode)
}

/// The seed of goal `goal` of environment `env`'s evaluation goal set
/// under `seed`: a function of the name, so an environment is evaluated on
/// the same goals whatever division it is in, at whatever position, and on
/// however many copies (docs/env.md "Evaluation", docs/fidelity.md).
pub fn goal_seed(seed: u64, env: &str, goal: u64) -> u64 {
    // FNV-1a: stable across platforms and releases, unlike std's hasher.
    let name = env.bytes().fold(0xCBF2_9CE4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01B3));
    mixed_seed(seed, name, goal)
}

fn mixed_seed(seed: u64, stream: u64, k: u64) -> u64 {
    let mix = |mut z: u64| {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    mix(mix(mix(seed) ^ stream) ^ k)
}

/// How an episode ended, recorded when a [`VecEnv`] auto-resets.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeEnd {
    /// Environment index in the [`VecEnv`].
    pub index: usize,
    /// The episode's reset seed.
    pub seed: u64,
    pub length: u32,
    pub episode_return: f64,
    pub success: bool,
    /// Per goal the distance at the last state, and the paper's normalized distance there.
    pub distances: Vec<f64>,
    pub normalized_distance: f64,
    /// Set when the episode ended because the simulation diverged.
    pub instability: Option<Instability>,
    /// The episode's last observation (`rows x (width * history)`, unpadded):
    /// after the auto-reset [`VecEnv::obs`] is the next episode's first, and
    /// a learner bootstrapping a truncated episode needs this one.
    pub final_obs: Vec<f64>,
}

/// Observations of all environments padded to a common row count (f32, the
/// policy's input; the layout of `policy::batch::HostBatch`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BatchObs {
    pub batch: usize,
    /// Rows per environment after padding (the largest row count).
    pub rows: usize,
    /// Columns per row (`width * history`).
    pub width: usize,
    /// `batch x rows x width`, padded rows zero; per environment its flat
    /// `rows * width` slice is also the MLP's padded input.
    pub obs: Vec<f32>,
    /// `batch x rows`: 1 on real rows.
    pub row_mask: Vec<f32>,
    /// `batch x rows`: 1 on rows that carry an action.
    pub action_mask: Vec<f32>,
    /// Real rows per environment.
    pub real_rows: Vec<usize>,
}

/// Many environments, stepped together.
pub struct VecEnv {
    envs: Vec<EnvTask>,
    physics: Box<dyn Physics>,
    seed: u64,
    /// Every episode of environment `i` replays its episode-0 start.
    fixed_goals: bool,
    frame_skip: u32,
    episodes: Vec<u64>,
    steps: Vec<Step>,
    ended: Vec<Option<EpisodeEnd>>,
    warnings: Vec<Instability>,
    rows: usize,
    width: usize,
    /// Every world's index, and scratch: controls, the [`VIEW_FIELDS`] arrays,
    /// per-world first instabilities, worlds to reset and their starts.
    all: Vec<usize>,
    ctrl: Vec<f64>,
    view: [Vec<f64>; 6],
    bad: Vec<Option<Instability>>,
    to_reset: Vec<usize>,
    start: [Vec<f64>; 4],
}

impl VecEnv {
    /// One environment per scene (mixed morphologies and tasks allowed), all
    /// observed with `cfg`, on the CPU batch, reset with their episode-0 seeds.
    pub fn new(scenes: &[Scene], cfg: &EnvConfig, seed: u64) -> Result<VecEnv> {
        let envs = scenes.par_iter().map(|s| EnvTask::new(s, cfg)).collect::<Result<Vec<_>>>()?;
        VecEnv::from_tasks(envs, seed)
    }

    /// A [`VecEnv`] of already built environments (they must share one
    /// frame width, the same observation config and history, and one frame
    /// skip), on the CPU batch.
    pub fn from_envs(envs: Vec<Env>, seed: u64) -> Result<VecEnv> {
        VecEnv::from_tasks(envs.into_iter().map(Env::into_task).collect(), seed)
    }

    /// As [`VecEnv::from_envs`], from the task sides (e.g. another
    /// `VecEnv`'s [`VecEnv::envs`]).
    pub fn from_tasks(envs: Vec<EnvTask>, seed: u64) -> Result<VecEnv> {
        let physics = CpuPhysics::from_models(envs.iter().map(|e| e.model_arc().clone()).collect())
            .map_err(|e| Error::invalid("vec env", e.to_string()))?;
        VecEnv::with_physics(envs, Box::new(physics), seed)
    }

    /// The environments `envs` over `physics`, whose world `i` must be of
    /// environment `i`'s model (same sizes); any backend of the [`Physics`] seam.
    pub fn with_physics(envs: Vec<EnvTask>, physics: Box<dyn Physics>, seed: u64) -> Result<VecEnv> {
        if physics.nworld() != envs.len() {
            return Err(Error::invalid("vec env", format!("{} worlds for {} environments", physics.nworld(), envs.len())));
        }
        for (i, e) in envs.iter().enumerate() {
            let (a, b) = (e.model(), physics.model(i));
            if (a.nq, a.nv, a.nu, a.nbody, a.nmocap) != (b.nq, b.nv, b.nu, b.nbody, b.nmocap) {
                return Err(Error::invalid(
                    "vec env",
                    format!("world {i} is of model '{}', which does not match environment '{}'", b.name, e.name()),
                ));
            }
        }
        let width = envs.first().map_or(0, |e| e.row_width());
        if let Some(e) = envs.iter().find(|e| e.row_width() != width) {
            return Err(Error::invalid(
                "vec env",
                format!(
                    "environment '{}' has {} columns per row, the first has {width}; use one config and history",
                    e.name(),
                    e.row_width()
                ),
            ));
        }
        let frame_skip = envs.first().map_or(1, |e| e.frame_skip());
        if let Some(e) = envs.iter().find(|e| e.frame_skip() != frame_skip) {
            return Err(Error::invalid(
                "vec env",
                format!(
                    "environment '{}' takes {} physics steps per control step, the first {frame_skip}; one batch steps every world alike",
                    e.name(),
                    e.frame_skip()
                ),
            ));
        }
        let rows = envs.iter().map(|e| e.rows()).max().unwrap_or(0);
        let n = envs.len();
        let layout = physics.layout().clone();
        let mut v = VecEnv {
            envs,
            physics,
            seed,
            fixed_goals: false,
            frame_skip,
            episodes: vec![0; n],
            steps: vec![Step { reward: 0.0, terminated: false, truncated: false, success: false, instability: None }; n],
            ended: vec![None; n],
            warnings: Vec::new(),
            rows,
            width,
            all: (0..n).collect(),
            ctrl: vec![0.0; layout.len(Field::Ctrl)],
            view: VIEW_FIELDS.map(|f| vec![0.0; layout.len(f)]),
            bad: vec![None; n],
            to_reset: Vec::with_capacity(n),
            start: START_FIELDS.map(|f| Vec::with_capacity(layout.len(f))),
        };
        v.reset();
        Ok(v)
    }

    /// Restarts every environment at episode 0 of the seed sequence of
    /// `seed` (the same episodes as a new `VecEnv` with that seed, on the
    /// same batch).
    pub fn reseed(&mut self, seed: u64) {
        self.seed = seed;
        self.reset();
    }

    /// With `fixed`, every episode of environment `i` starts from the same
    /// draw, that of its episode 0 (`episode_seed(seed, i, 0)`): the
    /// original's goal protocol, where Brax's auto-reset restores an
    /// environment slot's first state, so a batch of n environments sees n
    /// goals in all (facts 11, 15.5). Off (the default), every episode draws
    /// anew. Takes effect at the next reset of each environment.
    pub fn set_fixed_goals(&mut self, fixed: bool) {
        self.fixed_goals = fixed;
    }

    pub fn fixed_goals(&self) -> bool {
        self.fixed_goals
    }

    /// Restarts every environment at episode 0 of its seed sequence.
    pub fn reset(&mut self) {
        self.episodes.fill(0);
        self.ended.fill(None);
        self.to_reset.clear();
        self.to_reset.extend(0..self.envs.len());
        self.reset_chosen();
    }

    /// The seed whose sequence the episodes follow.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Resets the worlds in `to_reset` to their tasks' next starts (the
    /// current `episodes` count) and observes them.
    fn reset_chosen(&mut self) {
        if self.to_reset.is_empty() {
            return;
        }
        let (seed, fixed) = (self.seed, self.fixed_goals);
        for s in &mut self.start {
            s.clear();
        }
        for &i in &self.to_reset {
            let episode = if fixed { 0 } else { self.episodes[i] };
            let st = self.envs[i].begin_episode(episode_seed(seed, i, episode));
            for (buf, part) in self.start.iter_mut().zip([&st.qpos, &st.qvel, &st.mocap_pos, &st.mocap_quat]) {
                buf.extend_from_slice(part);
            }
        }
        // The worlds exist and the lengths are the tasks' own, so the batch cannot refuse.
        let done: std::result::Result<(), _> = self
            .physics
            .reset(&self.to_reset)
            .and_then(|()| START_FIELDS.iter().zip(&self.start).try_for_each(|(&f, values)| self.physics.write(f, &self.to_reset, values)));
        if let Err(e) = done {
            unreachable!("vec env: reset refused by the batch after its checks: {e}");
        }
        self.observe_chosen(true);
    }

    /// Recomputes the kinematics and lets the tasks in `to_reset` observe
    /// their worlds (after a reset, with `fill`).
    fn observe_chosen(&mut self, fill: bool) {
        self.physics.kinematics();
        self.read_view();
        let (layout, view) = (self.physics.layout(), &self.view);
        let chosen = &self.to_reset;
        self.envs.par_iter_mut().enumerate().filter(|(i, _)| chosen.binary_search(i).is_ok()).for_each(|(i, e)| {
            e.observe(world_view(layout, view, i), fill);
        });
    }

    fn read_view(&mut self) {
        for (f, buf) in VIEW_FIELDS.iter().zip(self.view.iter_mut()) {
            if let Err(e) = self.physics.read(*f, buf) {
                unreachable!("vec env: read refused by the batch after its checks: {e}");
            }
        }
    }

    /// One control step of every environment with `actions[i]` (ctrl order).
    /// An environment whose episode ends (success, length, divergence) is
    /// reset at once with its next seed, so [`VecEnv::obs`] is then the new
    /// episode's first observation; [`VecEnv::ended`] tells how the old one
    /// ended. Divergences are also kept in [`VecEnv::warnings`]. A bad action
    /// is an error (the first in environment order) and nothing is stepped.
    pub fn step(&mut self, actions: &[Vec<f64>]) -> Result<&[Step]> {
        if actions.len() != self.envs.len() {
            return Err(Error::invalid("vec env", format!("{} actions for {} environments", actions.len(), self.envs.len())));
        }
        for (i, (e, a)) in self.envs.iter().zip(actions).enumerate() {
            e.ctrl_of(a, &mut self.ctrl[self.physics.layout().range(Field::Ctrl, i)])?;
        }
        if let Err(e) = self.physics.write(Field::Ctrl, &self.all, &self.ctrl) {
            unreachable!("vec env: controls refused by the batch after their checks: {e}");
        }
        self.bad.fill(None);
        for w in self.physics.step(self.frame_skip as usize) {
            if self.bad[w.world].is_none() {
                self.bad[w.world] = Some(w.clone());
            }
        }
        self.physics.kinematics();
        self.read_view();
        let (layout, view) = (self.physics.layout(), &self.view);
        self.envs
            .par_iter_mut()
            .zip(self.steps.par_iter_mut())
            .zip(self.ended.par_iter_mut())
            .zip(self.episodes.par_iter_mut())
            .zip(self.bad.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((((env, step), ended), episode), bad))| {
                *step = match bad.take() {
                    Some(b) => env.diverged(b),
                    None => env.finish_step(world_view(layout, view, i)),
                };
                *ended = env.is_done().then(|| EpisodeEnd {
                    index: i,
                    seed: env.seed(),
                    length: env.steps(),
                    episode_return: env.episode_return(),
                    success: step.success,
                    distances: env.distances(),
                    normalized_distance: env.normalized_distance(),
                    instability: step.instability.clone(),
                    final_obs: env.obs().to_vec(),
                });
                if ended.is_some() {
                    *episode += 1;
                }
            });
        self.to_reset.clear();
        self.to_reset.extend(self.ended.iter().enumerate().filter(|(_, e)| e.is_some()).map(|(i, _)| i));
        self.reset_chosen();
        self.warnings.extend(self.steps.iter().filter_map(|s| s.instability.clone()));
        Ok(&self.steps)
    }

    /// [`VecEnv::step`] from per-row outputs, `batch x rows` (padded to
    /// [`VecEnv::rows`]): each environment takes the values of its action rows.
    pub fn step_rows(&mut self, per_row: &[f64]) -> Result<&[Step]> {
        let l = self.rows;
        if per_row.len() != self.envs.len() * l {
            return Err(Error::invalid("vec env", format!("{} row outputs; expected {} x {l}", per_row.len(), self.envs.len())));
        }
        let actions: Vec<Vec<f64>> =
            self.envs.iter().enumerate().map(|(i, e)| e.action_rows().iter().map(|&r| per_row[i * l + r]).collect()).collect();
        self.step(&actions)
    }

    /// The batched physics under the environments.
    pub fn physics(&self) -> &dyn Physics {
        &*self.physics
    }

    /// The batched physics, for edits (scripted states in tests); the
    /// environments see an edit at the next step, when they observe again.
    pub fn physics_mut(&mut self) -> &mut dyn Physics {
        &mut *self.physics
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// No environments.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The environments.
    pub fn envs(&self) -> &[EnvTask] {
        &self.envs
    }

    /// Environment `i`.
    pub fn env(&self, i: usize) -> &EnvTask {
        &self.envs[i]
    }

    /// Mutable access to the environments (e.g. to change episode lengths).
    pub fn envs_mut(&mut self) -> &mut [EnvTask] {
        &mut self.envs
    }

    /// Observation of environment `i` (unpadded, see [`EnvTask::obs`]).
    pub fn obs(&self, i: usize) -> &[f64] {
        self.envs[i].obs()
    }

    /// The steps of the last [`VecEnv::step`].
    pub fn last_steps(&self) -> &[Step] {
        &self.steps
    }

    /// Per environment, how its episode ended in the last step (`None` when it goes on).
    pub fn ended(&self) -> &[Option<EpisodeEnd>] {
        &self.ended
    }

    /// Every divergence so far, in step and environment order.
    pub fn warnings(&self) -> &[Instability] {
        &self.warnings
    }

    /// Rows per environment after padding.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns per row (`width * history`).
    pub fn width(&self) -> usize {
        self.width
    }

    /// The padded batch of observations and masks.
    pub fn batch_obs(&self) -> BatchObs {
        let mut b = BatchObs::default();
        self.fill_batch(&mut b);
        b
    }

    /// [`VecEnv::batch_obs`] into `out`, reusing its buffers.
    pub fn fill_batch(&self, out: &mut BatchObs) {
        let (n, l, w) = (self.envs.len(), self.rows, self.width);
        out.batch = n;
        out.rows = l;
        out.width = w;
        out.obs.clear();
        out.obs.resize(n * l * w, 0.0);
        out.row_mask.clear();
        out.row_mask.resize(n * l, 0.0);
        out.action_mask.clear();
        out.action_mask.resize(n * l, 0.0);
        out.real_rows.clear();
        for (i, e) in self.envs.iter().enumerate() {
            let r = e.rows();
            for (dst, &src) in out.obs[i * l * w..i * l * w + r * w].iter_mut().zip(e.obs()) {
                *dst = src as f32;
            }
            out.row_mask[i * l..i * l + r].fill(1.0);
            for (dst, &m) in out.action_mask[i * l..i * l + r].iter_mut().zip(e.action_mask()) {
                *dst = f32::from(m);
            }
            out.real_rows.push(r);
        }
    }
}

/// What a learner needs of a batch of environments with auto-reset, on
/// whichever runtime steps it: [`VecEnv`] (the task runtime on the host,
/// over any physics batch) or `mxt_gpu_env::GpuVecEnv` (the task runtime on
/// the device). Both follow the same seed sequence and fixed-goal protocol,
/// so a learner's run does not depend on which one it is given beyond f32
/// rounding.
pub trait TaskBatch {
    /// The environments' task sides, in world order (names, sizes, goals; a
    /// device runtime does not keep their state current).
    fn tasks(&self) -> &[EnvTask];
    /// [`VecEnv::set_fixed_goals`].
    fn set_fixed_goals(&mut self, fixed: bool);
    /// [`VecEnv::reseed`].
    fn reseed(&mut self, seed: u64) -> Result<()>;
    /// Every environment's observation ([`EnvTask::obs`]: `rows x row_width`,
    /// unpadded), concatenated in world order into `out` (cleared first).
    fn flat_obs(&self, out: &mut Vec<f64>) -> Result<()>;
    /// [`VecEnv::step`] with the actions of all environments concatenated
    /// (each `action_dim` values, ctrl order).
    fn step_flat(&mut self, actions: &[f64]) -> Result<Vec<Step>>;
    /// [`VecEnv::ended`].
    fn ended(&self) -> &[Option<EpisodeEnd>];
    /// The normalized distance of every environment's current state (after an
    /// auto-reset, the new episode's start).
    fn normalized_distances(&self) -> Result<Vec<f64>>;
    /// Centres of mass (`xipos`) of `bodies` in every world, world-major:
    /// `n x bodies.len()`.
    fn xipos_of(&self, bodies: &[usize]) -> Result<Vec<Vec3>>;
}

impl TaskBatch for VecEnv {
    fn tasks(&self) -> &[EnvTask] {
        self.envs()
    }

    fn set_fixed_goals(&mut self, fixed: bool) {
        VecEnv::set_fixed_goals(self, fixed);
    }

    fn reseed(&mut self, seed: u64) -> Result<()> {
        VecEnv::reseed(self, seed);
        Ok(())
    }

    fn flat_obs(&self, out: &mut Vec<f64>) -> Result<()> {
        out.clear();
        for e in &self.envs {
            out.extend_from_slice(e.obs());
        }
        Ok(())
    }

    fn step_flat(&mut self, actions: &[f64]) -> Result<Vec<Step>> {
        let per_env = split_actions(&self.envs, actions)?;
        Ok(self.step(&per_env)?.to_vec())
    }

    fn ended(&self) -> &[Option<EpisodeEnd>] {
        VecEnv::ended(self)
    }

    fn normalized_distances(&self) -> Result<Vec<f64>> {
        Ok(self.envs.iter().map(EnvTask::normalized_distance).collect())
    }

    fn xipos_of(&self, bodies: &[usize]) -> Result<Vec<Vec3>> {
        self.envs.iter().flat_map(|e| bodies.iter().map(move |&b| body_xipos(e, b))).collect()
    }
}

fn body_xipos(e: &EnvTask, b: usize) -> Result<Vec3> {
    e.bodies().get(b).map(|s| s.xipos).ok_or_else(|| Error::invalid(format!("environment '{}'", e.name()), format!("no body {b}")))
}

/// `actions` (every environment's, concatenated) cut into each
/// environment's `action_dim` values; an error naming the sizes otherwise.
pub fn split_actions(envs: &[EnvTask], actions: &[f64]) -> Result<Vec<Vec<f64>>> {
    let want: usize = envs.iter().map(EnvTask::action_dim).sum();
    if actions.len() != want {
        return Err(Error::invalid(
            "batch actions",
            format!("{} actions for {} environments taking {want} in all", actions.len(), envs.len()),
        ));
    }
    let mut at = 0;
    Ok(envs
        .iter()
        .map(|e| {
            let a = actions[at..at + e.action_dim()].to_vec();
            at += e.action_dim();
            a
        })
        .collect())
}

/// World `i`'s slices of the flat [`VIEW_FIELDS`] arrays.
fn world_view<'a>(layout: &mxt_sim::Layout, view: &'a [Vec<f64>; 6], i: usize) -> WorldView<'a> {
    let at = |k: usize| &view[k][layout.range(VIEW_FIELDS[k], i)];
    WorldView { qpos: at(0), qvel: at(1), xipos: at(2), xquat: at(3), cvel: at(4), subtree_com: at(5) }
}
