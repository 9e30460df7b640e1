use std::path::PathBuf;

use mxt_compiler::compose::compile_env;

use super::*;
use mxt_env::{episode_seed, Env, EnvConfig};
use mxt_sim::rng::Rng;

fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mxt-record-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn env(name: &str, history: usize) -> Env {
    let scene = compile_env(name).unwrap();
    let mut e = Env::new(&scene, &EnvConfig { history, ..Default::default() }).unwrap();
    e.set_episode_length(4);
    e
}

/// What the test itself saw while recording, to compare with what is read back.
#[derive(Default)]
struct Seen {
    obs: Vec<Vec<f64>>,
    poses: Vec<Vec<Pose>>,
    actions: Vec<Vec<f64>>,
    outcomes: Vec<Outcome>,
    goals: Vec<Vec<Goal>>,
}

/// Records `episodes` episodes of each env with random actions, every
/// episode ending at its time limit with a final frame.
fn record(path: &std::path::Path, envs: &mut [Env], episodes: u64, options: RecordOptions) -> Vec<Seen> {
    let mut rec = Recorder::create(path, &RecordingInfo { policy: "random".into(), seed: 7, mxt_version: String::new() }, options).unwrap();
    let mut seen: Vec<Seen> = envs.iter().map(|_| Seen::default()).collect();
    let mut rng = Rng::new(3);
    for (i, e) in envs.iter_mut().enumerate() {
        assert_eq!(rec.add_env(&EnvInfo::of_env(e, 7)).unwrap(), i);
    }
    for k in 0..episodes {
        for (i, e) in envs.iter_mut().enumerate() {
            let seed = episode_seed(7, i, k);
            e.reset(seed);
            let s = &mut seen[i];
            s.goals.push(env_goals(e));
            rec.begin_episode(i, seed, &env_goals(e)).unwrap();
            loop {
                rec.observe_env(i, e).unwrap();
                s.obs.push(e.obs().to_vec());
                s.poses.push(poses(e.model(), e.data()));
                if e.is_done() {
                    break;
                }
                let a: Vec<f64> = (0..e.action_dim()).map(|_| rng.range(-1.0, 1.0)).collect();
                let step = e.step(&a).unwrap();
                rec.act(i, &a, &Outcome::from(&step)).unwrap();
                s.actions.push(a);
                s.outcomes.push(Outcome::from(&step));
            }
            rec.end_episode(i).unwrap();
        }
    }
    assert_eq!(rec.finish().unwrap(), path);
    seen
}

fn bits(xs: &[f64]) -> Vec<u64> {
    xs.iter().map(|x| x.to_bits()).collect()
}

fn pose_bits(ps: &[Pose]) -> Vec<u64> {
    ps.iter().flat_map(|p| p.pos.iter().chain(&p.quat).map(|x| x.to_bits())).collect()
}

