//! `mxt forward`, `mxt step` and `mxt parity` as a user runs them.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::Oracle;
use serde_json::Value;

fn mxt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mxt"))
}

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/unimals/floor-5506-0-2-01-15-36-43.xml")
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mxt-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(name)
}

/// The fixture with contacts and limits off, as a file of its own.
fn smooth_fixture() -> PathBuf {
    let xml = std::fs::read_to_string(fixture()).expect("fixture");
    let xml = xml.replacen("<flag filterparent=\"disable\"/>", "<flag filterparent=\"disable\" contact=\"disable\" limit=\"disable\"/>", 1);
    assert!(xml.contains("contact=\"disable\""), "the fixture's flag element moved");
    let path = tmp("unimal_smooth.xml");
    std::fs::write(&path, xml).expect("write model");
    path
}

fn floats(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(floats).collect(),
        Value::Number(n) => vec![n.as_f64().expect("f64")],
        other => panic!("not numbers: {other}"),
    }
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let num = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let den = b.iter().map(|y| y.abs()).fold(1e-12, f64::max);
    num / den
}

#[test]
fn forward_writes_mujoco_named_fields_that_match_mujoco() {
    let model = smooth_fixture();
    let mut o = Oracle::start();
    let h = o.load_path(&model);
    let qpos0 = o.model_field(h, "qpos0").data;
    let mut qpos = qpos0.clone();
    for (i, q) in qpos.iter_mut().enumerate().skip(7) {
        *q += 0.1 * (i as f64 - 9.0);
    }
    let qvel: Vec<f64> = (0..h.nv).map(|i| 0.2 * (i as f64).sin()).collect();
    let ctrl: Vec<f64> = (0..h.nu).map(|i| 0.5 - 0.3 * i as f64).collect();
    let state = tmp("state.json");
    std::fs::write(&state, serde_json::json!({"qpos": qpos, "qvel": qvel, "ctrl": ctrl}).to_string()).expect("state");
    let out = tmp("forward.json");
    let run = mxt().args(["forward"]).arg(&model).arg("--state").arg(&state).arg("--out").arg(&out).output().expect("mxt runs");
    assert!(run.status.success(), "mxt forward failed: {}", String::from_utf8_lossy(&run.stderr));
    let got: Value = serde_json::from_str(&std::fs::read_to_string(&out).expect("output written")).expect("JSON");

    o.set_state(h, &qpos, &qvel, &ctrl);
    o.call(h, "mj_forward", 1);
    for field in ["xpos", "xquat", "qfrc_bias", "qfrc_passive", "qfrc_actuator", "qacc_smooth", "qacc"] {
        let theirs = o.data_field(h, field).data;
        let e = max_rel(&floats(&got[field]), &theirs);
        assert!(e <= 1e-9, "{field}: relative error {e:.3e}");
    }
    let m = floats(&got["qM"]);
    assert_eq!(got["qM"].as_array().expect("rows").len(), h.nv, "qM is nv x nv");
    assert!(max_rel(&m, &o.full_m(h).data) <= 1e-9, "qM");
    // qM_sparse (MuJoCo's tree-sparse layout) expands to the same matrix.
    let sp = &got["qM_sparse"];
    let (adr, parent, vals) = (floats(&sp["dof_Madr"]), floats(&sp["dof_parentid"]), floats(&sp["data"]));
    let mut dense = vec![0.0; h.nv * h.nv];
    for i in 0..h.nv {
        let (mut a, mut j) = (adr[i] as usize, i as i64);
        while j >= 0 {
            dense[i * h.nv + j as usize] = vals[a];
            dense[j as usize * h.nv + i] = vals[a];
            a += 1;
            j = parent[j as usize] as i64;
        }
    }
    assert_eq!(dense, m, "qM_sparse");
}

#[test]
fn forward_rejects_a_state_of_the_wrong_size() {
    let state = tmp("bad_state.json");
    std::fs::write(&state, r#"{"qpos": [1, 2, 3]}"#).expect("state");
    let run = mxt().arg("forward").arg(smooth_fixture()).arg("--state").arg(&state).output().expect("mxt runs");
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("qpos") && err.contains("3 numbers"), "{err}");
}

fn step_json(model: &Path, seed: &str, out: &Path) -> Value {
    let run = mxt().arg("step").arg(model).args(["--steps", "50", "--seed", seed, "--out"]).arg(out).output().expect("mxt runs");
    assert!(run.status.success(), "mxt step failed: {}", String::from_utf8_lossy(&run.stderr));
    serde_json::from_str(&std::fs::read_to_string(out).expect("trajectory")).expect("JSON")
}

#[test]
fn step_is_seeded_and_keeps_controls_in_range() {
    let model = smooth_fixture();
    let a = step_json(&model, "7", &tmp("a.json"));
    let b = step_json(&model, "7", &tmp("b.json"));
    let c = step_json(&model, "8", &tmp("c.json"));
    assert_eq!(a, b, "same seed, same trajectory");
    assert_ne!(a["ctrl"], c["ctrl"], "another seed, other controls");
    assert_eq!(a["qpos"].as_array().expect("states").len(), 51);
    assert_eq!(a["ctrl"].as_array().expect("controls").len(), 50);
    // The fixture's motors are ctrllimited to [-1, 1].
    assert!(floats(&a["ctrl"]).iter().all(|c| (-1.0..=1.0).contains(c)));
    let t = floats(&a["time"]);
    assert!((t[50] - 50.0 * 0.005).abs() < 1e-12, "time {}", t[50]);

    let run = mxt().arg("step").arg(&model).args(["--steps", "20"]).output().expect("mxt runs");
    assert!(run.status.success());
    let text = String::from_utf8_lossy(&run.stdout);
    for key in ["steps: 20", "sim time:", "final qpos norm:", "wall time:", "steps/s:"] {
        assert!(text.contains(key), "summary lacks '{key}':\n{text}");
    }
}

#[test]
fn step_simulates_constraints() {
    // The fixture has contacts and joint limits: they are simulated now, without a note.
    let run = mxt().arg("step").arg(fixture()).args(["--steps", "1"]).output().expect("mxt runs");
    assert!(run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!err.contains("no constraint stage"), "{err}");
}

#[test]
fn parity_prints_a_passing_table() {
    let run = mxt().arg("parity").arg(fixture()).args(["--states", "2"]).output().expect("mxt runs");
    let out = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "mxt parity failed:\n{out}\n{}", String::from_utf8_lossy(&run.stderr));
    assert!(out.contains("stage") && out.contains("max rel err"), "{out}");
    for field in ["xpos", "cinert", "qM", "qfrc_bias", "qacc_smooth", "qacc"] {
        assert!(out.lines().any(|l| l.contains(&format!("| {field} ")) && l.trim_end().ends_with("yes")), "no passing {field} row:\n{out}");
    }
    assert!(!out.contains("| NO"), "{out}");
}
