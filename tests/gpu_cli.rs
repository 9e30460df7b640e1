//! `--sim gpu` of `mxt forward` and `mxt step`, `--worlds`, and `mxt bench gpu`
//! as a user runs them, on the machine's compute device (Mesa's lavapipe
//! without a GPU: `apt-get install mesa-vulkan-drivers`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use mxt_compiler::{compose, mjcf};
use serde_json::Value;

fn mxt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mxt"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mxt-gpu-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(name)
}

/// ant_reach_4 with `<flag constraint="disable"/>`: constraint-free, so the
/// GPU backend takes it.
fn smooth_ant() -> PathBuf {
    let path = tmp("ant_smooth.xml");
    if !path.exists() {
        let mut scene = compose::compile_env("ant_reach_4").expect("compile");
        scene.option.flags.constraint = false;
        std::fs::write(&path, mjcf::write_mjcf(&scene)).expect("write model");
    }
    path
}

fn ok(run: Output, what: &str) -> Output {
    assert!(run.status.success(), "{what} failed:\n{}\n{}", String::from_utf8_lossy(&run.stdout), String::from_utf8_lossy(&run.stderr));
    run
}

fn step(model: &Path, sim: &str, worlds: &str, steps: &str, out: &Path) -> Vec<u8> {
    let run = mxt()
        .arg("step")
        .arg(model)
        .args(["--sim", sim, "--worlds", worlds, "--steps", steps, "--seed", "5", "--out"])
        .arg(out)
        .output()
        .expect("mxt runs");
    ok(run, &format!("mxt step --sim {sim}"));
    std::fs::read(out).expect("trajectory written")
}

fn floats(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(floats).collect(),
        Value::Number(n) => vec![n.as_f64().expect("f64")],
        other => panic!("not numbers: {other}"),
    }
}

/// max |a - b| / max |b| (b the CPU's, f64).
fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let num = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    num / b.iter().map(|y| y.abs()).fold(1e-12, f64::max)
}

#[test]
fn gpu_step_files_of_equal_seeds_are_byte_identical() {
    let model = smooth_ant();
    let a = step(&model, "gpu", "64", "20", &tmp("gpu_a.json"));
    let b = step(&model, "gpu", "64", "20", &tmp("gpu_b.json"));
    assert!(a == b, "two runs of mxt step --sim gpu --worlds 64 with one seed wrote different files");
    let v: Value = serde_json::from_slice(&a).expect("JSON");
    assert_eq!(v["worlds"], 64);
    assert_eq!(v["sim"], "gpu");
    assert_eq!(v["qpos"].as_array().expect("states").len(), 21);
    assert!(v.get("wall_time").is_none() && v.get("steps_per_s").is_none(), "no timings in the file");
}

#[test]
fn cpu_and_gpu_trajectories_are_close() {
    let model = smooth_ant();
    let cpu: Value = serde_json::from_slice(&step(&model, "cpu", "4", "50", &tmp("cpu4.json"))).expect("JSON");
    let gpu: Value = serde_json::from_slice(&step(&model, "gpu", "4", "50", &tmp("gpu4.json"))).expect("JSON");
    // World 0 draws the same controls on both (f32 on the device).
    assert!(max_rel(&floats(&gpu["ctrl"]), &floats(&cpu["ctrl"])) < 1e-6, "controls differ");
    assert!(max_rel(&floats(&gpu["time"]), &floats(&cpu["time"])) < 1e-6, "time differs");
    // The bounds of gpu/tests/parity.rs over 200 steps (measured: ~1e-6).
    let eq = max_rel(&floats(&gpu["qpos"]), &floats(&cpu["qpos"]));
    let ev = max_rel(&floats(&gpu["qvel"]), &floats(&cpu["qvel"]));
    assert!(eq < 5e-5 && ev < 1e-4, "50 steps: qpos relative error {eq:.3e}, qvel {ev:.3e}");
    // More worlds do not change world 0 (its own control stream).
    let one: Value = serde_json::from_slice(&step(&model, "cpu", "1", "50", &tmp("cpu1.json"))).expect("JSON");
    assert_eq!(one["qpos"], cpu["qpos"]);
}

