//! `mxt attention`: the heatmaps and numbers of a Transformer checkpoint's
//! attention along a rollout, and clear errors for what has none.

use std::path::{Path, PathBuf};
use std::process::Command;

use mxt_render::Image;

mod common;

use common::{mxt, run_ok, tmp_dir};

fn run_err(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{cmd:?} did not fail cleanly:\n{err}");
    assert!(err.contains("error: ") && !err.contains("internal error") && !err.contains("panicked"), "{cmd:?}:\n{err}");
    err
}

/// A tiny checkpoint of `model` trained two steps on synthetic ant_reach_2 data.
fn checkpoint(dir: &Path, model: &str) -> PathBuf {
    let run = dir.join(model);
    run_ok(
        mxt()
            .args(["train-bc", "--data", "synthetic:ant_reach_2", "--model", model, "--steps", "2", "--batch", "8"])
            .args(["--samples-per-env", "32", "--held-out-per-env", "8", "--eval-every", "0", "--checkpoint-every", "0", "--quiet"])
            .args(match model {
                "mlp" => vec!["--hidden", "16"],
                _ => vec!["--layers", "2", "--heads", "2", "--d-model", "16", "--ffn", "16"],
            })
            .arg("--out")
            .arg(&run),
    );
    run.join("checkpoint.mxtckpt")
}

#[test]
fn draws_every_layer_and_writes_weights_that_are_distributions() {
    let dir = tmp_dir("attention");
    let ckpt = checkpoint(&dir, "transformer-v2");
    let out = dir.join("maps");
    let line =
        run_ok(mxt().args(["attention", "ant_reach_2", "--steps", "12", "--snapshots", "3", "--policy"]).arg(&ckpt).arg("--out").arg(&out));
    assert!(line.contains("12 steps, 2 layers"), "{line}");
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("attention.json")).unwrap()).unwrap();
    let labels: Vec<&str> = report["labels"].as_array().unwrap().iter().map(|l| l.as_str().unwrap()).collect();
    let n = labels.len();
    // mtg_v2 of a 2-leg ant: the torso, two bodies per leg and the goal, a row each, named after their nodes.
    assert_eq!(n, 6, "{labels:?}");
    assert_eq!(labels[0], "torso", "{labels:?}");
    assert!(labels.iter().all(|l| !l.is_empty()), "{labels:?}");
    assert_eq!(report["snapshot_steps"], serde_json::json!([0, 6, 11]));
    let layers = report["layers"].as_array().unwrap();
    assert_eq!(layers.len(), 2);
    for layer in layers {
        assert_eq!(layer["heads"], 2);
        let snaps = layer["snapshots"].as_array().unwrap();
        assert_eq!(snaps.len(), 3);
        for s in snaps {
            let w: Vec<f64> = s.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            assert_eq!(w.len(), n * n);
            // Each query's weights over the real keys sum to one.
            for q in 0..n {
                let sum: f64 = w[q * n..(q + 1) * n].iter().sum();
                assert!((sum - 1.0).abs() < 1e-4 && w.iter().all(|&x| x >= 0.0), "query {q}: {sum}");
            }
        }
        let received = layer["received"].as_array().unwrap();
        assert_eq!(received.len(), 12);
        for r in received {
            let sum: f64 = r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).sum();
            assert!((sum - 1.0).abs() < 1e-4, "{sum}");
        }
    }
    for k in 1..=2 {
        for name in [format!("layer_{k}.png"), format!("layer_{k}_over_time.png")] {
            let img = Image::from_png(&std::fs::read(out.join(&name)).unwrap()).unwrap();
            // Three square panels side by side are wider than tall; heat cells are drawn in colour.
            assert!(img.width > 300 && img.height > 150, "{name}: {}x{}", img.width, img.height);
            let coloured = img.rgb.chunks_exact(3).filter(|p| p[2] > p[1].saturating_add(40) || p[1] > p[0].saturating_add(60)).count();
            assert!(coloured > 500, "{name}: {coloured} coloured pixels");
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn refuses_models_without_attention_and_bad_arguments() {
    let dir = tmp_dir("attention-err");
    let mlp = checkpoint(&dir, "mlp");
    let out = dir.join("maps");
    let e = run_err(mxt().args(["attention", "ant_reach_2", "--steps", "2", "--policy"]).arg(&mlp).arg("--out").arg(&out));
    assert!(e.contains("mlp") && e.contains("Transformer"), "{e}");
    let e = run_err(mxt().args(["attention", "no_such_env", "--policy"]).arg(&mlp).arg("--out").arg(&out));
    assert!(e.contains("no_such_env"), "{e}");
    let e = run_err(mxt().args(["attention", "ant_reach_2", "--policy", "/no/such.mxtckpt", "--out"]).arg(&out));
    assert!(e.contains("/no/such.mxtckpt"), "{e}");
    let e = run_err(mxt().args(["attention", "ant_reach_2", "--snapshots", "0", "--policy"]).arg(&mlp).arg("--out").arg(&out));
    assert!(e.contains("--snapshots"), "{e}");
    assert!(!out.exists());
    std::fs::remove_dir_all(dir).unwrap();
}
