//! The one client of the MuJoCo oracle (`oracle/python/server.py`, embedded
//! as [`crate::SERVER_PY`]): one Python process per [`Oracle`], speaking JSON
//! lines over its stdin/stdout. Used by `mxt parity` and by the tests.
//!
//! Two levels: [`Oracle::spawn`], [`Oracle::request`] and [`Loaded`] (the
//! [`Reference`] of the parity harness) return errors; the typed helpers
//! ([`Oracle::start`], [`Oracle::load_xml`], [`Oracle::data_fields`], ...)
//! are for tests and panic with the oracle's message, so a failing parity
//! test says what MuJoCo said. The interpreter is `$MXT_ORACLE_PYTHON`, else
//! `.venv/bin/python` (made by `scripts/test`); a missing interpreter or a
//! MuJoCo other than [`MUJOCO_VERSION`] is an error, and fails a test: parity
//! tests are never skipped.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use serde_json::{json, Value};

use crate::parity::{RefContact, RefEfc, Reference};

/// The pinned MuJoCo (`requirements-oracle.txt`) the oracle must run.
pub const MUJOCO_VERSION: &str = "4.0.1";

/// A model loaded in the oracle, with its sizes. Cheap to copy; valid for the
/// [`Oracle`] that loaded it until [`Oracle::free`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Model {
    pub handle: u64,
    pub nq: usize,
    pub nv: usize,
    pub nu: usize,
    pub na: usize,
    pub nbody: usize,
    pub ngeom: usize,
    pub njnt: usize,
    pub nsite: usize,
    pub nmocap: usize,
}

/// One array from MuJoCo: its numpy shape and row-major data. Integer
/// fields come back as floats; scalars have an empty shape.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

impl Field {
    /// The only element of a scalar (or one-element) field.
    pub fn scalar(&self) -> f64 {
        assert_eq!(self.data.len(), 1, "field of shape {:?} is not a scalar", self.shape);
        self.data[0]
    }

    /// Element (i, j) of a 2-D field.
    pub fn at(&self, i: usize, j: usize) -> f64 {
        assert_eq!(self.shape.len(), 2, "field of shape {:?} is not 2-D", self.shape);
        assert!(i < self.shape[0] && j < self.shape[1], "index ({i}, {j}) outside shape {:?}", self.shape);
        self.data[i * self.shape[1] + j]
    }

    /// Row `i` of a 2-D field (e.g. `xpos` of body i).
    pub fn row(&self, i: usize) -> &[f64] {
        assert_eq!(self.shape.len(), 2, "field of shape {:?} is not 2-D", self.shape);
        let w = self.shape[1];
        &self.data[i * w..(i + 1) * w]
    }

    /// Whether every element is finite.
    pub fn all_finite(&self) -> bool {
        self.data.iter().all(|x| x.is_finite())
    }
}

/// Named fields of one request, by the names asked for.
pub type Fields = BTreeMap<String, Field>;

/// One entry of `MjData.contact`, plus the geoms' bodies and the contact
/// force from `mj_contactForce` (contact frame; zeros before the solve).
#[derive(Clone, Debug, PartialEq)]
pub struct Contact {
    pub geom1: i64,
    pub geom2: i64,
    pub body1: i64,
    pub body2: i64,
    pub pos: [f64; 3],
    /// Rows of the contact frame; row 0 is the normal (from geom1 to geom2).
    pub frame: [f64; 9],
    pub dist: f64,
    pub dim: i64,
    pub includemargin: f64,
    pub friction: [f64; 5],
    pub solref: [f64; 2],
    pub solreffriction: [f64; 2],
    pub solimp: [f64; 5],
    pub mu: f64,
    pub efc_address: i64,
    pub exclude: i64,
    pub force: [f64; 6],
}

/// The constraint rows of the current `MjData`.
#[derive(Clone, Debug, PartialEq)]
pub struct Efc {
    pub nefc: usize,
    pub ne: usize,
    pub nf: usize,
    pub nl: usize,
    pub nv: usize,
    /// Every per-row `efc_*` vector MuJoCo has (`efc_type`, `efc_id`, `efc_pos`,
    /// `efc_margin`, `efc_D`, `efc_R`, `efc_aref`, `efc_force`, ...), by MuJoCo's name.
    pub fields: BTreeMap<String, Vec<f64>>,
    /// The constraint Jacobian, dense, `nefc x nv` row-major.
    pub j: Vec<f64>,
}

