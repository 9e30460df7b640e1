//! `mxt bench step`: steps per second of compiled catalogue scenes in mxt
//! (one thread, and batched over B environments with rayon at each thread
//! count), in MuJoCo (`mujoco.rollout`, a Python `mj_step` loop, and a
//! batched rollout with one MjData per thread) and in Rapier, all in one run,
//! from the reference state under the same seeded random controls in [-1, 1].
//! The figures are the best of `--rounds` rounds; the table gives the ratios
//! mxt / peer of steps per second (above 1: mxt is faster).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};

use super::{fmt_ratio, fmt_sps};
use mxt_compiler::scene::Scene;
use mxt_compiler::{compose, mjcf};
use std::sync::Arc;

use mxt_sim::physics::{Instability, Physics};
use mxt_sim::rng::Rng;
use mxt_sim::CpuPhysics;
use mxt_sim::{Data, Model};
use serde_json::{json, Value};

/// MuJoCo's side of the benchmark.
const BENCH_PY: &str = mxt_oracle::BENCH_STEP_PY;

/// The default scenes: one per agent family with contacts on the ground.
pub const DEFAULT_ENVS: [&str; 3] = ["ant_reach_4", "centipede_touch_4", "claw_reach_4"];

#[derive(clap::Args)]
pub struct StepArgs {
    /// Catalogue environments to measure (default: ant_reach_4 centipede_touch_4 claw_reach_4).
    #[arg(long = "env", num_args = 1..)]
    pub envs: Vec<String>,
    /// MJCF files to measure as well (or instead, when no --env is given);
    /// MuJoCo gets the model as mxt read it (`mxt import` of the file).
    #[arg(long = "model", num_args = 1..)]
    pub models: Vec<PathBuf>,
    /// Steps per rollout (the control sequence's length) [default: 2000; 100 with --quick].
    #[arg(long)]
    pub steps: Option<usize>,
    /// Timed rounds per figure; the best is kept [default: 3; 1 with --quick].
    #[arg(long)]
    pub rounds: Option<usize>,
    /// Environments of the batched runs [default: 32; 4 with --quick].
    #[arg(long)]
    pub batch: Option<usize>,
    /// Thread counts of the batched runs.
    #[arg(long, num_args = 1.., default_values_t = [1usize, 2])]
    pub threads: Vec<usize>,
    /// Seed of the random controls.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Small sizes, for tests (figures are then noisy).
    #[arg(long)]
    pub quick: bool,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Python with mujoco 4.0.1 (default: $MXT_ORACLE_PYTHON, else ./.venv/bin/python from `scripts/test`).
    #[arg(long)]
    pub python: Option<PathBuf>,
}

/// Batched environments start `CTRL_OFFSET * env` steps into the control sequence, so they differ.
const CTRL_OFFSET: usize = 7;

struct Sizes {
    steps: usize,
    rounds: usize,
    batch: usize,
}

/// Best-of-`rounds` steps per second of `f`, which runs `steps` steps; `setup` is not timed.
fn best_sps<S>(rounds: usize, steps: usize, mut setup: impl FnMut() -> S, mut f: impl FnMut(&mut S)) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let mut s = setup();
        let t = Instant::now();
        f(&mut s);
        best = best.min(t.elapsed().as_secs_f64());
    }
    steps as f64 / best.max(1e-12)
}

/// What mxt measured on one scene.
struct MxtFigures {
    single: f64,
    batch: Vec<(usize, f64)>,
    mean_ncon: f64,
    mean_nefc: f64,
    instabilities: Vec<Instability>,
}

fn controls(nu: usize, steps: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::derived(seed, "bench-step-ctrl");
    (0..nu * steps).map(|_| rng.range(-1.0, 1.0)).collect()
}

