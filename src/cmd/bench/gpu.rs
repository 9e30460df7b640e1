//! `mxt bench gpu`: world-steps per second of mxt-gpu (`GpuPhysics`) on
//! catalogue environments, each as a homogeneous batch and, with
//! `--division`, the division as one mixed batch (its environments in equal
//! contiguous blocks of worlds), at each `--worlds` count: under zero
//! controls and under seeded random controls, with the first-step latency
//! (building the batch, then the first step, which compiles the kernels on a
//! cold cache), contacts and constraint rows per world, device bytes per
//! world, and the CPU backend (mxt-sim, rayon) on the same batch in the same
//! run. With `--peer-python`, MuJoCo Warp and MJX on the same MJCF
//! (`scripts/gpu_peers.py`), and the ratios mxt / peer.
//!
//! The physics is the model as compiled. A model the GPU refuses prints the
//! refusal in its row, or, with `--if-refused disable-constraints`, runs on
//! every engine with `<flag constraint="disable"/>` and its row says so.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::catalogue::Catalogue;
use mxt_compiler::{compose, mjcf};
use mxt_sim::physics::Physics;
use mxt_sim::Model;
use serde_json::{json, Value};

use super::{fmt_ratio, fmt_sps};
use crate::cmd::sim::{check_worlds, Batch, GpuRuntime};
use crate::cmd::step::{draw_controls, world_rng};

/// The peers' side (MuJoCo Warp, MJX).
const PEERS_PY: &str = include_str!("../../../scripts/gpu_peers.py");

#[derive(clap::Args)]
pub struct GpuArgs {
    /// Catalogue environments, each measured as a homogeneous batch.
    #[arg(long, num_args = 1..)]
    pub envs: Vec<String>,
    /// A division (`mxt divisions`): each of its environments, and all of them as one mixed batch.
    #[arg(long)]
    pub division: Option<String>,
    /// With `--division`: measure the mixed batch alone, not each environment too.
    #[arg(long, requires = "division")]
    pub mixed_only: bool,
    /// World counts, comma-separated.
    #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = [1024usize, 4096, 16384])]
    pub worlds: Vec<usize>,
    /// Steps of each timed run.
    #[arg(long, default_value_t = 100)]
    pub steps: usize,
    /// CubeCL runtime of the GPU backend.
    #[arg(long, value_enum, default_value_t = GpuRuntime::Wgpu)]
    pub gpu_runtime: GpuRuntime,
    /// A model the GPU refuses: report the refusal in its row, or run it (on every engine) with constraints disabled.
    #[arg(long, value_enum, default_value_t = IfRefused::Report)]
    pub if_refused: IfRefused,
    /// Python with mujoco, mujoco_warp and jax: MuJoCo Warp and MJX on the same MJCF, in the same run.
    #[arg(long)]
    pub peer_python: Option<PathBuf>,
    /// Seed of the random controls.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum IfRefused {
    /// The row prints the GPU's refusal; nothing of it is measured.
    Report,
    /// The row runs the model with `<flag constraint="disable"/>` on every engine, and says so.
    DisableConstraints,
}

/// One environment as it runs: the model, its MJCF (for the peers), and
/// which settings those are.
struct Prepared {
    name: String,
    model: Arc<Model>,
    xml: String,
    settings: String,
    refused: Option<String>,
}

fn prepare(catalogue: &Catalogue, name: &str, if_refused: IfRefused) -> anyhow::Result<Prepared> {
    let mut scene = compose::compile_env_in(catalogue, name).with_context(|| format!("compiling {name}"))?;
    let build = |scene: &mxt_compiler::scene::Scene| Model::from_scene(scene).with_context(|| format!("building the model of {name}"));
    let model = build(&scene)?;
    let Some(reason) = mxt_gpu::unsupported(&model) else {
        return Ok(Prepared {
            name: name.into(),
            model: Arc::new(model),
            xml: mjcf::write_mjcf(&scene),
            settings: "as compiled".into(),
            refused: None,
        });
    };
    let refusal = |m: &Model, feature: String| mxt_gpu::GpuError::Unsupported { model: m.name.clone(), feature }.to_string();
    if if_refused == IfRefused::Report {
        let refused = Some(refusal(&model, reason));
        return Ok(Prepared { name: name.into(), model: Arc::new(model), xml: String::new(), settings: "as compiled".into(), refused });
    }
    // The scene, not the model, is changed, so that the MJCF the peers
    // read has the same flag.
    scene.option.flags.constraint = false;
    let model = build(&scene)?;
    let settings =
        format!("constraints disabled (<flag constraint=\"disable\"/>, every engine): the GPU refuses the compiled model: {reason}");
    let refused = mxt_gpu::unsupported(&model).map(|r| refusal(&model, r));
    Ok(Prepared { name: name.into(), model: Arc::new(model), xml: mjcf::write_mjcf(&scene), settings, refused })
}

