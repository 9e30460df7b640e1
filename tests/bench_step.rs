//! `mxt bench step --quick` runs end to end: every engine's row is there for
//! every scene, with finite positive figures (timings are never asserted).

mod common;

use std::process::Command;

fn mxt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mxt"))
}

const ENVS: [&str; 3] = ["ant_reach_4", "centipede_touch_4", "claw_reach_4"];

fn finite_positive(v: &serde_json::Value, what: &str) -> f64 {
    let x = v.as_f64().unwrap_or_else(|| panic!("{what} is not a number: {v}"));
    assert!(x.is_finite() && x > 0.0, "{what} = {x}");
    x
}

#[test]
fn bench_step_quick_prints_every_row_with_finite_figures() {
    let python = common::oracle::oracle_python();
    let out = mxt().args(["bench", "step", "--quick", "--python"]).arg(&python).output().expect("mxt runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "mxt bench step failed:\n{stdout}\n{stderr}");
    let labels = [
        "mxt step, 1 thread",
        "rollout, 1 thread",
        "mj_step Python loop",
        "multibody, 1 thread",
        "mxt batch of 4, 1 thread(s)",
        "mxt batch of 4, 2 thread(s)",
        "rollout batch of 4, 1 thread(s)",
        "rollout batch of 4, 2 thread(s)",
    ];
    for env in ENVS {
        let start = stdout.find(&format!("\n{env} (")).unwrap_or_else(|| panic!("no table for {env}:\n{stdout}"));
        let section: String = stdout[start + 1..].lines().take_while(|l| !l.is_empty()).collect::<Vec<_>>().join("\n");
        for label in labels {
            let line = section.lines().find(|l| l.contains(label)).unwrap_or_else(|| panic!("{env}: no row {label:?}:\n{section}"));
            // The figures: steps/s and the ratio mxt/this, right after the label.
            let rest = &line[line.find(label).expect("found") + label.len()..];
            let nums: Vec<f64> = rest.split_whitespace().take(2).map(|x| x.parse().unwrap_or(f64::NAN)).collect();
            assert_eq!(nums.len(), 2, "{env}: {line}");
            assert!(nums.iter().all(|x| x.is_finite() && *x > 0.0), "{env}: non-finite figures in {line:?}");
        }
        assert!(section.contains("scaling 1 -> 2 threads"), "{section}");
        assert!(section.contains("instabilities: mxt 0"), "{section}");
    }
}

#[test]
fn bench_step_json_has_every_figure() {
    let python = common::oracle::oracle_python();
    let out = mxt()
        .args([
            "bench",
            "step",
            "--quick",
            "--json",
            "--env",
            "ant_reach_4",
            "--steps",
            "30",
            "--batch",
            "3",
            "--threads",
            "1",
            "2",
            "--python",
        ])
        .arg(&python)
        .output()
        .expect("mxt runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}"));
    assert_eq!(v["steps"], 30);
    let envs = v["envs"].as_array().expect("envs");
    assert_eq!(envs.len(), 1);
    let e = &envs[0];
    assert_eq!(e["env"], "ant_reach_4");
    finite_positive(&e["mxt"]["single_sps"], "mxt single");
    // One world's Data, as `Model::memory_per_world` sizes it: more than its
    // state alone, far less than a dense all-pairs capacity would need.
    let mem = finite_positive(&e["mxt"]["memory_per_world"], "memory per world");
    assert!(mem > 1e3 && mem < 1e8, "memory per world {mem} bytes");
    let batch = e["mxt"]["batch_sps"].as_array().expect("batch");
    assert_eq!(batch.iter().map(|b| b["threads"].as_u64()).collect::<Vec<_>>(), vec![Some(1), Some(2)]);
    for b in batch {
        finite_positive(&b["sps"], "mxt batch");
    }
    assert_eq!(e["mujoco"]["mujoco"], common::oracle::MUJOCO_VERSION);
    assert_eq!(e["mujoco"]["nstep"], 30);
    for k in ["rollout", "loop"] {
        finite_positive(&e["mujoco"][k], k);
    }
    for t in ["1", "2"] {
        finite_positive(&e["mujoco"]["batch"][t], "MuJoCo batch");
    }
    finite_positive(&e["rapier"]["sps"], "rapier");
    assert_eq!(e["rapier"]["finite"], true);
    assert!(e["mxt"]["instabilities"].as_array().expect("list").is_empty(), "{}", e["mxt"]["instabilities"]);
}

#[test]
fn bench_step_rejects_unknown_envs_by_name() {
    let python = common::oracle::oracle_python();
    let out = mxt().args(["bench", "step", "--quick", "--env", "ant_reech_4", "--python"]).arg(&python).output().expect("mxt runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("ant_reech_4"), "{stderr}");
}
