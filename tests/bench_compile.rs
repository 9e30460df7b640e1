//! `mxt bench compile` runs end to end: both sides compile the same models
//! and it prints both timings and their ratio (timings are not asserted).

mod common;

use std::process::Command;

fn mxt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mxt"))
}

#[test]
fn bench_compile_reports_both_sides_and_the_ratio() {
    let python = common::oracle::oracle_python();
    let out = mxt()
        .args(["bench", "compile", "--repeat", "2", "--envs", "ant_reach_2", "centipede_push_3", "--python"])
        .arg(&python)
        .output()
        .expect("mxt runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "mxt bench compile failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("2 procedural environments, 2 timed rounds per side"), "{stdout}");
    assert!(stdout.contains("mxt: compose + MJCF + URDF + MTG"), "{stdout}");
    assert!(stdout.contains(&format!("MuJoCo {}: MjModel.from_xml_string", common::oracle::MUJOCO_VERSION)), "{stdout}");
    let ratio_line =
        stdout.lines().find(|l| l.contains("ratio MuJoCo time / mxt time")).unwrap_or_else(|| panic!("no ratio line:\n{stdout}"));
    let first: f64 = ratio_line
        .split(':')
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("ratio not a number: {ratio_line}"));
    assert!(first.is_finite() && first > 0.0, "{ratio_line}");
}

#[test]
fn bench_compile_errors_name_the_problem() {
    let out = mxt().args(["bench", "compile", "--python", "/nonexistent/python"]).output().expect("mxt runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("/nonexistent/python") && stderr.contains("scripts/test"), "{stderr}");

    let python = common::oracle::oracle_python();
    let out = mxt().args(["bench", "compile", "--envs", "ant_reech_2", "--python"]).arg(&python).output().expect("mxt runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("ant_reech_2"), "{stderr}");
}
