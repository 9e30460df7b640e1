//! `mxt.evaluate` (the paper's evaluation, `mxt_env::eval`, for a Python
//! policy) and `mxt.rollout` (episodes of a Python policy recorded to MCAP,
//! `mxt_record::record_episodes`, as `mxt rollout` records them).
//!
//! The simulation runs detached from the interpreter; the policy is called
//! attached, once per control step (per environment, or for every
//! unfinished environment at once with `batched`). An exception raised by
//! the policy ends the run and is re-raised as it was.

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::Context;
use mxt_compiler::Error;
use mxt_env::eval::{self, DivisionEval};
use mxt_env::Env;
use mxt_record::{record_episodes, EnvInfo, ObsEncoding, RecordOptions, Recorder, RecordingInfo};
use mxt_unimal::EnvResolver;
use numpy::{PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::env::{env_config, PyEnvInfo};
use crate::util::{copy1, copy_nd, guard, OrRaise};

/// `obj` as an f64 numpy array (lists, float32 arrays and scalars are converted).
fn as_f64<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    let arr = py.import("numpy")?.getattr("asarray")?.call1((obj, "float64"))?;
    Ok(arr.cast_into::<numpy::PyArrayDyn<f64>>()?.readonly())
}

/// Builds the environments of `names` as the CLI's `mxt eval` and `mxt rollout` do.
pub(crate) fn build_envs(names: &[String], obs: &str, history: usize, episode_length: Option<u32>) -> PyResult<Vec<Env>> {
    if let Some(0) = episode_length {
        return Err(PyValueError::new_err("episode_length must be at least 1"));
    }
    let resolver = EnvResolver::load().or_raise()?;
    let cfg = env_config(obs, history);
    let mut envs = Vec::with_capacity(names.len());
    for n in names {
        let scene = resolver.scene(n).or_raise()?;
        let mut env = Env::new(&scene, &cfg).with_context(|| format!("building environment {n}")).or_raise()?;
        if let Some(len) = episode_length {
            env.set_episode_length(len);
        }
        envs.push(env);
    }
    Ok(envs)
}

/// Where a Python policy's exception waits while the Rust side unwinds its run.
#[derive(Default)]
pub(crate) struct Raised(pub(crate) Option<PyErr>);

impl Raised {
    /// Keeps `e` and gives the Rust side an error that stops the run.
    pub(crate) fn keep(&mut self, e: PyErr) -> Error {
        self.0 = Some(e);
        Error::invalid("python policy", "raised an exception")
    }
}

/// One environment's action from `policy(obs, info)`.
pub(crate) fn call_one(
    py: Python<'_>,
    policy: &Bound<'_, PyAny>,
    env: &Env,
    info: &Py<PyEnvInfo>,
    buf: &mut Vec<f32>,
) -> PyResult<Vec<f64>> {
    env.obs_f32_into(buf);
    let obs = copy_nd(py, buf, &[env.rows(), env.row_width()])?;
    let out = policy.call1((obs, info.clone_ref(py)))?;
    let a = as_f64(py, &out)?;
    let want = env.action_dim();
    if a.shape().len() > 1 || a.len() != want {
        return Err(PyValueError::new_err(format!(
            "the policy returned an action of shape {:?} for environment '{}', which takes {want} values",
            a.shape(),
            env.name()
        )));
    }
    Ok(a.as_array().iter().copied().collect())
}

