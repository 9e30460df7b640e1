//! The environment runtime (docs/env.md): an MxT-Bench task around a
//! [`Model`]/[`Data`] pair, observed through the scene's MTG.
//!
//! - [`Env`]: one environment. `reset(seed)` samples goals and objects from the
//!   task's samplers (a new draw at every reset, from the seed only);
//!   `step(action)` clips the action to `ctrlrange`, runs `frame_skip` physics
//!   steps ([`mxt_sim::step`]), then computes the reward terms, success and the
//!   episode flags of the original (facts section 6).
//! - [`VecEnv`]: many environments (mixed morphologies and tasks) stepped in
//!   parallel with rayon, auto-reset, deterministic given the seed whatever the
//!   thread count; batched observations padded to a common row count.
//! - [`eval`]: the paper's normalized final distance and the success rate per
//!   environment and per division.

pub mod bench;
pub mod eval;
mod vec;

pub use vec::{episode_seed, goal_seed, split_actions, BatchObs, EpisodeEnd, TaskBatch, VecEnv};

use std::sync::Arc;

use mxt_compiler::mtg::{self, BodyState, Mtg, State};
use mxt_compiler::scene::{JointType, Scene, Vec3};
use mxt_compiler::task::{Goal, Metric, RewardKind, Sampler, Task};
use mxt_compiler::{Error, Result};
use mxt_math as math;

use mxt_sim::physics::Physics;
use mxt_sim::rng::Rng;
use mxt_sim::{CpuPhysics, Data, Model};

pub use mxt_sim::physics::{Instability, MAX_VAL};

/// How an environment is observed and stepped.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvConfig {
    /// MTG layout config name (`mtg_v2_base_m`, `mtg_v1_base`, `amorpheus`, ...).
    pub obs: String,
    /// Frames per observation row (1 = no history).
    pub history: usize,
    /// Physics steps per control step; 0 takes the task's (`Task::frame_skip`, 10).
    pub frame_skip: u32,
}

impl Default for EnvConfig {
    /// The original's BC setting: `mtg_v2_base_m`, no history, the task's frame skip.
    fn default() -> Self {
        EnvConfig { obs: "mtg_v2_base_m".to_string(), history: 1, frame_skip: 0 }
    }
}

/// The outcome of one control step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// Sum of the task's reward terms, plus the success bonus on success.
    pub reward: f64,
    /// The episode ended by success (the original's `done` without truncation).
    pub terminated: bool,
    /// The episode reached its length without success, or the simulation diverged.
    pub truncated: bool,
    /// Every goal is within its `d_min` at once.
    pub success: bool,
    /// Set when the simulation diverged during this step; the episode is over
    /// and the environment must be reset.
    pub instability: Option<Instability>,
}

/// A goal slot resolved to body ids (for other runtimes of the same task:
/// the device one of `mxt-gpu-env` reads these).
#[derive(Clone, Debug)]
pub struct GoalRt {
    /// The goal body.
    pub body: usize,
    /// The bodies that must reach it (the nearest counts).
    pub targets: Vec<usize>,
    pub metric: Metric,
    pub d_min: f64,
    pub d_max: f64,
}

/// Something placed at reset: a mocap marker or a free object.
#[derive(Clone, Debug)]
struct Placement {
    body: usize,
    sampler: Sampler,
    /// The sector sampler's reference body.
    reference: Option<usize>,
    at: Place,
}

#[derive(Clone, Copy, Debug)]
enum Place {
    Mocap(usize),
    /// qpos and dof address of the free joint.
    Free(usize, usize),
}

/// A reward term resolved to body ids: `(raw(a, b) + offset) * scale`.
#[derive(Clone, Debug)]
pub struct RewardRt {
    pub kind: RewardKind,
    pub a: Vec<usize>,
    pub b: usize,
    pub scale: f64,
    pub offset: f64,
}

/// The state a world starts an episode from: the model's reference state
/// with the task's goals and objects placed (`mj_resetData`, then the draws).
#[derive(Clone, Debug, PartialEq)]
pub struct WorldStart {
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub mocap_pos: Vec<f64>,
    pub mocap_quat: Vec<f64>,
}

