//! `mxt.parity`: the stage table of `mxt parity` for one model, against the
//! MuJoCo of a Python interpreter (by default the one running `mxt`).

use std::path::PathBuf;

use mxt_compiler::mjcf;
use mxt_oracle::client::{Loaded, Oracle};
use mxt_oracle::table::{format_table, passes, stage_table, TableOptions};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::util::{guard, mxt_err, OrRaise};

/// (rows as dicts, the printed table) of `source` (MJCF text, or a path).
#[pyfunction]
#[pyo3(signature = (source, python, states=3, seed=0, tol=1e-9, with_constraints=false))]
pub fn parity<'py>(
    py: Python<'py>,
    source: &Bound<'py, PyAny>,
    python: PathBuf,
    states: usize,
    seed: u64,
    tol: f64,
    with_constraints: bool,
) -> PyResult<(Bound<'py, PyList>, String)> {
    guard(|| {
        let text: Option<String> = source.extract::<String>().ok().filter(|t| t.trim_start().starts_with('<'));
        let (scene, label, path) = match text {
            Some(xml) => (mjcf::read_mjcf_str(&xml, "<string>").or_raise()?, "<string>".to_string(), Err(xml)),
            None => {
                let p: PathBuf = source.extract()?;
                (mjcf::read_mjcf_file(&p).or_raise()?, p.display().to_string(), Ok(p))
            }
        };
        let opts = TableOptions { states, seed, with_constraints };
        let rows = py.detach(|| -> Result<_, String> {
            let mut oracle = Oracle::spawn(&python)?;
            let mut r = match &path {
                Ok(p) => Loaded::load_path(&mut oracle, &std::fs::canonicalize(p).map_err(|e| format!("{}: {e}", p.display()))?)?,
                Err(xml) => {
                    let m = oracle.try_load_xml(xml)?;
                    Loaded::new(&mut oracle, m)
                }
            };
            let rows = stage_table(&scene, &label, &mut r, &opts)?;
            r.free()?;
            Ok(rows)
        });
        let rows = rows.map_err(|e| mxt_err(anyhow::Error::msg(e)))?;
        let list = PyList::empty(py);
        for r in &rows {
            let d = PyDict::new(py);
            d.set_item("stage", r.stage)?;
            d.set_item("field", r.field)?;
            d.set_item("max_rel_err", r.max_rel_err)?;
            d.set_item("passed", passes(r, tol))?;
            list.append(d)?;
        }
        Ok((list, format_table(&label, states, &rows, tol)))
    })
}
