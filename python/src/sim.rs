//! `mxt.Model` and `mxt.Data`: mxt-sim's model and state. The arrays of a
//! `Data` are numpy views of the simulator's own buffers (no copies): a
//! write through `d.qpos[...]` is what the next `forward()` reads, and a
//! view keeps its `Data` alive (the view's base object).

use std::ffi::CString;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use mxt_compiler::mjcf;
use mxt_sim::{Data, Model};
use numpy::ndarray::{ArrayView, IxDyn};
use numpy::{PyArrayDyn, PyReadonlyArrayDyn};
use pyo3::exceptions::{PyAttributeError, PyRuntimeWarning, PyValueError};
use pyo3::prelude::*;

use crate::util::{flat_exact, guard, OrRaise};

/// A compiled model (MuJoCo's `mjModel`): static, shared by its `Data`s.
#[pyclass(module = "mxt", name = "Model", frozen)]
pub struct PyModel {
    pub model: Arc<Model>,
}

/// MJCF text when it looks like XML (first non-blank character `<`), else a path.
fn read_scene(source: &Bound<'_, PyAny>) -> PyResult<(mxt_compiler::scene::Scene, String)> {
    if let Ok(text) = source.extract::<String>() {
        if text.trim_start().starts_with('<') {
            let label = "<string>".to_string();
            return Ok((mjcf::read_mjcf_str(&text, &label).or_raise()?, label));
        }
    }
    let path: PathBuf = source.extract().map_err(|_| {
        PyValueError::new_err(format!(
            "Model.from_mjcf: expected MJCF text or a path (str or os.PathLike), got {}",
            source.get_type().name().map(|n| n.to_string()).unwrap_or_default()
        ))
    })?;
    Ok((mjcf::read_mjcf_file(&path).or_raise()?, path.display().to_string()))
}

#[pymethods]
impl PyModel {
    /// The model of MJCF text or of an MJCF file (`mxt forward` and `mxt step` read files the same way).
    #[staticmethod]
    fn from_mjcf(text_or_path: &Bound<'_, PyAny>) -> PyResult<PyModel> {
        guard(|| {
            let (scene, label) = read_scene(text_or_path)?;
            let model = Model::from_scene(&scene).with_context(|| format!("building the model of {label}")).or_raise()?;
            Ok(PyModel { model: Arc::new(model) })
        })
    }

    #[getter]
    fn name(&self) -> &str {
        &self.model.name
    }
    #[getter]
    fn nq(&self) -> usize {
        self.model.nq
    }
    #[getter]
    fn nv(&self) -> usize {
        self.model.nv
    }
    #[getter]
    fn nu(&self) -> usize {
        self.model.nu
    }
    #[getter]
    fn nbody(&self) -> usize {
        self.model.nbody
    }
    #[getter]
    fn njnt(&self) -> usize {
        self.model.njnt
    }
    #[getter]
    fn ngeom(&self) -> usize {
        self.model.ngeom
    }
    #[getter]
    fn nmocap(&self) -> usize {
        self.model.nmocap
    }
    /// Seconds per physics step.
    #[getter]
    fn timestep(&self) -> f64 {
        self.model.opt.timestep
    }
    #[getter]
    fn body_names(&self) -> Vec<String> {
        self.model.names_body.clone()
    }
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.names_jnt.clone()
    }
    #[getter]
    fn actuator_names(&self) -> Vec<String> {
        self.model.names_actuator.clone()
    }

    fn __repr__(&self) -> String {
        let m = &self.model;
        format!("<mxt.Model '{}' nq={} nv={} nu={} nbody={}>", m.name, m.nq, m.nv, m.nu, m.nbody)
    }
}

/// The state and every intermediate of one world (MuJoCo's `mjData`).
#[pyclass(module = "mxt", name = "Data")]
pub struct PyData {
    model: Arc<Model>,
    data: Data,
}

/// Shape of a named field: rows of a known width become 2-D.
fn field_shape(name: &str, len: usize) -> Vec<usize> {
    let width = match name {
        "xpos" | "xipos" | "subtree_com" | "mocap_pos" | "geom_xpos" | "site_xpos" | "xanchor" | "xaxis" => 3,
        "xquat" | "mocap_quat" => 4,
        "xfrc_applied" | "cvel" | "cdof" | "cdof_dot" => 6,
        "xmat" | "ximat" | "geom_xmat" | "site_xmat" => 9,
        "cinert" | "crb" => 10,
        _ => 0,
    };
    if width > 0 && len % width == 0 {
        vec![len / width, width]
    } else {
        vec![len]
    }
}

impl PyData {
    /// A writable numpy view of field `name`, its base the `Data` object.
    fn view<'py>(slf: &Bound<'py, Self>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let this = slf.borrow();
        let values = this
            .data
            .field(name)
            .ok_or_else(|| PyAttributeError::new_err(format!("Data has no field '{name}'; known: {}", Data::FIELD_NAMES.join(", "))))?;
        let shape = field_shape(name, values.len());
        let view = ArrayView::from_shape(IxDyn(&shape), values).map_err(|e| PyValueError::new_err(e.to_string()))?;
        // SAFETY: the buffers of a `Data` are allocated once by `Data::new`
        // and never reallocated (stages write in place; `mem::take` and put
        // back keeps the allocation), and the array's base object is the
        // `Data`, which so outlives the view.
        Ok(unsafe { PyArrayDyn::borrow_from_array(&view, slf.clone().into_any()) })
    }

    /// Copies `values` into field `name`, which must have the same number of entries.
    fn assign(&mut self, name: &str, values: &PyReadonlyArrayDyn<'_, f64>) -> PyResult<()> {
        let len = self.data.field(name).map_or(0, |f| f.len());
        let v = flat_exact(values, len, name)?;
        if let Some(dst) = self.data.field_mut(name) {
            dst.copy_from_slice(&v);
        }
        Ok(())
    }
}

