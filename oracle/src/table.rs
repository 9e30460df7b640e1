//! The stage table of `mxt parity` (and `mxt.parity` in Python): every
//! pipeline stage of mxt-sim against MuJoCo on random states (and the
//! sensors, per type, when the model has some), reduced to the worst
//! relative error per (stage, field).

use mxt_compiler::scene::Scene;
use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};
use serde_json::json;

use crate::client::Loaded;
use crate::parity::{compare_constraints, compare_model, compare_sensors, compare_stages, random_state, Row};

/// What one table compares.
#[derive(Clone, Debug, PartialEq)]
pub struct TableOptions {
    /// Random states (each compared stage by stage).
    pub states: usize,
    /// Seed of the random states.
    pub seed: u64,
    /// Keep contacts, limits and friction loss, and compare contacts and constraint rows too.
    pub with_constraints: bool,
}

impl Default for TableOptions {
    fn default() -> Self {
        TableOptions { states: 3, seed: 0, with_constraints: false }
    }
}

/// The worst error per (stage, field) over the model and `opts.states`
/// random states of `scene`, in pipeline order. `reference` is the same
/// model loaded in the oracle; `label` names the model in errors. Without
/// `with_constraints`, contacts, limits and friction loss are switched off
/// in both simulators, so the smooth stages are judged alone.
pub fn stage_table(scene: &Scene, label: &str, reference: &mut Loaded<'_>, opts: &TableOptions) -> Result<Vec<Row>, String> {
    let mut scene = scene.clone();
    if !opts.with_constraints {
        scene.option.flags.contact = false;
        scene.option.flags.limit = false;
        scene.option.flags.frictionloss = false;
        reference.request(json!({"cmd": "set_option", "disable": ["contact", "limit", "frictionloss"]}))?;
    }
    let model = Model::from_scene(&scene).map_err(|e| format!("building the model of {label}: {e}"))?;
    let mut data = Data::try_new(&model).map_err(|e| format!("{label}: {e}"))?;
    let mut worst: Vec<Row> = Vec::new();
    let mut add = |rows: Vec<Row>| {
        for row in rows {
            match worst.iter_mut().find(|w| (w.stage, w.field) == (row.stage, row.field)) {
                // NaN (a comparison that failed outright) sticks.
                Some(w) if row.max_rel_err > w.max_rel_err || row.max_rel_err.is_nan() => w.max_rel_err = row.max_rel_err,
                Some(_) => {}
                None => worst.push(row),
            }
        }
    };
    add(compare_model(&model, reference)?);
    let mut rng = Rng::new(opts.seed);
    for _ in 0..opts.states {
        let state = random_state(&model, &mut rng);
        add(compare_stages(&model, &mut data, reference, &state)?);
        if opts.with_constraints {
            add(compare_constraints(&model, &mut data, reference, &state)?);
        }
        if model.nsensor > 0 {
            add(compare_sensors(&model, &mut data, reference, &state)?);
        }
    }
    Ok(worst)
}

/// Whether a row's error passes `tol` (a NaN never does).
pub fn passes(row: &Row, tol: f64) -> bool {
    row.max_rel_err <= tol
}

/// The printed table: a heading line with `label`, then `stage | field |
/// max rel err | pass` per row.
pub fn format_table(label: &str, states: usize, rows: &[Row], tol: f64) -> String {
    let mut s = format!("{label} ({states} states)\n");
    s += &format!("{:<16} | {:<20} | {:>11} | pass\n", "stage", "field", "max rel err");
    for r in rows {
        s += &format!("{:<16} | {:<20} | {:>11.3e} | {}\n", r.stage, r.field, r.max_rel_err, if passes(r, tol) { "yes" } else { "NO" });
    }
    s
}
