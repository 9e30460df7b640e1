//! The MxT-Bench environment runtime on the device (docs/gpu_env.md).
//!
//! [`GpuVecEnv`] is [`mxt_env::VecEnv`] with the per-step work where the
//! worlds live: over an [`mxt_gpu::GpuPhysics`] batch, the actions go into
//! the controls, and after the physics each world's MTG observation frame,
//! reward terms, goal distances and episode flags are computed by kernels
//! that read the physics' data buffer in place. The observations stay in a
//! device buffer (`batch x rows x width`, the layout of
//! [`mxt_env::BatchObs`]) for a learner on the same device; only the small
//! per-world record of the step (reward, flags, distances) comes back to
//! the host, which draws the starts of the episodes that ended (the same
//! [`mxt_env::EnvTask::begin_episode`] as the CPU runtime, so the same
//! seeds give the same goals) and writes them into the batch.
//!
//! Numbers match the CPU runtime on the same states to f32 precision
//! (`tests/parity.rs`).

pub mod kernel;
pub mod table;

use std::collections::HashMap;

use cubecl::prelude::*;
use cubecl::server::Handle;
use mxt_compiler::{Error, Result};
use mxt_env::{episode_seed, EnvTask, EpisodeEnd, Instability, Step};
use mxt_gpu::{GpuPhysics, WgpuRuntime};
use mxt_sim::physics::{Field, Physics};

use table::*;

/// Threads per cube of the kernels.
const CUBE: u32 = 64;

/// The state fields a reset writes, in [`mxt_env::WorldStart`] order.
const START_FIELDS: [Field; 4] = [Field::Qpos, Field::Qvel, Field::MocapPos, Field::MocapQuat];

/// A device array and its length in elements.
struct Buf {
    handle: Handle,
    len: usize,
}

impl Buf {
    fn arg<R: Runtime>(&self) -> ArrayArg<R> {
        // SAFETY: `len` is the number of elements the buffer was created with.
        unsafe { ArrayArg::from_raw_parts(self.handle.clone(), self.len.max(1)) }
    }
}

fn upload_f32<R: Runtime>(client: &ComputeClient<R>, v: &[f32]) -> Buf {
    let data = if v.is_empty() { vec![0.0f32] } else { v.to_vec() };
    Buf { handle: client.create_from_slice(f32::as_bytes(&data)), len: v.len() }
}

fn upload_u32<R: Runtime>(client: &ComputeClient<R>, v: &[u32]) -> Buf {
    let data = if v.is_empty() { vec![0u32] } else { v.to_vec() };
    Buf { handle: client.create_from_slice(u32::as_bytes(&data)), len: v.len() }
}

fn upload_i32<R: Runtime>(client: &ComputeClient<R>, v: &[i32]) -> Buf {
    let data = if v.is_empty() { vec![0i32] } else { v.to_vec() };
    Buf { handle: client.create_from_slice(i32::as_bytes(&data)), len: v.len() }
}

fn device_err(e: impl std::fmt::Display) -> Error {
    Error::invalid("gpu vec env", e.to_string())
}

/// Where a [`GpuVecEnv`]'s control steps spent their wall time since it
/// was made (or [`GpuVecEnv::reset_times`]): each part ends with the
/// device work it launched finished (a read of its result), so the parts
/// add up to the steps' time.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTimes {
    /// Control steps timed.
    pub steps: u64,
    /// Actions into controls, and the check of them.
    pub actions: std::time::Duration,
    /// `frame_skip` physics steps of every world.
    pub physics: std::time::Duration,
    /// Kinematics, observations, rewards and flags, and their record read back.
    pub task: std::time::Duration,
    /// Starts of ended episodes: drawn on the host, written, observed.
    pub resets: std::time::Duration,
}