fn measure_mxt(m: &Model, ctrl: &[f64], sz: &Sizes, threads: &[usize]) -> anyhow::Result<MxtFigures> {
    let (nu, t) = (m.nu, sz.steps);
    let shared = Arc::new(m.clone());
    let mut instabilities = Vec::new();
    // Counts from one untimed pass (the timed loops do nothing but step).
    let (mut ncon, mut nefc) = (0usize, 0usize);
    {
        let mut p = CpuPhysics::new(shared.clone(), 1)?;
        // The timed rounds below build the same batches, so they cannot fail.
        for k in 0..t {
            instabilities.extend_from_slice(p.rollout(&ctrl[k * nu..(k + 1) * nu], 1)?);
            ncon += p.data()[0].contact.len();
            nefc += p.data()[0].efc.nefc;
        }
    }
    // Both figures go through the batched-physics seam (`Physics::rollout`),
    // the path environments take: one world, then `batch` worlds.
    let single = best_sps(
        sz.rounds,
        t,
        || CpuPhysics::new(shared.clone(), 1).expect("built above"),
        |p| {
            let _ = std::hint::black_box(p.rollout(ctrl, t));
        },
    );
    // World `w` starts `CTRL_OFFSET * w` steps into the control sequence.
    let mut seq = vec![0.0; t * sz.batch * nu];
    for k in 0..t {
        for w in 0..sz.batch {
            let s = (k + CTRL_OFFSET * w) % t;
            seq[(k * sz.batch + w) * nu..(k * sz.batch + w + 1) * nu].copy_from_slice(&ctrl[s * nu..(s + 1) * nu]);
        }
    }
    let mut batch = Vec::new();
    for &nt in threads {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(nt).build().context("building the rayon pool")?;
        let mut warned = Vec::new();
        let sps = best_sps(
            sz.rounds,
            sz.batch * t,
            || CpuPhysics::new(shared.clone(), sz.batch).expect("one world of it was built above"),
            |p| {
                pool.install(|| {
                    if let Ok(w) = p.rollout(&seq, t) {
                        warned.extend_from_slice(w);
                    }
                })
            },
        );
        if nt == threads[0] {
            instabilities.extend(warned.iter().take(sz.batch).cloned());
        }
        batch.push((nt, sps));
    }
    let n = t.max(1) as f64;
    Ok(MxtFigures { single, batch, mean_ncon: ncon as f64 / n, mean_nefc: nefc as f64 / n, instabilities })
}

#[cfg(feature = "rapier")]
fn measure_rapier(m: &Model, ctrl: &[f64], sz: &Sizes) -> anyhow::Result<Value> {
    let mut d = Data::new(m);
    mxt_sim::forward(m, &mut d);
    let (nu, t) = (m.nu, sz.steps);
    // Build errors are reported, not hidden: the row then says why.
    super::rapier::World::new(m, &d)?;
    let mut finite = true;
    let mut ncon = 0;
    let sps = best_sps(
        sz.rounds,
        t,
        || super::rapier::World::new(m, &d).expect("built above"),
        |w| {
            for k in 0..t {
                w.step(&ctrl[k * nu..(k + 1) * nu]);
            }
            finite &= w.is_finite();
            ncon = w.ncontact();
        },
    );
    Ok(json!({"engine": super::rapier::VERSION, "sps": sps, "final_ncon": ncon, "finite": finite}))
}

#[cfg(not(feature = "rapier"))]
fn measure_rapier(_m: &Model, _ctrl: &[f64], _sz: &Sizes) -> anyhow::Result<Value> {
    bail!("mxt was built without the `rapier` feature")
}

fn measure_mujoco(python: &Path, xml: &str, ctrl: &[f64], nu: usize, sz: &Sizes, threads: &[usize]) -> anyhow::Result<Value> {
    let rows: Vec<&[f64]> = if nu == 0 { vec![&[]; sz.steps] } else { ctrl.chunks(nu).collect() };
    let request =
        json!({"xml": xml, "ctrl": rows, "rounds": sz.rounds, "batch": sz.batch, "batch_ctrl_offset": CTRL_OFFSET, "threads": threads});
    super::python_json(python, BENCH_PY, &request, "MuJoCo benchmark")
}

fn num(v: &Value, path: &[&str]) -> Option<f64> {
    let mut v = v;
    for p in path {
        v = v.get(p)?;
    }
    v.as_f64()
}

/// One catalogue environment's figures.
fn bench_env(name: &str, python: &Path, sz: &Sizes, threads: &[usize], seed: u64) -> anyhow::Result<Value> {
    let scene = compose::compile_env(name).with_context(|| format!("compiling {name}"))?;
    bench_scene(name, &scene, python, sz, threads, seed)
}