/// A batch to measure: one environment, or a division's mixed batch.
struct Row<'a> {
    label: String,
    envs: Vec<&'a Prepared>,
}

impl Row<'_> {
    /// World `w` of `n`: the environments in equal contiguous blocks (a
    /// device's neighbouring threads then mostly run the same model).
    fn models(&self, n: usize) -> Vec<Arc<Model>> {
        let k = self.envs.len();
        (0..n).map(|w| self.envs[w * k / n].model.clone()).collect()
    }

    fn refused(&self) -> Option<String> {
        let r: Vec<String> = self.envs.iter().filter_map(|p| p.refused.clone()).collect();
        (!r.is_empty()).then(|| r.join("; "))
    }
}

/// The seeded random controls of `steps` steps of every world, step after step.
fn control_sequence(models: &[Arc<Model>], steps: usize, seed: u64) -> Vec<f64> {
    let per_step: usize = models.iter().map(|m| m.nu).sum();
    let mut rngs: Vec<_> = (0..models.len()).map(|w| world_rng(seed, w)).collect();
    let mut seq = vec![0.0; per_step * steps];
    for k in 0..steps {
        let mut at = k * per_step;
        for (m, rng) in models.iter().zip(&mut rngs) {
            draw_controls(m, rng, &mut seq[at..at + m.nu]);
            at += m.nu;
        }
    }
    seq
}

fn sps(n: usize, steps: usize, d: Duration) -> f64 {
    (n * steps) as f64 / d.as_secs_f64().max(1e-12)
}

/// Mean contacts per world (and the total dropped) after the last step.
fn contacts(p: &dyn Physics) -> anyhow::Result<(f64, usize)> {
    let n = p.nworld();
    let (mut ncon, mut dropped) = (vec![0; n], vec![0; n]);
    p.contacts(&mut ncon, &mut dropped)?;
    Ok((ncon.iter().sum::<usize>() as f64 / n as f64, dropped.iter().sum()))
}

/// One batch size of one row, on the GPU and on the CPU.
fn measure(row: &Row, n: usize, args: &GpuArgs) -> anyhow::Result<Value> {
    let models = row.models(n);
    let all: Vec<usize> = (0..n).collect();
    let k = args.steps;
    let t = Instant::now();
    let mut gpu = Batch::gpu(args.gpu_runtime, models.clone())?;
    let build = t.elapsed();
    let t = Instant::now();
    let mut instabilities = gpu.physics_mut().step(1).len();
    let first = t.elapsed();

    gpu.physics_mut().reset(&all)?;
    let t = Instant::now();
    instabilities += gpu.physics_mut().step(k).len();
    let zero = sps(n, k, t.elapsed());

    let seq = control_sequence(&models, k, args.seed);
    gpu.physics_mut().reset(&all)?;
    let t = Instant::now();
    instabilities += gpu.physics_mut().rollout(&seq, k)?.len();
    let random = sps(n, k, t.elapsed());
    let (ncon, dropped) = contacts(gpu.physics())?;
    let rows = gpu.gpu_rows().map(|v| v.iter().sum::<usize>() as f64 / n as f64);
    let bytes = gpu.device_bytes_per_world();
    let label = gpu.label();
    drop(gpu);

    let mut cpu = Batch::cpu(models)?;
    let t = Instant::now();
    let cpu_instabilities = cpu.physics_mut().rollout(&seq, k)?.len();
    let cpu_random = sps(n, k, t.elapsed());
    let (cpu_ncon, _) = contacts(cpu.physics())?;
    let cpu_rows = cpu.as_cpu_mut().map(|c| c.data().iter().map(|d| d.efc.nefc).sum::<usize>() as f64 / n as f64);
    Ok(json!({
        "worlds": n,
        "simulator": label,
        "build_s": build.as_secs_f64(),
        "first_step_s": first.as_secs_f64(),
        "zero_sps": zero,
        "random_sps": random,
        "contacts_per_world": ncon,
        "dropped_contacts": dropped,
        "rows_per_world": rows,
        "device_bytes_per_world": bytes,
        "instabilities": instabilities,
        "cpu": {"random_sps": cpu_random, "contacts_per_world": cpu_ncon, "rows_per_world": cpu_rows, "instabilities": cpu_instabilities,
                "threads": rayon::current_num_threads()},
    }))
}