impl Efc {
    /// A per-row vector by MuJoCo's name; panics naming the ones that exist.
    pub fn get(&self, name: &str) -> &[f64] {
        match self.fields.get(name) {
            Some(v) => v,
            None => panic!("oracle efc has no '{name}' (has: {:?})", self.fields.keys().collect::<Vec<_>>()),
        }
    }

    /// Jacobian entry (row, dof).
    pub fn j_at(&self, row: usize, dof: usize) -> f64 {
        self.j[row * self.nv + dof]
    }
}

/// A running oracle process. Dropping it ends the process.
pub struct Oracle {
    child: Child,
    stdin: Option<BufWriter<ChildStdin>>,
    stdout: BufReader<ChildStdout>,
    next_id: u64,
}

/// The repository root (the parent of this crate's folder).
pub fn repo_root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent().unwrap_or(here).to_path_buf()
}

/// The oracle Python: `$MXT_ORACLE_PYTHON`, else `.venv/bin/python` of the
/// working directory, else of the repository; an error saying to run
/// `scripts/test` when none exists.
pub fn find_python() -> Result<PathBuf, String> {
    let python = match std::env::var_os("MXT_ORACLE_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => [PathBuf::from(".venv/bin/python"), repo_root().join(".venv/bin/python")]
            .into_iter()
            .find(|p| p.exists())
            .unwrap_or_else(|| PathBuf::from(".venv/bin/python")),
    };
    if !python.exists() {
        return Err(format!(
            "MuJoCo oracle: no Python at {} (MXT_ORACLE_PYTHON {}). Run `scripts/test`, which builds .venv \
             from requirements-oracle.txt and sets MXT_ORACLE_PYTHON.",
            python.display(),
            if std::env::var_os("MXT_ORACLE_PYTHON").is_some() { "is set" } else { "is unset, .venv missing" }
        ));
    }
    // Absolute, since the server runs in the temporary directory and a
    // relative program path would be taken from there.
    std::path::absolute(&python).map_err(|e| format!("MuJoCo oracle: bad path {}: {e}", python.display()))
}

/// [`find_python`] for tests: panics (failing the test) with its message.
pub fn oracle_python() -> PathBuf {
    find_python().unwrap_or_else(|e| panic!("{e}"))
}

