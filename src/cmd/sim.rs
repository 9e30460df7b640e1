//! `--sim cpu|gpu` and `--gpu-runtime wgpu|cuda` of the simulating commands
//! (`mxt forward`, `mxt step`, `mxt bench gpu`): one batch of worlds behind
//! the batched-physics seam (`mxt_sim::physics::Physics`), on mxt-sim (f64,
//! rayon) or on mxt-gpu (f32, a compute device).

use std::sync::Arc;

use anyhow::bail;
use mxt_gpu::GpuPhysics;
use mxt_sim::physics::Physics;
use mxt_sim::{CpuPhysics, Model};

/// Which simulator steps the worlds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Sim {
    /// mxt-sim: f64, every feature, rayon over the worlds.
    #[default]
    Cpu,
    /// mxt-gpu: f32 on a compute device, one device thread per world.
    Gpu,
}

impl Sim {
    pub fn name(self) -> &'static str {
        match self {
            Sim::Cpu => "cpu",
            Sim::Gpu => "gpu",
        }
    }
}

/// Which CubeCL runtime drives the device of `--sim gpu`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum GpuRuntime {
    /// wgpu on Vulkan (Mesa's lavapipe on a machine without a GPU).
    #[default]
    Wgpu,
    /// CUDA (NVIDIA driver and NVRTC, loaded at run time; needs mxt built with `--features cuda`).
    Cuda,
}

impl GpuRuntime {
    pub fn name(self) -> &'static str {
        match self {
            GpuRuntime::Wgpu => "wgpu",
            GpuRuntime::Cuda => "cuda",
        }
    }
}

/// The simulator flags, flattened into a command's arguments.
#[derive(clap::Args, Clone, Debug)]
pub struct SimArgs {
    /// Simulator: cpu (mxt-sim, f64) or gpu (mxt-gpu, f32).
    #[arg(long, value_enum, default_value_t = Sim::Cpu)]
    pub sim: Sim,
    /// Runtime of --sim gpu: wgpu (Vulkan; lavapipe without a GPU) or cuda (mxt built with `--features cuda`) [default: wgpu].
    #[arg(long, value_enum)]
    pub gpu_runtime: Option<GpuRuntime>,
}

impl SimArgs {
    /// The runtime `--sim gpu` uses; an error when `--gpu-runtime` comes without `--sim gpu`.
    pub fn runtime(&self) -> anyhow::Result<GpuRuntime> {
        if self.sim == Sim::Cpu && self.gpu_runtime.is_some() {
            bail!("--gpu-runtime applies to --sim gpu only");
        }
        Ok(self.gpu_runtime.unwrap_or_default())
    }

    /// A batch of these worlds on the chosen simulator.
    pub fn batch(&self, models: Vec<Arc<Model>>) -> anyhow::Result<Batch> {
        let runtime = self.runtime()?;
        match self.sim {
            Sim::Cpu => Batch::cpu(models),
            Sim::Gpu => Batch::gpu(runtime, models),
        }
    }
}

/// Most host memory a batch may ask for (worlds x `Model::memory_per_world`),
/// so that an absurd `--worlds` is an error, not an allocation failure.
const MAX_BATCH_BYTES: usize = 64 << 30;

/// Most worlds of one batch (the GPU's world table indexes with `u32`).
const MAX_WORLDS: usize = 1 << 26;

/// Checks that `worlds` worlds of `model` make a batch that can be built.
pub fn check_worlds(worlds: usize, model: &Model) -> anyhow::Result<()> {
    if worlds == 0 {
        bail!("--worlds must be at least 1");
    }
    if worlds > MAX_WORLDS {
        bail!("--worlds {worlds}: at most {MAX_WORLDS} worlds in one batch");
    }
    let bytes = worlds.saturating_mul(model.memory_per_world());
    let (limit, what) = match available_memory() {
        Some(a) if a < MAX_BATCH_BYTES => (a, "the memory available on this machine"),
        _ => (MAX_BATCH_BYTES, "what one batch may take"),
    };
    if bytes > limit {
        bail!(
            "--worlds {worlds}: {worlds} worlds of '{}' need {:.1} GB of host memory ({} bytes each), more than {what} ({:.1} GB)",
            model.name,
            bytes as f64 / 1e9,
            model.memory_per_world(),
            limit as f64 / 1e9
        );
    }
    Ok(())
}

/// `MemAvailable` of /proc/meminfo (Linux), in bytes.
fn available_memory() -> Option<usize> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: usize = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb.saturating_mul(1024))
}

