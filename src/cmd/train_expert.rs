//! `mxt train-expert ENV [--steps N --num-envs E --seed S --out DIR --resume]`:
//! a PPO expert for one environment (docs/ppo.md), on CPU. Writes
//! DIR/expert.mxtppo (resumable checkpoint), DIR/learning.csv,
//! DIR/learning.png and DIR/summary.json. Simulated environments come from
//! `mxt_unimal::env_scene` through `mxt_policy::ppo::sim::SimEnvs`;
//! `toy:point_mass` trains on the toy 2-D point mass instead.

use std::path::PathBuf;

use mxt_policy::backend::BackendKind;
use mxt_policy::ppo::toy::PointMass;
use mxt_policy::ppo::{run as run_ppo, Envs, Ppo, PpoConfig, RunFiles, RunOptions, RunSummary};
use mxt_policy::CpuTrain;

use crate::pipeline::expert;
use crate::pipeline::preset::ExpertStage;

/// The toy environment's name.
const TOY: &str = "toy:point_mass";

#[derive(clap::Args)]
pub struct Args {
    /// Environment name (catalogue or unimal), or `toy:point_mass`.
    #[arg(required_unless_present = "division")]
    pub env: Option<String>,
    /// Train the expert of every environment of this division instead, each
    /// in `--out/ENV` by its own `mxt train-expert` process (`--jobs` at a
    /// time, sharing the GPU with `--sim gpu`); resumes finished and
    /// interrupted runs; `--time-limit` bounds the whole call.
    #[arg(long, conflicts_with = "env")]
    pub division: Option<String>,
    /// With `--division`: trainings running at once.
    #[arg(long, default_value_t = 1, requires = "division")]
    pub jobs: usize,
    /// Simulator of the training rollouts (`--sim gpu`: physics and the task
    /// runtime on the GPU, the learner where --backend says); evaluations run
    /// on the CPU simulator (f64) either way.
    #[command(flatten)]
    pub sim: super::sim::SimArgs,
    /// Total environment steps (a resumed run trains up to this count).
    #[arg(long, default_value_t = 10_000_000)]
    pub steps: u64,
    /// Parallel environments (the original's 2048; the CPU preset's 128).
    #[arg(long)]
    pub num_envs: Option<usize>,
    /// Seed of the weights, action noise, minibatches and environment resets.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue from the checkpoint in --out (its settings; --steps is the new total, --lr a new rate,
    /// --heading-reward a new heading weight).
    #[arg(long)]
    pub resume: bool,
    /// Hyperparameter preset: `cpu` (scaled to 128 environments) or `brax` (the original's).
    #[arg(long, default_value = "cpu")]
    pub preset: String,
    /// Sequences per minibatch (default: the preset's; with --num-envs alone it scales with E).
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// Minibatches per update (default: the preset's).
    #[arg(long)]
    pub minibatches: Option<usize>,
    /// Adam learning rate. With `--resume` it replaces the checkpoint's rate
    /// from there on (a fine-tuning phase); every other training flag then
    /// comes from the checkpoint.
    #[arg(long)]
    pub lr: Option<f64>,
    /// Progress bonus per unit of normalized distance gained (PPO's
    /// `progress_reward`, potential-based shaping; 0: the original's reward).
    #[arg(long)]
    pub progress_reward: Option<f64>,
    /// Heading bonus for turning the root towards the goal (PPO's
    /// `heading_reward`, potential-based shaping for bodies with a front such
    /// as the worm; 0: off). With `--resume` it replaces the checkpoint's weight.
    #[arg(long)]
    pub heading_reward: Option<f64>,
    /// Rewards are multiplied by this in the loss (the original's 1).
    #[arg(long)]
    pub reward_scaling: Option<f64>,
    /// Entropy bonus weight (the original's 0.01).
    #[arg(long)]
    pub entropy_cost: Option<f64>,
    /// Discount of returns and GAE (the original's 0.97).
    #[arg(long)]
    pub discount: Option<f64>,
    /// Standardize advantages per minibatch (newer Brax's default; off in the original).
    #[arg(long)]
    pub normalize_advantage: bool,
    /// Policy MLP hidden sizes, comma-separated (the original's 256,256).
    #[arg(long, value_delimiter = ',')]
    pub policy_hidden: Option<Vec<usize>>,
    /// Value MLP hidden sizes, comma-separated (the original's 256,256).
    #[arg(long, value_delimiter = ',')]
    pub value_hidden: Option<Vec<usize>>,
    /// Activation of both MLPs: relu (the original's) or swish (Brax's default,
    /// that of the experts in docs/experts/).
    #[arg(long)]
    pub activation: Option<String>,
    /// Every training environment keeps the goal of its first episode for
    /// the whole run, as the original (facts 15.5); default: a new goal at
    /// every reset.
    #[arg(long)]
    pub fixed_goals: bool,
    /// Checkpoint (and environment re-reset) every N updates.
    #[arg(long)]
    pub checkpoint_every: Option<u64>,
    /// Deterministic evaluation every N updates.
    #[arg(long)]
    pub eval_every: Option<u64>,
    /// Episodes per evaluation (run on as many evaluation environments).
    #[arg(long)]
    pub eval_episodes: Option<usize>,
    /// Episode length of the toy environment.
    #[arg(long, default_value_t = 50)]
    pub toy_horizon: u32,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Stop (checkpoint, evaluation, summary) at the first checkpoint after
    /// this many seconds; `--resume` continues the run bit-identically.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Learner backend: ndarray (CPU) or wgpu (GPU; needs a build with `--features gpu`).
    /// The environments step on the simulator of --sim; checkpoints are the same on both.
    #[arg(long, default_value = "ndarray")]
    pub backend: String,
}

