//! `forward` and `step` of the compiled `ant_reach_4` scene with contacts and
//! limits off (the smooth dynamics alone), with MuJoCo timed on the same
//! MJCF in the same run, through the oracle Python (`$MXT_ORACLE_PYTHON`, else
//! `.venv/bin/python` at the repository root): `mujoco.rollout` for steps
//! when it exists, a Python `mj_step` loop otherwise, and an `mj_forward` loop.
//! The ratios printed at the end compare like with like (best of 5 rounds of
//! the same number of calls); criterion's own report comes first.
//!
//! Criterion also times `step` of the contact scenes (ant, centipede and claw
//! with the scene's own flags: contacts and limits as compiled) and a
//! [`CpuPhysics`] batch of 32 ant environments on 1 and 2 rayon threads.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use criterion::{black_box, Criterion};
use mxt_compiler::mjcf::write_mjcf;
use mxt_compiler::scene::Scene;
use mxt_sim::physics::Physics;
use mxt_sim::rng::Rng;
use mxt_sim::{CpuPhysics, Data, Model};

const ENV: &str = "ant_reach_4";
const CALLS: usize = 20_000;
const ROUNDS: usize = 5;

fn scene() -> Scene {
    let mut s = mxt_compiler::compose::compile_env(ENV).expect("ant_reach_4 compiles");
    s.option.flags.contact = false;
    s.option.flags.limit = false;
    s
}

/// A moving state: random joint angles, velocities and controls.
fn start(m: &Model) -> Data {
    let mut d = Data::new(m);
    let mut rng = Rng::new(1);
    let mut s = mxt_oracle::parity::random_state(m, &mut rng);
    s.scale_inputs(0.3, 1.0);
    s.qfrc_applied.fill(0.0);
    s.xfrc_applied.fill(0.0);
    s.apply(&mut d);
    d
}

fn criterion_benches(c: &mut Criterion, m: &Model) {
    let mut d = start(m);
    c.bench_function("mxt forward ant_reach_4", |b| b.iter(|| mxt_sim::forward(black_box(m), &mut d)));
    let mut d = start(m);
    let d0 = d.clone();
    let mut n = 0;
    c.bench_function("mxt step ant_reach_4", |b| {
        b.iter(|| {
            // Restart now and then so the state stays near the start.
            n += 1;
            if n % 1000 == 0 {
                d.clone_from(&d0);
            }
            mxt_sim::step(black_box(m), &mut d)
        })
    });
}

/// The catalogue scenes with contacts, as compiled.
const CONTACT_ENVS: [&str; 3] = ["ant_reach_4", "centipede_touch_4", "claw_reach_4"];

/// Steps from the reference state under random controls in [-1, 1],
/// restarting every `RESTART` steps so that the state stays typical.
const RESTART: usize = 500;

fn contact_benches(c: &mut Criterion) {
    for env in CONTACT_ENVS {
        let scene = mxt_compiler::compose::compile_env(env).expect("catalogue scene compiles");
        let m = Model::from_scene(&scene).expect("model builds");
        let mut d = Data::new(&m);
        let mut rng = Rng::new(2);
        let ctrl: Vec<f64> = (0..m.nu * RESTART).map(|_| rng.range(-1.0, 1.0)).collect();
        let mut k = 0;
        c.bench_function(&format!("mxt step {env} (scene flags)"), |b| {
            b.iter(|| {
                if k == RESTART {
                    k = 0;
                    d.reset(&m);
                }
                d.ctrl.copy_from_slice(&ctrl[k * m.nu..(k + 1) * m.nu]);
                k += 1;
                mxt_sim::step_checked(black_box(&m), &mut d)
            })
        });
    }
}

fn batch_benches(c: &mut Criterion, m: &Model) {
    const N: usize = 32;
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("rayon pool");
        let mut b = CpuPhysics::new(std::sync::Arc::new(m.clone()), N).expect("batch");
        let d0 = start(m);
        for d in b.data_mut() {
            d.clone_from(&d0);
        }
        let mut n = 0;
        // One iteration = 10 steps of each of the N environments.
        c.bench_function(&format!("mxt batch {N} x 10 steps ant_reach_4, {threads} thread(s)"), |bch| {
            bch.iter(|| {
                n += 1;
                if n % 100 == 0 {
                    for d in b.data_mut() {
                        d.clone_from(&d0);
                    }
                }
                pool.install(|| b.step(10).len())
            })
        });
    }
}