/// Every active environment's action from one `policy(obs_batch, infos)` call.
fn call_batched(
    py: Python<'_>,
    policy: &Bound<'_, PyAny>,
    view: &[&Env],
    infos: &HashMap<String, Py<PyEnvInfo>>,
    rows: usize,
    buf: &mut Vec<f32>,
) -> PyResult<Vec<Vec<f64>>> {
    let cols = view.first().map_or(0, |e| e.row_width());
    let mut batch = vec![0.0f32; view.len() * rows * cols];
    for (k, e) in view.iter().enumerate() {
        e.obs_f32_into(buf);
        batch[k * rows * cols..k * rows * cols + buf.len()].copy_from_slice(buf);
    }
    let obs = copy_nd(py, &batch, &[view.len(), rows, cols])?;
    let list = PyList::new(py, view.iter().map(|e| infos[e.name()].clone_ref(py)))?;
    let out = policy.call1((obs, list))?;
    let a = as_f64(py, &out)?;
    let need = view.iter().map(|e| e.action_dim()).max().unwrap_or(0);
    let shape = a.shape().to_vec();
    if shape.len() != 2 || shape[0] != view.len() || shape[1] < need {
        return Err(PyValueError::new_err(format!(
            "the batched policy returned shape {shape:?} for {} environments; expected ({}, at least {need})",
            view.len(),
            view.len()
        )));
    }
    let a = a.as_array();
    Ok(view.iter().enumerate().map(|(k, e)| (0..e.action_dim()).map(|j| a[[k, j]]).collect()).collect())
}

/// The results of [`evaluate`] as Python objects.
fn results<'py>(py: Python<'py>, d: &DivisionEval, policy_name: &str) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("division", &d.name)?;
    out.set_item("normalized_distance", d.normalized_distance())?;
    out.set_item("success_rate", d.success_rate())?;
    out.set_item("episodes", d.episodes())?;
    out.set_item("table", eval::table(d, policy_name))?;
    let envs = PyList::empty(py);
    for e in &d.envs {
        let env = PyDict::new(py);
        env.set_item("env", &e.env)?;
        env.set_item("normalized_distance", e.normalized_distance())?;
        env.set_item("success_rate", e.success_rate())?;
        env.set_item("mean_return", e.mean_return())?;
        let eps = PyList::empty(py);
        for ep in &e.episodes {
            let x = PyDict::new(py);
            x.set_item("seed", ep.seed)?;
            x.set_item("length", ep.length)?;
            x.set_item("return", ep.episode_return)?;
            x.set_item("success", ep.success)?;
            x.set_item("normalized_distance", ep.normalized_distance)?;
            x.set_item("final_distances", copy1(py, &ep.final_distances))?;
            x.set_item("instability", ep.instability.as_ref().map(|b| b.to_string()))?;
            eps.append(x)?;
        }
        env.set_item("episodes", eps)?;
        envs.append(env)?;
    }
    out.set_item("envs", envs)?;
    Ok(out)
}

/// `episodes` episodes of every environment of `names` under a Python
/// policy; the paper's normalized final distance and success rates.
#[pyfunction]
#[pyo3(signature = (policy, names, label, episodes=1, seed=0, obs="mtg_v2", history=1, episode_length=None, batched=false))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate<'py>(
    py: Python<'py>,
    policy: Py<PyAny>,
    names: Vec<String>,
    label: String,
    episodes: usize,
    seed: u64,
    obs: &str,
    history: usize,
    episode_length: Option<u32>,
    batched: bool,
) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        if episodes == 0 {
            return Err(PyValueError::new_err("episodes must be at least 1"));
        }
        if names.is_empty() {
            return Err(PyValueError::new_err("no environments to evaluate"));
        }
        let mut envs = build_envs(&names, obs, history, episode_length)?;
        let mut infos = HashMap::new();
        for e in &envs {
            if !infos.contains_key(e.name()) {
                infos.insert(e.name().to_string(), Py::new(py, PyEnvInfo::of(e))?);
            }
        }
        let rows = envs.iter().map(|e| e.rows()).max().unwrap_or(0);
        let mut raised = Raised::default();
        let mut buf = Vec::new();
        let run = py.detach(|| {
            let mut act = |view: &[&Env]| -> mxt_compiler::Result<Vec<Vec<f64>>> {
                Python::attach(|py| {
                    // Ctrl-C reaches a long evaluation here.
                    py.check_signals().map_err(|e| raised.keep(e))?;
                    let policy = policy.bind(py);
                    if batched {
                        call_batched(py, policy, view, &infos, rows, &mut buf).map_err(|e| raised.keep(e))
                    } else {
                        view.iter().map(|e| call_one(py, policy, e, &infos[e.name()], &mut buf).map_err(|err| raised.keep(err))).collect()
                    }
                })
            };
            eval::evaluate_batched(&mut envs, &mut act, episodes, seed, &mut |_| {})
        });
        if let Some(e) = raised.0.take() {
            return Err(e);
        }
        let envs = run.or_raise()?;
        let policy_name = policy.bind(py).getattr("__name__").and_then(|n| n.extract::<String>()).unwrap_or_else(|_| "python".into());
        results(py, &DivisionEval { name: label, envs }, &policy_name)
    })
}

