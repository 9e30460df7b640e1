//! `mxt forward MODEL.xml [--state STATE.json] [--out OUT.json] [--sim cpu|gpu] [--fields A,B,..]`:
//! the forward dynamics of one state, written under MuJoCo's field names,
//! with the contacts and the constraint rows' types and forces.
//!
//! Both simulators write the same JSON: every value goes through
//! [`shaped`], whichever simulator produced the flat array. A field the GPU
//! backend does not hold is an error naming it (`--fields` leaves it out).

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{bail, Context};
use mxt_compiler::atomic::write_atomic;
use mxt_sim::data::full_from_sparse;
use mxt_sim::physics::Field;
use mxt_sim::{Data, Model};
use serde_json::{json, Map, Value};

use super::sim::{Batch, SimArgs};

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
    #[command(flatten)]
    pub sim: SimArgs,
    /// Only these output fields, comma-separated (the model's name and sizes always come) [default: all].
    #[arg(long, value_delimiter = ',')]
    pub fields: Vec<String>,
}

/// The output fields, in output order (after `model`, `nq`, `nv`, `nu`).
pub const FIELDS: [&str; 18] = [
    "time",
    "qpos",
    "qvel",
    "ctrl",
    "xpos",
    "xquat",
    "qM",
    "qM_sparse",
    "qfrc_bias",
    "qfrc_passive",
    "qfrc_actuator",
    "qacc_smooth",
    "qacc",
    "contacts",
    "nefc",
    "efc_type",
    "efc_id",
    "efc_force",
];

pub fn run(args: Args) -> anyhow::Result<()> {
    let fields = selected(&args.fields)?;
    let model = Arc::new(super::step::load_model(&args.model)?.0);
    let state = match &args.state {
        Some(path) => read_state(path, &model)?,
        None => Vec::new(),
    };
    let mut batch = args.sim.batch(vec![model.clone()])?;
    for (field, values) in &state {
        batch.physics_mut().write(*field, &[0], values)?;
    }
    let mut out = Map::new();
    out.insert("model".into(), json!(model.name));
    out.insert("nq".into(), json!(model.nq));
    out.insert("nv".into(), json!(model.nv));
    out.insert("nu".into(), json!(model.nu));
    match batch.as_cpu_mut() {
        Some(cpu) => {
            let data = &mut cpu.data_mut()[0];
            mxt_sim::forward(&model, data);
            for name in fields {
                out.insert(name.into(), cpu_value(&model, data, name));
            }
        }
        None => {
            batch.gpu_forward();
            for name in fields {
                out.insert(name.into(), gpu_value(&model, &batch, name)?);
            }
        }
    }
    let text = serde_json::to_string_pretty(&Value::Object(out))? + "\n";
    match &args.out {
        Some(path) => write_atomic(path, text.as_bytes())?,
        None => print!("{text}"),
    }
    Ok(())
}

/// The `--fields` selection in output order; every field when empty.
fn selected(given: &[String]) -> anyhow::Result<Vec<&'static str>> {
    if given.is_empty() {
        return Ok(FIELDS.to_vec());
    }
    for g in given {
        if !FIELDS.contains(&g.as_str()) {
            bail!("--fields: unknown field '{g}' (known: {})", FIELDS.join(", "));
        }
    }
    Ok(FIELDS.iter().copied().filter(|f| given.iter().any(|g| g == f)).collect())
}

/// The `--state` file as (field, values) pairs, checked against the model's sizes.
fn read_state(path: &std::path::Path, model: &Model) -> anyhow::Result<Vec<(Field, Vec<f64>)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let state: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let Some(obj) = state.as_object() else { bail!("{}: the state must be a JSON object", path.display()) };
    for key in obj.keys() {
        if !["qpos", "qvel", "ctrl"].contains(&key.as_str()) {
            bail!("{}: unknown state field '{key}' (expected qpos, qvel, ctrl)", path.display());
        }
    }
    let mut out = Vec::new();
    for field in [Field::Qpos, Field::Qvel, Field::Ctrl] {
        let name = field.name();
        if let Some(v) = obj.get(name) {
            let values = numbers(v).with_context(|| format!("{}: field '{name}'", path.display()))?;
            let need = field.size(model);
            if values.len() != need {
                bail!("{}: field '{name}' has {} numbers, the model needs {need}", path.display(), values.len());
            }
            out.push((field, values));
        }
    }
    Ok(out)
}

