//! `mxt forward MODEL.xml [--state STATE.json] [--out OUT.json]`: the
//! forward dynamics of one state, written under MuJoCo's field names,
//! with the contacts and the constraint rows' types and forces.

use std::path::PathBuf;

use anyhow::{bail, Context};
use mxt_compiler::atomic::write_atomic;
use serde_json::{json, Value};

#[derive(clap::Args)]
pub struct Args {
    /// MJCF model.
    pub model: PathBuf,
    /// JSON object with any of `qpos`, `qvel`, `ctrl` (arrays); missing ones are qpos0 and zeros.
    #[arg(long)]
    pub state: Option<PathBuf>,
    /// Output JSON file (stdout when absent).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (model, mut data) = super::step::load_model(&args.model)?;
    if let Some(path) = &args.state {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let state: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
        let Some(obj) = state.as_object() else { bail!("{}: the state must be a JSON object", path.display()) };
        for key in obj.keys() {
            if !["qpos", "qvel", "ctrl"].contains(&key.as_str()) {
                bail!("{}: unknown state field '{key}' (expected qpos, qvel, ctrl)", path.display());
            }
        }
        for (name, dst) in [("qpos", &mut data.qpos), ("qvel", &mut data.qvel), ("ctrl", &mut data.ctrl)] {
            if let Some(v) = obj.get(name) {
                let values = numbers(v).with_context(|| format!("{}: field '{name}'", path.display()))?;
                if values.len() != dst.len() {
                    bail!("{}: field '{name}' has {} numbers, the model needs {}", path.display(), values.len(), dst.len());
                }
                dst.copy_from_slice(&values);
            }
        }
    }
    mxt_sim::forward(&model, &mut data);
    let out = json!({
        "model": model.name,
        "nq": model.nq,
        "nv": model.nv,
        "nu": model.nu,
        "time": data.time,
        "qpos": data.qpos,
        "qvel": data.qvel,
        "ctrl": data.ctrl,
        "xpos": rows(&data.xpos, 3),
        "xquat": rows(&data.xquat, 4),
        // Dense only while small: nv x nv of a 10,000-body model would be 29 GB.
        "qM": if model.nv <= DENSE_QM_MAX_NV { json!(rows(&data.full_m(&model), model.nv.max(1))) } else { Value::Null },
        "qM_sparse": json!({"dof_Madr": model.dof_Madr, "dof_parentid": model.dof_parentid, "data": &data.qM[..model.nM]}),
        "qfrc_bias": data.qfrc_bias,
        "qfrc_passive": data.qfrc_passive,
        "qfrc_actuator": data.qfrc_actuator,
        "qacc_smooth": data.qacc_smooth,
        "qacc": data.qacc,
        "contacts": contacts(&model, &data),
        "nefc": data.efc.nefc,
        "efc_type": (0..data.efc.nefc).map(|i| data.efc.efc_type[i].code()).collect::<Vec<_>>(),
        "efc_id": &data.efc.efc_id[..data.efc.nefc],
        "efc_force": &data.efc.efc_force[..data.efc.nefc],
    });
    let text = serde_json::to_string_pretty(&out)? + "\n";
    match &args.out {
        Some(path) => write_atomic(path, text.as_bytes())?,
        None => print!("{text}"),
    }
    Ok(())
}

/// Largest `nv` whose inertia is also printed dense (`qM`, nv x nv rows).
const DENSE_QM_MAX_NV: usize = 1000;

/// The contacts of the last collision: geom pair (ids and names), distance,
/// position and frame (rows: normal, tangents), as MuJoCo's `mjContact`.
fn contacts(model: &mxt_sim::Model, data: &mxt_sim::Data) -> Vec<Value> {
    data.contact
        .as_slice()
        .iter()
        .map(|c| {
            json!({
                "geom": c.geom,
                "geom_names": [&model.names_geom[c.geom[0]], &model.names_geom[c.geom[1]]],
                "dist": c.dist,
                "pos": c.pos,
                "frame": rows(&c.frame, 3),
                "dim": c.dim,
                "efc_address": if c.efc_address == usize::MAX { -1 } else { c.efc_address as i64 },
            })
        })
        .collect()
}

/// A flat array as rows of `width`.
pub fn rows(flat: &[f64], width: usize) -> Vec<Vec<f64>> {
    flat.chunks(width).map(|c| c.to_vec()).collect()
}

fn numbers(v: &Value) -> anyhow::Result<Vec<f64>> {
    let Some(arr) = v.as_array() else { bail!("expected an array of numbers") };
    arr.iter().enumerate().map(|(i, x)| x.as_f64().with_context(|| format!("element {i} is not a number: {x}"))).collect()
}