#[test]
fn gpu_forward_writes_the_cpu_fields() {
    let model = smooth_ant();
    let state = tmp("ant_state.json");
    let qvel: Vec<f64> = (0..14).map(|i| 0.3 * ((i as f64) * 1.7).sin()).collect();
    let ctrl: Vec<f64> = (0..8).map(|i| 0.4 - 0.1 * i as f64).collect();
    std::fs::write(&state, serde_json::json!({"qvel": qvel, "ctrl": ctrl}).to_string()).expect("state");
    let forward = |sim: &str| -> Value {
        let out = tmp(&format!("forward_{sim}.json"));
        let run = mxt().arg("forward").arg(&model).arg("--state").arg(&state).args(["--sim", sim, "--out"]).arg(&out).output();
        ok(run.expect("mxt runs"), &format!("mxt forward --sim {sim}"));
        serde_json::from_str(&std::fs::read_to_string(&out).expect("written")).expect("JSON")
    };
    let (cpu, gpu) = (forward("cpu"), forward("gpu"));
    let keys = |v: &Value| v.as_object().expect("object").keys().cloned().collect::<Vec<_>>();
    assert_eq!(keys(&gpu), keys(&cpu), "same fields");
    for field in ["qpos", "qvel", "ctrl", "xpos", "xquat", "qM", "qfrc_bias", "qfrc_passive", "qfrc_actuator", "qacc_smooth", "qacc"] {
        let e = max_rel(&floats(&gpu[field]), &floats(&cpu[field]));
        assert!(e < 5e-4, "{field}: relative error {e:.3e}");
    }
    assert_eq!(gpu["qM_sparse"]["dof_Madr"], cpu["qM_sparse"]["dof_Madr"]);
    assert_eq!(gpu["contacts"], serde_json::json!([]));
    assert_eq!(gpu["nefc"], 0);

    // --fields keeps only those (and the model's name and sizes).
    let run = mxt().arg("forward").arg(&model).args(["--sim", "gpu", "--fields", "qacc,qpos"]).output().expect("mxt runs");
    let v: Value = serde_json::from_slice(&ok(run, "mxt forward --fields").stdout).expect("JSON");
    let mut got = keys(&v);
    got.sort();
    assert_eq!(got, ["model", "nq", "nu", "nv", "qacc", "qpos"]);
}

#[test]
fn gpu_refusals_and_missing_devices_are_errors() {
    // The ant with the PGS solver: the GPU backend's refusal, as an error.
    let mut scene = compose::compile_env("ant_reach_4").expect("compile");
    scene.option.solver = mxt_compiler::scene::Solver::PGS;
    let pgs = tmp("ant_pgs.xml");
    std::fs::write(&pgs, mjcf::write_mjcf(&scene)).expect("write");
    let run = mxt().arg("step").arg(&pgs).args(["--steps", "1", "--sim", "gpu"]).output().expect("mxt runs");
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert!(err.contains("error: gpu physics: model 'ant_reach_4' uses the PGS solver"), "{err}");

    // No Vulkan driver at all: GpuError::NoDevice's message and its hint.
    let run = mxt()
        .arg("step")
        .arg(smooth_ant())
        .args(["--steps", "1", "--sim", "gpu"])
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .output()
        .expect("mxt runs");
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert!(err.contains("no compute device") && err.contains("mesa-vulkan-drivers"), "{err}");
    assert!(!err.contains("panicked") && !err.contains("internal error"), "{err}");
}