fn config(args: &Args) -> anyhow::Result<PpoConfig> {
    if let Some(lr) = args.lr {
        if !(lr > 0.0 && lr.is_finite()) {
            anyhow::bail!("--lr must be a positive number, got {lr}");
        }
    }
    let base = expert::preset_config(&args.preset)?;
    let stage = ExpertStage {
        kept: None,
        steps: args.steps,
        preset: args.preset.clone(),
        num_envs: args.num_envs,
        batch_size: args.batch_size,
        minibatches: args.minibatches,
        lr: args.lr,
        checkpoint_every: args.checkpoint_every,
        eval_every: args.eval_every,
        progress_reward: args.progress_reward,
        heading_reward: args.heading_reward,
        reward_scaling: args.reward_scaling,
        normalize_advantage: args.normalize_advantage,
        entropy_cost: args.entropy_cost,
        discount: args.discount,
        policy_hidden: args.policy_hidden.clone(),
        value_hidden: args.value_hidden.clone(),
        activation: args.activation.clone(),
        fixed_goals: args.fixed_goals,
        eval_episodes: args.eval_episodes.unwrap_or(base.eval_episodes),
    };
    let mut c = expert::ppo_config(&stage, args.seed)?;
    // Unlike the pipeline, an explicit episode count is not capped at the training batch.
    c.eval_episodes = stage.eval_episodes;
    c.validate()?;
    Ok(c)
}

fn options(args: &Args) -> RunOptions {
    RunOptions {
        resume: args.resume,
        progress: !args.quiet,
        time_limit: args.time_limit.map(std::time::Duration::from_secs_f64),
        resume_lr: args.lr.filter(|_| args.resume),
        resume_heading_reward: args.heading_reward.filter(|_| args.resume),
    }
}

fn train<E: Envs>(train: &mut E, eval: &mut E, c: &PpoConfig, args: &Args) -> anyhow::Result<RunSummary> {
    let info = serde_json::json!({ "env": args.env_name() });
    match BackendKind::parse(&args.backend)? {
        BackendKind::NdArray => Ok(run_ppo::<CpuTrain, E, E>(train, Some(eval), c, info, &args.out, &options(args), &Default::default())?),
        BackendKind::Wgpu => train_wgpu(train, eval, c, info, args),
    }
}