/// Many environments (mixed morphologies and tasks) over a GPU batch, with
/// observations, rewards and episode ends computed on the device, and
/// auto-reset. The seed sequence is [`mxt_env::VecEnv`]'s: episode k of
/// environment i starts from [`episode_seed`]`(seed, i, k)`.
pub struct GpuVecEnv<R: Runtime = WgpuRuntime> {
    envs: Vec<EnvTask>,
    physics: GpuPhysics<R>,
    seed: u64,
    /// [`mxt_env::VecEnv::set_fixed_goals`]'s protocol.
    fixed_goals: bool,
    frame_skip: u32,
    rows: usize,
    width: usize,
    episodes: Vec<u64>,
    steps: Vec<Step>,
    ended: Vec<Option<EpisodeEnd>>,
    warnings: Vec<Instability>,
    ti: Buf,
    tf: Buf,
    wt: Buf,
    /// `batch x rows x width` observations.
    obs: Buf,
    /// Per world its record of the last step ([`O_STRIDE`] numbers, `O_*`).
    out: Buf,
    /// Per world 1 when its physics diverged in this step.
    div: Buf,
    /// Per world the index + 1 of its first non-finite action.
    bad: Buf,
    no_div: Buf,
    row_mask: Vec<f32>,
    action_mask: Vec<f32>,
    /// The host copy of `out` after the last step (before its resets).
    last: Vec<f32>,
    /// The host copy of `out` of the current states (after the last step's resets).
    now: Vec<f32>,
    times: StepTimes,
}

impl<R: Runtime> GpuVecEnv<R> {
    /// The environments `envs` over `physics`, whose world `i` must be of
    /// environment `i`'s model; reset with their episode-0 seeds. Every
    /// environment must have the same frame skip and columns per row (as
    /// for [`mxt_env::VecEnv`]).
    pub fn new(envs: Vec<EnvTask>, physics: GpuPhysics<R>, seed: u64) -> Result<Self> {
        let n = envs.len();
        if physics.nworld() != n {
            return Err(Error::invalid("gpu vec env", format!("{} worlds for {n} environments", physics.nworld())));
        }
        for (i, e) in envs.iter().enumerate() {
            let (a, b) = (e.model(), physics.model(i));
            if (a.nq, a.nv, a.nu, a.nbody, a.nmocap) != (b.nq, b.nv, b.nu, b.nbody, b.nmocap) {
                return Err(Error::invalid(
                    "gpu vec env",
                    format!("world {i} is of model '{}', which does not match environment '{}'", b.name, e.name()),
                ));
            }
        }
        let width = envs.first().map_or(0, |e| e.row_width());
        if let Some(e) = envs.iter().find(|e| e.row_width() != width) {
            return Err(Error::invalid(
                "gpu vec env",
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
                "gpu vec env",
                format!(
                    "environment '{}' takes {} physics steps per control step, the first {frame_skip}; one batch steps every world alike",
                    e.name(),
                    e.frame_skip()
                ),
            ));
        }
        let rows = envs.iter().map(|e| e.rows()).max().unwrap_or(0);

        // One table per distinct environment (name, layout, history, length).
        let mut tables = Tables::default();
        let mut seen: HashMap<(String, String, usize, u32), usize> = HashMap::new();
        let mut wt = Vec::with_capacity(n * W_STRIDE);
        let (mut row_mask, mut action_mask) = (vec![0.0; n * rows], vec![0.0; n * rows]);
        for (i, e) in envs.iter().enumerate() {
            let key = (e.name().to_string(), e.config().obs.clone(), e.config().history, e.episode_length());
            let h = match seen.get(&key) {
                Some(&h) => h,
                None => {
                    let h = tables.push(e)?;
                    seen.insert(key, h);
                    h
                }
            };
            let at = |f: Field| physics.field_start(i, f).map_err(device_err);
            wt.extend([
                h,
                at(Field::Qpos)?,
                at(Field::Qvel)?,
                at(Field::Xipos)?,
                at(Field::Xquat)?,
                at(Field::Cvel)?,
                at(Field::SubtreeCom)?,
                at(Field::Ctrl)?,
                i * rows * width,
            ]);
            row_mask[i * rows..i * rows + e.rows()].fill(1.0);
            for (r, &m) in e.action_mask().iter().enumerate() {
                action_mask[i * rows + r] = f32::from(m);
            }
        }
        let obs_len = n * rows * width;
        if tables.ti.len() > i32::MAX as usize || wt.iter().chain([&obs_len]).any(|&x| x > u32::MAX as usize) {
            return Err(Error::invalid("gpu vec env", "the batch's tables or observations exceed the device's 32-bit indices"));
        }
        let wt: Vec<u32> = wt.into_iter().map(|x| x as u32).collect();
        let client = physics.client().clone();
        let zeros_n = vec![0u32; n];
        let v = GpuVecEnv {
            ti: upload_i32(&client, &tables.ti),
            tf: upload_f32(&client, &tables.tf),
            wt: upload_u32(&client, &wt),
            obs: upload_f32(&client, &vec![0.0; obs_len]),
            out: upload_f32(&client, &vec![0.0; n * O_STRIDE]),
            div: upload_u32(&client, &zeros_n),
            bad: upload_u32(&client, &zeros_n),
            no_div: upload_u32(&client, &zeros_n),
            steps: vec![Step { reward: 0.0, terminated: false, truncated: false, success: false, instability: None }; n],
            ended: vec![None; n],
            episodes: vec![0; n],
            warnings: Vec::new(),
            envs,
            physics,
            seed,
            fixed_goals: false,
            frame_skip,
            rows,
            width,
            row_mask,
            action_mask,
            last: vec![0.0; n * O_STRIDE],
            now: vec![0.0; n * O_STRIDE],
            times: StepTimes::default(),
        };
        let mut v = v;
        v.reset()?;
        Ok(v)
    }

