//! Rollout files written by `mxt rollout` are read by the reference `mcap`
//! Python package (as Foxglove and other tools would read them): every CRC,
//! schema and message checks out, and the values it decodes are the bits that
//! mxt's own reader returns.

mod common;

use std::path::PathBuf;
use std::process::Command;

use mxt_record::RolloutReader;
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mxt-mcap-python-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn rollout(out: &std::path::Path, encoding: &str) {
    let o = Command::new(env!("CARGO_BIN_EXE_mxt"))
        .args(["rollout", "ant_reach_4", "worm_touch_4", "--policy", "random", "--episodes", "2", "--episode-length", "5"])
        .args(["--seed", "11", "--obs-encoding", encoding, "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "mxt rollout failed: {}", String::from_utf8_lossy(&o.stderr));
}

fn python_read(path: &std::path::Path) -> Value {
    let python = common::oracle::oracle_python();
    let script = common::oracle::repo_root().join("oracle/python/read_rollout.py");
    let o = Command::new(&python).arg(&script).arg(path).output().unwrap();
    assert!(o.status.success(), "read_rollout.py failed: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn f64s(v: &Value) -> Vec<u64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap().to_bits()).collect()
}

#[test]
fn python_mcap_reads_every_channel_of_an_mxt_rollout() {
    for encoding in ["base64", "json"] {
        let path = tmp(&format!("py-{encoding}.mcap"));
        rollout(&path, encoding);
        let py = python_read(&path);
        let ours = RolloutReader::open(&path).unwrap();
        let episodes = ours.episodes().count() as u64;
        let steps = ours.steps().count() as u64;
        let frames = steps + ours.episodes().filter(|e| e.final_frame.is_some()).count() as u64;
        assert_eq!((episodes, steps, frames), (4, 20, 24));
        let expected = [("/goal", episodes), ("/poses", frames), ("/observation", frames), ("/action", steps), ("/reward", steps)];
        for (topic, n) in expected {
            assert_eq!(py["counts"][topic].as_u64(), Some(n), "{topic}: {}", py["counts"]);
            assert_eq!(py["summary_counts"][topic].as_u64(), Some(n), "{topic} in the summary statistics");
        }
        assert_eq!(py["schemas"]["/poses"][0], "foxglove.FrameTransforms");
        assert_eq!(py["schemas"]["/reward"][1], "jsonschema");
        let rec = &py["metadata"]["mxt.recording"];
        assert_eq!(rec.as_array().unwrap().len(), 1);
        assert_eq!(rec[0]["policy"], "random");
        assert_eq!(rec[0]["seed"], "11");
        assert_eq!(rec[0]["format"], "mxt-rollout");
        let env_meta = py["metadata"]["mxt.env"].as_array().unwrap();
        assert_eq!(env_meta.iter().map(|e| e["env"].as_str().unwrap()).collect::<Vec<_>>(), ["ant_reach_4", "worm_touch_4"]);
        assert!(py["library"].as_str().unwrap().starts_with("mxt/"));
        for (i, info) in ours.envs().iter().enumerate() {
            let first = &py["first"][&info.name];
            let ep = ours.episodes().find(|e| e.env == i).unwrap();
            let st = &ep.steps[0];
            assert_eq!(f64s(&first["obs"]), st.frame.obs.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), "{}", info.name);
            let p = st.frame.poses[0];
            assert_eq!(f64s(&first["pose"]), p.pos.iter().chain(&p.quat).map(|x| x.to_bits()).collect::<Vec<_>>());
            assert_eq!(f64s(&first["action"]), st.action.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
            assert_eq!(first["reward"].as_f64().unwrap().to_bits(), st.outcome.reward.to_bits());
        }
    }
}