/// Largest `nv` whose inertia is also printed dense (`qM`, nv x nv rows).
const DENSE_QM_MAX_NV: usize = 1000;

/// An array field's JSON from its flat values, the same for both simulators:
/// frames as rows, `qM` dense (while small) and `qM_sparse` from the
/// tree-sparse values, `time` a number.
fn shaped(model: &Model, name: &str, flat: &[f64]) -> Value {
    match name {
        "time" => json!(flat[0]),
        "xpos" => json!(rows(flat, 3)),
        "xquat" => json!(rows(flat, 4)),
        // Dense only while small: nv x nv of a 10,000-body model would be 29 GB.
        "qM" if model.nv <= DENSE_QM_MAX_NV => json!(rows(&full_from_sparse(model, flat), model.nv.max(1))),
        "qM" => Value::Null,
        "qM_sparse" => json!({"dof_Madr": model.dof_Madr, "dof_parentid": model.dof_parentid, "data": flat}),
        _ => json!(flat),
    }
}

/// One output field of the CPU's `Data`.
fn cpu_value(model: &Model, data: &Data, name: &str) -> Value {
    let flat: &[f64] = match name {
        "time" => std::slice::from_ref(&data.time),
        "qpos" => &data.qpos,
        "qvel" => &data.qvel,
        "ctrl" => &data.ctrl,
        "xpos" => &data.xpos,
        "xquat" => &data.xquat,
        "qM" | "qM_sparse" => &data.qM[..model.nM],
        "qfrc_bias" => &data.qfrc_bias,
        "qfrc_passive" => &data.qfrc_passive,
        "qfrc_actuator" => &data.qfrc_actuator,
        "qacc_smooth" => &data.qacc_smooth,
        "qacc" => &data.qacc,
        "contacts" => return json!(contacts(model, data)),
        "nefc" => return json!(data.efc.nefc),
        "efc_type" => return json!((0..data.efc.nefc).map(|i| data.efc.efc_type[i].code()).collect::<Vec<_>>()),
        "efc_id" => return json!(&data.efc.efc_id[..data.efc.nefc]),
        "efc_force" => return json!(&data.efc.efc_force[..data.efc.nefc]),
        _ => unreachable!("FIELDS lists every name"),
    };
    shaped(model, name, flat)
}

/// One output field of a GPU batch of one world: the seam's fields through
/// `Physics::read`, the others through the device's `Data` arrays. Contacts
/// and constraint rows are known without the device only when the model
/// cannot have any; otherwise the field is an error until the GPU backend
/// hands them out.
fn gpu_value(model: &Model, batch: &Batch, name: &str) -> anyhow::Result<Value> {
    let not_held = |what: &str| {
        anyhow::anyhow!("--sim gpu: field '{name}' is not held by the GPU backend ({what}); leave it out with --fields, or use --sim cpu")
    };
    let seam = Field::ALL.iter().find(|f| f.name() == name);
    let flat = match (seam, name) {
        (Some(&f), _) => {
            let mut v = vec![0.0; batch.physics().layout().len(f)];
            batch.physics().read(f, &mut v)?;
            v
        }
        (None, "contacts") if !can_collide(model) => return Ok(json!([])),
        (None, "contacts") => return Err(not_held("the device does not hand out contact details yet")),
        (None, "nefc") if !model.has_constraints() => return Ok(json!(0)),
        (None, "efc_type" | "efc_id" | "efc_force") if !model.has_constraints() => return Ok(json!([])),
        (None, "nefc" | "efc_type" | "efc_id" | "efc_force") => return Err(not_held("the device does not hand out constraint rows yet")),
        (None, "qM_sparse") => batch.device_data("qM").ok_or_else(|| not_held("no device array qM"))?,
        (None, _) => batch.device_data(name).ok_or_else(|| not_held("no device array of that name"))?,
    };
    Ok(shaped(model, name, &flat))
}

/// Whether a step of `model` may find contacts at all (flags and contact pairs).
fn can_collide(model: &Model) -> bool {
    model.has_constraints() && model.ncon_max > 0
}

/// The contacts of the last collision: geom pair (ids and names), distance,
/// position and frame (rows: normal, tangents), as MuJoCo's `mjContact`.
fn contacts(model: &Model, data: &Data) -> Vec<Value> {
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