#[pymethods]
impl PyData {
    /// The reference state of `model` (qpos0, zero velocity and controls).
    #[new]
    fn new(model: &Bound<'_, PyModel>) -> PyResult<PyData> {
        guard(|| {
            let model = model.get().model.clone();
            let data = Data::try_new(&model).or_raise()?;
            Ok(PyData { model, data })
        })
    }

    /// The model of this data.
    #[getter]
    fn model(&self) -> PyModel {
        PyModel { model: self.model.clone() }
    }

    /// MuJoCo's `mj_forward`: every stage of the current state, no integration.
    fn forward(&mut self, py: Python<'_>) -> PyResult<()> {
        guard(|| {
            let (m, d) = (&*self.model, &mut self.data);
            py.detach(|| mxt_sim::forward(m, d));
            Ok(())
        })
    }

    /// `n` steps as MuJoCo's `mj_step`, each checked for divergence: a NaN, an
    /// infinity or a magnitude above 1e10 in qpos, qvel or qacc resets the
    /// state to the reference and goes on (as MuJoCo does), with a
    /// RuntimeWarning naming the field. Returns the number of such resets.
    #[pyo3(signature = (n=1))]
    fn step(&mut self, py: Python<'_>, n: usize) -> PyResult<usize> {
        guard(|| {
            let (m, d) = (&*self.model, &mut self.data);
            let bad = py.detach(|| {
                let mut bad = Vec::new();
                for _ in 0..n {
                    if let Err(e) = mxt_sim::step_checked(m, d) {
                        bad.push(e);
                    }
                }
                bad
            });
            for b in &bad {
                let msg = CString::new(format!("mxt: {b}")).unwrap_or_default();
                PyErr::warn(py, &py.get_type::<PyRuntimeWarning>().into_any(), &msg, 1)?;
            }
            Ok(bad.len())
        })
    }

    /// MuJoCo's `mj_resetData`: the reference state, zero velocity, controls, time and warm start.
    fn reset(&mut self) {
        mxt_sim::reset_data(&self.model, &mut self.data);
    }

    /// Simulated seconds.
    #[getter]
    fn time(&self) -> f64 {
        self.data.time
    }
    #[setter]
    fn set_time(&mut self, t: f64) {
        self.data.time = t;
    }

    /// A numpy view of any `f64` field by its MuJoCo name (`Data.FIELDS` lists them).
    fn field<'py>(slf: &Bound<'py, Self>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, name)
    }

    /// The names `field()` knows.
    #[classattr]
    #[allow(non_snake_case)]
    fn FIELDS() -> Vec<&'static str> {
        Data::FIELD_NAMES.to_vec()
    }

    /// Joint positions (nq), a view.
    #[getter]
    fn qpos<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "qpos")
    }
    #[setter]
    fn set_qpos(&mut self, values: PyReadonlyArrayDyn<'_, f64>) -> PyResult<()> {
        self.assign("qpos", &values)
    }
    /// Joint velocities (nv), a view.
    #[getter]
    fn qvel<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "qvel")
    }
    #[setter]
    fn set_qvel(&mut self, values: PyReadonlyArrayDyn<'_, f64>) -> PyResult<()> {
        self.assign("qvel", &values)
    }
    /// Controls (nu), a view.
    #[getter]
    fn ctrl<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "ctrl")
    }
    #[setter]
    fn set_ctrl(&mut self, values: PyReadonlyArrayDyn<'_, f64>) -> PyResult<()> {
        self.assign("ctrl", &values)
    }
    /// Applied generalized forces (nv), a view.
    #[getter]
    fn qfrc_applied<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "qfrc_applied")
    }
    #[setter]
    fn set_qfrc_applied(&mut self, values: PyReadonlyArrayDyn<'_, f64>) -> PyResult<()> {
        self.assign("qfrc_applied", &values)
    }
    /// Mocap body positions (nmocap x 3), a view.
    #[getter]
    fn mocap_pos<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "mocap_pos")
    }
    /// Mocap body orientations (nmocap x 4, w x y z), a view.
    #[getter]
    fn mocap_quat<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "mocap_quat")
    }
    /// Accelerations (nv) of the last forward, a view.
    #[getter]
    fn qacc<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "qacc")
    }
    /// Body frame positions (nbody x 3) of the last kinematics, a view.
    #[getter]
    fn xpos<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "xpos")
    }
    /// Body frame orientations (nbody x 4, w x y z), a view.
    #[getter]
    fn xquat<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "xquat")
    }
    /// Body centres of mass (nbody x 3), a view.
    #[getter]
    fn xipos<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        PyData::view(slf, "xipos")
    }

    fn __repr__(&self) -> String {
        format!("<mxt.Data of '{}' time={}>", self.model.name, self.data.time)
    }
}
