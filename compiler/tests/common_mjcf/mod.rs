//! Shared helpers of the MJCF tests: where the fixtures are, and the MuJoCo
//! oracle (`oracle/python/compiled_fields.py` run by the project's Python).

#![allow(dead_code)]

pub mod random;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The unimal fixtures (`../shared/fixtures/unimals` beside the repository).
pub fn unimal_fixtures() -> Vec<PathBuf> {
    let dir = repo().join("../shared/fixtures/unimals");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("unimal fixtures at {}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "xml"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no unimal fixtures in {}", dir.display());
    files
}

/// dm_control suite models that use only what mxt reads (no spatial
/// tendons, connect or weld constraints, meshes or height fields).
pub const SUITE_MODELS: [&str; 15] = [
    "acrobot",
    "cartpole",
    "cheetah",
    "finger",
    "hopper",
    "humanoid",
    "humanoid_CMU",
    "lqr",
    "manipulator",
    "pendulum",
    "point_mass",
    "reacher",
    "stacker",
    "swimmer",
    "walker",
];

/// The oracle's Python: `MXT_ORACLE_PYTHON`, else the project's `.venv`,
/// else the developer venv at /tmp/vtest.
pub fn python() -> PathBuf {
    if let Ok(p) = std::env::var("MXT_ORACLE_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = repo().join(".venv/bin/python");
    if venv.exists() {
        return venv;
    }
    let dev = PathBuf::from("/tmp/vtest/bin/python");
    assert!(dev.exists(), "no oracle Python: set MXT_ORACLE_PYTHON or run scripts/test to make .venv");
    dev
}

fn script() -> PathBuf {
    repo().join("oracle/python/compiled_fields.py")
}

/// The installed dm_control suite folder.
pub fn suite_dir() -> PathBuf {
    let out = Command::new(python()).arg(script()).arg("--suite-dir").output().expect("run the oracle Python");
    assert!(out.status.success(), "dm_control not importable: {}", String::from_utf8_lossy(&out.stderr));
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

pub fn suite_models() -> Vec<PathBuf> {
    let dir = suite_dir();
    SUITE_MODELS.iter().map(|m| dir.join(format!("{m}.xml"))).collect()
}

/// MuJoCo's compiled fields per file: name -> flat values.
pub type Fields = HashMap<String, Vec<f64>>;

/// Compiles every file with MuJoCo; panics with MuJoCo's message if one fails.
pub fn oracle(files: &[PathBuf]) -> Vec<Fields> {
    // MuJoCo writes MUJOCO_LOG.TXT into the working folder on warnings
    // (e.g. deprecated settotalmass): keep it out of the source tree.
    let out = Command::new(python()).arg(script()).args(files).current_dir(std::env::temp_dir()).output().expect("run the oracle Python");
    assert!(out.status.success(), "oracle failed: {}", String::from_utf8_lossy(&out.stderr));
    let all: HashMap<String, serde_json::Value> = serde_json::from_slice(&out.stdout).expect("oracle JSON");
    files
        .iter()
        .map(|f| {
            let v = &all[&f.to_string_lossy().into_owned()];
            if let Some(e) = v.get("error") {
                panic!("MuJoCo rejects {}: {e}", f.display());
            }
            serde_json::from_value(v.clone()).expect("field map")
        })
        .collect()
}

/// A fresh scratch folder for one test.
pub fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mxt-mjcf-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Asserts two flat arrays agree to `tol` (absolute), naming the field and file.
pub fn assert_close(what: &str, field: &str, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len(), "{what}: {field} has {} values, expected {}", a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol, "{what}: {field}[{k}] = {x}, expected {y} (tolerance {tol})");
    }
}