/// The peers on every measurable homogeneous row, in one Python process;
/// their figures by (label, worlds), or why there are none.
fn peers(python: &std::path::Path, rows: &[Row], args: &GpuArgs) -> anyhow::Result<Value> {
    let dir = std::env::temp_dir().join(format!("mxt-bench-gpu-{}", std::process::id()));
    let mut models = Vec::new();
    for r in rows.iter().filter(|r| r.envs.len() == 1 && r.refused().is_none()) {
        let path = dir.join(format!("{}.xml", r.label));
        write_atomic(&path, r.envs[0].xml.as_bytes())?;
        models.push(json!({"label": r.label, "path": path}));
    }
    if models.is_empty() {
        return Ok(json!({"results": []}));
    }
    let request = json!({"models": models, "worlds": args.worlds, "steps": args.steps, "seed": args.seed});
    let out = super::python_json(python, PEERS_PY, &request, "GPU peers (scripts/gpu_peers.py)");
    let _ = std::fs::remove_dir_all(&dir);
    out
}

/// One peer's entry of one row and world count, or the peers' common failure.
fn peer_of(peers: &Value, label: &str, n: usize, peer: &str) -> Value {
    if let Some(e) = peers.get("error") {
        return json!({"error": e});
    }
    let found = peers["results"].as_array().and_then(|rs| rs.iter().find(|r| r["label"] == label && r["worlds"] == n));
    found.map(|r| r[peer].clone()).unwrap_or(json!({"error": "no result"}))
}

pub fn run(args: GpuArgs) -> anyhow::Result<()> {
    if args.steps == 0 {
        bail!("--steps must be at least 1");
    }
    if args.worlds.is_empty() || args.worlds.contains(&0) {
        bail!("--worlds takes world counts of at least 1, e.g. --worlds 1024,4096");
    }
    let catalogue = Catalogue::load()?;
    let mut names: Vec<String> = args.envs.clone();
    let division = match &args.division {
        Some(d) => Some(catalogue.division(d)?.into_iter().map(String::from).collect::<Vec<_>>()),
        None => None,
    };
    for n in division.iter().flatten() {
        if !names.contains(n) {
            names.push(n.clone());
        }
    }
    if names.is_empty() {
        bail!("mxt bench gpu needs --envs ENV... or --division NAME (`mxt list`, `mxt divisions`)");
    }
    for n in &names {
        catalogue.entry(n)?;
    }
    let python = args.peer_python.as_deref().map(peer_python).transpose()?;
    // No device is an error before anything is compiled.
    let t = Instant::now();
    probe(args.gpu_runtime)?;
    let device_s = t.elapsed().as_secs_f64();
    let prepared = names.iter().map(|n| prepare(&catalogue, n, args.if_refused)).collect::<anyhow::Result<Vec<_>>>()?;
    let mut rows: Vec<Row> =
        if args.mixed_only { Vec::new() } else { prepared.iter().map(|p| Row { label: p.name.clone(), envs: vec![p] }).collect() };
    if let (Some(d), Some(envs)) = (&args.division, &division) {
        let envs = envs.iter().map(|e| prepared.iter().find(|p| &p.name == e).expect("prepared above")).collect();
        rows.push(Row { label: d.clone(), envs });
    }
    // Every batch size is checked before anything is measured (or allocated).
    for p in prepared.iter().filter(|p| p.refused.is_none()) {
        for &n in &args.worlds {
            check_worlds(n, &p.model)?;
        }
    }
    let mut results = Vec::new();
    for r in &rows {
        let mut per = Vec::new();
        if r.refused().is_none() {
            for &n in &args.worlds {
                let m = measure(r, n, &args)?;
                // The table comes at the end; a run cut short still shows what it measured.
                eprintln!(
                    "  measured {} x {n}: gpu {:.0} (zero) {:.0} (random), cpu {:.0} world-steps/s",
                    r.label,
                    m["zero_sps"].as_f64().unwrap_or(f64::NAN),
                    m["random_sps"].as_f64().unwrap_or(f64::NAN),
                    m["cpu"]["random_sps"].as_f64().unwrap_or(f64::NAN)
                );
                per.push(m);
            }
        }
        results.push(per);
    }
    let peers = python.as_ref().map(|py| peers(py, &rows, &args).unwrap_or_else(|e| json!({"error": format!("{e:#}")})));
    let report: Vec<Value> = rows
        .iter()
        .zip(&results)
        .map(|(r, per)| {
            let per: Vec<Value> = per
                .iter()
                .map(|m| {
                    let mut m = m.clone();
                    if let Some(p) = &peers {
                        let n = m["worlds"].as_u64().unwrap_or(0) as usize;
                        for peer in ["mjx", "warp"] {
                            let v = if r.envs.len() > 1 {
                                json!({"error": "one model per batch: MJX and MuJoCo Warp have no mixed batches"})
                            } else {
                                peer_of(p, &r.label, n, peer)
                            };
                            m[peer] = v;
                        }
                    }
                    m
                })
                .collect();
            json!({
                "label": r.label,
                "envs": r.envs.iter().map(|p| json!({"env": p.name, "settings": p.settings, "nq": p.model.nq, "nv": p.model.nv,
                    "nu": p.model.nu, "nbody": p.model.nbody})).collect::<Vec<_>>(),
                "refused": r.refused(),
                "runs": per,
            })
        })
        .collect();
    let out = json!({
        "steps": args.steps, "seed": args.seed, "worlds": args.worlds, "runtime": args.gpu_runtime.name(), "device_open_s": device_s,
        "kernel_cache": mxt_gpu::kernel_cache_dir(),
        "if_refused": match args.if_refused { IfRefused::Report => "report", IfRefused::DisableConstraints => "disable-constraints" }, "cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
        "peer_versions": peers.as_ref().map(|p| p["versions"].clone()),
        "rows": report,
    });
    if args.json {
        println!("{out}");
    } else {
        print_report(&out);
    }
    Ok(())
}

