//! `mxt.Env` (one environment, `mxt_env::Env`) and `mxt.VecEnv` (many over
//! one batched physics, `mxt_env::VecEnv`), the native halves of
//! `mxt.gym.make` and `mxt.gym.make_vec`. Stepping detaches from the
//! interpreter, so other Python threads run while the worlds step.

use std::sync::{Arc, Mutex};

use anyhow::Context;
use mxt_env::{BatchObs, Env, EnvConfig, EnvTask, VecEnv};
use mxt_sim::physics::Physics;
use mxt_sim::{CpuPhysics, Model};
use mxt_unimal::EnvResolver;
use numpy::{PyArray1, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyIndexError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::MutexExt;

use crate::render::{options as render_options, EnvRenderer};
use crate::sim::PyModel;
use crate::util::{copy1, copy_nd, flat_exact, guard, mxt_err, NoDeviceError, OrRaise};
use mxt_render::env::goal_markers;
use mxt_render::{Appearance, View};
use mxt_sim::physics::Field;

/// The observation config a short name stands for: `mtg_v2` and `mtg_v1`
/// are the paper's default layouts (`mtg_v2_base_m`, `mtg_v1_base_m`); any
/// other name is an MTG layout config as is (docs/mtg.md).
pub fn obs_config(name: &str) -> String {
    match name {
        "mtg_v2" => "mtg_v2_base_m".to_string(),
        "mtg_v1" => "mtg_v1_base_m".to_string(),
        other => other.to_string(),
    }
}

/// The config of `obs` and `history`, checked as `Env::new` would check it.
pub fn env_config(obs: &str, history: usize) -> EnvConfig {
    EnvConfig { obs: obs_config(obs), history, frame_skip: 0 }
}

/// What a policy needs to know of one environment, fixed for its lifetime.
#[pyclass(module = "mxt", name = "EnvInfo", frozen)]
pub struct PyEnvInfo {
    #[pyo3(get)]
    name: String,
    /// Actuators (`nu`): an action has this many values, in ctrl order.
    #[pyo3(get)]
    action_dim: usize,
    /// Observation rows (MTG nodes of the layout).
    #[pyo3(get)]
    rows: usize,
    /// Columns of one observation row (`width * history`).
    #[pyo3(get)]
    cols: usize,
    #[pyo3(get)]
    obs_config: String,
    #[pyo3(get)]
    history: usize,
    /// Physics steps per control step.
    #[pyo3(get)]
    frame_skip: u32,
    /// Seconds of simulated time per control step.
    #[pyo3(get)]
    control_dt: f64,
    #[pyo3(get)]
    episode_length: u32,
    /// The MTG schema as JSON text (`mxt.EnvInfo.mtg` in Python parses it).
    #[pyo3(get)]
    mtg_json: String,
    action_rows: Vec<usize>,
    action_mask: Vec<bool>,
    ctrl_low: Vec<f64>,
    ctrl_high: Vec<f64>,
}

impl PyEnvInfo {
    pub fn of(t: &EnvTask) -> PyEnvInfo {
        let (lo, hi) = t.ctrl_range().iter().map(|r| r.map_or((f64::NEG_INFINITY, f64::INFINITY), |[a, b]| (a, b))).unzip();
        PyEnvInfo {
            name: t.name().to_string(),
            action_dim: t.action_dim(),
            rows: t.rows(),
            cols: t.row_width(),
            obs_config: t.config().obs.clone(),
            history: t.config().history,
            frame_skip: t.frame_skip(),
            control_dt: t.model().opt.timestep * f64::from(t.frame_skip()),
            episode_length: t.episode_length(),
            mtg_json: t.mtg().to_json(),
            action_rows: t.action_rows().to_vec(),
            action_mask: t.action_mask().iter().map(|&m| m != 0).collect(),
            ctrl_low: lo,
            ctrl_high: hi,
        }
    }
}

#[pymethods]
impl PyEnvInfo {
    /// Per action (ctrl order), the observation row that carries it.
    #[getter]
    fn action_rows<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let v: Vec<i64> = self.action_rows.iter().map(|&r| r as i64).collect();
        copy1(py, &v)
    }
    /// Per observation row: whether it carries an action.
    #[getter]
    fn action_mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        copy1(py, &self.action_mask)
    }
    /// Lower control bounds (ctrl order; -inf where the actuator is not ctrllimited).
    #[getter]
    fn ctrl_low<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        copy1(py, &self.ctrl_low)
    }
    /// Upper control bounds (ctrl order; +inf where the actuator is not ctrllimited).
    #[getter]
    fn ctrl_high<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        copy1(py, &self.ctrl_high)
    }
    fn __repr__(&self) -> String {
        format!("<mxt.EnvInfo '{}' action_dim={} rows={} cols={}>", self.name, self.action_dim, self.rows, self.cols)
    }
}