impl Oracle {
    /// Starts the server under `python` and checks its MuJoCo version.
    pub fn spawn(python: &Path) -> Result<Oracle, String> {
        // MuJoCo writes MUJOCO_LOG.TXT into the working directory on warnings;
        // keep it out of the repository.
        let mut child = Command::new(python)
            .arg("-u")
            .arg("-c")
            .arg(crate::SERVER_PY)
            .current_dir(std::env::temp_dir())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("MuJoCo oracle: cannot start {}: {e}", python.display()))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            return Err("MuJoCo oracle: no pipes to the server process".into());
        };
        let mut oracle = Oracle { child, stdin: Some(BufWriter::new(stdin)), stdout: BufReader::new(stdout), next_id: 0 };
        let v = oracle.request(json!({"cmd": "version"}))?;
        let version = v["version"].as_str().unwrap_or("?");
        if version != MUJOCO_VERSION {
            return Err(format!(
                "MuJoCo oracle at {} runs mujoco {version}, mxt needs {MUJOCO_VERSION}: run `scripts/test` to rebuild .venv",
                python.display()
            ));
        }
        Ok(oracle)
    }

    /// [`Oracle::spawn`] under [`oracle_python`], for tests: panics (failing
    /// the test) when the interpreter is missing or runs another MuJoCo.
    pub fn start() -> Oracle {
        Oracle::spawn(&oracle_python()).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Sends one request (an object with "cmd") and returns the response
    /// object, or the oracle's error message (also when the process failed).
    pub fn request(&mut self, mut req: Value) -> Result<Value, String> {
        let id = self.next_id;
        self.next_id += 1;
        let cmd = req.get("cmd").and_then(Value::as_str).unwrap_or("?").to_string();
        req.as_object_mut().ok_or("MuJoCo oracle: a request must be a JSON object")?.insert("id".into(), json!(id));
        let line = req.to_string();
        let stdin = self.stdin.as_mut().ok_or("MuJoCo oracle: stdin closed")?;
        if let Err(e) = stdin.write_all(line.as_bytes()).and_then(|_| stdin.write_all(b"\n")).and_then(|_| stdin.flush()) {
            return Err(format!("MuJoCo oracle: writing request '{cmd}' failed ({e}); process status: {:?}", self.child.try_wait()));
        }
        let mut resp = String::new();
        match self.stdout.read_line(&mut resp) {
            Ok(0) => return Err(format!("MuJoCo oracle: process ended while serving '{cmd}'; status: {:?}", self.child.try_wait())),
            Ok(_) => {}
            Err(e) => return Err(format!("MuJoCo oracle: reading response to '{cmd}' failed: {e}")),
        }
        let value: Value =
            serde_json::from_str(&resp).map_err(|e| format!("MuJoCo oracle: response to '{cmd}' is not JSON ({e}): {resp}"))?;
        if value.get("request_id") != Some(&json!(id)) {
            return Err(format!("MuJoCo oracle: response out of order: {resp}"));
        }
        if value.get("ok") == Some(&Value::Bool(true)) {
            Ok(value)
        } else {
            Err(value.get("error").and_then(Value::as_str).unwrap_or("error response without a message").to_string())
        }
    }

    fn must(&mut self, req: Value) -> Value {
        let what = req.to_string();
        let what =
            if what.len() > 300 { format!("{}...", &what[..what.char_indices().nth(300).map_or(what.len(), |c| c.0)]) } else { what };
        self.request(req).unwrap_or_else(|e| panic!("MuJoCo oracle error: {e}\n  request: {what}"))
    }

    /// The MuJoCo version the oracle runs.
    pub fn version(&mut self) -> String {
        let v = self.must(json!({"cmd": "version"}));
        v["version"].as_str().expect("version string").to_string()
    }

    /// The `mj_*` functions [`Oracle::call`] accepts.
    pub fn functions(&mut self) -> Vec<String> {
        let v = self.must(json!({"cmd": "functions"}));
        v["functions"].as_array().expect("function list").iter().map(|f| f.as_str().expect("name").to_string()).collect()
    }

    /// Loads an MJCF string; panics with MuJoCo's message if it does not compile.
    pub fn load_xml(&mut self, xml: &str) -> Model {
        let v = self.must(json!({"cmd": "load", "xml": xml}));
        model_from(&v)
    }

    /// Loads an MJCF string, returning MuJoCo's error message on failure.
    pub fn try_load_xml(&mut self, xml: &str) -> Result<Model, String> {
        self.request(json!({"cmd": "load", "xml": xml})).map(|v| model_from(&v))
    }

    /// Loads an MJCF file (relative includes and assets resolve from its directory).
    pub fn load_path(&mut self, path: &Path) -> Model {
        // The server runs elsewhere (see `start`), so relative paths are made absolute here.
        let path = std::path::absolute(path).unwrap_or_else(|e| panic!("MuJoCo oracle: bad path {}: {e}", path.display()));
        let v = self.must(json!({"cmd": "load", "path": path.to_string_lossy()}));
        model_from(&v)
    }

    /// Releases a model and its data in the oracle.
    pub fn free(&mut self, m: Model) {
        self.must(json!({"cmd": "free", "handle": m.handle}));
    }

    /// `MjModel` fields by name (`body_mass`, `opt.timestep`, `stat.meaninertia`, ...).
    pub fn model_fields(&mut self, m: Model, names: &[&str]) -> Fields {
        let v = self.must(json!({"cmd": "model", "handle": m.handle, "fields": names}));
        fields_from(&v["fields"])
    }

    /// One `MjModel` field.
    pub fn model_field(&mut self, m: Model, name: &str) -> Field {
        self.model_fields(m, &[name]).remove(name).expect("requested field present")
    }

    /// `MjData` fields by name (`qpos`, `xpos`, `qfrc_bias`, `cinert`, ...).
    pub fn data_fields(&mut self, m: Model, names: &[&str]) -> Fields {
        let v = self.must(json!({"cmd": "data", "handle": m.handle, "fields": names}));
        fields_from(&v["fields"])
    }

    /// One `MjData` field.
    pub fn data_field(&mut self, m: Model, name: &str) -> Field {
        self.data_fields(m, &[name]).remove(name).expect("requested field present")
    }

    /// Sets `MjData` arrays: any of qpos, qvel, ctrl, act, qacc, qacc_warmstart,
    /// xfrc_applied, qfrc_applied, mocap_pos, mocap_quat, time. Sizes must match.
    pub fn set_data(&mut self, m: Model, fields: &[(&str, &[f64])]) {
        let map: serde_json::Map<String, Value> = fields.iter().map(|(k, v)| (k.to_string(), numbers(v))).collect();
        self.must(json!({"cmd": "set", "handle": m.handle, "fields": map}));
    }

    /// Sets qpos, qvel and ctrl (each may be empty to leave it as is).
    pub fn set_state(&mut self, m: Model, qpos: &[f64], qvel: &[f64], ctrl: &[f64]) {
        let all = [("qpos", qpos), ("qvel", qvel), ("ctrl", ctrl)];
        let given: Vec<(&str, &[f64])> = all.into_iter().filter(|(_, v)| !v.is_empty()).collect();
        self.set_data(m, &given);
    }

    /// Overwrites numeric `MjModel` arrays (`geom_friction`, `body_mass`, ...).
    pub fn set_model(&mut self, m: Model, fields: &[(&str, &[f64])]) {
        let map: serde_json::Map<String, Value> = fields.iter().map(|(k, v)| (k.to_string(), numbers(v))).collect();
        self.must(json!({"cmd": "set_model", "handle": m.handle, "fields": map}));
    }

    /// Sets one `MjOption` field (`timestep`, `disableflags`, `gravity` as 3 values, ...).
    pub fn set_option(&mut self, m: Model, name: &str, values: &[f64]) {
        let value = if values.len() == 1 { number(values[0]) } else { numbers(values) };
        self.must(json!({"cmd": "set_option", "handle": m.handle, "fields": {name: value}}));
    }

    /// Turns pipeline stages off or on by flag name (`contact`, `gravity`,
    /// `warmstart`, ...; enable flags: `energy`, `override`, ...).
    pub fn set_flags(&mut self, m: Model, disable: &[&str], enable: &[&str]) {
        self.must(json!({"cmd": "set_option", "handle": m.handle, "disable": disable, "enable": enable}));
    }

    /// Calls an allowed `mj_*(m, d)` function `n` times.
    pub fn call(&mut self, m: Model, function: &str, n: usize) {
        self.must(json!({"cmd": "call", "handle": m.handle, "fn": function, "n": n}));
    }

    /// Calls `function` once with extra arguments (e.g. `{"N": 4}` for
    /// mj_RungeKutta) and returns the named `MjData` fields afterwards.
    pub fn call_then(&mut self, m: Model, function: &str, n: usize, args: Value, data: &[&str]) -> Fields {
        let v = self.must(json!({"cmd": "call", "handle": m.handle, "fn": function, "n": n, "args": args, "data": data}));
        fields_from(&v["fields"])
    }

    /// `mj_rne(m, d, flg_acc, result)`: M(qpos) qacc + C(qpos, qvel) (without the inertial term when `flg_acc` is false).
    pub fn rne(&mut self, m: Model, flg_acc: bool) -> Vec<f64> {
        let v = self.must(json!({"cmd": "call", "handle": m.handle, "fn": "mj_rne", "args": {"flg_acc": flg_acc as i32}}));
        field_from(&v["result"]).data
    }

    /// `mj_resetData` (or `mj_resetDataKeyframe` with a key index).
    pub fn reset(&mut self, m: Model, key: Option<usize>) {
        self.must(json!({"cmd": "reset", "handle": m.handle, "key": key}));
    }

    /// The dense joint-space inertia matrix from `mj_fullM` (needs `mj_crb`
    /// or `mj_forward` first). Shape (nv, nv).
    pub fn full_m(&mut self, m: Model) -> Field {
        let v = self.must(json!({"cmd": "full_m", "handle": m.handle}));
        field_from(&v)
    }

    /// The contacts of the current `MjData` (after `mj_collision` or `mj_forward`).
    pub fn contacts(&mut self, m: Model) -> Vec<Contact> {
        let v = self.must(json!({"cmd": "contacts", "handle": m.handle}));
        v["contacts"].as_array().expect("contact list").iter().map(contact_from).collect()
    }

    /// The constraint rows of the current `MjData`, Jacobian made dense.
    pub fn efc(&mut self, m: Model) -> Efc {
        let v = self.must(json!({"cmd": "efc", "handle": m.handle}));
        let count = |k: &str| v[k].as_u64().unwrap_or_else(|| panic!("efc response lacks {k}")) as usize;
        let fields = v["fields"]
            .as_object()
            .expect("efc fields")
            .iter()
            .map(|(k, arr)| (k.clone(), arr.as_array().expect("efc row list").iter().map(to_f64).collect()))
            .collect();
        Efc {
            nefc: count("nefc"),
            ne: count("ne"),
            nf: count("nf"),
            nl: count("nl"),
            nv: count("nv"),
            fields,
            j: field_from(&v["efc_J"]).data,
        }
    }

    /// Names of all objects of a type (`body`, `joint`, `geom`, `site`, `actuator`, ...), by id.
    pub fn names(&mut self, m: Model, obj: &str) -> Vec<String> {
        let v = self.must(json!({"cmd": "names", "handle": m.handle, "obj": obj}));
        v["names"].as_array().expect("names").iter().map(|n| n.as_str().expect("name").to_string()).collect()
    }

    /// `mj_name2id`; `None` when no object of that type has the name.
    pub fn name2id(&mut self, m: Model, obj: &str, name: &str) -> Option<usize> {
        let v = self.must(json!({"cmd": "name2id", "handle": m.handle, "obj": obj, "name": name}));
        usize::try_from(v["id"].as_i64().expect("id")).ok()
    }

    /// `MjData.warning[*].number` by warning name (`mjWARN_BADQACC`, ...).
    pub fn warnings(&mut self, m: Model) -> BTreeMap<String, i64> {
        let v = self.must(json!({"cmd": "warnings", "handle": m.handle}));
        v["warnings"].as_object().expect("warnings").iter().map(|(k, n)| (k.clone(), n.as_i64().expect("count"))).collect()
    }
}