/// What a task reads of its world after a step: MuJoCo-named arrays of the
/// current state (kinematics recomputed for `qpos` and `qvel` as they are).
#[derive(Clone, Copy, Debug)]
pub struct WorldView<'a> {
    pub qpos: &'a [f64],
    pub qvel: &'a [f64],
    pub xipos: &'a [f64],
    pub xquat: &'a [f64],
    pub cvel: &'a [f64],
    pub subtree_com: &'a [f64],
}

impl<'a> WorldView<'a> {
    /// The view of one world's [`Data`].
    pub fn of_data(d: &'a Data) -> WorldView<'a> {
        WorldView { qpos: &d.qpos, qvel: &d.qvel, xipos: &d.xipos, xquat: &d.xquat, cvel: &d.cvel, subtree_com: &d.subtree_com }
    }
}

/// The task side of one MxT-Bench environment, without its physics: goals,
/// placements, reward and success terms, episode bookkeeping and the MTG
/// observation of one world. An [`Env`] is an `EnvTask` with a one-world
/// physics of its own; a [`VecEnv`] drives many over one batched [`Physics`].
#[derive(Clone, Debug)]
pub struct EnvTask {
    name: String,
    model: Arc<Model>,
    mtg: Mtg,
    task: Task,
    cfg: EnvConfig,
    frame_skip: u32,
    episode_length: u32,
    rows: usize,
    width: usize,
    /// For each action (ctrl index), its row in the observation layout.
    action_rows: Vec<usize>,
    /// Per observation row: 1 when it carries an action.
    action_mask: Vec<u8>,
    goals: Vec<GoalRt>,
    placements: Vec<Placement>,
    reward: Vec<RewardRt>,
    ctrl_range: Vec<Option<[f64; 2]>>,
    /// The start of the current episode (kept to reuse its buffers).
    start: WorldStart,
    /// The state last observed: per body, and qpos/qvel.
    bodies: Vec<BodyState>,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    /// `rows x (width * history)`: per row its frames, newest first.
    obs: Vec<f64>,
    steps: u32,
    episode_return: f64,
    done: bool,
    seed: u64,
}

impl EnvTask {
    /// The task of `scene` (which must carry a task) observed as `cfg` says,
    /// with its model. Not yet observed: call [`EnvTask::begin_episode`] and
    /// [`EnvTask::observe`] (as [`Env::reset`] does) before reading it.
    pub fn new(scene: &Scene, cfg: &EnvConfig) -> Result<EnvTask> {
        let ctx = format!("environment '{}'", scene.model);
        let task = scene.task.clone().ok_or_else(|| Error::invalid(&ctx, "the scene has no task"))?;
        if cfg.history == 0 {
            return Err(Error::invalid(&ctx, "history must be at least 1 frame"));
        }
        let compiled = mxt_compiler::compiled::compile(scene)?;
        let model = Arc::new(Model::from_compiled(scene, &compiled)?);
        let mtg = mtg::build_mtg_compiled(scene, &compiled)?;
        let layout = mtg.layout(&cfg.obs)?;
        let (rows, width) = (layout.row_count, layout.width);
        let mut layout_row_of = vec![usize::MAX; mtg.rows.len()];
        for (i, &r) in layout.rows.iter().enumerate() {
            layout_row_of[r] = i;
        }
        let action_rows = mtg
            .action_rows
            .iter()
            .enumerate()
            .map(|(a, &r)| match layout_row_of.get(r) {
                Some(&i) if i != usize::MAX => Ok(i),
                _ => Err(Error::invalid(&ctx, format!("action {a} sits on MTG row {r}, which layout {} drops", cfg.obs))),
            })
            .collect::<Result<Vec<_>>>()?;
        let action_mask = layout.rows.iter().map(|&r| mtg.action_mask[r]).collect();

        let body = |name: &str, what: &str| -> Result<usize> {
            model.body_id(name).ok_or_else(|| Error::invalid(format!("{ctx}: task"), format!("{what} '{name}' is not a body of the scene")))
        };
        let mut goals = Vec::with_capacity(task.goals.len());
        for (i, g) in task.goals.iter().enumerate() {
            if !(g.d_max - g.d_min).is_finite() || g.d_max <= g.d_min {
                return Err(Error::invalid(
                    format!("{ctx}: task.goals[{i}]"),
                    format!("d_max {} must exceed d_min {} (the normalized distance divides by their difference)", g.d_max, g.d_min),
                ));
            }
            if g.targets.is_empty() {
                return Err(Error::invalid(format!("{ctx}: task.goals[{i}]"), "no target bodies"));
            }
            let targets = g.targets.iter().map(|t| body(t, "target")).collect::<Result<Vec<_>>>()?;
            goals.push(GoalRt { body: body(&g.body, "goal body")?, targets, metric: g.metric, d_min: g.d_min, d_max: g.d_max });
        }
        // Objects first (a push target's sector refers to the box), then goal markers, as the original's component order.
        let mut placements = Vec::new();
        let to_place = task
            .objects
            .iter()
            .map(|o| (&o.body, &o.sampler))
            .chain(task.goals.iter().filter_map(|g| g.sampler.as_ref().map(|s| (&g.body, s))));
        for (name, sampler) in to_place {
            let b = body(name, "placed body")?;
            let at = if model.body_mocapid[b] >= 0 {
                Place::Mocap(model.body_mocapid[b] as usize)
            } else {
                let j = model.body_jntadr[b];
                if model.body_jntnum[b] == 1 && j >= 0 && model.jnt_type[j as usize] == JointType::Free {
                    Place::Free(model.jnt_qposadr[j as usize], model.jnt_dofadr[j as usize])
                } else {
                    return Err(Error::invalid(
                        format!("{ctx}: task"),
                        format!("body '{name}' has a sampler but is neither a mocap body nor a body with one free joint"),
                    ));
                }
            };
            let reference = match sampler {
                Sampler::Sector { reference, .. } => {
                    let r = body(reference, "sector reference")?;
                    if !placements.iter().any(|p: &Placement| p.body == r) {
                        return Err(Error::invalid(
                            format!("{ctx}: task"),
                            format!("the sector of '{name}' refers to '{reference}', which is not placed before it"),
                        ));
                    }
                    Some(r)
                }
                _ => None,
            };
            placements.push(Placement { body: b, sampler: sampler.clone(), reference, at });
        }
        let mut reward = Vec::with_capacity(task.reward.len());
        for r in &task.reward {
            if r.a.is_empty() {
                return Err(Error::invalid(format!("{ctx}: task.reward"), "a reward term without bodies"));
            }
            let a = r.a.iter().map(|n| body(n, "reward body")).collect::<Result<Vec<_>>>()?;
            reward.push(RewardRt { kind: r.kind, a, b: body(&r.b, "reward body")?, scale: r.scale, offset: r.offset });
        }
        let ctrl_range = (0..model.nu)
            .map(|i| model.actuator_ctrllimited[i].then(|| [model.actuator_ctrlrange[2 * i], model.actuator_ctrlrange[2 * i + 1]]))
            .collect();
        let frame_skip = if cfg.frame_skip == 0 { task.frame_skip.max(1) } else { cfg.frame_skip };
        let zero = BodyState { xipos: [0.0; 3], xquat: [1.0, 0.0, 0.0, 0.0], linvel: [0.0; 3], angvel: [0.0; 3] };
        let start = WorldStart {
            qpos: model.qpos0.clone(),
            qvel: vec![0.0; model.nv],
            mocap_pos: vec![0.0; 3 * model.nmocap],
            mocap_quat: vec![0.0; 4 * model.nmocap],
        };
        Ok(EnvTask {
            name: scene.model.clone(),
            bodies: vec![zero; model.nbody],
            qpos: model.qpos0.clone(),
            qvel: vec![0.0; model.nv],
            start,
            model,
            obs: vec![0.0; rows * width * cfg.history],
            episode_length: task.episode_length.max(1),
            mtg,
            task,
            cfg: cfg.clone(),
            frame_skip,
            rows,
            width,
            action_rows,
            action_mask,
            goals,
            placements,
            reward,
            ctrl_range,
            steps: 0,
            episode_return: 0.0,
            done: false,
            seed: 0,
        })
    }

