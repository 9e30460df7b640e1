//! `mxt bench compile`: how long mxt takes to compile the procedural catalogue
//! (scene composition + MJCF + URDF + MTG) against how long MuJoCo takes to
//! compile the same MJCF (`MjModel.from_xml_string`), both measured in this
//! run. MuJoCo's side runs `oracle/python/bench_compile.py` (embedded) under
//! the oracle Python.
//!
//! `mxt bench step`: steps per second of mxt, MuJoCo and Rapier on the same
//! scenes (module `step`).
//!
//! `mxt bench gpu`: world-steps per second of the GPU backend against the CPU
//! backend, MuJoCo Warp and MJX (module `gpu`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::catalogue::{Catalogue, Morphology};
use mxt_compiler::{compose, mjcf, mtg, urdf};
use serde_json::Value;

mod gpu;
#[cfg(feature = "rapier")]
mod rapier;
mod step;

/// MuJoCo's side of the benchmark.
const BENCH_PY: &str = mxt_oracle::BENCH_COMPILE_PY;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub what: What,
}

#[derive(clap::Subcommand)]
pub enum What {
    /// Compile the procedural catalogue with mxt and with MuJoCo; print both and the ratio.
    Compile(CompileArgs),
    /// Steps/s of mxt (one thread and batched), MuJoCo's rollout and Rapier on the same compiled scenes.
    Step(step::StepArgs),
    /// Training samples/s of a policy (Transformer MTG v2, batch 256) on each built backend.
    Policy(crate::cmd::policy_bench::Args),
    /// SGD samples/s of PPO updates of the expert networks (synthetic rollouts) on each built backend.
    PpoUpdate(crate::cmd::ppo_bench::Args),
    /// Control steps/s of a VecEnv of mixed environments (`mxt_env`; module bench_envs).
    Envs(crate::cmd::bench_envs::EnvsArgs),
    /// World-steps/s of the GPU backend per environment and mixed division batch, against the CPU backend (and MuJoCo Warp, MJX).
    Gpu(Box<gpu::GpuArgs>),
}

#[derive(clap::Args)]
pub struct CompileArgs {
    /// Timed rounds per side (each round compiles every environment).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Only these environments (default: every procedural catalogue environment).
    #[arg(long, num_args = 1..)]
    pub envs: Vec<String>,
    /// Python with mujoco 4.0.1 (default: $MXT_ORACLE_PYTHON, else ./.venv/bin/python from `scripts/test`).
    #[arg(long)]
    pub python: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.what {
        What::Compile(a) => run_compile(a),
        What::Step(a) => step::run_step(a),
        What::Policy(a) => crate::cmd::policy_bench::run(a),
        What::PpoUpdate(a) => crate::cmd::ppo_bench::run(a),
        What::Envs(a) => crate::cmd::bench_envs::run(a),
        What::Gpu(a) => gpu::run(*a),
    }
}

/// The three artefacts of one environment, in memory.
fn emit(catalogue: &Catalogue, name: &str) -> anyhow::Result<[String; 3]> {
    let scene = compose::compile_env_in(catalogue, name)?;
    let xml = mjcf::write_mjcf(&scene);
    let urdf = urdf::write_urdf(&scene)?;
    let graph = mtg::build_mtg(&scene)?.to_json();
    Ok([xml, urdf, graph])
}

fn python_path(given: Option<PathBuf>) -> anyhow::Result<PathBuf> {
    let p = given
        .or_else(|| std::env::var_os("MXT_ORACLE_PYTHON").filter(|p| !p.is_empty()).map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from(".venv/bin/python"));
    if !p.exists() {
        bail!("no oracle Python at {}: run `scripts/test` (it builds .venv) or pass --python", p.display());
    }
    // Absolute (the oracle runs in the temp directory) but not canonical: a
    // venv's python is a symlink that must keep its venv path.
    Ok(std::path::absolute(&p)?)
}

/// Runs `script` under `python` (`python -c`, in the temp directory) with
/// `request` as JSON on stdin and returns what it prints, one JSON object;
/// an `error` member of it is an error. `what` names the script in errors.
fn python_json(python: &Path, script: &str, request: &Value, what: &str) -> anyhow::Result<Value> {
    let mut child = Command::new(python)
        .arg("-c")
        .arg(script)
        .current_dir(std::env::temp_dir())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("starting {}", python.display()))?;
    {
        let mut stdin = child.stdin.take().context("python stdin")?;
        stdin.write_all(request.to_string().as_bytes()).with_context(|| format!("sending the request of the {what} to python"))?;
    }
    let out = child.wait_with_output().context("waiting for python")?;
    let text = String::from_utf8_lossy(&out.stdout);
    let v: Value = serde_json::from_str(text.trim()).with_context(|| format!("{what} output is not JSON: {text}"))?;
    if let Some(e) = v.get("error").and_then(|e| e.as_str()) {
        bail!("{what}: {e}");
    }
    if !out.status.success() {
        bail!("{what} exited with {}", out.status);
    }
    Ok(v)
}

