//! The backends a policy runs on, chosen at run time by name: `ndarray`
//! (CPU, always built) and `wgpu` (GPU through Vulkan, Metal or GL; Mesa's
//! lavapipe on a machine without a GPU), built with the `gpu` feature. The
//! models, the trainer and the checkpoints are the same code on both: the
//! backend is the type parameter `B` (docs/policy.md "GPU").
//!
//! [`measure_throughput`] is the training benchmark of `mxt bench policy`.

use std::time::Instant;

use burn::tensor::backend::AutodiffBackend;
use mxt_compiler::{Error, Result};

use crate::dataset::{DataSource, Dataset};
use crate::model::ModelConfig;
use crate::train::{data_shape, model_config, RunSpec, TrainOptions, Trainer};

/// A backend named on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendKind {
    /// burn's ndarray backend, f32, on the CPU.
    NdArray,
    /// burn's wgpu backend, f32, on the GPU wgpu picks (`gpu` feature).
    Wgpu,
}

impl BackendKind {
    /// Every backend, built or not.
    pub const ALL: [BackendKind; 2] = [BackendKind::NdArray, BackendKind::Wgpu];

    /// `ndarray` or `wgpu`.
    pub fn parse(text: &str) -> Result<BackendKind> {
        match text {
            "ndarray" => Ok(BackendKind::NdArray),
            "wgpu" => Ok(BackendKind::Wgpu),
            _ => Err(Error::invalid(format!("backend '{text}'"), "unknown backend; known: ndarray, wgpu")),
        }
    }

    /// The name [`BackendKind::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::NdArray => "ndarray",
            BackendKind::Wgpu => "wgpu",
        }
    }

    /// Whether this build has the backend.
    pub fn is_built(self) -> bool {
        match self {
            BackendKind::NdArray => true,
            BackendKind::Wgpu => cfg!(feature = "gpu"),
        }
    }

    /// `Ok` when this build has the backend, else an error naming the cargo feature that adds it.
    pub fn require(self) -> Result<()> {
        if self.is_built() {
            Ok(())
        } else {
            Err(Error::invalid(
                format!("backend '{}'", self.name()),
                "this mxt was built without it: rebuild with `--features gpu` (cargo build --release --features gpu)",
            ))
        }
    }

    /// The backends a `--backends` list names (every built one when empty),
    /// each checked to be in this build.
    pub fn selected(names: &[String]) -> Result<Vec<BackendKind>> {
        let kinds: Vec<BackendKind> = if names.is_empty() {
            BackendKind::ALL.into_iter().filter(|b| b.is_built()).collect()
        } else {
            names.iter().map(|b| BackendKind::parse(b)).collect::<Result<_>>()?
        };
        kinds.iter().try_for_each(|b| b.require())?;
        Ok(kinds)
    }
}

/// The wgpu inference backend (f32), with burn's kernel fusion.
#[cfg(feature = "gpu")]
pub type Gpu = burn::backend::Wgpu<f32, i32>;
/// The wgpu training backend.
#[cfg(feature = "gpu")]
pub type GpuTrain = burn::backend::Autodiff<Gpu>;