/// `--peer-python`: a path (absolute, since the peers run in the temp
/// directory) or a name on `PATH`; an error before anything is measured
/// when it is neither.
fn peer_python(p: &std::path::Path) -> anyhow::Result<PathBuf> {
    if p.components().count() > 1 {
        if !p.is_file() {
            bail!("--peer-python {}: no such file", p.display());
        }
        return Ok(std::path::absolute(p)?);
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path).map(|d| d.join(p)).find(|c| c.is_file()).with_context(|| {
        format!("--peer-python {}: not found on PATH (give a path to a Python with mujoco, mujoco_warp and jax)", p.display())
    })
}

/// A client of the runtime, so that a missing device is reported first.
fn probe(runtime: GpuRuntime) -> anyhow::Result<()> {
    match runtime {
        GpuRuntime::Wgpu => drop(mxt_gpu::wgpu_client()?),
        #[cfg(feature = "cuda")]
        GpuRuntime::Cuda => drop(mxt_gpu::cuda_client()?),
        #[cfg(not(feature = "cuda"))]
        GpuRuntime::Cuda => {
            bail!("--gpu-runtime cuda: this mxt was built without CUDA (rebuild with `cargo build --release --features cuda`)")
        }
    }
    Ok(())
}

fn f(v: &Value) -> Option<f64> {
    v.as_f64()
}