#[test]
fn bench_gpu_prints_rows_refusals_and_peer_failures() {
    // As compiled (contacts, limits), the catalogue runs on the GPU; the
    // division's mixed batch is a row of its own.
    let run = mxt()
        .args(["bench", "gpu", "--envs", "claw_reach_4", "--division", "code_ant_reach_zs_5_train", "--worlds", "8,12"])
        .args(["--steps", "3"])
        .output()
        .expect("mxt runs");
    let out = String::from_utf8_lossy(&ok(run, "mxt bench gpu --division").stdout).to_string();
    assert!(out.contains("code_ant_reach_zs_5_train: mixed batch of 4 environments"), "{out}");
    assert!(!out.contains("refused"), "{out}");
    // 6 rows (claw, the division's 4 ants, the mixed batch) of 2 sizes, each with its rows per world.
    let lines: Vec<&str> = out.lines().filter(|l| l.trim_start().starts_with(|c: char| c.is_ascii_digit()) && l.contains(" + ")).collect();
    assert_eq!(lines.len(), 12, "{out}");
    assert!(lines.iter().all(|l| !l.contains(" n/a ")), "{out}");
    // `--mixed-only`: the division's mixed batch alone, each size's progress on stderr.
    let run = mxt()
        .args(["bench", "gpu", "--division", "code_ant_reach_zs_5_train", "--mixed-only", "--worlds", "8", "--steps", "2"])
        .output()
        .expect("mxt runs");
    let err = String::from_utf8_lossy(&run.stderr).to_string();
    let out = String::from_utf8_lossy(&ok(run, "mxt bench gpu --mixed-only").stdout).to_string();
    let lines: Vec<&str> = out.lines().filter(|l| l.trim_start().starts_with(|c: char| c.is_ascii_digit()) && l.contains(" + ")).collect();
    assert_eq!(lines.len(), 1, "{out}");
    assert!(out.contains("mixed batch of 4 environments"), "{out}");
    assert!(err.contains("measured code_ant_reach_zs_5_train x 8: gpu "), "{err}");
    let run = mxt().args(["bench", "gpu", "--envs", "ant_reach_4", "--mixed-only"]).output().expect("mxt runs");
    assert!(!run.status.success() && String::from_utf8_lossy(&run.stderr).contains("--division"));

    // The peers: MJX (JAX on the CPU in the oracle venv) measures, MuJoCo
    // Warp (not installed there) is an error in the rows, not the end of the run.
    let python = mxt_oracle::client::oracle_python();
    let run = mxt()
        .args(["bench", "gpu", "--envs", "ant_reach_4", "--worlds", "4,8", "--steps", "2"])
        .args(["--json", "--peer-python"])
        .arg(&python)
        .output()
        .expect("mxt runs");
    let v: Value = serde_json::from_slice(&ok(run, "mxt bench gpu --json").stdout).expect("JSON");
    let rows = v["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 1);
    for r in rows {
        let settings = r["envs"][0]["settings"].as_str().expect("settings");
        assert!(settings.starts_with("as compiled"), "{settings}");
        let runs = r["runs"].as_array().expect("runs");
        assert_eq!(runs.iter().map(|m| m["worlds"].as_u64().unwrap()).collect::<Vec<_>>(), [4, 8]);
        for m in runs {
            for key in ["zero_sps", "random_sps", "build_s", "first_step_s"] {
                let x = m[key].as_f64().unwrap_or(f64::NAN);
                assert!(x.is_finite() && x > 0.0, "{key} = {x}");
            }
            assert!(m["cpu"]["random_sps"].as_f64().unwrap() > 0.0);
            assert!(m["device_bytes_per_world"].as_u64().unwrap() > 1000);
            // Contacts as the CPU's; rows a number (the GPU hands them out).
            let ncon = m["contacts_per_world"].as_f64().unwrap();
            assert!(m["rows_per_world"].as_f64().is_some(), "{m}");
            assert_eq!(ncon, m["cpu"]["contacts_per_world"].as_f64().unwrap(), "{m}");
            // Each peer's entry: figures, or why there are none.
            for peer in ["mjx", "warp"] {
                let p = &m[peer];
                match p["error"].as_str() {
                    Some(e) => assert!(!e.is_empty(), "{peer}: {p}"),
                    None => assert!(p["random_sps"].as_f64().is_some_and(|x| x > 0.0), "{peer}: {p}"),
                }
            }
            let warp = m["warp"]["error"].as_str().unwrap_or_default();
            assert!(warp.contains("No module named 'mujoco_warp'") || m["warp"]["random_sps"].is_number(), "{warp}");
        }
    }
}

/// `mxt train-expert --sim gpu`: the training rollouts step on the GPU
/// batch (the evaluation on the CPU) and the run writes its files; a run
/// resumed from its checkpoint on the GPU continues it; `--gpu-runtime`
/// needs `--sim gpu`.
#[test]
fn train_expert_rollouts_run_on_the_gpu() {
    let out = tmp("expert_gpu");
    let _ = std::fs::remove_dir_all(&out);
    let base = ["train-expert", "ant_reach_2", "--sim", "gpu", "--num-envs", "4", "--batch-size", "4", "--minibatches", "1"];
    let run = |steps: &str, resume: bool| {
        let mut c = mxt();
        c.args(base).args(["--steps", steps, "--eval-episodes", "2", "--quiet", "--out"]).arg(&out);
        if resume {
            c.arg("--resume");
        }
        ok(c.output().expect("mxt runs"), "mxt train-expert --sim gpu")
    };
    // One update (4 environments x 5 steps) each: lavapipe steps slowly.
    let first = run("20", false);
    let text = String::from_utf8_lossy(&first.stdout);
    assert!(text.contains("trained ant_reach_2 for 20 env steps"), "{text}");
    for f in ["learning.csv", "expert.mxtppo", "policy.mxtexp"] {
        assert!(out.join(f).exists(), "{f} missing after a GPU run");
    }
    let second = run("40", true);
    let text = String::from_utf8_lossy(&second.stdout);
    assert!(text.contains("for 40 env steps"), "{text}");
    let bad = mxt().args(["train-expert", "ant_reach_2", "--gpu-runtime", "wgpu", "--out"]).arg(&out).output().expect("mxt runs");
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("--gpu-runtime applies to --sim gpu only"));
}

