//! Every command on hostile input, as a user would hand it over: deep
//! nesting, huge sizes, NaN and infinities, random bytes, truncated files,
//! dangling references, absurd `<size>` values, corrupt checkpoints, datasets
//! and presets, bad arguments. Each run must end with exit code 0, or 1 with
//! `error:` and a message; never a panic, an abort, a signal or a hang.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Longer than any case takes in a debug build; a run past it is a hang.
const LIMIT: Duration = Duration::from_secs(120);

fn tmp() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mxt-hostile-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write case");
    p
}

/// Runs `mxt args` and checks how it ended; returns its exit code and stderr.
fn survives(case: &str, args: &[&str]) -> (i32, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mxt"))
        .args(args)
        .current_dir(tmp())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start mxt");
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if start.elapsed() > LIMIT {
            let _ = child.kill();
            panic!("{case}: mxt {args:?} still running after {LIMIT:?} (a hang)");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    if let Some(mut s) = child.stderr.take() {
        use std::io::Read;
        let _ = s.read_to_string(&mut err);
    }
    assert!(!err.contains("panicked"), "{case}: mxt {args:?} panicked:\n{err}");
    match status.code() {
        Some(0) => (0, err),
        Some(1) => {
            assert!(
                err.lines().any(|l| l.starts_with("error:") && l.len() > "error: ".len()),
                "{case}: exit 1 without an `error:` message:\n{err}"
            );
            (1, err)
        }
        other => panic!("{case}: mxt {args:?} ended with {other:?} (signal or abort):\n{err}"),
    }
}

/// Deterministic bytes (splitmix64).
fn noise(seed: u64, n: usize) -> Vec<u8> {
    let mut z = seed;
    (0..n)
        .map(|_| {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (x ^ (x >> 31)) as u8
        })
        .collect()
}

const GOOD: &str = r#"<mujoco model="good">
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="torso" pos="0 0 1">
      <joint name="root" type="free"/>
      <geom type="sphere" size="0.2"/>
      <body name="leg" pos="0.2 0 0">
        <joint name="hip" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="hip" gear="50" ctrlrange="-1 1"/></actuator>
</mujoco>
"#;

/// Hostile MJCF files, by case name.
fn models(dir: &Path) -> Vec<(String, PathBuf)> {
    let mut out: Vec<(String, String)> = Vec::new();
    let mut deep = String::from("<mujoco><worldbody>");
    for i in 0..20_000 {
        let _ = write!(deep, "<body name=\"b{i}\"><geom size=\"0.1\"/>");
    }
    deep += &"</body>".repeat(20_000);
    deep += "</worldbody></mujoco>";
    out.push(("bodies 20,000 deep".into(), deep));
    let mut defaults = String::from("<mujoco><default>");
    for i in 0..5_000 {
        let _ = write!(defaults, "<default class=\"c{i}\">");
    }
    defaults += &"</default>".repeat(5_000);
    defaults += "</default><worldbody><geom size=\"1\"/></worldbody></mujoco>";
    out.push(("defaults 5,000 deep".into(), defaults));
    let mut wide = String::from("<mujoco><worldbody>");
    for i in 0..10_000 {
        // A 100 x 100 grid, 0.3 apart: big, but no box overlaps another
        // (a pile of them is the solver's business, not the reader's).
        let _ = write!(
            wide,
            "<body name=\"w{i}\" pos=\"{:.1} {:.1} 1\"><freejoint/><geom type=\"box\" size=\"0.1 0.1 0.1\"/></body>",
            (i % 100) as f64 * 0.3,
            (i / 100) as f64 * 0.3
        );
    }
    wide += "</worldbody></mujoco>";
    out.push(("10,000 free boxes".into(), wide));
    for bad in ["nan", "inf", "-inf", "1e308", "-1e400"] {
        out.push((format!("size {bad}"), GOOD.replace("size=\"0.2\"", &format!("size=\"{bad}\""))));
        out.push((format!("pos {bad}"), GOOD.replace("pos=\"0 0 1\"", &format!("pos=\"0 {bad} 1\""))));
        out.push((format!("gear {bad}"), GOOD.replace("gear=\"50\"", &format!("gear=\"{bad}\""))));
    }
    out.push(("timestep nan".into(), GOOD.replace("<worldbody>", "<option timestep=\"nan\"/><worldbody>")));
    out.push(("dangling joint".into(), GOOD.replace("joint=\"hip\"", "joint=\"knee\"")));
    out.push(("dangling class".into(), GOOD.replace("<geom type=\"sphere\"", "<geom class=\"nope\" type=\"sphere\"")));
    out.push((
        "dangling exclude".into(),
        GOOD.replace("</worldbody>", "</worldbody><contact><exclude body1=\"torso\" body2=\"arm\"/></contact>"),
    ));
    out.push((
        "dangling pair".into(),
        GOOD.replace("</worldbody>", "</worldbody><contact><pair geom1=\"floor\" geom2=\"nope\"/></contact>"),
    ));
    out.push(("dangling mesh".into(), GOOD.replace("type=\"sphere\" size=\"0.2\"", "type=\"mesh\" mesh=\"nope\"")));
    for size in
        ["nconmax=\"-5\"", "njmax=\"1e30\"", "memory=\"999999T\"", "memory=\"-1\"", "nconmax=\"abc\"", "njmax=\"99999999999999999999\""]
    {
        out.push((format!("<size {size}>"), GOOD.replace("<worldbody>", &format!("<size {size}/><worldbody>"))));
    }
    out.push(("duplicate names".into(), GOOD.replace("name=\"leg\"", "name=\"torso\"")));
    out.push(("empty".into(), String::new()));
    out.push(("not xml".into(), "this is not MJCF".into()));
    out.push(("unclosed".into(), "<mujoco><worldbody><body>".into()));
    for k in [1, 7, 40, 123, 300, 517] {
        out.push((format!("truncated at {k}"), GOOD[..k.min(GOOD.len())].to_string()));
    }
    let mut cases: Vec<(String, PathBuf)> =
        out.into_iter().enumerate().map(|(i, (name, xml))| (name, write(dir, &format!("model{i}.xml"), xml))).collect();
    cases.push(("random bytes".into(), write(dir, "noise.xml", noise(7, 4096))));
    let mut utf16 = vec![0xFF, 0xFE];
    utf16.extend(GOOD.encode_utf16().flat_map(|u| u.to_le_bytes()));
    cases.push(("UTF-16".into(), write(dir, "utf16.xml", utf16)));
    cases.push(("missing file".into(), dir.join("no-such-model.xml")));
    cases.push(("a directory".into(), dir.to_path_buf()));
    cases
}

#[test]
fn model_commands_survive_hostile_models() {
    let dir = tmp();
    let out = dir.join("out");
    let out = out.to_str().expect("utf-8 temp path");
    for (case, path) in models(&dir) {
        let p = path.to_str().expect("utf-8 temp path");
        survives(&case, &["import", p, "--out", out]);
        survives(&case, &["import-unimal", p, "--out", out]);
        survives(&case, &["forward", p]);
        survives(&case, &["step", p, "--steps", "3"]);
        // The GPU simulator: refusals and device errors are errors too.
        survives(&case, &["forward", p, "--sim", "gpu"]);
        survives(&case, &["step", p, "--steps", "3", "--sim", "gpu", "--worlds", "3"]);
    }
    // The good model itself works, so the cases above fail for their own reason.
    let good = write(&dir, "good.xml", GOOD);
    let g = good.to_str().expect("utf-8");
    for cmd in [&["step", g, "--steps", "3"][..], &["forward", g][..], &["import", g, "--out", out][..]] {
        let (code, err) = survives("good", cmd);
        assert_eq!(code, 0, "mxt {cmd:?} on the good model failed:\n{err}");
    }
    // 10,000 free boxes (MuJoCo loads and steps them): the collision table
    // goes to broadphase mode, the rows are row-sparse and Newton forms no
    // dense nv x nv Hessian, so one step runs.
    let (code, err) = survives("10,000 free boxes", &["step", models(&dir)[2].1.to_str().expect("utf-8"), "--steps", "1"]);
    assert_eq!(code, 0, "10,000 free boxes must step:\n{err}");
    // Bad batch sizes and simulator flags: errors that say which flag.
    // The good model has contacts and limits: the GPU backend runs it.
    let (code, err) = survives("gpu step", &["step", g, "--steps", "1", "--sim", "gpu"]);
    assert_eq!(code, 0, "mxt step --sim gpu on the good model failed:\n{err}");
    let bad: [(&str, &[&str], &str); 7] = [
        ("zero worlds", &["--worlds", "0"], "--worlds must be at least 1"),
        ("absurd worlds", &["--worlds", "100000000000"], "--worlds 100000000000"),
        ("worlds beyond memory", &["--worlds", "60000000"], "of host memory"),
        ("negative worlds", &["--worlds", "-3"], "'-3'"),
        ("unknown simulator", &["--sim", "tpu"], "--sim"),
        ("runtime without gpu", &["--gpu-runtime", "wgpu"], "--gpu-runtime applies to --sim gpu"),
        ("gpu worlds zero", &["--sim", "gpu", "--worlds", "0"], "--worlds must be at least 1"),
    ];
    for (case, flags, says) in bad {
        let mut args = vec!["step", g, "--steps", "1"];
        args.extend_from_slice(flags);
        let (code, err) = survives(case, &args);
        assert!(code == 1 && err.contains(says), "{case}: mxt {args:?} should fail saying {says:?}:\n{err}");
    }
    let (code, err) = survives("forward unknown field", &["forward", g, "--fields", "qpos,nope"]);
    assert!(code == 1 && err.contains("unknown field 'nope'"), "{err}");
}

#[test]
fn forward_survives_hostile_states() {
    let dir = tmp();
    let good = write(&dir, "good-state.xml", GOOD);
    let g = good.to_str().expect("utf-8");
    let states = [
        ("nan qpos", r#"{"qpos": [NaN, 0, 1, 1, 0, 0, 0, 0]}"#.to_string()),
        ("string nan", r#"{"qpos": ["NaN", 0, 1, 1, 0, 0, 0, 0]}"#.to_string()),
        ("huge qvel", r#"{"qvel": [1e308, 1e308, 1e308, 1e308, 1e308, 1e308, 1e308]}"#.to_string()),
        ("short qpos", r#"{"qpos": [0]}"#.to_string()),
        ("long ctrl", format!("{{\"ctrl\": [{}]}}", vec!["1"; 10_000].join(","))),
        ("wrong type", r#"{"qpos": "zero"}"#.to_string()),
        ("not json", "qpos = 0".to_string()),
        ("empty", String::new()),
        ("array", "[1, 2, 3]".to_string()),
    ];
    for (i, (case, text)) in states.iter().enumerate() {
        let s = write(&dir, &format!("state{i}.json"), text);
        survives(case, &["forward", g, "--state", s.to_str().expect("utf-8")]);
    }
}

#[test]
fn training_and_data_commands_survive_corrupt_files() {
    let dir = tmp();
    let out = dir.join("out-train");
    let o = out.to_str().expect("utf-8");
    let noise_file = write(&dir, "noise.bin", noise(11, 10_000));
    let n = noise_file.to_str().expect("utf-8");
    let empty = write(&dir, "empty.bin", []);
    let e = empty.to_str().expect("utf-8");
    let mcap_head = write(&dir, "trunc.mcap", b"\x89MCAP0\r\n\x01\x02\x03");
    let t = mcap_head.to_str().expect("utf-8");
    let preset = write(&dir, "bad.toml", "[[stage]]\nname = 3\nenvs = [\"ant_reach_9\"]\n");
    let p = preset.to_str().expect("utf-8");
    let bad_run = dir.join("bad-run");
    std::fs::create_dir_all(&bad_run).unwrap();
    write(&bad_run, "learning.csv", "update,env_steps\n1,x,3\n");
    let r = bad_run.to_str().expect("utf-8");
    let d = dir.to_str().expect("utf-8");
    let runs: Vec<(&str, Vec<&str>)> = vec![
        ("plot missing dir", vec!["plot", "no-such-run"]),
        ("plot dir without csv", vec!["plot", d]),
        ("plot corrupt csv", vec!["plot", r]),
        ("unknown env", vec!["compile", "ant_reech_3", "--out", o]),
        ("no env", vec!["compile", "--out", o]),
        ("unknown division", vec!["list", "--division", "nope"]),
        ("rollout unknown env", vec!["rollout", "nope_reach_3", "--out", o]),
        ("rollout corrupt policy", vec!["rollout", "ant_reach_2", "--policy", n, "--out", o]),
        ("rollout zero episodes", vec!["rollout", "ant_reach_2", "--episodes", "0", "--out", o]),
        ("eval corrupt policy", vec!["eval", "--envs", "ant_reach_2", "--policy", n]),
        ("eval empty policy", vec!["eval", "--envs", "ant_reach_2", "--policy", e]),
        ("eval unknown division", vec!["eval", "--division", "nope", "--policy", "zero"]),
        ("train-bc noise data", vec!["train-bc", "--data", n, "--out", o, "--steps", "1"]),
        ("train-bc truncated mcap", vec!["train-bc", "--data", t, "--out", o, "--steps", "1"]),
        ("train-bc missing data", vec!["train-bc", "--data", "no-such.mcap", "--out", o, "--steps", "1"]),
        ("train-bc bad model", vec!["train-bc", "--data", t, "--model", "nope", "--out", o]),
        ("train-bc noise init", vec!["train-bc", "--data", "synthetic:ant_reach_2", "--init", n, "--out", o, "--steps", "1"]),
        (
            "train-bc missing init",
            vec!["train-bc", "--data", "synthetic:ant_reach_2", "--init", "no-such.mxtckpt", "--out", o, "--steps", "1"],
        ),
        ("train-bc zero rows", vec!["train-bc", "--data", "synthetic:ant_reach_2", "--max-rows", "0", "--out", o, "--steps", "1"]),
        ("train-expert unknown env", vec!["train-expert", "nope_reach_3", "--out", o]),
        ("train-expert bad preset", vec!["train-expert", "ant_reach_2", "--preset", "nope", "--out", o]),
        ("train-expert unknown division", vec!["train-expert", "--division", "nope", "--out", o]),
        ("train-expert no env", vec!["train-expert", "--out", o]),
        ("train-expert env and division", vec!["train-expert", "ant_reach_2", "--division", "morph_test", "--out", o]),
        ("train-expert zero jobs", vec!["train-expert", "--division", "morph_test", "--jobs", "0", "--out", o]),
        ("collect missing experts", vec!["collect", "--envs", "ant_reach_2", "--experts", "no-such-dir", "--out", o]),
        ("collect corrupt expert", vec!["collect", "--envs", "ant_reach_2", "--experts", n, "--out", o]),
        ("pipeline bad preset", vec!["pipeline", "--preset", p, "--out", o]),
        ("pipeline noise preset", vec!["pipeline", "--preset", n, "--out", o]),
        ("pipeline unknown preset", vec!["pipeline", "--preset", "nope"]),
        ("bad number", vec!["step", "model.xml", "--steps", "many"]),
        ("gpu bench unknown env", vec!["bench", "gpu", "--envs", "nope_reach_3", "--worlds", "8"]),
        ("gpu bench no envs", vec!["bench", "gpu", "--worlds", "8"]),
        ("gpu bench unknown division", vec!["bench", "gpu", "--division", "nope"]),
        ("gpu bench zero worlds", vec!["bench", "gpu", "--envs", "ant_reach_4", "--worlds", "0"]),
        ("gpu bench bad worlds", vec!["bench", "gpu", "--envs", "ant_reach_4", "--worlds", "8,,x"]),
        ("gpu bench zero steps", vec!["bench", "gpu", "--envs", "ant_reach_4", "--worlds", "8", "--steps", "0"]),
        (
            "gpu bench absurd worlds",
            vec!["bench", "gpu", "--envs", "ant_reach_4", "--worlds", "100000000000", "--if-refused", "disable-constraints"],
        ),
        ("gpu bench missing python", vec!["bench", "gpu", "--envs", "ant_reach_4", "--worlds", "8", "--peer-python", "no-such-python"]),
        ("gpu bench bad runtime", vec!["bench", "gpu", "--envs", "ant_reach_4", "--gpu-runtime", "metal"]),
        ("ppo-update bench zero updates", vec!["bench", "ppo-update", "--updates", "0", "--backends", "ndarray"]),
        ("ppo-update bench unknown preset", vec!["bench", "ppo-update", "--preset", "tpu", "--backends", "ndarray"]),
        ("ppo-update bench unknown env", vec!["bench", "ppo-update", "--env", "nope_reach_3", "--backends", "ndarray"]),
        ("ppo-update bench unknown backend", vec!["bench", "ppo-update", "--backends", "torch"]),
        ("unknown flag", vec!["eval", "--frobnicate"]),
        ("unknown command", vec!["frobnicate"]),
    ];
    for (case, args) in runs {
        survives(case, &args);
    }
}