impl Drop for Oracle {
    fn drop(&mut self) {
        // Closing stdin is the server's signal to exit.
        drop(self.stdin.take());
        if self.child.wait().is_err() {
            let _ = self.child.kill();
        }
    }
}

fn number(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else if x.is_nan() {
        json!("NaN")
    } else if x > 0.0 {
        json!("Infinity")
    } else {
        json!("-Infinity")
    }
}

fn numbers(xs: &[f64]) -> Value {
    Value::Array(xs.iter().map(|&x| number(x)).collect())
}

fn to_f64(v: &Value) -> f64 {
    match v {
        Value::Number(n) => n.as_f64().expect("number fits f64"),
        Value::String(s) if s == "NaN" => f64::NAN,
        Value::String(s) if s == "Infinity" => f64::INFINITY,
        Value::String(s) if s == "-Infinity" => f64::NEG_INFINITY,
        other => panic!("MuJoCo oracle: expected a number, got {other}"),
    }
}

fn floats<const N: usize>(v: &Value) -> [f64; N] {
    let arr = v.as_array().unwrap_or_else(|| panic!("expected a list of {N} numbers, got {v}"));
    assert_eq!(arr.len(), N, "expected {N} numbers, got {v}");
    std::array::from_fn(|i| to_f64(&arr[i]))
}