    /// Starts an episode with `seed`: the model's reference state (the agent
    /// in its default pose, at rest) with goals and objects drawn from the
    /// task's samplers (a new draw at every reset, from the seed only). Returns
    /// the state to write into the world after resetting it; observe it next.
    pub fn begin_episode(&mut self, seed: u64) -> &WorldStart {
        let m = &*self.model;
        let st = &mut self.start;
        st.qpos.copy_from_slice(&m.qpos0);
        st.qvel.fill(0.0);
        for b in 0..m.nbody {
            if let Ok(k) = usize::try_from(m.body_mocapid[b]) {
                st.mocap_pos[3 * k..3 * k + 3].copy_from_slice(&m.body_pos[3 * b..3 * b + 3]);
                st.mocap_quat[4 * k..4 * k + 4].copy_from_slice(&m.body_quat[4 * b..4 * b + 4]);
            }
        }
        let mut rng = Rng::new(seed);
        for i in 0..self.placements.len() {
            let p = &self.placements[i];
            let reference = p.reference.map(|r| placed_pos(&self.placements, &self.start, r));
            let pos = sample(&p.sampler, reference, &mut rng);
            let st = &mut self.start;
            match p.at {
                Place::Mocap(k) => {
                    st.mocap_pos[3 * k..3 * k + 3].copy_from_slice(&pos);
                    st.mocap_quat[4 * k..4 * k + 4].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
                }
                Place::Free(q, v) => {
                    st.qpos[q..q + 3].copy_from_slice(&pos);
                    st.qpos[q + 3..q + 7].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
                    st.qvel[v..v + 6].fill(0.0);
                }
            }
        }
        self.steps = 0;
        self.episode_return = 0.0;
        self.done = false;
        self.seed = seed;
        &self.start
    }