/// One environment; `mxt.gym.make` wraps it in a `gymnasium.Env`.
#[pyclass(module = "mxt", name = "Env")]
pub struct PyEnv {
    env: Env,
    info: Py<PyEnvInfo>,
    scratch: Vec<f32>,
    /// Geom colours, and the device (opened at the first `render` call).
    renderer: EnvRenderer,
}

/// A step as Python receives it: (obs, reward, terminated, truncated, success, instability message).
type StepTuple<'py> = (Bound<'py, PyAny>, f64, bool, bool, bool, Option<String>);

impl PyEnv {
    fn obs_array<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.env.obs_f32_into(&mut self.scratch);
        copy_nd(py, &self.scratch, &[self.env.rows(), self.env.row_width()])
    }

    fn step_tuple<'py>(&mut self, py: Python<'py>, step: mxt_env::Step) -> PyResult<StepTuple<'py>> {
        let obs = self.obs_array(py)?;
        Ok((obs, step.reward, step.terminated, step.truncated, step.success, step.instability.map(|b| b.to_string())))
    }
}

#[pymethods]
impl PyEnv {
    /// Environment `name` of the catalogue (procedural or unimal), observed with `obs`.
    #[new]
    #[pyo3(signature = (name, obs="mtg_v2", history=1, episode_length=None))]
    fn new(py: Python<'_>, name: &str, obs: &str, history: usize, episode_length: Option<u32>) -> PyResult<PyEnv> {
        guard(|| {
            let scene = EnvResolver::load().or_raise()?.scene(name).or_raise()?;
            let mut env = Env::new(&scene, &env_config(obs, history)).with_context(|| format!("building environment {name}")).or_raise()?;
            if let Some(n) = episode_length {
                check_length(n)?;
                env.set_episode_length(n);
            }
            let info = Py::new(py, PyEnvInfo::of(&env))?;
            Ok(PyEnv { env, info, scratch: Vec::new(), renderer: EnvRenderer::new(Appearance::of_scene(&scene)) })
        })
    }

    /// Starts an episode from `seed` (goals and objects drawn from it alone); the observation.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyAny>> {
        guard(|| {
            self.env.reset(seed);
            self.obs_array(py)
        })
    }

    /// One control step with `action` (ctrl order, `action_dim` values, clipped to ctrlrange).
    fn step<'py>(&mut self, py: Python<'py>, action: PyReadonlyArrayDyn<'py, f64>) -> PyResult<StepTuple<'py>> {
        guard(|| {
            let a = flat_exact(&action, self.env.action_dim(), &format!("action of environment '{}'", self.env.name()))?;
            let env = &mut self.env;
            let step = py.detach(|| env.step(&a)).or_raise()?;
            self.step_tuple(py, step)
        })
    }

    /// One control step from one value per observation row (a graph policy's output).
    fn step_rows<'py>(&mut self, py: Python<'py>, per_row: PyReadonlyArrayDyn<'py, f64>) -> PyResult<StepTuple<'py>> {
        guard(|| {
            let r = flat_exact(&per_row, self.env.rows(), &format!("row outputs of environment '{}'", self.env.name()))?;
            let env = &mut self.env;
            let step = py.detach(|| env.step_rows(&r)).or_raise()?;
            self.step_tuple(py, step)
        })
    }

    /// The current state drawn as `mxt render` draws it: `(height, width, 3)`
    /// uint8, the camera tracking the agent (`camera="track"`) or fixed where
    /// it starts (`"fixed"`), at `distance` metres (default: from the agent's
    /// size), `azimuth` and `elevation` degrees. Raises `mxt.NoDeviceError`
    /// without a Vulkan device.
    #[pyo3(signature = (width=320, height=240, camera="track", distance=None, azimuth=135.0, elevation=-25.0))]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        width: u32,
        height: u32,
        camera: &str,
        distance: Option<f64>,
        azimuth: f64,
        elevation: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        guard(|| {
            let opts = render_options(width, height, camera, distance, azimuth, elevation)?;
            self.renderer.frame(py, &self.env, opts)
        })
    }

    #[getter]
    fn info(&self, py: Python<'_>) -> Py<PyEnvInfo> {
        self.info.clone_ref(py)
    }
    /// The simulator model.
    #[getter]
    fn model(&self) -> PyModel {
        PyModel { model: self.env.model_arc().clone() }
    }
    /// The paper's normalized distance at the current state (its value at an episode's last state is the metric).
    #[getter]
    fn normalized_distance(&self) -> f64 {
        self.env.normalized_distance()
    }
    /// Per goal slot, the distance at the current state.
    #[getter]
    fn distances<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        copy1(py, &self.env.distances())
    }
    /// Every goal within its threshold at once.
    #[getter]
    fn success(&self) -> bool {
        self.env.success()
    }
    /// Goal positions of this episode (goals x 3).
    #[getter]
    fn goals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let g: Vec<f64> = self.env.goals().iter().flatten().copied().collect();
        copy_nd(py, &g, &[g.len() / 3, 3])
    }
    #[getter]
    fn episode_return(&self) -> f64 {
        self.env.episode_return()
    }
    /// Control steps of the current episode so far.
    #[getter]
    fn steps(&self) -> u32 {
        self.env.steps()
    }
    /// The current episode's reset seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.env.seed()
    }
}