fn field_from(v: &Value) -> Field {
    let shape = v["shape"].as_array().unwrap_or_else(|| panic!("array without shape: {v}"));
    let data = v["data"].as_array().unwrap_or_else(|| panic!("array without data: {v}"));
    Field { shape: shape.iter().map(|s| s.as_u64().expect("shape entry") as usize).collect(), data: data.iter().map(to_f64).collect() }
}

fn fields_from(v: &Value) -> Fields {
    v.as_object().expect("fields object").iter().map(|(k, f)| (k.clone(), field_from(f))).collect()
}

fn model_from(v: &Value) -> Model {
    try_model_from(v).unwrap_or_else(|e| panic!("{e}"))
}

fn try_model_from(v: &Value) -> Result<Model, String> {
    let s = &v["sizes"];
    let size = |k: &str| s[k].as_u64().map(|n| n as usize).ok_or_else(|| format!("MuJoCo oracle: load response lacks size {k}: {s}"));
    Ok(Model {
        handle: v["handle"].as_u64().ok_or("MuJoCo oracle: load response lacks a handle")?,
        nq: size("nq")?,
        nv: size("nv")?,
        nu: size("nu")?,
        na: size("na")?,
        nbody: size("nbody")?,
        ngeom: size("ngeom")?,
        njnt: size("njnt")?,
        nsite: size("nsite")?,
        nmocap: size("nmocap")?,
    })
}