    /// The controls of `action` (ctrl order, `action_dim` values) clipped to
    /// each actuator's `ctrlrange`, into `ctrl`. An error for a wrong length,
    /// a non-finite value, or an episode that is over.
    pub fn ctrl_of(&self, action: &[f64], ctrl: &mut [f64]) -> Result<()> {
        if self.done {
            return Err(Error::invalid(self.ctx(), "the episode is over; call reset before stepping again"));
        }
        if action.len() != self.model.nu {
            return Err(Error::invalid(
                self.ctx(),
                format!("action of {} values; the environment has {} actuators", action.len(), self.model.nu),
            ));
        }
        if let Some(i) = action.iter().position(|a| !a.is_finite()) {
            return Err(Error::invalid(self.ctx(), format!("action[{i}] is {}", action[i])));
        }
        for ((c, &a), r) in ctrl.iter_mut().zip(action).zip(&self.ctrl_range) {
            *c = match r {
                Some([lo, hi]) => a.clamp(*lo, *hi),
                None => a,
            };
        }
        Ok(())
    }

    /// Ends the control step whose physics diverged: the episode is over,
    /// truncated, with no reward.
    pub fn diverged(&mut self, bad: Instability) -> Step {
        self.done = true;
        Step { reward: 0.0, terminated: false, truncated: true, success: false, instability: Some(bad) }
    }

    /// Ends a control step whose physics went well: observes `view` (the
    /// state after the step, kinematics recomputed), then the reward, success
    /// and episode flags.
    pub fn finish_step(&mut self, view: WorldView) -> Step {
        self.observe(view, false);
        self.steps += 1;
        let success = self.success();
        let mut reward = self.reward();
        if success {
            reward += self.task.success_bonus;
        }
        self.episode_return += reward;
        let truncated = !success && self.steps >= self.episode_length;
        self.done = success || truncated;
        Step { reward, terminated: success, truncated, success, instability: None }
    }

    /// The per-body state the task and the MTG read, from `view`, observed
    /// into the newest history slot (older frames move back one); with
    /// `fill` (after a reset), into every slot.
    pub fn observe(&mut self, view: WorldView, fill: bool) {
        self.refresh_bodies(view);
        self.push_frame(fill);
    }

    /// The action (ctrl order) from one value per observation row.
    pub fn actions_from_rows(&self, per_row: &[f64]) -> Result<Vec<f64>> {
        if per_row.len() != self.rows {
            return Err(Error::invalid(self.ctx(), format!("{} row outputs for {} observation rows", per_row.len(), self.rows)));
        }
        Ok(self.action_rows.iter().map(|&r| per_row[r]).collect())
    }