/// Steps per second for a table column (`-` when unknown).
fn fmt_sps(x: Option<f64>) -> String {
    match x {
        Some(x) if x.is_finite() => format!("{x:>12.0}"),
        _ => format!("{:>12}", "-"),
    }
}

/// The ratio `a / b` for a table column (`-` when either is unknown).
fn fmt_ratio(a: Option<f64>, b: Option<f64>) -> String {
    match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => format!("{:>8.2}", a / b),
        _ => format!("{:>8}", "-"),
    }
}

fn ms(d: Duration) -> String {
    format!("{:.1} ms", d.as_secs_f64() * 1e3)
}

/// (min, median) of the rounds.
fn summary(rounds: &[Duration]) -> (Duration, Duration) {
    let mut v = rounds.to_vec();
    v.sort();
    (v[0], v[v.len() / 2])
}

fn run_compile(args: CompileArgs) -> anyhow::Result<()> {
    if args.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    let python = python_path(args.python)?;
    let start = Instant::now();
    let catalogue = Catalogue::load()?;
    let catalogue_load = start.elapsed();
    let names: Vec<String> = if args.envs.is_empty() {
        catalogue
            .entries()
            .iter()
            .filter(|e| matches!(e.spec.morphology, Morphology::Procedural(_)))
            .map(|e| e.name().to_string())
            .collect()
    } else {
        for n in &args.envs {
            catalogue.entry(n)?;
        }
        args.envs.clone()
    };
    if names.is_empty() {
        bail!("no procedural environments to compile");
    }

    // Warm-up round; its MJCF is what MuJoCo compiles.
    let mut xmls = Vec::with_capacity(names.len());
    for name in &names {
        let [xml, _, _] = emit(&catalogue, name).with_context(|| format!("compiling {name}"))?;
        xmls.push(xml);
    }
    let mut ours = Vec::with_capacity(args.repeat);
    for _ in 0..args.repeat {
        let t = Instant::now();
        for name in &names {
            std::hint::black_box(emit(&catalogue, name)?);
        }
        ours.push(t.elapsed());
    }
    // One more round that also writes the files, as `mxt compile` does.
    let dir = std::env::temp_dir().join(format!("mxt-bench-compile-{}", std::process::id()));
    let t = Instant::now();
    for name in &names {
        for (ext, text) in ["xml", "urdf", "mtg.json"].iter().zip(emit(&catalogue, name)?) {
            write_atomic(&dir.join(format!("{name}.{ext}")), text.as_bytes())?;
        }
    }
    let with_files = t.elapsed();
    let _ = std::fs::remove_dir_all(&dir);

    let theirs = mujoco_rounds(&python, &xmls, args.repeat)?;
    let (our_min, our_med) = summary(&ours);
    let (their_min, their_med) = summary(&theirs.1);
    let label_mujoco = format!("MuJoCo {}: MjModel.from_xml_string", theirs.0);
    println!("compile benchmark: {} procedural environments, {} timed rounds per side", names.len(), args.repeat);
    println!("  {:<46} {}", "catalogue load (once)", ms(catalogue_load));
    println!("  {:<46} {} min, {} median", "mxt: compose + MJCF + URDF + MTG (in memory)", ms(our_min), ms(our_med));
    println!("  {:<46} {} (one round)", "mxt: the same + atomic file writes", ms(with_files));
    println!("  {:<46} {} min, {} median", label_mujoco, ms(their_min), ms(their_med));
    println!(
        "  ratio MuJoCo time / mxt time: {:.2} (min), {:.2} (median)",
        their_min.as_secs_f64() / our_min.as_secs_f64().max(1e-12),
        their_med.as_secs_f64() / our_med.as_secs_f64().max(1e-12)
    );
    Ok(())
}

/// MuJoCo's version and its timed rounds over `xmls`.
fn mujoco_rounds(python: &Path, xmls: &[String], repeat: usize) -> anyhow::Result<(String, Vec<Duration>)> {
    let request = serde_json::json!({"xmls": xmls, "repeat": repeat});
    let v = python_json(python, BENCH_PY, &request, "MuJoCo benchmark")?;
    let version = v["mujoco"].as_str().unwrap_or("?").to_string();
    let rounds: Vec<Duration> = v["rounds"]
        .as_array()
        .context("MuJoCo benchmark output lacks rounds")?
        .iter()
        .map(|r| r.as_f64().map(Duration::from_secs_f64).context("round is not a number"))
        .collect::<anyhow::Result<_>>()?;
    if rounds.len() != repeat {
        bail!("MuJoCo benchmark returned {} rounds, asked for {repeat}", rounds.len());
    }
    Ok((version, rounds))
}
