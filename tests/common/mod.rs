//! Shared helpers of the integration tests (`mod common;` in each test file).
//! The oracle client is mxt-oracle's, the same one `mxt parity` uses.
#![allow(dead_code, unused_imports)]

pub use mxt_oracle::client as oracle;

pub use oracle::{Contact, Efc, Field, Fields, Model, Oracle};

use std::path::PathBuf;
use std::process::Command;

use mxt_sim::rng::Rng;

/// The `mxt` program of this build.
pub fn mxt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mxt"))
}

/// A fresh, empty temporary directory for this test process and `tag`.
pub fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mxt-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `cmd`, which must succeed; its stdout.
pub fn run_ok(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{cmd:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Seeded controls for one step: uniform in each actuator's `ctrlrange`,
/// in [-1, 1] where it has none.
pub fn controls(m: &mxt_sim::Model, rng: &mut Rng) -> Vec<f64> {
    (0..m.nu)
        .map(|i| {
            let (lo, hi) =
                if m.actuator_ctrllimited[i] { (m.actuator_ctrlrange[2 * i], m.actuator_ctrlrange[2 * i + 1]) } else { (-1.0, 1.0) };
            rng.range(lo, hi)
        })
        .collect()
}

/// Largest absolute difference of two equally long arrays.
pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The folder of the oracle venv's Python package `module` (e.g.
/// `dm_control`, `gymnasium`): their models are test inputs read in place.
pub fn package_dir(module: &str) -> std::path::PathBuf {
    let python = oracle::find_python().unwrap_or_else(|e| panic!("{e}"));
    let out = std::process::Command::new(&python)
        .args(["-c", &format!("import os, {module}; print(os.path.dirname({module}.__file__))")])
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", python.display()));
    assert!(out.status.success(), "{module} is not installed in the oracle venv: {}", String::from_utf8_lossy(&out.stderr));
    std::path::PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

/// Worst error per (stage, field) over several checks.
#[derive(Default)]
pub struct Worst {
    pub rows: std::collections::BTreeMap<(&'static str, &'static str), (f64, String)>,
}

impl Worst {
    pub fn add(&mut self, rows: &[mxt_oracle::parity::Row], what: &str) {
        for r in rows {
            let e = self.rows.entry((r.stage, r.field)).or_insert((0.0, String::new()));
            if r.max_rel_err > e.0 || r.max_rel_err.is_nan() {
                *e = (r.max_rel_err, what.to_string());
            }
        }
    }

    pub fn get(&self, stage: &str, field: &str) -> Option<f64> {
        self.rows.iter().find(|((s, f), _)| *s == stage && *f == field).map(|(_, (e, _))| *e)
    }

    /// Prints the table and fails on any row above `tol`.
    pub fn check(&self, title: &str, tol: f64) {
        println!("{title}: stage | field | max rel err | worst case");
        let mut bad = Vec::new();
        for ((stage, field), (e, what)) in &self.rows {
            println!("  {stage:<20} | {field:<18} | {e:9.2e} | {what}");
            if e.is_nan() || *e > tol {
                bad.push(format!("{stage}/{field}: {e:.3e} ({what})"));
            }
        }
        assert!(bad.is_empty(), "{title}: fields above {tol:e}:\n  {}", bad.join("\n  "));
    }
}
