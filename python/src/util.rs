//! The boundary between Rust and Python: errors become `mxt.MxtError` with
//! the CLI's message, panics become `mxt.MxtError` too (never an abort or a
//! `PanicException`, which `except Exception` would miss), and small array
//! helpers.

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    mxt,
    MxtError,
    PyException,
    "An error of mxt (unknown names, malformed MJCF, bad settings, ...), with the message the `mxt` command prints."
);
pyo3::create_exception!(mxt, NoDeviceError, MxtError, "The GPU simulator found no compute device (no Vulkan adapter, or CUDA missing).");

/// The `mxt` program prints `error: {e:#}`: the message and its causes.
pub fn mxt_err(e: impl Into<anyhow::Error>) -> PyErr {
    MxtError::new_err(format!("{:#}", e.into()))
}

/// `?` from any mxt error into `mxt.MxtError`.
pub trait OrRaise<T> {
    fn or_raise(self) -> PyResult<T>;
}

impl<T, E: Into<anyhow::Error>> OrRaise<T> for Result<T, E> {
    fn or_raise(self) -> PyResult<T> {
        self.map_err(mxt_err)
    }
}

/// Runs `f`, turning a Rust panic into `mxt.MxtError` that says it is a bug,
/// as the `mxt` program does. Every entry point goes through it.
pub fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| {
        let what = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".to_string());
        Err(MxtError::new_err(format!("internal error in mxt: {what} (a bug: please report it with the call and its input files)")))
    })
}

/// `values` as a flat f64 vector of exactly `len` values, else a ValueError
/// naming `what` and both shapes.
pub fn flat_exact(values: &PyReadonlyArrayDyn<'_, f64>, len: usize, what: &str) -> PyResult<Vec<f64>> {
    let shape = values.shape();
    let n: usize = shape.iter().product();
    if n != len || shape.len() > 1 {
        return Err(PyValueError::new_err(format!("{what}: expected {len} values (shape ({len},)), got an array of shape {shape:?}")));
    }
    Ok(values.as_array().iter().copied().collect())
}

/// A new 1-D numpy array holding a copy of `v`.
pub fn copy1<'py, T: numpy::Element + Copy>(py: Python<'py>, v: &[T]) -> Bound<'py, PyArray1<T>> {
    PyArray1::from_slice(py, v)
}

/// A new numpy array of `shape` holding a copy of `v` (row-major).
pub fn copy_nd<'py, T: numpy::Element + Copy>(py: Python<'py>, v: &[T], shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_slice(py, v).reshape(shape)?.into_any())
}