/// PPO's environments over the device task runtime give the learner what
/// they give over the host one: observations, shaped rewards (progress and
/// heading bonuses), episode ends and distances, with fixed goals across
/// auto-resets and after a reseed.
#[test]
fn ppo_environments_on_the_device_task_runtime_match_the_host_ones() {
    use mxt_env::{EnvConfig, EnvTask, VecEnv};
    use mxt_policy::ppo::sim::{SimEnvs, PPO_OBS_CONFIG};
    use mxt_policy::ppo::Envs;
    let scene = compose::compile_env("worm_touch_4").expect("catalogue env");
    let cfg = EnvConfig { obs: PPO_OBS_CONFIG.to_string(), history: 1, frame_skip: 0 };
    let mut task = EnvTask::new(&scene, &cfg).unwrap();
    task.set_episode_length(5);
    let tasks = vec![task; 3];
    let models: Vec<_> = tasks.iter().map(|t| t.model_arc().clone()).collect();
    let shaped = |e: SimEnvs| e.with_progress_reward(50.0).with_heading_reward(40.0).unwrap().with_fixed_goals(true);
    let host = mxt_gpu::GpuPhysics::from_models(models.clone()).unwrap();
    let mut cpu = shaped(SimEnvs::from_batch(Box::new(VecEnv::with_physics(tasks.clone(), Box::new(host), 0).unwrap())).unwrap());
    let device = mxt_gpu::GpuPhysics::from_models(models).unwrap();
    let mut gpu = shaped(SimEnvs::from_batch(Box::new(mxt_gpu_env::GpuVecEnv::new(tasks, device, 0).unwrap())).unwrap());
    let close = |a: &[f64], b: &[f64], tol: f64, what: &str| {
        assert_eq!(a.len(), b.len(), "{what}");
        let e = max_rel(a, b);
        assert!(e <= tol, "{what}: error {e:.2e}");
    };
    close(&gpu.reset(7).unwrap(), &cpu.reset(7).unwrap(), 2e-4, "first observations");
    let mut ends = 0;
    for k in 0..12 {
        let a: Vec<f64> = (0..3 * cpu.action_dim()).map(|j| ((j + 3 * k) as f64 * 0.7).sin()).collect();
        let (c, g) = (cpu.step(&a).unwrap(), gpu.step(&a).unwrap());
        assert_eq!((&c.done, &c.truncated), (&g.done, &g.truncated), "step {k}: episode ends");
        close(&g.obs, &c.obs, 2e-4, &format!("step {k}: observations"));
        close(&g.distance, &c.distance, 1e-4, &format!("step {k}: distances"));
        close(&g.reward, &c.reward, 2e-3, &format!("step {k}: shaped rewards"));
        ends += c.done.iter().filter(|&&d| d).count();
    }
    assert!(ends >= 6, "expected auto-resets within 12 steps of 5-step episodes, saw {ends}");
    close(&gpu.reset(3).unwrap(), &cpu.reset(3).unwrap(), 2e-4, "observations after a reseed");
}

