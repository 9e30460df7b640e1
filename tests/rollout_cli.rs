//! `mxt rollout`: killed mid-way it leaves no file under the final name; its
//! files train a policy with `mxt train-bc --data mcap:DIR`, and that
//! checkpoint drives a rollout again.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use mxt_record::RolloutReader;

mod common;

use common::{mxt, run_ok, tmp_dir};

fn run_err(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap();
    assert!(!o.status.success(), "{cmd:?} succeeded");
    String::from_utf8(o.stderr).unwrap()
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn a_killed_rollout_leaves_no_file_under_the_final_name() {
    let dir = tmp_dir("rollout-kill");
    let out = dir.join("killed.mcap");
    // Far more episodes than the test waits for.
    let mut child =
        mxt().args(["rollout", "ant_reach_4", "--policy", "random", "--episodes", "100000", "--out"]).arg(&out).spawn().unwrap();
    let start = Instant::now();
    // Recording has begun once the temporary file holds more than the header.
    let tmp = dir.join(format!("killed.mcap.tmp.{}", child.id()));
    while std::fs::metadata(&tmp).map_or(true, |m| m.len() < 1024) {
        assert!(child.try_wait().unwrap().is_none(), "mxt rollout ended before it was killed");
        assert!(start.elapsed() < Duration::from_secs(300), "no recording appeared at {}", tmp.display());
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!out.exists(), "a killed writer left {}", out.display());
    // Only its temporary remains, and that is no readable rollout.
    assert_eq!(names_in(&dir), [tmp.file_name().unwrap().to_string_lossy().into_owned()]);
    let e = RolloutReader::open(&tmp).unwrap_err().to_string();
    assert!(e.contains("truncated"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn rollout_refuses_bad_arguments_by_name() {
    let dir = tmp_dir("rollout-bad");
    let out = dir.join("x.mcap");
    let e = run_err(mxt().args(["rollout", "ant_reach_44", "--out"]).arg(&out));
    assert!(e.contains("unknown environment 'ant_reach_44'"), "{e}");
    let e = run_err(mxt().args(["rollout", "ant_reach_4", "--policy", "/no/such/ckpt", "--out"]).arg(&out));
    assert!(e.contains("/no/such/ckpt") && e.contains("zero, random"), "{e}");
    let e = run_err(mxt().args(["rollout", "ant_reach_4", "--obs-encoding", "xml", "--out"]).arg(&out));
    assert!(e.contains("--obs-encoding 'xml'"), "{e}");
    let e = run_err(mxt().args(["rollout", "ant_reach_4", "--obs", "mtg_v9", "--out"]).arg(&out));
    assert!(e.contains("mtg_v9"), "{e}");
    assert!(names_in(&dir).is_empty(), "{:?}", names_in(&dir));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn train_bc_learns_from_rollouts_and_its_checkpoint_rolls_out() {
    let dir = tmp_dir("rollout-bc");
    let data = dir.join("data");
    for (env, seed) in [("ant_reach_4", "1"), ("worm_touch_4", "2")] {
        let line = run_ok(
            mxt()
                .args(["rollout", env, "--policy", "random", "--episodes", "3", "--episode-length", "6", "--seed", seed, "--out"])
                .arg(data.join(format!("{env}.mcap"))),
        );
        assert!(line.contains("recorded 3 episodes of 1 environments (18 steps"), "{line}");
    }
    let run = dir.join("run");
    let line = run_ok(
        mxt()
            .args(["train-bc", "--data"])
            .arg(format!("mcap:{}", data.display()))
            .args(["--model", "mlp", "--hidden", "16", "--steps", "4", "--batch", "8", "--eval-every", "0", "--checkpoint-every", "0"])
            .args(["--held-out-per-env", "6", "--quiet", "--out"])
            .arg(&run),
    );
    assert!(line.contains("to step 4"), "{line}");
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap();
    // Per environment one held-out episode of 6 steps, each scored on its actuated rows.
    let actuated: usize = ["ant_reach_4", "worm_touch_4"]
        .iter()
        .map(|e| RolloutReader::open(&data.join(format!("{e}.mcap"))).unwrap().envs()[0].action_dim)
        .sum();
    assert_eq!(summary["held_out"]["rows"].as_u64(), Some(6 * actuated as u64), "{summary}");
    let out = dir.join("policy.mcap");
    let ckpt = run.join("checkpoint.mxtckpt");
    run_ok(
        mxt().args(["rollout", "worm_touch_4", "--episodes", "1", "--episode-length", "3", "--policy"]).arg(&ckpt).arg("--out").arg(&out),
    );
    let r = RolloutReader::open(&out).unwrap();
    assert_eq!(r.recording().policy, ckpt.display().to_string());
    let steps: Vec<_> = r.steps().collect();
    assert_eq!(steps.len(), 3);
    assert!(steps.iter().all(|(_, s)| s.action.iter().all(|a| a.is_finite())));
    // A policy is not the zero policy: it acts on what it sees.
    assert!(steps.iter().any(|(_, s)| s.action.iter().any(|&a| a != 0.0)));
    std::fs::remove_dir_all(dir).unwrap();
}