fn check_length(n: u32) -> PyResult<()> {
    if n == 0 {
        return Err(PyValueError::new_err("episode_length must be at least 1"));
    }
    Ok(())
}

/// The batched physics of `models` on `sim` ("cpu" or "gpu") and `gpu_runtime` ("wgpu" or "cuda").
fn physics(models: Vec<Arc<Model>>, sim: &str, gpu_runtime: &str) -> PyResult<(Box<dyn Physics>, String)> {
    let gpu = |e: mxt_gpu::GpuError| -> PyErr {
        match e {
            mxt_gpu::GpuError::NoDevice(_) => NoDeviceError::new_err(e.to_string()),
            other => mxt_err(other),
        }
    };
    match (sim, gpu_runtime) {
        ("cpu", _) => Ok((Box::new(CpuPhysics::from_models(models).or_raise()?), "cpu".to_string())),
        ("gpu", "wgpu") => Ok((Box::new(mxt_gpu::GpuPhysics::from_models(models).map_err(gpu)?), "gpu (wgpu)".to_string())),
        #[cfg(feature = "cuda")]
        ("gpu", "cuda") => Ok((Box::new(mxt_gpu::GpuPhysics::from_models_cuda(models).map_err(gpu)?), "gpu (cuda)".to_string())),
        #[cfg(not(feature = "cuda"))]
        ("gpu", "cuda") => Err(NoDeviceError::new_err(
            "gpu_runtime='cuda': this mxt was built without CUDA (build the package with the `cuda` feature: \
             MATURIN_PEP517_ARGS=\"--features cuda\" pip install .)",
        )),
        ("gpu", other) => Err(PyValueError::new_err(format!("gpu_runtime '{other}': use 'wgpu' or 'cuda'"))),
        (other, _) => Err(PyValueError::new_err(format!("sim '{other}': use 'cpu' (mxt-sim, f64) or 'gpu' (mxt-gpu, f32)"))),
    }
}

struct VecInner {
    venv: VecEnv,
    batch: BatchObs,
    pool: Option<rayon::ThreadPool>,
    actions: Vec<Vec<f64>>,
    /// One renderer per distinct environment (`PyVecEnv::kinds`), opened at its first frame.
    renderers: Vec<EnvRenderer>,
}

impl VecInner {
    fn run<R: Send>(&mut self, py: Python<'_>, f: impl FnOnce(&mut VecEnv) -> R + Send) -> R {
        let (venv, pool) = (&mut self.venv, &self.pool);
        py.detach(|| match pool {
            Some(p) => p.install(|| f(venv)),
            None => f(venv),
        })
    }
}