fn print_report(out: &Value) {
    // A peer's failure is said once, however many rows it spoils.
    let mut said = Vec::new();
    let steps = &out["steps"];
    println!(
        "gpu benchmark: mxt-gpu ({} runtime) against mxt-sim on the CPU ({} cores), {steps} steps per timed run from the reference state; \
         world-steps per second (worlds x steps / s)",
        out["runtime"].as_str().unwrap_or("?"),
        out["cores"]
    );
    println!("physics: each model as compiled, unless its row says otherwise; controls: zero, or seeded uniform in ctrlrange ([-1, 1] if unlimited)");
    println!(
        "device opened in {:.3} s (before the rows); kernel cache: {}",
        f(&out["device_open_s"]).unwrap_or(f64::NAN),
        out["kernel_cache"].as_str().unwrap_or("off")
    );
    if let Some(v) = out["peer_versions"].as_object() {
        let vs: Vec<String> = v.iter().map(|(k, v)| format!("{k} {}", v.as_str().unwrap_or("-"))).collect();
        println!("peers: {}", vs.join(", "));
    }
    for r in out["rows"].as_array().into_iter().flatten() {
        let envs = r["envs"].as_array().cloned().unwrap_or_default();
        if envs.len() == 1 {
            let e = &envs[0];
            println!("\n{} (nq {}, nv {}, nu {}, nbody {})", r["label"].as_str().unwrap_or("?"), e["nq"], e["nv"], e["nu"], e["nbody"]);
        } else {
            let names: Vec<&str> = envs.iter().filter_map(|e| e["env"].as_str()).collect();
            println!(
                "\n{}: mixed batch of {} environments in equal blocks of worlds ({})",
                r["label"].as_str().unwrap_or("?"),
                names.len(),
                names.join(", ")
            );
        }
        let settings: Vec<&str> = envs.iter().map(|e| e["settings"].as_str().unwrap_or("?")).collect();
        if settings.iter().all(|s| *s == settings[0]) {
            println!("  settings{}: {}", if envs.len() > 1 { " (every environment)" } else { "" }, settings[0]);
        } else {
            for (e, s) in envs.iter().zip(&settings) {
                println!("  settings of {}: {s}", e["env"].as_str().unwrap_or("?"));
            }
        }
        if let Some(why) = r["refused"].as_str() {
            println!("  refused: {why}");
            continue;
        }
        let runs = r["runs"].as_array().cloned().unwrap_or_default();
        if let Some(sim) = runs.first().and_then(|m| m["simulator"].as_str()) {
            println!("  simulator: {sim}");
        }
        println!(
            "  {:>7} {:>22} {:>12} {:>12} {:>12} {:>8} {:>16} {:>10} {:>12}",
            "worlds",
            "first step (build+1)",
            "gpu zero",
            "gpu random",
            "cpu random",
            "gpu/cpu",
            "contacts/world",
            "rows/world",
            "device B/world"
        );
        for m in &runs {
            let first = format!("{:.3} + {:.3} s", f(&m["build_s"]).unwrap_or(f64::NAN), f(&m["first_step_s"]).unwrap_or(f64::NAN));
            let rows = match f(&m["rows_per_world"]) {
                Some(x) => format!("{x:.1}"),
                None => "n/a".into(),
            };
            let contacts = format!(
                "{:.1} (cpu {:.1})",
                f(&m["contacts_per_world"]).unwrap_or(f64::NAN),
                f(&m["cpu"]["contacts_per_world"]).unwrap_or(f64::NAN)
            );
            println!(
                "  {:>7} {:>22} {} {} {} {} {:>16} {:>10} {:>12}",
                m["worlds"].as_u64().unwrap_or(0),
                first,
                fmt_sps(f(&m["zero_sps"])),
                fmt_sps(f(&m["random_sps"])),
                fmt_sps(f(&m["cpu"]["random_sps"])),
                fmt_ratio(f(&m["random_sps"]), f(&m["cpu"]["random_sps"])),
                contacts,
                rows,
                m["device_bytes_per_world"].as_u64().unwrap_or(0)
            );
        }
        let bad: u64 = runs.iter().map(|m| m["instabilities"].as_u64().unwrap_or(0)).sum();
        let cpu_bad: u64 = runs.iter().map(|m| m["cpu"]["instabilities"].as_u64().unwrap_or(0)).sum();
        println!("  instabilities (reset worlds): gpu {bad}, cpu {cpu_bad}");
        if runs.iter().any(|m| m["rows_per_world"].is_null()) {
            println!("  rows/world: n/a until the GPU backend hands out constraint rows");
        }
        if runs.iter().any(|m| m.get("mjx").is_some()) {
            println!("  peers on the same MJCF (x zero, x random: mxt gpu / that peer, under zero and random controls):");
            println!(
                "  {:>7} {:>12} {:>12} {:>8} {:>8} {:>12} {:>12} {:>8} {:>8}",
                "worlds", "MJX zero", "MJX random", "x zero", "x random", "Warp zero", "Warp random", "x zero", "x random"
            );
            for m in &runs {
                let (mjx, warp) = (&m["mjx"], &m["warp"]);
                println!(
                    "  {:>7} {} {} {} {} {} {} {} {}",
                    m["worlds"].as_u64().unwrap_or(0),
                    fmt_sps(f(&mjx["zero_sps"])),
                    fmt_sps(f(&mjx["random_sps"])),
                    fmt_ratio(f(&m["zero_sps"]), f(&mjx["zero_sps"])),
                    fmt_ratio(f(&m["random_sps"]), f(&mjx["random_sps"])),
                    fmt_sps(f(&warp["zero_sps"])),
                    fmt_sps(f(&warp["random_sps"])),
                    fmt_ratio(f(&m["zero_sps"]), f(&warp["zero_sps"])),
                    fmt_ratio(f(&m["random_sps"]), f(&warp["random_sps"]))
                );
            }
            for m in &runs {
                for (name, peer) in [("MJX", &m["mjx"]), ("MuJoCo Warp", &m["warp"])] {
                    if let Some(e) = peer["error"].as_str() {
                        let line = format!("  {name}: {e}");
                        if !said.contains(&line) {
                            println!("{line}");
                            said.push(line);
                        }
                    }
                }
            }
        }
    }
}