/// A batch of worlds on one simulator.
// One per command, never in a collection: the size of the GPU variants is
// not worth a box.
#[allow(clippy::large_enum_variant)]
pub enum Batch {
    Cpu(CpuPhysics),
    Wgpu(GpuPhysics<mxt_gpu::WgpuRuntime>),
    #[cfg(feature = "cuda")]
    Cuda(GpuPhysics<mxt_gpu::cubecl::cuda::CudaRuntime>),
}

/// `$body` with `$g` bound to the batch's GpuPhysics, whatever its runtime;
/// `$cpu` for the CPU batch.
macro_rules! on_gpu {
    ($batch:expr, $g:ident => $body:expr, $c:ident => $cpu:expr) => {
        match $batch {
            Batch::Cpu($c) => $cpu,
            Batch::Wgpu($g) => $body,
            #[cfg(feature = "cuda")]
            Batch::Cuda($g) => $body,
        }
    };
}

impl Batch {
    pub fn cpu(models: Vec<Arc<Model>>) -> anyhow::Result<Batch> {
        Ok(Batch::Cpu(CpuPhysics::from_models(models)?))
    }

    /// A GPU batch; `GpuError`'s message when there is no device or a model is refused.
    pub fn gpu(runtime: GpuRuntime, models: Vec<Arc<Model>>) -> anyhow::Result<Batch> {
        match runtime {
            GpuRuntime::Wgpu => Ok(Batch::Wgpu(GpuPhysics::from_models(models)?)),
            #[cfg(feature = "cuda")]
            GpuRuntime::Cuda => Ok(Batch::Cuda(GpuPhysics::from_models_cuda(models)?)),
            #[cfg(not(feature = "cuda"))]
            GpuRuntime::Cuda => {
                bail!("--gpu-runtime cuda: this mxt was built without CUDA (rebuild with `cargo build --release --features cuda`)")
            }
        }
    }

    /// `tasks` (world `i` of this batch is task `i`'s model) stepped by the
    /// task runtime of this simulator: the host's (`VecEnv`) over a CPU
    /// batch, the device's (`GpuVecEnv`: actions, observations, rewards and
    /// episode ends as kernels) over a GPU one.
    pub fn into_task_batch(self, tasks: Vec<mxt_env::EnvTask>, seed: u64) -> anyhow::Result<Box<dyn mxt_env::TaskBatch>> {
        Ok(match self {
            Batch::Cpu(c) => Box::new(mxt_env::VecEnv::with_physics(tasks, Box::new(c), seed)?),
            Batch::Wgpu(g) => Box::new(mxt_gpu_env::GpuVecEnv::new(tasks, g, seed)?),
            #[cfg(feature = "cuda")]
            Batch::Cuda(g) => Box::new(mxt_gpu_env::GpuVecEnv::new(tasks, g, seed)?),
        })
    }

    pub fn physics(&self) -> &dyn Physics {
        on_gpu!(self, g => g as &dyn Physics, c => c as &dyn Physics)
    }

    pub fn physics_mut(&mut self) -> &mut dyn Physics {
        on_gpu!(self, g => g as &mut dyn Physics, c => c as &mut dyn Physics)
    }

    /// The simulator and runtime, as printed: `cpu`, `gpu (wgpu<wgsl>)`.
    pub fn label(&self) -> String {
        on_gpu!(self, g => format!("gpu ({})", runtime_name(g)), _c => "cpu".to_string())
    }

    /// Device bytes per world of a GPU batch ([`GpuPhysics::bytes_per_world`]).
    pub fn device_bytes_per_world(&self) -> Option<usize> {
        on_gpu!(self, g => Some(g.bytes_per_world()), _c => None)
    }

    /// A GPU batch's device `Data` array by its MuJoCo name (every world's,
    /// back to back), `None` when the device does not hold it or the batch
    /// is on the CPU.
    pub fn device_data(&self, name: &str) -> Option<Vec<f64>> {
        on_gpu!(self, g => g.read_data(name), _c => None)
    }

    /// Per world, the constraint rows of the last step (GPU batches).
    pub fn gpu_rows(&self) -> Option<Vec<usize>> {
        on_gpu!(self, g => g.solver_counts().ok().map(|c| c.iter().map(|k| k.nefc).collect()), _c => None)
    }

    /// The CPU batch, if it is one.
    pub fn as_cpu_mut(&mut self) -> Option<&mut CpuPhysics> {
        on_gpu!(self, _g => None, c => Some(c))
    }

    /// `forward` on every world's current state (GPU batches; the CPU
    /// batch's `Data` are reached directly).
    pub fn gpu_forward(&mut self) {
        on_gpu!(self, g => g.forward(), _c => ())
    }
}

fn runtime_name<R: mxt_gpu::cubecl::Runtime>(g: &GpuPhysics<R>) -> &'static str {
    R::name(g.client())
}