/// One scene's figures, under the label `name`.
fn bench_scene(name: &str, scene: &Scene, python: &Path, sz: &Sizes, threads: &[usize], seed: u64) -> anyhow::Result<Value> {
    let xml = mjcf::write_mjcf(scene);
    let m = Model::from_scene(scene).with_context(|| format!("building the mxt model of {name}"))?;
    let ctrl = controls(m.nu, sz.steps, seed);
    let mxt = measure_mxt(&m, &ctrl, sz, threads)?;
    // MuJoCo refusing a model (e.g. its arena is too small for 10,000
    // bodies without `<size memory>`) is reported in its rows, as Rapier's.
    let mujoco = match measure_mujoco(python, &xml, &ctrl, m.nu, sz, threads) {
        Ok(v) => v,
        Err(e) => json!({"error": format!("{e:#}")}),
    };
    let rapier = match measure_rapier(&m, &ctrl, sz) {
        Ok(v) => v,
        Err(e) => json!({"error": format!("{e:#}")}),
    };
    let contacts_in_step = m.ncon_max > 0;
    let instab: Vec<Value> = mxt
        .instabilities
        .iter()
        .map(|w| json!({"env": w.world, "time": w.time, "field": w.field.name(), "index": w.index, "value": w.value.to_string()}))
        .collect();
    Ok(json!({
        "env": name,
        "nq": m.nq, "nv": m.nv, "nu": m.nu, "nbody": m.nbody, "ngeom": m.ngeom, "timestep": m.opt.timestep,
        "mxt": {
            "contacts_in_step": contacts_in_step,
            "single_sps": mxt.single,
            "batch_sps": mxt.batch.iter().map(|(t, s)| json!({"threads": t, "sps": s})).collect::<Vec<_>>(),
            "mean_ncon": mxt.mean_ncon, "mean_nefc": mxt.mean_nefc,
            "memory_per_world": m.memory_per_world(), "ncon_max": m.ncon_max, "nefc_max": m.nefc_max,
            "instabilities": instab,
        },
        "mujoco": mujoco,
        "rapier": rapier,
    }))
}