    fn refresh_bodies(&mut self, v: WorldView) {
        let m = &*self.model;
        self.qpos.copy_from_slice(v.qpos);
        self.qvel.copy_from_slice(v.qvel);
        let v3 = |a: &[f64], i: usize| [a[3 * i], a[3 * i + 1], a[3 * i + 2]];
        for (b, out) in self.bodies.iter_mut().enumerate() {
            // mj_objectVelocity(mjOBJ_BODY, flg_local = 0): cvel is about the
            // subtree com of the body's tree root; shift it to the body's com.
            let xipos = v3(v.xipos, b);
            let c = v3(v.subtree_com, m.body_rootid[b]);
            let cv = &v.cvel[6 * b..6 * b + 6];
            let ang = [cv[0], cv[1], cv[2]];
            let lin = math::sub([cv[3], cv[4], cv[5]], math::cross(math::sub(xipos, c), ang));
            *out = BodyState {
                xipos,
                xquat: [v.xquat[4 * b], v.xquat[4 * b + 1], v.xquat[4 * b + 2], v.xquat[4 * b + 3]],
                linvel: lin,
                angvel: ang,
            };
        }
    }

    /// Observes the current state into the newest history slot (older frames
    /// move back one slot); with `fill`, into every slot (after a reset).
    fn push_frame(&mut self, fill: bool) {
        let state = State { bodies: &self.bodies, qpos: &self.qpos, qvel: &self.qvel };
        // The layout and state sizes are checked in `new`, so observe cannot fail here.
        let frame = match self.mtg.observe(&self.cfg.obs, &state) {
            Ok(f) => f,
            Err(e) => unreachable!("{}: observation failed after the checks in Env::new: {e}", self.name),
        };
        let (w, h) = (self.width, self.cfg.history);
        for r in 0..self.rows {
            let row = &mut self.obs[r * w * h..(r + 1) * w * h];
            let new = &frame[r * w..(r + 1) * w];
            if fill {
                for k in 0..h {
                    row[k * w..(k + 1) * w].copy_from_slice(new);
                }
            } else {
                row.copy_within(0..(h - 1) * w, w);
                row[..w].copy_from_slice(new);
            }
        }
    }

    fn ctx(&self) -> String {
        format!("environment '{}'", self.name)
    }

    /// The reward terms at the current state (without the success bonus), in task order.
    pub fn reward_terms(&self) -> Vec<f64> {
        self.reward.iter().map(|t| self.term(t)).collect()
    }

    /// The sum of the reward terms at the current state (without the success bonus).
    pub fn reward(&self) -> f64 {
        self.reward.iter().map(|t| self.term(t)).sum()
    }

    fn term(&self, t: &RewardRt) -> f64 {
        let p = |b: usize| self.bodies[b].xipos;
        let b = p(t.b);
        let raw = match t.kind {
            RewardKind::Nearest => -t.a.iter().map(|&a| xy_dist(p(a), b)).fold(f64::INFINITY, f64::min),
            RewardKind::DistanceXy => -xy_dist(p(t.a[0]), b),
            RewardKind::DistanceZ => -(p(t.a[0])[2] - b[2]).abs(),
            RewardKind::Moving => {
                let a = t.a[0];
                let d = math::sub(b, p(a));
                let n = math::norm(d) + 1e-6;
                math::dot(self.bodies[a].linvel, math::scale(d, 1.0 / n))
            }
            RewardKind::Fraction => 1.0 / (1e-6 + xy_dist(p(t.a[0]), b)),
        };
        (raw + t.offset) * t.scale
    }