#[test]
fn round_trip_is_bit_exact_for_both_encodings() {
    let dir = tmp_dir("roundtrip");
    for encoding in [ObsEncoding::Base64, ObsEncoding::Json] {
        let path = dir.join(format!("r-{}.mcap", encoding.name()));
        let mut envs = [env("ant_reach_4", 1), env("worm_touch_4", 2)];
        let seen = record(&path, &mut envs, 2, RecordOptions { obs_encoding: encoding, uncompressed: false });
        let r = RolloutReader::open(&path).unwrap();
        assert_eq!(r.recording().policy, "random");
        assert_eq!(r.recording().seed, 7);
        assert_eq!(r.recording().mxt_version, env!("CARGO_PKG_VERSION"));
        assert_eq!(r.envs().len(), 2);
        for (i, e) in envs.iter().enumerate() {
            let info = &r.envs()[i];
            assert_eq!(info, &EnvInfo::of_env(e, 7));
            assert_eq!(mxt_compiler::mtg::Mtg::from_json(&info.mtg_json, "meta").unwrap(), *e.mtg());
            let eps: Vec<&Episode> = r.episodes().filter(|ep| ep.env == i).collect();
            assert_eq!(eps.len(), 2);
            let s = &seen[i];
            let (mut f, mut a) = (0, 0);
            for (k, ep) in eps.iter().enumerate() {
                assert_eq!(ep.index, k as u64);
                assert_eq!(ep.seed, episode_seed(7, i, k as u64));
                assert_eq!(ep.goals, s.goals[k]);
                assert_eq!(ep.steps.len(), 4);
                for (t, st) in ep.steps.iter().enumerate() {
                    assert_eq!(st.step, t as u64);
                    assert_eq!(bits(&st.frame.obs), bits(&s.obs[f]), "env {i} episode {k} step {t}");
                    assert_eq!(pose_bits(&st.frame.poses), pose_bits(&s.poses[f]));
                    assert_eq!(bits(&st.action), bits(&s.actions[a]));
                    assert_eq!(st.outcome, s.outcomes[a]);
                    f += 1;
                    a += 1;
                }
                let last = ep.final_frame.as_ref().expect("final frame");
                assert_eq!(bits(&last.obs), bits(&s.obs[f]));
                assert_eq!(pose_bits(&last.poses), pose_bits(&s.poses[f]));
                f += 1;
                assert!(ep.steps.last().unwrap().outcome.truncated);
            }
            assert_eq!((f, a), (s.obs.len(), s.actions.len()));
        }
        assert_eq!(r.steps().count(), 2 * 2 * 4);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn same_rollout_gives_the_same_bytes_and_base64_is_smaller() {
    let dir = tmp_dir("determinism");
    let files: Vec<Vec<u8>> = [("a", ObsEncoding::Base64), ("b", ObsEncoding::Base64), ("c", ObsEncoding::Json)]
        .iter()
        .map(|(tag, enc)| {
            let path = dir.join(format!("{tag}.mcap"));
            record(&path, &mut [env("ant_reach_4", 1)], 2, RecordOptions { obs_encoding: *enc, uncompressed: true });
            std::fs::read(&path).unwrap()
        })
        .collect();
    assert_eq!(files[0], files[1]);
    assert!(files[0].len() < files[2].len(), "base64 {} bytes, json {}", files[0].len(), files[2].len());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_recorder_dropped_without_finish_leaves_no_file() {
    let dir = tmp_dir("drop");
    let path = dir.join("never.mcap");
    let mut e = env("ant_reach_4", 1);
    {
        let mut rec = Recorder::create(&path, &RecordingInfo::default(), RecordOptions::default()).unwrap();
        let i = rec.add_env(&EnvInfo::of_env(&e, 0)).unwrap();
        rec.begin_episode(i, 0, &env_goals(&e)).unwrap();
        rec.observe_env(i, &e).unwrap();
        let step = e.step(&vec![0.0; e.action_dim()]).unwrap();
        rec.act(i, &vec![0.0; e.action_dim()], &Outcome::from(&step)).unwrap();
        // The temporary exists while recording, under another name.
        assert!(writer::temporary_path(&path).unwrap().exists());
        assert!(!path.exists());
    }
    assert!(!path.exists());
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "the temporary file was removed");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn misuse_is_an_error_naming_env_episode_and_step() {
    let dir = tmp_dir("misuse");
    let e = env("ant_reach_4", 1);
    let mut rec = Recorder::create(&dir.join("m.mcap"), &RecordingInfo::default(), RecordOptions::default()).unwrap();
    let i = rec.add_env(&EnvInfo::of_env(&e, 0)).unwrap();
    let nu = e.action_dim();
    let msg = |r: Result<()>| r.unwrap_err().to_string();
    assert!(msg(rec.observe_env(i, &e)).contains("outside an episode"));
    rec.begin_episode(i, 0, &[]).unwrap();
    assert!(msg(rec.begin_episode(i, 0, &[])).contains("while an episode is open"));
    assert!(msg(rec.act(i, &vec![0.0; nu], &Outcome::default())).contains("before the step's observe"));
    let m = msg(rec.observe(i, &[0.0; 3], &poses(e.model(), e.data())));
    assert!(m.contains("ant_reach_4") && m.contains("episode 0 step 0") && m.contains("observation of 3 values"), "{m}");
    rec.observe_env(i, &e).unwrap();
    assert!(msg(rec.act(i, &[0.0], &Outcome::default())).contains(&format!("{nu} actuators")));
    assert!(msg(rec.begin_episode(5, 0, &[])).contains("environment index 5"));
    let bad_dt = EnvInfo { control_dt: 0.0, ..EnvInfo::of_env(&e, 0) };
    assert!(rec.add_env(&bad_dt).unwrap_err().to_string().contains("control_dt"));
    // finish closes the open episode: its observation is the final frame.
    let path = rec.finish().unwrap();
    let r = RolloutReader::open(&path).unwrap();
    let ep = r.episodes().next().unwrap();
    assert!(ep.steps.is_empty() && ep.final_frame.is_some());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn truncated_and_altered_files_are_errors_not_panics() {
    let dir = tmp_dir("damage");
    let path = dir.join("d.mcap");
    record(&path, &mut [env("ant_reach_4", 1)], 1, RecordOptions::default());
    let good = std::fs::read(&path).unwrap();
    RolloutReader::from_bytes(&good, "d.mcap").unwrap();
    // Every truncation (a killed writer's file, a partial copy).
    for len in 0..good.len() {
        let e = RolloutReader::from_bytes(&good[..len], "d.mcap").unwrap_err().to_string();
        assert!(e.starts_with("d.mcap: "), "{e}");
    }
    let e = RolloutReader::from_bytes(&good[..good.len() - 100], "d.mcap").unwrap_err().to_string();
    assert!(e.contains("truncated"), "{e}");
    // Every single-bit flip of every byte position's lowest and highest bit.
    for i in 0..good.len() {
        for bit in [0x01u8, 0x80] {
            let mut bad = good.clone();
            bad[i] ^= bit;
            let e = RolloutReader::from_bytes(&bad, "d.mcap");
            assert!(e.is_err(), "flipping byte {i} bit {bit:#x} went unnoticed");
        }
    }
    let mut bad = good.clone();
    bad[good.len() / 2] ^= 0x10;
    let e = RolloutReader::from_bytes(&bad, "d.mcap").unwrap_err().to_string();
    assert!(e.contains("CRC mismatch") && e.contains("damaged"), "{e}");
    let e = RolloutReader::open(&dir.join("missing.mcap")).unwrap_err().to_string();
    assert!(e.contains("missing.mcap"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn non_rollout_and_non_mcap_files_are_refused() {
    // A valid MCAP that is not a rollout (no mxt metadata) is refused by name.
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new().compression(None).create(&mut buf).unwrap();
        w.finish().unwrap();
    }
    let e = RolloutReader::from_bytes(buf.get_ref(), "other.mcap").unwrap_err().to_string();
    assert!(e.contains("other.mcap") && e.contains("not an mxt rollout"), "{e}");
    let e = RolloutReader::from_bytes(b"hello world, not an mcap file at all", "x.txt").unwrap_err().to_string();
    assert!(e.contains("not an MCAP file"), "{e}");
}