    fn cubes(n: usize) -> CubeCount {
        CubeCount::Static((n as u32).div_ceil(CUBE).max(1), 1, 1)
    }

    fn client(&self) -> &ComputeClient<R> {
        self.physics.client()
    }

    fn download_f32(&self, b: &Buf) -> Result<Vec<f32>> {
        let bytes = self.client().read_one(b.handle.clone()).map_err(|e| device_err(format!("device read: {e:?}")))?;
        Ok(f32::from_bytes(&bytes)[..b.len].to_vec())
    }

    fn download_u32(&self, b: &Buf) -> Result<Vec<u32>> {
        let bytes = self.client().read_one(b.handle.clone()).map_err(|e| device_err(format!("device read: {e:?}")))?;
        Ok(u32::from_bytes(&bytes)[..b.len].to_vec())
    }

    /// [`mxt_env::VecEnv::set_fixed_goals`]: with `fixed`, every episode of
    /// environment `i` starts from the draw of its episode 0. Takes effect at
    /// the next reset of each environment.
    pub fn set_fixed_goals(&mut self, fixed: bool) {
        self.fixed_goals = fixed;
    }

    pub fn fixed_goals(&self) -> bool {
        self.fixed_goals
    }

    /// Restarts every environment at episode 0 of the seed sequence of
    /// `seed` (the same episodes as a new batch with that seed).
    pub fn reseed(&mut self, seed: u64) -> Result<()> {
        self.seed = seed;
        self.reset()
    }

    /// Restarts every environment at episode 0 of its seed sequence.
    pub fn reset(&mut self) -> Result<()> {
        self.episodes.fill(0);
        self.ended.fill(None);
        let all: Vec<usize> = (0..self.envs.len()).collect();
        self.reset_worlds(&all)?;
        self.now = self.download_f32(&self.out)?;
        self.last.clone_from(&self.now);
        Ok(())
    }