/// Best-of-rounds seconds per call of `f`.
fn time_per_call(mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..ROUNDS {
        let t = Instant::now();
        for _ in 0..CALLS {
            f();
        }
        best = best.min(t.elapsed().as_secs_f64() / CALLS as f64);
    }
    best
}

const MUJOCO_TIMING: &str = r#"
import sys, time, json
import numpy as np
import mujoco
xml, calls, rounds = sys.stdin.read(), int(sys.argv[1]), int(sys.argv[2])
m = mujoco.MjModel.from_xml_string(xml)
d = mujoco.MjData(m)
rng = np.random.default_rng(1)
d.qvel[:] = 0.3 * rng.normal(size=m.nv)
d.ctrl[:] = rng.uniform(-1, 1, size=m.nu)
mujoco.mj_forward(m, d)
def best(f):
    b = float("inf")
    for _ in range(rounds):
        t = time.perf_counter(); f(); b = min(b, (time.perf_counter() - t) / calls)
    return b
def fwd():
    for _ in range(calls): mujoco.mj_forward(m, d)
def step():
    for _ in range(calls): mujoco.mj_step(m, d)
out = {"forward_loop": best(fwd), "step_loop": best(step)}
try:
    from mujoco import rollout
    state0 = np.zeros(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(m, d, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.tile(d.ctrl, (1, calls, 1))
    rollout.rollout(m, d, state0[None], ctrl[:, :10], nstep=10)
    out["step_rollout"] = best(lambda: rollout.rollout(m, d, state0[None], ctrl, nstep=calls))
except ImportError:
    pass
out["version"] = mujoco.__version__
print(json.dumps(out))
"#;

fn python() -> Option<PathBuf> {
    let p = std::env::var_os("MXT_ORACLE_PYTHON")
        .filter(|p| !p.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"));
    p.exists().then_some(p)
}

fn mujoco_times(xml: &str) -> Result<serde_json::Value, String> {
    let py = python().ok_or("no oracle Python (set MXT_ORACLE_PYTHON or run scripts/test)")?;
    let mut child = Command::new(&py)
        .args(["-c", MUJOCO_TIMING, &CALLS.to_string(), &ROUNDS.to_string()])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| format!("{}: {e}", py.display()))?;
    use std::io::Write;
    child.stdin.take().ok_or("stdin")?.write_all(xml.as_bytes()).map_err(|e| e.to_string())?;
    let out = child.wait_with_output().map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(format!("MuJoCo timing failed: {}", out.status));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())
}

fn main() {
    let scene = scene();
    let xml = write_mjcf(&scene);
    let m = Model::from_scene(&scene).expect("model builds");

    let mut c = Criterion::default().configure_from_args();
    criterion_benches(&mut c, &m);
    contact_benches(&mut c);
    batch_benches(&mut c, &m);
    c.final_summary();

    let mut d = start(&m);
    let mxt_forward = time_per_call(|| mxt_sim::forward(black_box(&m), &mut d));
    let mut d = start(&m);
    let mxt_step = time_per_call(|| mxt_sim::step(black_box(&m), &mut d));
    println!("\n{ENV} (nq {}, nv {}, nu {}), contacts and limits off, best of {ROUNDS} x {CALLS} calls:", m.nq, m.nv, m.nu);
    println!("  mxt     forward {:8.3} us   step {:8.3} us", mxt_forward * 1e6, mxt_step * 1e6);
    match mujoco_times(&xml) {
        Ok(t) => {
            let get = |k: &str| t.get(k).and_then(|v| v.as_f64());
            let version = t.get("version").and_then(|v| v.as_str()).unwrap_or("?");
            if let (Some(f), Some(s)) = (get("forward_loop"), get("step_loop")) {
                println!("  MuJoCo {version} forward {:8.3} us   step {:8.3} us   (Python loop, includes call overhead)", f * 1e6, s * 1e6);
                println!("  ratio mxt/MuJoCo: forward {:.2}   step {:.2}   (vs Python loop)", mxt_forward / f, mxt_step / s);
            }
            if let Some(r) = get("step_rollout") {
                println!("  MuJoCo {version} step {:8.3} us (mujoco.rollout, no Python per step)", r * 1e6);
                println!("  ratio mxt/MuJoCo: step {:.2}   (vs rollout)", mxt_step / r);
            }
        }
        Err(e) => println!("  MuJoCo: not timed: {e}"),
    }
}
