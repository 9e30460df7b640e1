//! `mxt._mxt`, the native module of the `mxt` Python package (python/mxt/):
//! thin bindings over the library crates the `mxt` program uses, so a Python
//! call and the matching command do the same work and fail with the same
//! message (docs/python.md).

mod catalogue;
mod dataset;
mod env;
mod eval;
mod parity;
mod render;
mod sim;
mod util;

use pyo3::prelude::*;

/// `mxt bench envs` in this process: control steps per second of a `VecEnv`
/// of `batch` environments of the benchmark mix under seeded random actions
/// (`mxt_env::bench::measure`), on `num_threads` threads (None: every core).
#[pyfunction]
#[pyo3(signature = (batch=64, steps=200, num_threads=None, obs="mtg_v2"))]
fn bench_envs(py: Python<'_>, batch: usize, steps: usize, num_threads: Option<usize>, obs: &str) -> PyResult<(f64, f64, usize, f64)> {
    use util::OrRaise;
    util::guard(|| {
        if batch == 0 || steps == 0 || num_threads == Some(0) {
            return Err(pyo3::exceptions::PyValueError::new_err("batch, steps and num_threads must be at least 1"));
        }
        let catalogue = mxt_compiler::catalogue::Catalogue::load().or_raise()?;
        let scenes = mxt_env::bench::mix(batch)
            .into_iter()
            .map(|n| mxt_compiler::compose::compile_env_in(&catalogue, n))
            .collect::<Result<Vec<_>, _>>()
            .or_raise()?;
        let cfg = env::env_config(obs, 1);
        let threads = num_threads.unwrap_or_else(rayon::current_num_threads);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        let t = py.detach(|| pool.install(|| mxt_env::bench::measure(&scenes, &cfg, steps, 0))).or_raise()?;
        Ok((t.env_steps_per_s, t.physics_steps_per_s, t.resets, t.seconds))
    })
}

/// The names of the benchmark mix of `mxt bench envs`, cycled to `batch`.
#[pyfunction]
fn bench_mix(batch: usize) -> Vec<&'static str> {
    mxt_env::bench::mix(batch)
}

/// Panics inside the boundary, so the tests can see a panic arrive as
/// `mxt.MxtError` (not part of the API).
#[pyfunction]
fn _panic(what: &str) -> PyResult<()> {
    util::guard(|| panic!("{what}"))
}

#[pymodule]
fn _mxt(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("MxtError", py.get_type::<util::MxtError>())?;
    m.add("NoDeviceError", py.get_type::<util::NoDeviceError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(catalogue::list, m)?)?;
    m.add_function(wrap_pyfunction!(catalogue::divisions, m)?)?;
    m.add_function(wrap_pyfunction!(catalogue::check_names, m)?)?;
    m.add_function(wrap_pyfunction!(catalogue::compile, m)?)?;
    m.add_function(wrap_pyfunction!(catalogue::import_mjcf, m)?)?;
    m.add_function(wrap_pyfunction!(catalogue::import_unimal, m)?)?;
    m.add_function(wrap_pyfunction!(parity::parity, m)?)?;
    m.add_function(wrap_pyfunction!(eval::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(eval::rollout, m)?)?;
    m.add_function(wrap_pyfunction!(render::render, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::read_rollout, m)?)?;
    m.add_function(wrap_pyfunction!(env::obs_config_name, m)?)?;
    m.add_function(wrap_pyfunction!(bench_envs, m)?)?;
    m.add_function(wrap_pyfunction!(bench_mix, m)?)?;
    m.add_function(wrap_pyfunction!(_panic, m)?)?;
    m.add_class::<sim::PyModel>()?;
    m.add_class::<sim::PyData>()?;
    m.add_class::<env::PyEnvInfo>()?;
    m.add_class::<env::PyEnv>()?;
    m.add_class::<env::PyVecEnv>()?;
    Ok(())
}