/// `train-expert --division` on the GPU: every environment's expert in its
/// own directory, two processes at a time, division.json with each state;
/// a second call resumes (re-reports finished runs); a time limit already
/// spent starts nothing; a failing child fails the call and is listed.
#[test]
fn train_expert_trains_a_division_on_the_gpu() {
    let out = tmp("division_gpu");
    let _ = std::fs::remove_dir_all(&out);
    let division = "code_ant_reach_zs_5_train";
    let envs: Vec<String> = String::from_utf8(ok(mxt().args(["list", "--division", division]).output().unwrap(), "mxt list").stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(envs.len(), 4, "{envs:?}");
    let base = ["train-expert", "--division", division, "--jobs", "2", "--sim", "gpu", "--num-envs", "4", "--batch-size", "4"];
    let common = ["--minibatches", "1", "--steps", "20", "--eval-episodes", "2"];
    let table = |dir: &Path| -> Value { serde_json::from_slice(&std::fs::read(dir.join("division.json")).unwrap()).unwrap() };
    let run = ok(mxt().args(base).args(common).arg("--out").arg(&out).output().unwrap(), "train-expert --division");
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(text.contains("4 done"), "{text}");
    let t = table(&out);
    for (e, name) in t["environments"].as_array().unwrap().iter().zip(&envs) {
        assert_eq!(e["env"], name.as_str());
        assert_eq!(e["status"], "done", "{e}");
        assert_eq!(e["env_steps"], 20, "{e}");
        assert!(e["final_distance"].as_f64().is_some_and(f64::is_finite), "{e}");
        for f in ["expert.mxtppo", "policy.mxtexp", "learning.csv", "train.log"] {
            assert!(out.join(name).join(f).exists(), "{name}/{f} missing");
        }
    }
    // Resumed: the runs are at --steps, so nothing trains again.
    let again = ok(mxt().args(base).args(common).arg("--out").arg(&out).output().unwrap(), "train-expert --division, again");
    assert!(String::from_utf8_lossy(&again.stdout).contains("4 done"));
    assert_eq!(std::fs::read_to_string(out.join(&envs[0]).join("learning.csv")).unwrap().lines().count(), 2, "one update, not two");

    let late = tmp("division_late");
    let _ = std::fs::remove_dir_all(&late);
    let none = ok(
        mxt().args(base).args(common).args(["--time-limit", "0"]).arg("--out").arg(&late).output().unwrap(),
        "train-expert --division --time-limit 0",
    );
    assert!(String::from_utf8_lossy(&none.stdout).contains("4 waiting"));
    assert!(table(&late)["environments"].as_array().unwrap().iter().all(|e| e["status"] == "waiting"));

    let bad = tmp("division_bad");
    let _ = std::fs::remove_dir_all(&bad);
    let failed = mxt().args(base).args(common).args(["--activation", "nope"]).arg("--out").arg(&bad).output().unwrap();
    assert!(!failed.status.success());
    assert!(String::from_utf8_lossy(&failed.stderr).contains("4 of 4 trainings failed"), "{}", String::from_utf8_lossy(&failed.stderr));
    let e = &table(&bad)["environments"][0];
    assert_eq!(e["status"], "failed");
    assert!(e["error"].as_str().unwrap().contains("activation"), "{e}");
}