fn contact_from(c: &Value) -> Contact {
    let int = |k: &str| c[k].as_i64().unwrap_or_else(|| panic!("contact lacks {k}: {c}"));
    Contact {
        geom1: int("geom1"),
        geom2: int("geom2"),
        body1: int("body1"),
        body2: int("body2"),
        pos: floats(&c["pos"]),
        frame: floats(&c["frame"]),
        dist: to_f64(&c["dist"]),
        dim: int("dim"),
        includemargin: to_f64(&c["includemargin"]),
        friction: floats(&c["friction"]),
        solref: floats(&c["solref"]),
        solreffriction: floats(&c["solreffriction"]),
        solimp: floats(&c["solimp"]),
        mu: to_f64(&c["mu"]),
        efc_address: int("efc_address"),
        exclude: int("exclude"),
        force: floats(&c["force"]),
    }
}

/// A model loaded in an [`Oracle`], as the parity harness's [`Reference`]:
/// every call returns the oracle's error instead of panicking (`mxt parity`
/// and the tests use it alike).
pub struct Loaded<'a> {
    oracle: &'a mut Oracle,
    model: Model,
}

impl<'a> Loaded<'a> {
    /// The reference of `model`, loaded in `oracle`.
    pub fn new(oracle: &'a mut Oracle, model: Model) -> Loaded<'a> {
        Loaded { oracle, model }
    }

    /// Loads the MJCF file at `path` (MuJoCo's own reader, includes and assets relative to it).
    pub fn load_path(oracle: &'a mut Oracle, path: &Path) -> Result<Loaded<'a>, String> {
        let path = std::path::absolute(path).map_err(|e| format!("MuJoCo oracle: bad path {}: {e}", path.display()))?;
        let v = oracle.request(json!({"cmd": "load", "path": path.to_string_lossy()}))?;
        let model = try_model_from(&v)?;
        Ok(Loaded { oracle, model })
    }

    /// The loaded model's handle and sizes.
    pub fn model_info(&self) -> Model {
        self.model
    }

    /// A request about this model (the handle is added).
    pub fn request(&mut self, mut req: Value) -> Result<Value, String> {
        if let Some(o) = req.as_object_mut() {
            o.insert("handle".into(), json!(self.model.handle));
        }
        self.oracle.request(req)
    }

    /// Frees the model in the oracle.
    pub fn free(mut self) -> Result<(), String> {
        self.request(json!({"cmd": "free"})).map(|_| ())
    }

    fn arrays(&mut self, cmd: &str, names: &[&str]) -> Result<BTreeMap<String, Vec<f64>>, String> {
        let v = self.request(json!({"cmd": cmd, "fields": names}))?;
        let obj = v["fields"].as_object().ok_or_else(|| format!("MuJoCo oracle: '{cmd}' answer without fields"))?;
        obj.iter().map(|(k, f)| Ok((k.clone(), lenient_numbers(&f["data"])))).collect()
    }
}

/// Numbers of a JSON array, non-numbers as NaN (so a comparison fails on them).
fn lenient_numbers(v: &Value) -> Vec<f64> {
    let one = |x: &Value| match x {
        Value::Number(n) => n.as_f64().unwrap_or(f64::NAN),
        Value::String(s) if s == "Infinity" => f64::INFINITY,
        Value::String(s) if s == "-Infinity" => f64::NEG_INFINITY,
        _ => f64::NAN,
    };
    v.as_array().map(|a| a.iter().map(one).collect()).unwrap_or_default()
}

impl Reference for Loaded<'_> {
    fn set_state(&mut self, qpos: &[f64], qvel: &[f64], ctrl: &[f64]) -> Result<(), String> {
        let mut f = serde_json::Map::new();
        for (k, v) in [("qpos", qpos), ("qvel", qvel), ("ctrl", ctrl)] {
            if !v.is_empty() {
                f.insert(k.into(), numbers(v));
            }
        }
        self.request(json!({"cmd": "set", "fields": f})).map(|_| ())
    }
    fn set_applied(&mut self, qfrc_applied: &[f64], xfrc_applied: &[f64]) -> Result<(), String> {
        let f = json!({"qfrc_applied": numbers(qfrc_applied), "xfrc_applied": numbers(xfrc_applied)});
        self.request(json!({"cmd": "set", "fields": f})).map(|_| ())
    }
    fn call(&mut self, function: &str, n: usize) -> Result<(), String> {
        self.request(json!({"cmd": "call", "fn": function, "n": n})).map(|_| ())
    }
    fn data(&mut self, names: &[&str]) -> Result<BTreeMap<String, Vec<f64>>, String> {
        self.arrays("data", names)
    }
    fn full_m(&mut self) -> Result<Vec<f64>, String> {
        let v = self.request(json!({"cmd": "full_m"}))?;
        Ok(lenient_numbers(&v["data"]))
    }
    fn model(&mut self, names: &[&str]) -> Result<BTreeMap<String, Vec<f64>>, String> {
        self.arrays("model", names)
    }
    fn contacts(&mut self) -> Result<Vec<RefContact>, String> {
        let v = self.request(json!({"cmd": "contacts"}))?;
        let list = v["contacts"].as_array().ok_or("MuJoCo oracle: contacts answer without a list")?;
        let mut out = Vec::with_capacity(list.len());
        for c in list {
            let (pos, frame) = (lenient_numbers(&c["pos"]), lenient_numbers(&c["frame"]));
            if pos.len() != 3 || frame.len() != 9 {
                return Err(format!("MuJoCo oracle: malformed contact {c}"));
            }
            let geom = |k: &str| c[k].as_u64().map(|g| g as usize).ok_or(format!("MuJoCo oracle: contact without {k}"));
            out.push(RefContact {
                geom: [geom("geom1")?, geom("geom2")?],
                dist: c["dist"].as_f64().unwrap_or(f64::NAN),
                pos: [pos[0], pos[1], pos[2]],
                frame: std::array::from_fn(|i| frame[i]),
                efc_address: c["efc_address"].as_i64().and_then(|a| usize::try_from(a).ok()),
            });
        }
        Ok(out)
    }
    fn efc(&mut self) -> Result<RefEfc, String> {
        let v = self.request(json!({"cmd": "efc"}))?;
        let row = |k: &str| lenient_numbers(&v["fields"][k]);
        Ok(RefEfc {
            efc_type: row("efc_type").iter().map(|&x| x as i32).collect(),
            efc_id: row("efc_id").iter().map(|&x| x as usize).collect(),
            efc_J: lenient_numbers(&v["efc_J"]["data"]),
            efc_pos: row("efc_pos"),
            efc_R: row("efc_R"),
            efc_D: row("efc_D"),
            efc_aref: row("efc_aref"),
            efc_force: row("efc_force"),
        })
    }
}