/// The table of one scene.
fn print_env(r: &Value, sz: &Sizes) {
    let mx = &r["mxt"];
    let mj = &r["mujoco"];
    let ver = mj["mujoco"].as_str().unwrap_or("?");
    println!(
        "\n{} (nq {}, nv {}, nu {}, nbody {}, ngeom {}, timestep {}; {} steps from the reference state, best of {})",
        r["env"].as_str().unwrap_or("?"),
        r["nq"],
        r["nv"],
        r["nu"],
        r["nbody"],
        r["ngeom"],
        r["timestep"],
        sz.steps,
        sz.rounds
    );
    println!(
        "  memory per world: mxt {:.2} MB (one Data, sized for {} contacts and {} constraint rows)",
        mx["memory_per_world"].as_f64().unwrap_or(f64::NAN) / 1e6,
        mx["ncon_max"],
        mx["nefc_max"]
    );
    if mx["contacts_in_step"].as_bool() == Some(true) {
        println!(
            "  contacts per step: mxt {:.1} (constraint rows {:.1}), MuJoCo {:.1} (rows {:.1})",
            mx["mean_ncon"].as_f64().unwrap_or(f64::NAN),
            mx["mean_nefc"].as_f64().unwrap_or(f64::NAN),
            mj["mean_ncon"].as_f64().unwrap_or(f64::NAN),
            mj["mean_nefc"].as_f64().unwrap_or(f64::NAN)
        );
    } else {
        println!(
            "  NOTE: the scene has no contact pairs in mxt (Model::ncon_max = 0); MuJoCo and Rapier found {:.1} contacts, {:.1} rows per step in MuJoCo",
            mj["mean_ncon"].as_f64().unwrap_or(f64::NAN),
            mj["mean_nefc"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let single = mx["single_sps"].as_f64();
    println!("  {:<44} {:>12} {:>8}", "engine", "steps/s", "mxt/this");
    let row = |label: &str, v: Option<f64>, base: Option<f64>| println!("  {:<44} {} {}", label, fmt_sps(v), fmt_ratio(base, v));
    row("mxt step, 1 thread", single, single);
    if let Some(e) = mj.get("error").and_then(|e| e.as_str()) {
        println!("  {:<44} {:>12} {:>8}   ({e})", "MuJoCo", "-", "-");
    }
    row(&format!("MuJoCo {ver} rollout, 1 thread"), num(mj, &["rollout"]), single);
    row(&format!("MuJoCo {ver} mj_step Python loop"), num(mj, &["loop"]), single);
    match r["rapier"].get("error").and_then(|e| e.as_str()) {
        Some(e) => println!("  {:<44} {:>12} {:>8}   ({e})", "Rapier", "-", "-"),
        None => {
            row(&format!("{} multibody, 1 thread", r["rapier"]["engine"].as_str().unwrap_or("Rapier")), num(&r["rapier"], &["sps"]), single)
        }
    }
    let batches = mx["batch_sps"].as_array().cloned().unwrap_or_default();
    let first = batches.first().and_then(|b| b["sps"].as_f64());
    for b in &batches {
        let nt = b["threads"].as_u64().unwrap_or(0);
        let ours = b["sps"].as_f64();
        row(&format!("mxt batch of {}, {nt} thread(s)", sz.batch), ours, ours);
        row(&format!("MuJoCo {ver} rollout batch of {}, {nt} thread(s)", sz.batch), num(mj, &["batch", &nt.to_string()]), ours);
    }
    if let (Some(f), Some(last)) = (first, batches.last()) {
        if batches.len() > 1 {
            let nt = last["threads"].as_u64().unwrap_or(0);
            let mj_scale = match (num(mj, &["batch", &nt.to_string()]), num(mj, &["batch", &batches[0]["threads"].to_string()])) {
                (Some(a), Some(b)) if b > 0.0 => format!("{:.2}", a / b),
                _ => "-".into(),
            };
            println!(
                "  scaling {} -> {nt} threads: mxt {:.2}, MuJoCo {}",
                batches[0]["threads"],
                last["sps"].as_f64().unwrap_or(f64::NAN) / f,
                mj_scale
            );
        }
    }
    let inst = mx["instabilities"].as_array().map(|a| a.len()).unwrap_or(0);
    let w = &mj["warnings"];
    println!(
        "  instabilities: mxt {} (single run + first batch run), MuJoCo loop qpos/qvel/qacc warnings {}/{}/{}",
        inst, w["qpos"], w["qvel"], w["qacc"]
    );
    for i in mx["instabilities"].as_array().into_iter().flatten().take(3) {
        println!("    env {} t={} {}[{}] = {}", i["env"], i["time"], i["field"].as_str().unwrap_or("?"), i["index"], i["value"]);
    }
}

pub fn run_step(args: StepArgs) -> anyhow::Result<()> {
    let sz = Sizes {
        steps: args.steps.unwrap_or(if args.quick { 100 } else { 2000 }),
        rounds: args.rounds.unwrap_or(if args.quick { 1 } else { 3 }),
        batch: args.batch.unwrap_or(if args.quick { 4 } else { 32 }),
    };
    if sz.steps == 0 || sz.rounds == 0 || sz.batch == 0 {
        bail!("--steps, --rounds and --batch must be at least 1");
    }
    if args.threads.is_empty() || args.threads.contains(&0) {
        bail!("--threads takes thread counts of at least 1");
    }
    let python = super::python_path(args.python)?;
    let envs: Vec<String> =
        if args.envs.is_empty() && args.models.is_empty() { DEFAULT_ENVS.iter().map(|s| s.to_string()).collect() } else { args.envs };
    let mut results = Vec::new();
    for name in &envs {
        results.push(bench_env(name, &python, &sz, &args.threads, args.seed)?);
    }
    for path in &args.models {
        let scene = mjcf::read_mjcf_file(path)?;
        results.push(bench_scene(&path.display().to_string(), &scene, &python, &sz, &args.threads, args.seed)?);
    }
    if args.json {
        let out = json!({
            "steps": sz.steps, "rounds": sz.rounds, "batch": sz.batch, "threads": args.threads, "seed": args.seed,
            "cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
            "envs": results,
        });
        println!("{out}");
    } else {
        println!(
            "step benchmark: steps per second, one process at a time on {} core(s); ratio = mxt steps/s / that engine's",
            std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0)
        );
        for r in &results {
            print_env(r, &sz);
        }
    }
    Ok(())
}