    /// Resets `worlds` to their tasks' next starts and observes them on the device.
    fn reset_worlds(&mut self, worlds: &[usize]) -> Result<()> {
        if worlds.is_empty() {
            return Ok(());
        }
        let mut start: [Vec<f64>; 4] = Default::default();
        for &i in worlds {
            let episode = if self.fixed_goals { 0 } else { self.episodes[i] };
            let st = self.envs[i].begin_episode(episode_seed(self.seed, i, episode));
            for (buf, part) in start.iter_mut().zip([&st.qpos, &st.qvel, &st.mocap_pos, &st.mocap_quat]) {
                buf.extend_from_slice(part);
            }
        }
        self.physics.reset(worlds).map_err(device_err)?;
        for (f, values) in START_FIELDS.iter().zip(&start) {
            self.physics.write(*f, worlds, values).map_err(device_err)?;
        }
        self.physics.kinematics();
        let list: Vec<u32> = worlds.iter().map(|&w| w as u32).collect();
        let list = upload_u32(self.client(), &list);
        self.launch_task(&list, worlds.len(), kernel::MODE_RESET, false);
        Ok(())
    }

    fn launch_task(&self, list: &Buf, n: usize, mode: u32, diverged: bool) {
        let (d, dlen) = self.physics.data_buffer();
        let d = Buf { handle: d, len: dlen };
        kernel::task_kernel::launch::<R>(
            self.client(),
            Self::cubes(n),
            CubeDim::new_1d(CUBE),
            self.ti.arg(),
            self.tf.arg(),
            self.wt.arg(),
            d.arg(),
            self.obs.arg(),
            self.out.arg(),
            if diverged { self.div.arg() } else { self.no_div.arg() },
            list.arg(),
            n as u32,
            mode,
        );
    }

    /// One control step from per-row outputs on the host, `batch x rows`
    /// (padded to [`GpuVecEnv::rows`]): each environment takes the values of
    /// its action rows (as [`mxt_env::VecEnv::step_rows`]).
    pub fn step_rows(&mut self, per_row: &[f32]) -> Result<&[Step]> {
        let expected = self.envs.len() * self.rows;
        if per_row.len() != expected {
            return Err(Error::invalid(
                "gpu vec env",
                format!("{} row outputs; expected {} x {}", per_row.len(), self.envs.len(), self.rows),
            ));
        }
        let act = upload_f32(self.client(), per_row);
        self.step_buf(&act)
    }

    /// One control step from per-row outputs already on the device: `handle`
    /// holds `batch x rows` f32 values (a learner's action tensor on the same
    /// device). Environments whose episode ends are reset at once with their
    /// next seed; [`GpuVecEnv::ended`] tells how the old episode ended. A
    /// non-finite action is an error naming the environment, and nothing is
    /// stepped.
    pub fn step_rows_device(&mut self, handle: Handle) -> Result<&[Step]> {
        let act = Buf { handle, len: self.envs.len() * self.rows };
        self.step_buf(&act)
    }

