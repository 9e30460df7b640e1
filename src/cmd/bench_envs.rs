//! `mxt bench envs`: control steps per second of a `VecEnv` of mixed
//! environments (every procedural morphology family and task family), with
//! seeded random actions, on one thread and on all of rayon's threads
//! (`mxt_env::bench::measure`). With `--sim gpu`, the same mix over a GPU
//! batch twice: driven by the CPU task runtime (`VecEnv` over `GpuPhysics`)
//! and by the device one (`mxt_gpu_env::GpuVecEnv`), with the device
//! runtime's split of time.

use anyhow::{bail, Context};
use mxt_compiler::catalogue::Catalogue;
use mxt_compiler::compose;
use mxt_env::bench::{self, MIX};
use mxt_env::EnvConfig;

#[derive(clap::Args)]
pub struct EnvsArgs {
    /// Environments in the batch.
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    /// Timed control steps (each is `frame_skip` = 10 physics steps per environment).
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Observation config.
    #[arg(long, default_value = "mtg_v2_base_m")]
    pub obs: String,
    #[command(flatten)]
    pub sim: super::sim::SimArgs,
}

pub fn run(args: EnvsArgs) -> anyhow::Result<()> {
    if args.batch == 0 || args.steps == 0 {
        bail!("--batch and --steps must be at least 1");
    }
    let catalogue = Catalogue::load()?;
    let scenes = bench::mix(args.batch)
        .into_iter()
        .map(|n| compose::compile_env_in(&catalogue, n).with_context(|| format!("compiling {n}")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let cfg = EnvConfig { obs: args.obs.clone(), ..EnvConfig::default() };
    let runtime = args.sim.runtime()?;
    if args.sim.sim == super::sim::Sim::Gpu {
        return run_gpu(&args, &scenes, &cfg, runtime);
    }
    let threads = rayon::current_num_threads();
    println!(
        "env benchmark: {} environments ({} kinds: {}), {} control steps, frame skip 10, {}",
        args.batch,
        MIX.len().min(args.batch),
        MIX[..MIX.len().min(args.batch)].join(", "),
        args.steps,
        cfg.obs
    );
    let mut counts = vec![1];
    if threads > 1 {
        counts.push(threads);
    }
    for n in counts {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().context("thread pool")?;
        let t = pool.install(|| bench::measure(&scenes, &cfg, args.steps, 0))?;
        println!(
            "  {n:>2} thread(s): {:>10.0} env steps/s ({:>11.0} physics steps/s, {} auto-resets, {:.2} s)",
            t.env_steps_per_s, t.physics_steps_per_s, t.resets, t.seconds
        );
    }
    Ok(())
}

/// `--sim gpu`: the host task runtime over a GPU batch, then the device one.
fn run_gpu(args: &EnvsArgs, scenes: &[mxt_compiler::scene::Scene], cfg: &EnvConfig, runtime: super::sim::GpuRuntime) -> anyhow::Result<()> {
    use super::sim::Batch;
    let tasks = scenes.iter().map(|s| mxt_env::EnvTask::new(s, cfg)).collect::<Result<Vec<_>, _>>()?;
    let models: Vec<_> = tasks.iter().map(|t| t.model_arc().clone()).collect();
    // One batch steps every world alike (VecEnv and GpuVecEnv check it).
    let skip = tasks.first().map_or(1, |t| t.frame_skip()) as f64;
    let batch = Batch::gpu(runtime, models.clone())?;
    println!(
        "env benchmark on the GPU ({}): {} environments of the mix, {} control steps, frame skip 10, {}",
        batch.label(),
        args.batch,
        args.steps,
        cfg.obs
    );
    let host = match batch {
        Batch::Wgpu(g) => bench::measure_vec_env(mxt_env::VecEnv::with_physics(tasks.clone(), Box::new(g), 0)?, args.steps, 0)?,
        #[cfg(feature = "cuda")]
        Batch::Cuda(g) => bench::measure_vec_env(mxt_env::VecEnv::with_physics(tasks.clone(), Box::new(g), 0)?, args.steps, 0)?,
        Batch::Cpu(_) => unreachable!("Batch::gpu makes a GPU batch"),
    };
    println!(
        "  host task runtime (VecEnv over GpuPhysics): {:>10.0} env steps/s ({:>11.0} physics steps/s, {} auto-resets, {:.2} s)",
        host.env_steps_per_s, host.physics_steps_per_s, host.resets, host.seconds
    );
    let dev = match Batch::gpu(runtime, models)? {
        Batch::Wgpu(g) => time_device_runtime(tasks, g, args.steps)?,
        #[cfg(feature = "cuda")]
        Batch::Cuda(g) => time_device_runtime(tasks, g, args.steps)?,
        Batch::Cpu(_) => unreachable!("Batch::gpu makes a GPU batch"),
    };
    let (t, seconds, resets) = dev;
    let rate = (args.steps * args.batch) as f64 / seconds;
    println!(
        "  device task runtime (GpuVecEnv):             {rate:>10.0} env steps/s ({:>11.0} physics steps/s, {resets} auto-resets, {seconds:.2} s); x{:.2} the host runtime",
        rate * skip,
        rate / host.env_steps_per_s
    );
    let part = |d: std::time::Duration| 100.0 * d.as_secs_f64() / seconds;
    println!(
        "    time: physics {:.1}%, observations + rewards + flags {:.1}%, actions {:.1}%, resets {:.1}% (and the actions' upload from the host)",
        part(t.physics),
        part(t.task),
        part(t.actions),
        part(t.resets)
    );
    Ok(())
}

/// 5 untimed then `steps` timed control steps of a [`mxt_gpu_env::GpuVecEnv`]
/// with seeded random per-row actions (drawn before the clock starts):
/// its split of time, the seconds, and the episodes that ended.
fn time_device_runtime<R: mxt_gpu::cubecl::Runtime>(
    tasks: Vec<mxt_env::EnvTask>,
    physics: mxt_gpu::GpuPhysics<R>,
    steps: usize,
) -> anyhow::Result<(mxt_gpu_env::StepTimes, f64, usize)> {
    let mut env = mxt_gpu_env::GpuVecEnv::new(tasks, physics, 0)?;
    let mut rng = mxt_sim::rng::Rng::new(1);
    let n = env.len() * env.rows();
    let mut draw = || -> Vec<f32> { (0..n).map(|_| rng.range(-1.0, 1.0) as f32).collect() };
    for _ in 0..5 {
        env.step_rows(&draw())?;
    }
    let actions: Vec<Vec<f32>> = (0..steps).map(|_| draw()).collect();
    env.reset_times();
    let mut resets = 0;
    let t = std::time::Instant::now();
    for a in &actions {
        env.step_rows(a)?;
        resets += env.ended().iter().filter(|e| e.is_some()).count();
    }
    Ok((*env.times(), t.elapsed().as_secs_f64().max(1e-12), resets))
}