#[cfg(feature = "gpu")]
fn train_wgpu<E: Envs>(train: &mut E, eval: &mut E, c: &PpoConfig, info: serde_json::Value, args: &Args) -> anyhow::Result<RunSummary> {
    let (device, label) = mxt_policy::backend::gpu_device()?;
    eprintln!("wgpu device: {label}");
    Ok(run_ppo::<mxt_policy::GpuTrain, E, E>(train, Some(eval), c, info, &args.out, &options(args), &device)?)
}

#[cfg(not(feature = "gpu"))]
fn train_wgpu<E: Envs>(_: &mut E, _: &mut E, _: &PpoConfig, _: serde_json::Value, _: &Args) -> anyhow::Result<RunSummary> {
    BackendKind::Wgpu.require()?;
    anyhow::bail!("the wgpu backend is not built")
}

impl Args {
    /// The environment of a single run (clap requires it without `--division`).
    pub fn env_name(&self) -> &str {
        self.env.as_deref().unwrap_or_default()
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    BackendKind::parse(&args.backend)?.require()?;
    if let Some(division) = &args.division {
        return super::train_division::run(division, &args);
    }
    let mut c = config(&args)?;
    let ckpt = RunFiles::in_dir(&args.out).checkpoint;
    if args.resume && ckpt.exists() {
        // The batch size must be the checkpoint's, whatever the flags say.
        let (stored, _) = Ppo::<CpuTrain>::info_of(&ckpt)?;
        c = PpoConfig { total_steps: args.steps, heading_reward: args.heading_reward.unwrap_or(stored.heading_reward), ..stored };
    }
    let summary = if args.env_name() == TOY {
        let mut envs = PointMass::new(c.num_envs, args.toy_horizon);
        let mut eval = PointMass::new(c.eval_episodes, args.toy_horizon);
        train(&mut envs, &mut eval, &c, &args)?
    } else {
        sim::train_sim(&c, &args)?
    };
    let eval = summary
        .eval
        .map(|e| {
            format!("deterministic final distance {:.4}, success {:.3} over {} episodes", e.mean_final_distance, e.success_rate, e.episodes)
        })
        .unwrap_or_else(|| "no evaluation".into());
    println!(
        "trained {} for {} env steps ({} updates): {eval}; {:.0} env steps/s in rollouts, {:.1} s of updates; wrote {}",
        args.env_name(),
        summary.env_steps,
        summary.updates,
        summary.rollout_steps_per_s,
        summary.sgd_s,
        args.out.display()
    );
    Ok(())
}

mod sim {
    use mxt_env::EnvConfig;
    use mxt_policy::ppo::sim::{SimEnvs, PPO_OBS_CONFIG};

    use super::*;

    /// A catalogue or unimal environment, observed as the original's PPO
    /// (`amorpheus`, no history, the task's frame skip).
    pub fn train_sim(c: &PpoConfig, args: &Args) -> anyhow::Result<RunSummary> {
        let scene = mxt_unimal::env_scene(args.env_name())?;
        let cfg = EnvConfig { obs: PPO_OBS_CONFIG.to_string(), history: 1, frame_skip: 0 };
        let envs = match args.sim.sim {
            crate::cmd::sim::Sim::Cpu => {
                args.sim.runtime()?;
                SimEnvs::new(&scene, &cfg, c.num_envs)?
            }
            crate::cmd::sim::Sim::Gpu => {
                // The device task runtime: observations, rewards and episode
                // ends are computed on the GPU; the learner gets their host copies.
                let task = mxt_env::EnvTask::new(&scene, &cfg)?;
                let models = vec![task.model_arc().clone(); c.num_envs];
                let batch = crate::cmd::sim::Batch::gpu(args.sim.runtime()?, models)?;
                SimEnvs::from_batch(batch.into_task_batch(vec![task; c.num_envs], 0)?)?
            }
        };
        let mut envs = envs.with_progress_reward(c.progress_reward).with_heading_reward(c.heading_reward)?.with_fixed_goals(c.fixed_goals);
        let mut eval = SimEnvs::new(&scene, &cfg, c.eval_episodes)?;
        train(&mut envs, &mut eval, c, args)
    }
}