    fn step_buf(&mut self, act: &Buf) -> Result<&[Step]> {
        use std::time::Instant;
        self.physics.check().map_err(device_err)?;
        let t0 = Instant::now();
        let n = self.envs.len();
        let (d, dlen) = self.physics.data_buffer();
        let d = Buf { handle: d, len: dlen };
        kernel::act_kernel::launch::<R>(
            self.client(),
            Self::cubes(n),
            CubeDim::new_1d(CUBE),
            self.ti.arg(),
            self.tf.arg(),
            self.wt.arg(),
            act.arg(),
            d.arg(),
            self.bad.arg(),
            n as u32,
            self.rows as u32,
        );
        let bad = self.download_u32(&self.bad)?;
        if let Some(w) = bad.iter().position(|&b| b != 0) {
            let i = bad[w] as usize - 1;
            return Err(Error::invalid(
                format!("environment '{}'", self.envs[w].name()),
                format!("action[{i}] (world {w}) is not finite; nothing was stepped"),
            ));
        }

        let t1 = Instant::now();
        let mut first: Vec<Option<Instability>> = vec![None; n];
        for w in self.physics.step(self.frame_skip as usize) {
            if first[w.world].is_none() {
                first[w.world] = Some(w.clone());
            }
        }
        self.physics.check().map_err(device_err)?;
        let diverged = first.iter().any(Option::is_some);
        if diverged {
            let flags: Vec<u32> = first.iter().map(|b| u32::from(b.is_some())).collect();
            self.div = upload_u32(self.client(), &flags);
        }
        let t2 = Instant::now();
        self.physics.kinematics();
        self.launch_task(&self.no_div, n, kernel::MODE_STEP, diverged);

        let out = self.download_f32(&self.out)?;
        let t3 = Instant::now();
        let ends = |i: usize| out[O_STRIDE * i + O_TERMINATED] != 0.0 || out[O_STRIDE * i + O_TRUNCATED] != 0.0;
        // The ended episodes' last observations, before their resets overwrite them.
        let last_obs = if (0..n).any(ends) { Some(self.download_f32(&self.obs)?) } else { None };
        let per_env = self.rows * self.width;
        let mut to_reset = Vec::new();
        for (i, e) in self.envs.iter().enumerate() {
            let o = &out[O_STRIDE * i..O_STRIDE * (i + 1)];
            let step = Step {
                reward: o[O_REWARD] as f64,
                terminated: o[O_TERMINATED] != 0.0,
                truncated: o[O_TRUNCATED] != 0.0,
                success: o[O_SUCCESS] != 0.0,
                instability: first[i].take(),
            };
            self.ended[i] = (step.terminated || step.truncated).then(|| EpisodeEnd {
                index: i,
                seed: e.seed(),
                length: o[O_STEPS] as u32,
                episode_return: o[O_RETURN] as f64,
                success: step.success,
                distances: o[O_DIST..O_DIST + e.goal_ids().len()].iter().map(|&x| x as f64).collect(),
                normalized_distance: o[O_NORMALIZED] as f64,
                instability: step.instability.clone(),
                final_obs: last_obs
                    .as_ref()
                    .map_or_else(Vec::new, |all| all[per_env * i..per_env * i + e.obs().len()].iter().map(|&x| x as f64).collect()),
            });
            if self.ended[i].is_some() {
                self.episodes[i] += 1;
                to_reset.push(i);
            }
            if let Some(b) = &step.instability {
                self.warnings.push(b.clone());
            }
            self.steps[i] = step;
        }
        self.reset_worlds(&to_reset)?;
        if to_reset.is_empty() {
            self.now.clone_from(&out);
        } else {
            // The new episodes' first records (a read waits for the queue, so
            // the resets' kernels are timed here).
            self.now = self.download_f32(&self.out)?;
        }
        self.last = out;
        let t4 = Instant::now();
        let t = &mut self.times;
        t.steps += 1;
        t.actions += t1 - t0;
        t.physics += t2 - t1;
        t.task += t3 - t2;
        t.resets += t4 - t3;
        Ok(&self.steps)
    }

    /// The observations on the device, `batch x rows x width` f32 (padded
    /// rows zero), and their count: a learner on the same device reads them
    /// without a copy to the host.
    pub fn obs_device(&self) -> (Handle, usize) {
        (self.obs.handle.clone(), self.obs.len)
    }

    /// Where the control steps' time went.
    pub fn times(&self) -> &StepTimes {
        &self.times
    }

    /// Starts [`GpuVecEnv::times`] again from zero.
    pub fn reset_times(&mut self) {
        self.times = StepTimes::default();
    }

    /// The observations copied to the host, `batch x rows x width`.
    pub fn obs(&self) -> Result<Vec<f32>> {
        self.download_f32(&self.obs)
    }

    /// The last step's outcome per environment.
    pub fn steps(&self) -> &[Step] {
        &self.steps
    }

    /// Per environment the paper's normalized distance at the state the last
    /// step reached (before the resets of ended episodes).
    pub fn normalized_distances(&self) -> Vec<f64> {
        self.last.chunks(O_STRIDE).map(|o| o[O_NORMALIZED] as f64).collect()
    }

    /// The normalized distance of every environment's current state: after
    /// an auto-reset, the new episode's start (as `EnvTask::normalized_distance`).
    pub fn current_normalized_distances(&self) -> Vec<f64> {
        self.now.chunks(O_STRIDE).map(|o| o[O_NORMALIZED] as f64).collect()
    }