/// Records `episodes` episodes of every environment of `names` under a
/// Python policy (`None`: all-zero actions) to the MCAP file `out`, as
/// `mxt rollout` does; the path written and (steps, successes, diverged).
#[pyfunction]
#[pyo3(signature = (names, out, policy=None, episodes=1, seed=0, obs="mtg_v2", history=1, episode_length=None, obs_encoding="base64"))]
#[allow(clippy::too_many_arguments)]
pub fn rollout(
    py: Python<'_>,
    names: Vec<String>,
    out: PathBuf,
    policy: Option<Py<PyAny>>,
    episodes: u64,
    seed: u64,
    obs: &str,
    history: usize,
    episode_length: Option<u32>,
    obs_encoding: &str,
) -> PyResult<(PathBuf, u64, u64, u64)> {
    guard(|| {
        let encoding = ObsEncoding::parse(obs_encoding)
            .ok_or_else(|| PyValueError::new_err(format!("obs_encoding '{obs_encoding}': use base64 or json")))?;
        if names.is_empty() {
            return Err(PyValueError::new_err("no environments to record"));
        }
        let mut envs = build_envs(&names, obs, history, episode_length)?;
        let infos = envs.iter().map(|e| Py::new(py, PyEnvInfo::of(e))).collect::<PyResult<Vec<_>>>()?;
        let name = policy.as_ref().map_or_else(
            || "zero".to_string(),
            |p| {
                p.bind(py)
                    .getattr("__name__")
                    .and_then(|n| n.extract::<String>())
                    .map_or_else(|_| "python".into(), |n| format!("python:{n}"))
            },
        );
        let info = RecordingInfo { policy: name, seed, mxt_version: env!("CARGO_PKG_VERSION").to_string() };
        let mut rec = Recorder::create(&out, &info, RecordOptions { obs_encoding: encoding, uncompressed: false }).or_raise()?;
        for e in &envs {
            rec.add_env(&EnvInfo::of_env(e, seed)).or_raise()?;
        }
        let mut raised = Raised::default();
        let mut buf = Vec::new();
        let mut warnings = Vec::new();
        let stats = py.detach(|| {
            let mut act = |i: usize, env: &Env| -> mxt_compiler::Result<Vec<f64>> {
                match &policy {
                    None => Ok(vec![0.0; env.action_dim()]),
                    Some(p) => Python::attach(|py| {
                        py.check_signals().map_err(|e| raised.keep(e))?;
                        call_one(py, p.bind(py), env, &infos[i], &mut buf).map_err(|e| raised.keep(e))
                    }),
                }
            };
            record_episodes(&mut rec, &mut envs, episodes, seed, &mut act, &mut |bad, k| {
                warnings.push(format!("mxt: {bad}; episode {k} ends there"))
            })
        });
        if let Some(e) = raised.0.take() {
            return Err(e);
        }
        let stats = stats.or_raise()?;
        for w in warnings {
            let msg = std::ffi::CString::new(w).unwrap_or_default();
            PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyRuntimeWarning>().into_any(), &msg, 1)?;
        }
        let path = rec.finish().or_raise()?;
        Ok((path, stats.steps, stats.successes, stats.diverged))
    })
}