/// The wgpu device and a description of its adapter (name, type, graphics
/// API, driver). The runtime is set up on the first call, with the graphics
/// API wgpu prefers on this system (Vulkan on Linux); later calls return the
/// same device. `CUBECL_WGPU_DEFAULT_DEVICE` (e.g. `Cpu`) overrides the choice.
#[cfg(feature = "gpu")]
pub fn gpu_device() -> Result<(burn::backend::wgpu::WgpuDevice, String)> {
    use burn::backend::wgpu::{graphics::AutoGraphicsApi, init_setup, WgpuDevice};
    static SETUP: std::sync::OnceLock<std::result::Result<String, String>> = std::sync::OnceLock::new();
    let described = SETUP.get_or_init(|| {
        let device = WgpuDevice::DefaultDevice;
        // wgpu's adapter request panics when there is none; that is a missing
        // driver, reported as an error rather than a crash, so the process's
        // panic hook (mxt's says "internal error") stays quiet meanwhile.
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let setup = std::panic::catch_unwind(|| init_setup::<AutoGraphicsApi>(&device, Default::default()));
        std::panic::set_hook(hook);
        setup
            .map(|setup| {
                let info = setup.adapter.get_info();
                format!("{} ({:?}, {:?}, driver {} {})", info.name, info.device_type, info.backend, info.driver, info.driver_info)
            })
            .map_err(|panic| {
                let why = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown failure".into());
                format!("no usable wgpu adapter: {why} (on Linux: a Vulkan driver, e.g. mesa-vulkan-drivers for the CPU's lavapipe)")
            })
    });
    match described {
        Ok(d) => Ok((WgpuDevice::DefaultDevice, d.clone())),
        Err(e) => Err(Error::invalid("backend 'wgpu'", e.clone())),
    }
}

/// The model config and the training set of `spec`, as `mxt train-bc` builds them.
pub fn run_data(spec: &RunSpec) -> Result<(ModelConfig, Dataset)> {
    let config = model_config(spec)?;
    let (obs_config, history) = data_shape(spec)?;
    let (train, _) =
        DataSource::parse(&spec.data)?.load(&obs_config, history, spec.train_per_env, spec.held_out_per_env, spec.data_seed)?;
    Ok((config, train))
}

/// Training throughput of one model on one backend.
#[derive(Clone, Debug, PartialEq)]
pub struct Throughput {
    /// Timed gradient steps.
    pub steps: u64,
    /// Samples per step.
    pub batch_size: usize,
    /// Wall time of the timed steps, in seconds.
    pub seconds: f64,
    /// `steps * batch_size / seconds`.
    pub samples_per_s: f64,
    /// Loss of the last step (a sanity figure: finite, and comparable across backends).
    pub last_loss: f64,
}

/// Trains a fresh `config` model on `data` for `warmup` untimed then `steps`
/// timed steps of `options.batch_size` samples (Adam, the trainer's own
/// [`Trainer::train_step`]: sampling and collation on the host, upload,
/// forward, loss, backward, update). Every step reads its loss and gradient
/// norm back, so each step's work is finished when its time is taken; the
/// warm-up steps absorb kernel compilation and autotuning.
pub fn measure_throughput<B: AutodiffBackend>(
    config: &ModelConfig,
    options: &TrainOptions,
    data: &Dataset,
    warmup: u64,
    steps: u64,
    device: &B::Device,
) -> Result<Throughput> {
    if steps == 0 || options.batch_size == 0 {
        return Err(Error::invalid("benchmark", "steps and batch size must be positive"));
    }
    let mut trainer = Trainer::<B>::new(config.clone(), options.clone(), device)?;
    for _ in 0..warmup {
        trainer.train_step(data)?;
    }
    let t0 = Instant::now();
    let mut last_loss = f64::NAN;
    for _ in 0..steps {
        last_loss = trainer.train_step(data)?.loss;
    }
    // The last update is still queued on an asynchronous backend.
    B::sync(device).map_err(|e| Error::invalid("benchmark", format!("backend sync failed: {e:?}")))?;
    let seconds = t0.elapsed().as_secs_f64();
    Ok(Throughput {
        steps,
        batch_size: options.batch_size,
        seconds,
        samples_per_s: steps as f64 * options.batch_size as f64 / seconds.max(1e-12),
        last_loss,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_backends_and_names_the_feature() {
        for k in BackendKind::ALL {
            assert_eq!(BackendKind::parse(k.name()).unwrap(), k);
        }
        assert!(BackendKind::parse("cuda").unwrap_err().to_string().contains("ndarray, wgpu"));
        assert!(BackendKind::NdArray.require().is_ok());
        let wgpu = BackendKind::Wgpu.require();
        if cfg!(feature = "gpu") {
            assert!(wgpu.is_ok());
        } else {
            assert!(wgpu.unwrap_err().to_string().contains("--features gpu"));
        }
    }
}