    /// Per goal of environment `i`, its distance at the state the last step reached.
    pub fn distances(&self, i: usize) -> Vec<f64> {
        let o = &self.last[O_STRIDE * i..O_STRIDE * (i + 1)];
        o[O_DIST..O_DIST + self.envs[i].goal_ids().len()].iter().map(|&x| x as f64).collect()
    }

    /// Per environment, how its episode ended in the last step (then it was reset).
    pub fn ended(&self) -> &[Option<EpisodeEnd>] {
        &self.ended
    }

    /// Every divergence so far, in step and environment order.
    pub fn warnings(&self) -> &[Instability] {
        &self.warnings
    }

    /// `batch x rows`: 1 on real rows.
    pub fn row_mask(&self) -> &[f32] {
        &self.row_mask
    }

    /// `batch x rows`: 1 on rows that carry an action.
    pub fn action_mask(&self) -> &[f32] {
        &self.action_mask
    }

    /// Rows per environment after padding.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns per row (`width * history`).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// No environments.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The environments (task sides; their episode bookkeeping lives on the device).
    pub fn envs(&self) -> &[EnvTask] {
        &self.envs
    }

    /// The physics batch.
    pub fn physics(&self) -> &GpuPhysics<R> {
        &self.physics
    }

    /// The physics batch, for edits (scripted states in tests); observe
    /// the edit with [`GpuVecEnv::step_rows`] as usual.
    pub fn physics_mut(&mut self) -> &mut GpuPhysics<R> {
        &mut self.physics
    }
}

impl<R: Runtime> mxt_env::TaskBatch for GpuVecEnv<R> {
    fn tasks(&self) -> &[EnvTask] {
        &self.envs
    }

    fn set_fixed_goals(&mut self, fixed: bool) {
        GpuVecEnv::set_fixed_goals(self, fixed);
    }

    fn reseed(&mut self, seed: u64) -> Result<()> {
        GpuVecEnv::reseed(self, seed)
    }

    fn flat_obs(&self, out: &mut Vec<f64>) -> Result<()> {
        let all = self.obs()?;
        let per_env = self.rows * self.width;
        out.clear();
        for (i, e) in self.envs.iter().enumerate() {
            out.extend(all[per_env * i..per_env * i + e.obs().len()].iter().map(|&x| x as f64));
        }
        Ok(())
    }

    fn step_flat(&mut self, actions: &[f64]) -> Result<Vec<Step>> {
        let per_env = mxt_env::split_actions(&self.envs, actions)?;
        let mut per_row = vec![0.0f32; self.envs.len() * self.rows];
        for (i, (e, a)) in self.envs.iter().zip(&per_env).enumerate() {
            for (&row, &x) in e.action_rows().iter().zip(a) {
                per_row[i * self.rows + row] = x as f32;
            }
        }
        Ok(self.step_rows(&per_row)?.to_vec())
    }

    fn ended(&self) -> &[Option<EpisodeEnd>] {
        GpuVecEnv::ended(self)
    }

    fn normalized_distances(&self) -> Result<Vec<f64>> {
        Ok(self.current_normalized_distances())
    }

    fn xipos_of(&self, bodies: &[usize]) -> Result<Vec<mxt_compiler::scene::Vec3>> {
        let layout = self.physics.layout();
        let mut all = vec![0.0; layout.len(Field::Xipos)];
        self.physics.read(Field::Xipos, &mut all).map_err(device_err)?;
        let mut out = Vec::with_capacity(self.envs.len() * bodies.len());
        for (i, e) in self.envs.iter().enumerate() {
            let world = &all[layout.range(Field::Xipos, i)];
            for &b in bodies {
                let p = world
                    .get(3 * b..3 * b + 3)
                    .ok_or_else(|| Error::invalid(format!("environment '{}'", e.name()), format!("no body {b}")))?;
                out.push([p[0], p[1], p[2]]);
            }
        }
        Ok(out)
    }
}