/// Many environments (mixed morphologies) over one batched physics, with
/// auto-reset; `mxt.gym.make_vec` wraps it in a `gymnasium.vector.VectorEnv`.
#[pyclass(module = "mxt", name = "VecEnv")]
pub struct PyVecEnv {
    inner: Mutex<VecInner>,
    infos: Vec<Py<PyEnvInfo>>,
    #[pyo3(get)]
    num_envs: usize,
    /// Rows per environment after padding (the largest row count).
    #[pyo3(get)]
    rows: usize,
    /// Columns per row (`width * history`).
    #[pyo3(get)]
    cols: usize,
    /// The largest action dimension: actions are padded to it.
    #[pyo3(get)]
    max_action_dim: usize,
    /// The simulator stepping the worlds: "cpu", "gpu (wgpu)" or "gpu (cuda)".
    #[pyo3(get)]
    sim: String,
    dims: Vec<usize>,
    /// Per world, the index of its environment among the distinct ones.
    kinds: Vec<usize>,
}

/// What one vector step hands to Python: obs, rewards, terminated,
/// truncated, success, and per ended episode (index, length, return,
/// success, normalized distance, final observation, instability).
type VecStep<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Vec<EndTuple<'py>>,
);
type EndTuple<'py> = (usize, u32, f64, bool, f64, Bound<'py, PyAny>, Option<String>);

impl PyVecEnv {
    fn obs<'py>(py: Python<'py>, inner: &mut VecInner) -> PyResult<Bound<'py, PyAny>> {
        inner.venv.fill_batch(&mut inner.batch);
        let b = &inner.batch;
        copy_nd(py, &b.obs, &[b.batch, b.rows, b.width])
    }

    fn finish<'py>(&self, py: Python<'py>, inner: &mut VecInner) -> PyResult<VecStep<'py>> {
        let obs = PyVecEnv::obs(py, inner)?;
        let steps = inner.venv.last_steps();
        let reward: Vec<f64> = steps.iter().map(|s| s.reward).collect();
        let term: Vec<bool> = steps.iter().map(|s| s.terminated).collect();
        let trunc: Vec<bool> = steps.iter().map(|s| s.truncated).collect();
        let success: Vec<bool> = steps.iter().map(|s| s.success).collect();
        let (rows, cols) = (self.rows, self.cols);
        let mut ends = Vec::new();
        for e in inner.venv.ended().iter().flatten() {
            // Padded like the batch, so a learner can stack it with `obs`.
            let mut fin = vec![0.0f32; rows * cols];
            for (d, s) in fin.iter_mut().zip(&e.final_obs) {
                *d = *s as f32;
            }
            let fin = copy_nd(py, &fin, &[rows, cols])?;
            let bad = e.instability.as_ref().map(|b| b.to_string());
            ends.push((e.index, e.length, e.episode_return, e.success, e.normalized_distance, fin, bad));
        }
        Ok((obs, copy1(py, &reward), copy1(py, &term), copy1(py, &trunc), copy1(py, &success), ends))
    }
}

