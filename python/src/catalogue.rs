//! `mxt.list`, `mxt.divisions`, `mxt.compile`, `mxt.import_mjcf`,
//! `mxt.import_unimal`: the catalogue and compiler, as `mxt list`, `mxt
//! compile`, `mxt import` and `mxt import-unimal` do them, returning text
//! instead of writing files.

use std::path::PathBuf;

use anyhow::Context;
use mxt_compiler::catalogue::Catalogue;
use mxt_compiler::{mjcf, mtg, urdf};
use mxt_unimal::EnvResolver;
use pyo3::prelude::*;

use crate::util::{guard, OrRaise};

/// Environment names: the whole catalogue in catalogue order, or one division in its order.
#[pyfunction]
#[pyo3(signature = (division=None))]
pub fn list(division: Option<&str>) -> PyResult<Vec<String>> {
    guard(|| {
        let catalogue = Catalogue::load().or_raise()?;
        let names = match division {
            Some(d) => catalogue.division(d).or_raise()?,
            None => catalogue.names(),
        };
        Ok(names.into_iter().map(String::from).collect())
    })
}

/// Checks every name against the catalogue: the first unknown one is an
/// error with the closest names (a division name says so).
#[pyfunction]
pub fn check_names(names: Vec<String>) -> PyResult<()> {
    guard(|| {
        let catalogue = Catalogue::load().or_raise()?;
        for n in &names {
            if let Err(e) = catalogue.entry(n) {
                if catalogue.division(n).is_ok() {
                    return Err(crate::util::MxtError::new_err(format!(
                        "'{n}' is a division; pass it alone (not in a list of environments), or its environments"
                    )));
                }
                return Err(crate::util::mxt_err(e));
            }
        }
        Ok(())
    })
}

/// The division names, in the catalogue's order.
#[pyfunction]
pub fn divisions() -> PyResult<Vec<String>> {
    guard(|| Ok(Catalogue::load().or_raise()?.division_names().into_iter().map(String::from).collect()))
}

/// (MJCF, URDF, MTG JSON) of one catalogue environment: the three files `mxt compile` writes.
#[pyfunction]
pub fn compile(name: &str) -> PyResult<(String, String, String)> {
    guard(|| {
        let envs = EnvResolver::load().or_raise()?;
        envs.catalogue().entry(name).or_raise()?;
        // As `mxt compile` reports a failing environment: its name, then why.
        let built = || -> anyhow::Result<(String, String, String)> {
            let scene = envs.scene(name)?;
            Ok((mjcf::write_mjcf(&scene), urdf::write_urdf(&scene)?, mtg::build_mtg(&scene)?.to_json()))
        };
        built().with_context(|| name.to_string()).or_raise()
    })
}

/// (re-emitted MJCF, MTG JSON) of an MJCF file, as `mxt import` writes them.
#[pyfunction]
pub fn import_mjcf(path: PathBuf) -> PyResult<(String, String)> {
    guard(|| {
        let scene = mjcf::read_mjcf_file(&path).or_raise()?;
        let graph = mtg::build_mtg(&scene).with_context(|| format!("{}: building the MTG", path.display())).or_raise()?;
        Ok((mjcf::write_mjcf(&scene), graph.to_json()))
    })
}

/// (agent MJCF, MTG JSON) of a MetaMorph unimal file, as `mxt import-unimal` writes them.
#[pyfunction]
pub fn import_unimal(path: PathBuf) -> PyResult<(String, String)> {
    guard(|| {
        let agent = mxt_unimal::import_unimal(&path).or_raise()?;
        let graph = mtg::build_mtg(&agent.scene).with_context(|| format!("MTG of {}", path.display())).or_raise()?;
        Ok((mjcf::write_mjcf(&agent.scene), graph.to_json()))
    })
}