    /// Distance of goal slot `i` at the current state (the task's metric,
    /// nearest target).
    fn goal_distance(&self, g: &GoalRt) -> f64 {
        let goal = self.bodies[g.body].xipos;
        g.targets
            .iter()
            .map(|&t| {
                let p = self.bodies[t].xipos;
                match g.metric {
                    Metric::Xy => xy_dist(p, goal),
                    Metric::Z => (p[2] - goal[2]).abs(),
                }
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Per goal slot, the task's distance at the current state.
    pub fn distances(&self) -> Vec<f64> {
        self.goals.iter().map(|g| self.goal_distance(g)).collect()
    }

    /// Every goal is below its `d_min` at the current state.
    pub fn success(&self) -> bool {
        self.goals.iter().all(|g| self.goal_distance(g) < g.d_min)
    }

    /// The paper's normalized distance at the current state:
    /// the sum over goals of `(d - d_min) / (d_max - d_min)` (not clipped).
    pub fn normalized_distance(&self) -> f64 {
        self.goals.iter().map(|g| (self.goal_distance(g) - g.d_min) / (g.d_max - g.d_min)).sum()
    }

    /// The goal bodies' positions (centre of mass, world frame), in slot order.
    pub fn goals(&self) -> Vec<Vec3> {
        self.goals.iter().map(|g| self.bodies[g.body].xipos).collect()
    }

    /// The task's goal slots (bodies, targets, metric, d_min, d_max).
    pub fn goal_specs(&self) -> &[Goal] {
        &self.task.goals
    }

    /// The goal slots resolved to body ids, in slot order.
    pub fn goal_ids(&self) -> &[GoalRt] {
        &self.goals
    }

    /// The reward terms resolved to body ids, in task order.
    pub fn reward_ids(&self) -> &[RewardRt] {
        &self.reward
    }

    /// The observation: `rows x (width * history)`, row-major in MTG layout
    /// order, each row's frames newest first (`policy::infer::stack_history`'s layout).
    pub fn obs(&self) -> &[f64] {
        &self.obs
    }

    /// The flat view the MLP reads: the same values as [`Env::obs`] (row-major
    /// flattening of the row matrix), `obs_size * history` long.
    pub fn flat_obs(&self) -> &[f64] {
        &self.obs
    }

    /// [`Env::obs`] as `f32` into `out` (cleared first), the policy's input type.
    pub fn obs_f32_into(&self, out: &mut Vec<f32>) {
        out.clear();
        out.extend(self.obs.iter().map(|&x| x as f32));
    }

    /// The environment's MTG.
    pub fn mtg(&self) -> &Mtg {
        &self.mtg
    }

    /// Number of actuators (ctrl values per action).
    pub fn action_dim(&self) -> usize {
        self.model.nu
    }

    /// Observation rows (the layout's `row_count`).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns of one frame of one row (the layout's `width`).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Columns per observation row: `width * history`.
    pub fn row_width(&self) -> usize {
        self.width * self.cfg.history
    }

    /// For each action (ctrl index), the observation row that carries it.
    pub fn action_rows(&self) -> &[usize] {
        &self.action_rows
    }

    /// Per observation row: 1 when it carries an action.
    pub fn action_mask(&self) -> &[u8] {
        &self.action_mask
    }

    /// Per actuator its `ctrlrange`, `None` when not limited.
    pub fn ctrl_range(&self) -> &[Option<[f64; 2]>] {
        &self.ctrl_range
    }

    /// The environment's name (the scene's model name).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// Physics steps per control step.
    pub fn frame_skip(&self) -> u32 {
        self.frame_skip
    }

    /// Control steps per episode (the task's, 1000, unless changed).
    pub fn episode_length(&self) -> u32 {
        self.episode_length
    }

    /// Changes the episode length (at least 1), e.g. for short evaluations.
    pub fn set_episode_length(&mut self, steps: u32) {
        self.episode_length = steps.max(1);
    }

    /// Control steps taken in this episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Sum of rewards in this episode so far.
    pub fn episode_return(&self) -> f64 {
        self.episode_return
    }

    /// The episode is over (success, length reached or divergence).
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The seed of the current episode.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The simulator model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The simulator model, shared (to build a batch of it).
    pub fn model_arc(&self) -> &Arc<Model> {
        &self.model
    }

    /// Per-body state (MuJoCo body order) of the last refresh.
    pub fn bodies(&self) -> &[BodyState] {
        &self.bodies
    }
}

/// One MxT-Bench environment: an [`EnvTask`] (its methods are reached
/// through `Deref`) and a one-world [`CpuPhysics`] of its own.
#[derive(Clone, Debug)]
pub struct Env {
    task: EnvTask,
    physics: CpuPhysics,
}

impl std::ops::Deref for Env {
    type Target = EnvTask;
    fn deref(&self) -> &EnvTask {
        &self.task
    }
}

impl std::ops::DerefMut for Env {
    fn deref_mut(&mut self) -> &mut EnvTask {
        &mut self.task
    }
}

impl Env {
    /// The environment of `scene` (which must carry a task) observed as `cfg`
    /// says, reset with seed 0.
    pub fn new(scene: &Scene, cfg: &EnvConfig) -> Result<Env> {
        let task = EnvTask::new(scene, cfg)?;
        let physics =
            CpuPhysics::new(task.model.clone(), 1).map_err(|e| Error::invalid(format!("environment '{}'", scene.model), e.to_string()))?;
        let mut env = Env { task, physics };
        env.reset(0);
        Ok(env)
    }

    /// Starts an episode: the model's reference state (the agent in its
    /// default pose, at rest), goals and objects drawn from the task's
    /// samplers with `seed`; returns the observation.
    pub fn reset(&mut self, seed: u64) -> &[f64] {
        let model = self.task.model.clone();
        let start = self.task.begin_episode(seed);
        let d = &mut self.physics.data_mut()[0];
        mxt_sim::reset_data(&model, d);
        d.qpos.copy_from_slice(&start.qpos);
        d.qvel.copy_from_slice(&start.qvel);
        d.mocap_pos.copy_from_slice(&start.mocap_pos);
        d.mocap_quat.copy_from_slice(&start.mocap_quat);
        self.physics.kinematics();
        self.task.observe(WorldView::of_data(&self.physics.data()[0]), true);
        &self.task.obs
    }

    /// One control step with `action` in ctrl order (`action_dim` values,
    /// clipped to each actuator's `ctrlrange`): `frame_skip` checked physics
    /// steps, then the task's terms. An error for a wrong length, a non-finite
    /// value, or stepping an episode that is over.
    pub fn step(&mut self, action: &[f64]) -> Result<Step> {
        self.task.ctrl_of(action, &mut self.physics.data_mut()[0].ctrl)?;
        if let Some(bad) = self.physics.step(self.task.frame_skip as usize).first() {
            let bad = bad.clone();
            return Ok(self.task.diverged(bad));
        }
        self.physics.kinematics();
        Ok(self.task.finish_step(WorldView::of_data(&self.physics.data()[0])))
    }

    /// [`Env::step`] from one output per observation row (a graph policy's
    /// output): action `a` is the value of the row that carries it.
    pub fn step_rows(&mut self, per_row: &[f64]) -> Result<Step> {
        let action = self.task.actions_from_rows(per_row)?;
        self.step(&action)
    }

    /// Recomputes everything derived from the state after `data_mut` edits
    /// (kinematics, body states, the newest observation frame), so that
    /// [`EnvTask::reward`], [`EnvTask::success`] and the distances see the new state.
    pub fn sync(&mut self) {
        self.physics.kinematics();
        self.task.observe(WorldView::of_data(&self.physics.data()[0]), false);
    }

    /// The task side.
    pub fn env_task(&self) -> &EnvTask {
        &self.task
    }

    /// The task side, taken out (to drive it in a [`VecEnv`]).
    pub fn into_task(self) -> EnvTask {
        self.task
    }

    /// The simulator state.
    pub fn data(&self) -> &Data {
        &self.physics.data()[0]
    }

    /// The simulator state, writable (call [`Env::sync`] after editing it).
    pub fn data_mut(&mut self) -> &mut Data {
        &mut self.physics.data_mut()[0]
    }
}

/// Where body `b` was placed in `start` (its mocap or free-joint position).
fn placed_pos(placements: &[Placement], start: &WorldStart, b: usize) -> Vec3 {
    match placements.iter().find(|p| p.body == b).map(|p| p.at) {
        Some(Place::Mocap(k)) => [start.mocap_pos[3 * k], start.mocap_pos[3 * k + 1], start.mocap_pos[3 * k + 2]],
        Some(Place::Free(q, _)) => [start.qpos[q], start.qpos[q + 1], start.qpos[q + 2]],
        None => [1.0, 0.0, 0.0],
    }
}

fn xy_dist(a: Vec3, b: Vec3) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// A draw of `sampler` (facts 6.1); `reference` is the placed position of a sector's reference body.
pub fn sample(sampler: &Sampler, reference: Option<Vec3>, rng: &mut Rng) -> Vec3 {
    use std::f64::consts::TAU;
    let radius = |rng: &mut Rng, r_min: f64, r_max: f64| rng.range(r_min * r_min, r_max * r_max).sqrt();
    match sampler {
        Sampler::Annulus { r_min, r_max, z } => {
            let r = radius(rng, *r_min, *r_max);
            let phi = rng.range(0.0, TAU);
            [r * phi.cos(), r * phi.sin(), *z]
        }
        Sampler::Sector { r_min, r_max, t_min, t_max, z, .. } => {
            let r = radius(rng, *r_min, *r_max);
            let base = reference.map_or(0.0, |p| p[1].atan2(p[0]));
            let phi = TAU * rng.range(*t_min, *t_max) + base;
            [r * phi.cos(), r * phi.sin(), *z]
        }
        Sampler::UniformZ { z_min, z_max } => [0.0, 0.0, rng.range(*z_min, *z_max)],
    }
}