#[pymethods]
impl PyVecEnv {
    /// One environment per name (names repeat for several worlds of one
    /// environment), each observed with `obs`, on `sim` ("cpu" or "gpu").
    #[new]
    #[pyo3(signature = (names, obs="mtg_v2", history=1, seed=0, sim="cpu", gpu_runtime="wgpu", num_threads=None, episode_length=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        names: Vec<String>,
        obs: &str,
        history: usize,
        seed: u64,
        sim: &str,
        gpu_runtime: &str,
        num_threads: Option<usize>,
        episode_length: Option<u32>,
    ) -> PyResult<PyVecEnv> {
        guard(|| {
            if names.is_empty() {
                return Err(PyValueError::new_err("make_vec needs at least one environment"));
            }
            if let Some(n) = episode_length {
                check_length(n)?;
            }
            let pool = match num_threads {
                Some(0) => return Err(PyValueError::new_err("num_threads must be at least 1 (or None for every core)")),
                Some(n) => {
                    Some(rayon::ThreadPoolBuilder::new().num_threads(n).build().map_err(|e| PyRuntimeError::new_err(e.to_string()))?)
                }
                None => None,
            };
            let resolver = EnvResolver::load().or_raise()?;
            let cfg = env_config(obs, history);
            // Each distinct environment is built once; its worlds share the task's model.
            let mut built: Vec<(String, EnvTask)> = Vec::new();
            let mut looks = Vec::new();
            let mut kinds = Vec::with_capacity(names.len());
            let mut tasks = Vec::with_capacity(names.len());
            for n in &names {
                let kind = match built.iter().position(|(b, _)| b == n) {
                    Some(k) => k,
                    None => {
                        let scene = resolver.scene(n).or_raise()?;
                        let t = EnvTask::new(&scene, &cfg).with_context(|| format!("building environment {n}")).or_raise()?;
                        built.push((n.clone(), t));
                        looks.push(Appearance::of_scene(&scene));
                        built.len() - 1
                    }
                };
                kinds.push(kind);
                tasks.push(built[kind].1.clone());
            }
            if let Some(len) = episode_length {
                for t in &mut tasks {
                    t.set_episode_length(len);
                }
            }
            let models = tasks.iter().map(|t| t.model_arc().clone()).collect();
            let (phys, label) = physics(models, sim, gpu_runtime)?;
            let infos = tasks.iter().map(|t| Py::new(py, PyEnvInfo::of(t))).collect::<PyResult<Vec<_>>>()?;
            let dims: Vec<usize> = tasks.iter().map(|t| t.action_dim()).collect();
            let venv = py.detach(|| match &pool {
                Some(p) => p.install(|| VecEnv::with_physics(tasks, phys, seed)),
                None => VecEnv::with_physics(tasks, phys, seed),
            });
            let venv = venv.or_raise()?;
            let (num_envs, rows, cols) = (venv.len(), venv.rows(), venv.width());
            let max_action_dim = dims.iter().copied().max().unwrap_or(0);
            let renderers = looks.into_iter().map(EnvRenderer::new).collect();
            let actions = dims.iter().map(|&d| vec![0.0; d]).collect();
            let inner = VecInner { venv, batch: BatchObs::default(), pool, actions, renderers };
            Ok(PyVecEnv { inner: Mutex::new(inner), infos, num_envs, rows, cols, max_action_dim, sim: label, dims, kinds })
        })
    }

    /// Restarts every environment at episode 0 (of `seed`'s sequence when
    /// given); the padded observations.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyAny>> {
        guard(|| {
            let mut inner = self.inner.lock_py_attached(py).map_err(|_| PyRuntimeError::new_err("VecEnv: poisoned by an earlier error"))?;
            inner.run(py, |v| match seed {
                Some(s) => v.reseed(s),
                None => v.reset(),
            });
            PyVecEnv::obs(py, &mut inner)
        })
    }

    /// One control step of every environment: `actions` is (num_envs,
    /// max_action_dim), environment i reading its first `action_dim` values
    /// (the rest is padding and ignored). Ended episodes reset at once.
    fn step<'py>(&self, py: Python<'py>, actions: PyReadonlyArrayDyn<'py, f64>) -> PyResult<VecStep<'py>> {
        guard(|| {
            let (n, a) = (self.num_envs, self.max_action_dim);
            if actions.shape() != [n, a] {
                return Err(PyValueError::new_err(format!(
                    "actions: expected shape ({n}, {a}) (num_envs, max_action_dim), got {:?}",
                    actions.shape()
                )));
            }
            let view = actions.as_array();
            let mut inner = self.inner.lock_py_attached(py).map_err(|_| PyRuntimeError::new_err("VecEnv: poisoned by an earlier error"))?;
            for (i, act) in inner.actions.iter_mut().enumerate() {
                for (k, x) in act.iter_mut().enumerate() {
                    *x = view[[i, k]];
                }
            }
            let VecInner { venv, pool, actions, .. } = &mut *inner;
            let result = py.detach(|| match pool {
                Some(p) => p.install(|| venv.step(actions).map(|_| ())),
                None => venv.step(actions).map(|_| ()),
            });
            result.or_raise()?;
            self.finish(py, &mut inner)
        })
    }

    /// One control step from per-row outputs, (num_envs, rows) in the
    /// batch's padding: each environment takes the values of its action rows.
    fn step_rows<'py>(&self, py: Python<'py>, per_row: PyReadonlyArrayDyn<'py, f64>) -> PyResult<VecStep<'py>> {
        guard(|| {
            let (n, r) = (self.num_envs, self.rows);
            if per_row.shape() != [n, r] {
                return Err(PyValueError::new_err(format!(
                    "per_row: expected shape ({n}, {r}) (num_envs, rows), got {:?}",
                    per_row.shape()
                )));
            }
            let flat: Vec<f64> = per_row.as_array().iter().copied().collect();
            let mut inner = self.inner.lock_py_attached(py).map_err(|_| PyRuntimeError::new_err("VecEnv: poisoned by an earlier error"))?;
            inner.run(py, |v| v.step_rows(&flat).map(|_| ())).or_raise()?;
            self.finish(py, &mut inner)
        })
    }

    /// Per environment, what a policy needs to know of it.
    #[getter]
    fn infos(&self, py: Python<'_>) -> Vec<Py<PyEnvInfo>> {
        self.infos.iter().map(|i| i.clone_ref(py)).collect()
    }
    /// Action dimension per environment.
    #[getter]
    fn action_dims(&self) -> Vec<usize> {
        self.dims.clone()
    }
    /// The padded row and action masks of a batch: (row_mask, action_row_mask,
    /// action_mask), as `numpy` bool arrays.
    fn masks<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let (n, r, a) = (self.num_envs, self.rows, self.max_action_dim);
        let mut row = vec![false; n * r];
        let mut act_row = vec![false; n * r];
        let mut act = vec![false; n * a];
        for (i, info) in self.infos.iter().enumerate() {
            let info = info.get();
            row[i * r..i * r + info.rows].fill(true);
            for (k, &m) in info.action_mask.iter().enumerate() {
                act_row[i * r + k] = m;
            }
            act[i * a..i * a + info.action_dim].fill(true);
        }
        Ok((copy_nd(py, &row, &[n, r])?, copy_nd(py, &act_row, &[n, r])?, copy_nd(py, &act, &[n, a])?))
    }

    /// The current state of worlds `worlds` (default: every world, in
    /// order) drawn as `Env.render` draws one environment: a list of
    /// `(height, width, 3)` uint8 frames. Raises `mxt.NoDeviceError` without
    /// a Vulkan device and `IndexError` for a world that does not exist.
    #[pyo3(signature = (width=320, height=240, camera="track", distance=None, azimuth=135.0, elevation=-25.0, worlds=None))]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: u32,
        height: u32,
        camera: &str,
        distance: Option<f64>,
        azimuth: f64,
        elevation: f64,
        worlds: Option<Vec<usize>>,
    ) -> PyResult<Vec<Bound<'py, PyAny>>> {
        guard(|| {
            let opts = render_options(width, height, camera, distance, azimuth, elevation)?;
            let worlds = worlds.unwrap_or_else(|| (0..self.num_envs).collect());
            if let Some(&w) = worlds.iter().find(|&&w| w >= self.num_envs) {
                return Err(PyIndexError::new_err(format!("world {w} does not exist (the batch has {})", self.num_envs)));
            }
            let mut inner = self.inner.lock_py_attached(py).map_err(|_| PyRuntimeError::new_err("VecEnv: poisoned by an earlier error"))?;
            let inner = &mut *inner;
            // The step ends with the kinematics of the new state, so the body frames are current.
            let phys = inner.venv.physics();
            let layout = phys.layout();
            let mut xpos = vec![0.0; layout.len(Field::Xpos)];
            let mut xquat = vec![0.0; layout.len(Field::Xquat)];
            phys.read(Field::Xpos, &mut xpos).map_err(mxt_err)?;
            phys.read(Field::Xquat, &mut xquat).map_err(mxt_err)?;
            let mut frames = Vec::with_capacity(worlds.len());
            for w in worlds {
                // Body 0 (the world) is left out, as `View::of_bodies` takes it.
                let pos: Vec<[f64; 3]> = xpos[layout.range(Field::Xpos, w)].chunks_exact(3).skip(1).map(|c| [c[0], c[1], c[2]]).collect();
                let quat: Vec<[f64; 4]> =
                    xquat[layout.range(Field::Xquat, w)].chunks_exact(4).skip(1).map(|c| [c[0], c[1], c[2], c[3]]).collect();
                let (model, task) = (phys.model(w), inner.venv.env(w));
                let view = |track| Ok(View::of_bodies(model, &pos, &quat, track)?.with_markers(goal_markers(task)));
                frames.push(inner.renderers[self.kinds[w]].frame_of(py, model, opts, view)?);
            }
            Ok(frames)
        })
    }

    /// Every divergence so far, as messages naming world, model, time and field.
    #[getter]
    fn warnings(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        let inner = self.inner.lock_py_attached(py).map_err(|_| PyRuntimeError::new_err("VecEnv: poisoned by an earlier error"))?;
        Ok(inner.venv.warnings().iter().map(|w| w.to_string()).collect())
    }
}

/// The MTG layout config `obs` stands for (`mtg_v2` -> `mtg_v2_base_m`).
#[pyfunction]
pub fn obs_config_name(obs: &str) -> String {
    obs_config(obs)
}
