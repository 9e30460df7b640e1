//! `mxt step MODEL.xml --steps N [--seed S] [--out TRAJ.json]`: steps the
//! model under uniform random controls (within `ctrlrange`, or [-1, 1] for
//! unlimited actuators) drawn from the seed.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::mjcf::read_mjcf_file;
use mxt_sim::physics::Physics;
use mxt_sim::rng::Rng;
use mxt_sim::{CpuPhysics, Data, Model};
use serde_json::json;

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
    /// Write the trajectory (time, qpos, qvel per state; ctrl per step) as JSON.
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

pub fn run(args: Args) -> anyhow::Result<()> {
    let (model, d) = load_model(&args.model)?;
    let model = Arc::new(model);
    // One world of the batched-physics seam: checked steps as MuJoCo's mj_step
    // (a divergence is reported and the world reset, never silent).
    let mut physics = CpuPhysics::from_models(vec![model.clone()])?;
    physics.data_mut()[0] = d;
    let mut rng = Rng::new(args.seed);
    let keep = args.out.is_some();
    let (mut times, mut qpos, mut qvel, mut ctrl) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut u = vec![0.0; model.nu];
    if keep {
        let d = &physics.data()[0];
        times.push(d.time);
        qpos.push(d.qpos.clone());
        qvel.push(d.qvel.clone());
    }
    let mut diverged = 0usize;
    let start = Instant::now();
    for _ in 0..args.steps {
        for (i, c) in u.iter_mut().enumerate() {
            let (lo, hi) = if model.actuator_ctrllimited[i] {
                (model.actuator_ctrlrange[2 * i], model.actuator_ctrlrange[2 * i + 1])
            } else {
                (-1.0, 1.0)
            };
            *c = rng.range(lo, hi);
        }
        for bad in physics.rollout(&u, 1)? {
            diverged += 1;
            if diverged <= 3 {
                eprintln!("warning: {bad}");
            }
        }
        if keep {
            let d = &physics.data()[0];
            times.push(d.time);
            qpos.push(d.qpos.clone());
            qvel.push(d.qvel.clone());
            ctrl.push(d.ctrl.clone());
        }
    }
    let wall = start.elapsed().as_secs_f64();
    if diverged > 3 {
        eprintln!("warning: {diverged} divergences in {} steps (the first 3 shown)", args.steps);
    }
    let d = &physics.data()[0];
    match &args.out {
        Some(path) => {
            let traj = json!({
                "model": model.name,
                "timestep": model.opt.timestep,
                "seed": args.seed,
                "steps": args.steps,
                "time": times,
                "qpos": qpos,
                "qvel": qvel,
                "ctrl": ctrl,
            });
            write_atomic(path, (serde_json::to_string(&traj)? + "\n").as_bytes())?;
        }
        None => {
            let norm = d.qpos.iter().map(|x| x * x).sum::<f64>().sqrt();
            println!("steps: {}", args.steps);
            println!("sim time: {:.6} s", d.time);
            println!("final qpos norm: {norm:.9}");
            println!("wall time: {:.3} ms", wall * 1e3);
            println!("steps/s: {:.0}", if wall > 0.0 { args.steps as f64 / wall } else { f64::INFINITY });
        }
    }
    Ok(())
}
