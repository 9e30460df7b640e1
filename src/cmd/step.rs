//! `mxt step MODEL.xml --steps N [--seed S] [--worlds W] [--sim cpu|gpu] [--out TRAJ.json]`:
//! steps W worlds of the model under uniform random controls (within
//! `ctrlrange`, or [-1, 1] for unlimited actuators), each world drawing
//! from its own stream of the seed (world 0 draws what a single world does).
//! The trajectory file holds world 0 and nothing that depends on the run
//! (no timings), so equal seeds give byte-identical files.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::mjcf::read_mjcf_file;
use mxt_sim::physics::{Field, Physics};
use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};
use serde_json::json;

use super::sim::{Sim, SimArgs};

#[derive(clap::Args)]
pub struct Args {
    /// MJCF model.
    pub model: PathBuf,
    /// Number of steps.
    #[arg(long)]
    pub steps: usize,
    /// Seed of the random controls.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worlds of the model stepped together, each under its own random controls.
    #[arg(long, default_value_t = 1)]
    pub worlds: usize,
    #[command(flatten)]
    pub sim: SimArgs,
    /// Write world 0's trajectory (time, qpos, qvel per state; ctrl per step) as JSON.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Reads an MJCF file into a model and its data.
pub fn load_model(path: &Path) -> anyhow::Result<(Model, Data)> {
    let scene = read_mjcf_file(path)?;
    let model = Model::from_scene(&scene).with_context(|| format!("building the model of {}", path.display()))?;
    let data = Data::try_new(&model)?;
    Ok((model, data))
}

/// World `w`'s stream of random controls: world 0 the seed's own stream
/// (what `mxt step` has always drawn), the others streams derived from it.
pub fn world_rng(seed: u64, w: usize) -> Rng {
    if w == 0 {
        Rng::new(seed)
    } else {
        Rng::derived(seed, &format!("world-{w}"))
    }
}

/// One step's controls of one world: uniform in each actuator's
/// `ctrlrange`, in [-1, 1] where it has none.
pub fn draw_controls(m: &Model, rng: &mut Rng, out: &mut [f64]) {
    for (i, c) in out.iter_mut().enumerate() {
        let (lo, hi) = if m.actuator_ctrllimited[i] { (m.actuator_ctrlrange[2 * i], m.actuator_ctrlrange[2 * i + 1]) } else { (-1.0, 1.0) };
        *c = rng.range(lo, hi);
    }
}

/// World 0's slice of `field`.
fn world0(p: &dyn Physics, field: Field) -> anyhow::Result<Vec<f64>> {
    let mut all = vec![0.0; p.layout().len(field)];
    p.read(field, &mut all)?;
    all.truncate(p.layout().range(field, 0).end);
    Ok(all)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (model, _) = load_model(&args.model)?;
    let model = Arc::new(model);
    let n = args.worlds;
    super::sim::check_worlds(n, &model)?;
    let build_start = Instant::now();
    // The batched-physics seam on either simulator: checked steps as
    // MuJoCo's mj_step (a divergence is reported and the world reset, never silent).
    let mut batch = args.sim.batch(vec![model.clone(); n])?;
    let build = build_start.elapsed();
    let mut rngs: Vec<Rng> = (0..n).map(|w| world_rng(args.seed, w)).collect();
    let nu = model.nu;
    let keep = args.out.is_some();
    let (mut times, mut qpos, mut qvel, mut ctrl) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut u = vec![0.0; n * nu];
    if keep {
        let p = batch.physics();
        times.push(world0(p, Field::Time)?[0]);
        qpos.push(world0(p, Field::Qpos)?);
        qvel.push(world0(p, Field::Qvel)?);
    }
    let mut diverged = 0usize;
    let (mut first, mut wall) = (Duration::ZERO, Duration::ZERO);
    for k in 0..args.steps {
        for (w, rng) in rngs.iter_mut().enumerate() {
            draw_controls(&model, rng, &mut u[w * nu..(w + 1) * nu]);
        }
        let t = Instant::now();
        let bad = batch.physics_mut().rollout(&u, 1)?;
        let took = t.elapsed();
        wall += took;
        if k == 0 {
            first = took;
        }
        for b in bad {
            diverged += 1;
            if diverged <= 3 {
                eprintln!("warning: {b}");
            }
        }
        if keep {
            let p = batch.physics();
            times.push(world0(p, Field::Time)?[0]);
            qpos.push(world0(p, Field::Qpos)?);
            qvel.push(world0(p, Field::Qvel)?);
            ctrl.push(world0(p, Field::Ctrl)?);
        }
    }
    if diverged > 3 {
        eprintln!("warning: {diverged} divergences in {} steps of {n} world(s) (the first 3 shown)", args.steps);
    }
    match &args.out {
        Some(path) => {
            let traj = json!({
                "model": model.name,
                "timestep": model.opt.timestep,
                "seed": args.seed,
                "steps": args.steps,
                "worlds": n,
                "sim": args.sim.sim.name(),
                "world": 0,
                "time": times,
                "qpos": qpos,
                "qvel": qvel,
                "ctrl": ctrl,
            });
            write_atomic(path, (serde_json::to_string(&traj)? + "\n").as_bytes())?;
        }
        None => {
            let p = batch.physics();
            let q = world0(p, Field::Qpos)?;
            let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            // Rates leave the first step out when there are others: on the
            // GPU it compiles the kernels (unless cached), which is no rate.
            let (timed, secs) =
                if args.steps > 1 { (args.steps - 1, (wall - first).as_secs_f64()) } else { (args.steps, wall.as_secs_f64()) };
            let rate = |x: usize| if secs > 0.0 { x as f64 / secs } else { f64::INFINITY };
            println!("steps: {}", args.steps);
            println!("worlds: {n}");
            println!("simulator: {}", batch.label());
            println!("sim time: {:.6} s (world 0)", world0(p, Field::Time)?[0]);
            println!("final qpos norm: {norm:.9} (world 0)");
            println!("build: {:.3} ms", build.as_secs_f64() * 1e3);
            let note = if args.sim.sim == Sim::Gpu { " (compiles the kernels unless they are cached)" } else { "" };
            println!("first step: {:.3} ms{note}", first.as_secs_f64() * 1e3);
            println!("wall time: {:.3} ms (every step call)", wall.as_secs_f64() * 1e3);
            println!("steps/s: {:.0} ({timed} steps{})", rate(timed), if timed < args.steps { " after the first" } else { "" });
            println!("world-steps/s: {:.0}", rate(timed * n));
        }
    }
    Ok(())
}
