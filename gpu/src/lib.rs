//! mxt-gpu: the GPU backend of mxt's batched physics.
//!
//! [`GpuPhysics`] implements [`mxt_sim::physics::Physics`] with CubeCL
//! kernels (the wgpu runtime by default: Vulkan, or Mesa's lavapipe on a
//! machine without a GPU; CubeCL's CUDA runtime behind the `cuda` feature).
//! It runs MuJoCo's whole step stage for stage as `mxt-sim` does: `forward`
//! (kinematics, com_pos, crb, factor_m, collision, constraint rows,
//! transmission, com_vel, passive, rne, actuation, fwd_acceleration, the
//! Newton or CG solve) and the Euler, implicitfast or RK4 integrator (RK4's
//! three later stages are `forward` passes of their own), in f32, one GPU
//! thread per world, for batches whose worlds may be of different models
//! and integrators. Models it cannot simulate (the PGS solver, the
//! `implicit` integrator, geom pairs without a device collider, ...) are
//! refused when the batch is built ([`unsupported`]). See `docs/gpu.md`.

pub mod collide;
pub mod constraint;
pub mod integrate;
pub mod kernel;
pub mod layout;

use std::sync::Arc;

use cubecl::prelude::*;
use cubecl::server::Handle;
use mxt_scene::scene::{DynType, Integrator};
use mxt_sim::model::disable;
use mxt_sim::model::TrnType;
use mxt_sim::physics::{Field, Instability, Layout, Physics, PhysicsError};
use mxt_sim::Model;

use layout::{data_fields, data_index, ModelSlot, Store, FIELD_QACC, FIELD_QPOS, FIELD_QVEL, NDATA};

pub use cubecl;
pub use cubecl::wgpu::WgpuRuntime;

/// Solver iterations per launch on a CPU adapter (lavapipe bounds a
/// launch's loops; a catalogue model's iteration takes a few thousand).
pub const LAVAPIPE_SOLVER_ITERATIONS: u32 = 2;

/// Threads per workgroup (cube) of the per-world kernels.
const CUBE: u32 = 64;

/// Why a [`GpuPhysics`] could not be built.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GpuError {
    /// The runtime found no device (wgpu: no Vulkan/Metal/GL adapter).
    #[error(
        "gpu physics: no compute device: {0} (without a GPU, install Mesa's lavapipe Vulkan driver, e.g. `apt-get install mesa-vulkan-drivers`)"
    )]
    NoDevice(String),
    /// A model uses something milestone 1 does not simulate.
    #[error("gpu physics: model '{model}' uses {feature}, which the GPU backend does not simulate yet")]
    Unsupported { model: String, feature: String },
    /// A batch without worlds.
    #[error("gpu physics: a batch needs at least one world")]
    Empty,
}

/// What of `m` the GPU backend cannot simulate, if anything (the first
/// reason found): see `docs/gpu.md` ("What is refused").
pub fn unsupported(m: &Model) -> Option<String> {
    if !m.disabled(disable::CONSTRAINT) {
        // Contacts: every candidate pair needs a device collider.
        if collide::contacts_enabled(m) {
            if let Some(why) = collide::unsupported_pairs(m) {
                return Some(why);
            }
        }
    }
    if let Some(what) = constraint::unsupported(m) {
        return Some(what);
    }
    if layout::integrator_code(m).is_none() {
        return Some(format!(
            "the {:?} integrator (Euler, implicitfast and RK4 are on the GPU; mxt-sim does not have implicit either)",
            m.opt.integrator
        ));
    }
    if m.neq > 0 {
        return Some(format!("{} equality constraint(s) (they run on the CPU simulator only)", m.neq));
    }
    if m.ntendon > 0 {
        return Some(format!("{} tendon(s) (tendons run on the CPU simulator only)", m.ntendon));
    }
    if m.nsensor > 0 {
        return Some(format!("{} sensor(s) (sensors run on the CPU simulator only)", m.nsensor));
    }
    for i in 0..m.nu {
        if m.actuator_trntype[i] != TrnType::Joint || m.actuator_momentnum[i] != 1 {
            return Some(format!("actuator '{}' without a hinge or slide joint transmission", m.names_actuator[i]));
        }
        if m.actuator_dyntype[i] != DynType::None {
            return Some(format!("actuator '{}' with activation dynamics", m.names_actuator[i]));
        }
    }
    None
}

/// One world's constraint counts after a `forward` or step
/// ([`GpuPhysics::solver_counts`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverCounts {
    /// Constraint rows (MuJoCo's `nefc`).
    pub nefc: usize,
    /// Rows beyond the capacity `Model::nefc_max`, not made (`mjWARN_CNSTRFULL`).
    pub overflow: usize,
    /// Solver iterations (`solver_niter`).
    pub niter: usize,
    pub warmstarted: bool,
    /// Primal cost at the end of the solve.
    pub cost: f64,
}

/// Offset and length of one device buffer's array.
struct Buf {
    handle: Handle,
    len: usize,
}

impl Buf {
    fn arg<R: Runtime>(&self) -> ArrayArg<R> {
        // SAFETY: `len` is the number of elements the buffer was created with.
        unsafe { ArrayArg::from_raw_parts(self.handle.clone(), self.len.max(1)) }
    }
}

/// A batch of worlds stepped on a compute device (f32), one thread per
/// world; worlds may be of different models. See the crate documentation
/// and `docs/gpu.md` for the layout.
///
/// The state lives on the device: `step`, `rollout`, `reset`, `kinematics`
/// and `write` launch kernels, `read` copies one field of every world back
/// (gathered on the device into the batch layout first). Host values are
/// f64 as the trait has them, device values f32.
pub struct GpuPhysics<R: Runtime = WgpuRuntime> {
    client: ComputeClient<R>,
    models: Vec<Arc<Model>>,
    layout: Layout,
    /// Per world, its model's slot in `slots`.
    world_slot: Vec<usize>,
    slots: Vec<ModelSlot>,
    /// Per world, the start of its slab in `d`.
    base: Vec<usize>,
    mi: Buf,
    mf: Buf,
    wt: Buf,
    d: Buf,
    /// Per field of [`Field::ALL`], the gather table of `read`.
    gather: Vec<Buf>,
    /// A one-number stand-in for the control sequence of plain steps.
    no_seq: Buf,
    rec: Buf,
    cnt: Buf,
    /// Solver iterations per launch of the solve kernel (all by default;
    /// a few on devices that bound a launch's loops, see `docs/gpu.md`).
    solver_chunk: u32,
    /// Whether a world uses RK4: each step then launches RK4's three stage
    /// passes (the other worlds idle in them).
    rk4: bool,
    /// Why the device's state is no longer trusted, once it is not.
    fault: Option<String>,
    found: Vec<Vec<Instability>>,
    warnings: Vec<Instability>,
}

impl GpuPhysics<WgpuRuntime> {
    /// A batch of one world per model on the default wgpu device; an error
    /// when there is no adapter or a model is not supported.
    pub fn from_models(models: Vec<Arc<Model>>) -> Result<Self, GpuError> {
        let client = wgpu_client()?;
        // Only a CPU adapter (lavapipe) when wgpu lists no GPU of any kind:
        // then bound each launch's loops (see `set_solver_iterations_per_launch`).
        let backend = *client.info();
        let gpus: usize = (0..3).map(|t| WgpuRuntime::enumerate_devices(t, &backend).len()).sum();
        let mut p = GpuPhysics::with_client(client, models)?;
        if gpus == 0 {
            p.set_solver_iterations_per_launch(LAVAPIPE_SOLVER_ITERATIONS);
        }
        Ok(p)
    }

    /// `n` worlds of one model on the default wgpu device.
    pub fn new(m: Arc<Model>, n: usize) -> Result<Self, GpuError> {
        GpuPhysics::from_models(vec![m; n])
    }
}

/// The default wgpu device's client, or why there is none (CubeCL panics
/// when wgpu finds no adapter; the panic is turned into [`GpuError::NoDevice`]).
pub fn wgpu_client() -> Result<ComputeClient<WgpuRuntime>, GpuError> {
    use_kernel_cache();
    client_or_no_device(|| WgpuRuntime::client(&cubecl::wgpu::WgpuDevice::default()))
}

/// CUDA device 0's client, or why there is none (no driver, no device: the
/// runtime loads them when the client is made, and panics without them).
#[cfg(feature = "cuda")]
pub fn cuda_client() -> Result<ComputeClient<cubecl::cuda::CudaRuntime>, GpuError> {
    use_kernel_cache();
    client_or_no_device(|| cubecl::cuda::CudaRuntime::client(&Default::default())).map_err(|e| match e {
        GpuError::NoDevice(why) => GpuError::NoDevice(format!(
            "CUDA runtime: {why} (it loads the NVIDIA driver's libcuda and NVRTC at run time; `--gpu-runtime wgpu` runs on Vulkan)"
        )),
        other => other,
    })
}

/// Where compiled kernels are kept between processes: `$MXT_KERNEL_CACHE`
/// (`off` for no cache), else `$XDG_CACHE_HOME/mxt/kernels`, else
/// `~/.cache/mxt/kernels`; then a directory per build of the kernels
/// (`build.rs` hashes the sources they are compiled from, since CubeCL keys
/// its entries by a kernel's name and launch settings, not its code).
/// CubeCL writes `vulkan/0.10.0/spirv/` (SPIR-V of the wgpu runtime) and
/// `cuda/0.10.0/ptx/` (PTX) under it. Deleting the directory is always safe.
pub fn kernel_cache_dir() -> Option<std::path::PathBuf> {
    use std::path::PathBuf;
    let root = match std::env::var_os("MXT_KERNEL_CACHE") {
        Some(v) if v == "off" || v.is_empty() => return None,
        Some(v) => PathBuf::from(v),
        None => std::env::var_os("XDG_CACHE_HOME")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").filter(|v| !v.is_empty()).map(|h| PathBuf::from(h).join(".cache")))?
            .join("mxt")
            .join("kernels"),
    };
    Some(root.join(env!("MXT_GPU_SOURCE_HASH")))
}

/// Turns CubeCL's on-disk compilation cache on at [`kernel_cache_dir`],
/// once per process, before the first client: the first launch of a kernel
/// then loads its compiled form instead of compiling it (on lavapipe, the
/// step kernel's first launch goes from about half a minute to half a
/// second; the driver's own cache, Mesa's or NVIDIA's, then recognises the
/// identical SPIR-V). Left alone when CubeCL is configured already (a
/// `cubecl.toml` naming a cache, or a client made earlier in the process),
/// and skipped when the directory cannot be written, since CubeCL panics on
/// a cache it cannot open.
fn use_kernel_cache() {
    use cubecl::config::{cache::CacheConfig, CubeClRuntimeConfig, RuntimeConfig};
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let Some(dir) = kernel_cache_dir() else { return };
        let writable = std::fs::create_dir_all(&dir).is_ok() && {
            let probe = dir.join(format!(".probe-{}", std::process::id()));
            let ok = std::fs::write(&probe, b"").is_ok();
            let _ = std::fs::remove_file(&probe);
            ok
        };
        let mut state = CubeClRuntimeConfig::storage().lock();
        if state.is_some() || !writable {
            return;
        }
        let mut config = CubeClRuntimeConfig::from_current_dir().override_from_env();
        if config.compilation.cache.is_none() {
            config.compilation.cache = Some(CacheConfig::File(dir));
        }
        *state = Some(Arc::new(config));
    });
}

/// `make()`, with its panic (how CubeCL's runtimes say there is no device)
/// turned into [`GpuError::NoDevice`].
fn client_or_no_device<R: Runtime>(make: impl FnOnce() -> ComputeClient<R> + std::panic::UnwindSafe) -> Result<ComputeClient<R>, GpuError> {
    // The hook swap is serialised, so that concurrent callers restore the
    // hook they found (a test harness's, say).
    static HOOK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = HOOK.lock().unwrap_or_else(|e| e.into_inner());
    let hook = std::panic::take_hook();
    // The first panic message of the attempt, whatever its thread: a
    // runtime's device thread (CUDA's) panics with the cause, and the
    // client only sees the channel close.
    static FIRST: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);
    *FIRST.lock().unwrap_or_else(|e| e.into_inner()) = None;
    std::panic::set_hook(Box::new(|info| {
        let mut first = FIRST.lock().unwrap_or_else(|e| e.into_inner());
        if first.is_none() {
            *first = Some(panic_text(info.payload()));
        }
    }));
    let r = std::panic::catch_unwind(make);
    std::panic::set_hook(hook);
    r.map_err(|e| {
        let first = FIRST.lock().unwrap_or_else(|e| e.into_inner()).take();
        GpuError::NoDevice(first.unwrap_or_else(|| panic_text(&*e)))
    })
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload.downcast_ref::<String>().cloned().or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default()
}

#[cfg(feature = "cuda")]
impl GpuPhysics<cubecl::cuda::CudaRuntime> {
    /// A batch of one world per model on CUDA device 0; an error when there
    /// is no CUDA device or a model is not supported.
    pub fn from_models_cuda(models: Vec<Arc<Model>>) -> Result<Self, GpuError> {
        GpuPhysics::with_client(cuda_client()?, models)
    }
}

impl<R: Runtime> GpuPhysics<R> {
    /// A batch of one world per model on `client`'s device: the model store
    /// is uploaded once and every world starts at its reference state.
    pub fn with_client(client: ComputeClient<R>, models: Vec<Arc<Model>>) -> Result<Self, GpuError> {
        if models.is_empty() {
            return Err(GpuError::Empty);
        }
        for m in &models {
            if let Some(feature) = unsupported(m) {
                return Err(GpuError::Unsupported { model: m.name.clone(), feature });
            }
        }
        let mut store = Store::default();
        let mut distinct: Vec<Arc<Model>> = Vec::new();
        let mut slots = Vec::new();
        let mut world_slot = Vec::with_capacity(models.len());
        for m in &models {
            let s = match distinct.iter().position(|x| Arc::ptr_eq(x, m)) {
                Some(s) => s,
                None => {
                    distinct.push(m.clone());
                    slots.push(store.push(m));
                    slots.len() - 1
                }
            };
            world_slot.push(s);
        }
        let layout = Layout::of_models(models.iter().map(|m| &**m));
        let mut base = Vec::with_capacity(models.len());
        let mut at = 0;
        let mut wt = Vec::with_capacity(3 * models.len());
        let ctrl_off = layout.offsets(Field::Ctrl);
        for (w, &s) in world_slot.iter().enumerate() {
            base.push(at);
            wt.extend([slots[s].header as u32, at as u32, ctrl_off[w] as u32]);
            at += slots[s].slab_len;
        }
        let nworld = models.len();
        let rk4 = models.iter().any(|m| m.opt.integrator == Integrator::RK4);
        let gather = Field::ALL
            .iter()
            .map(|&f| {
                let mut tab = Vec::with_capacity(3 * nworld);
                for w in 0..nworld {
                    let s = &slots[world_slot[w]];
                    let r = layout.range(f, w);
                    tab.extend([(base[w] + s.data_offsets[data_index(f)]) as u32, r.start as u32, r.len() as u32]);
                }
                upload_u32(&client, &tab)
            })
            .collect();
        let d = Buf { handle: client.create_from_slice(f32::as_bytes(&vec![0.0f32; at.max(1)])), len: at.max(1) };
        let mi = Buf { handle: client.create_from_slice(i32::as_bytes(&store.mi)), len: store.mi.len() };
        let mf_data = if store.mf.is_empty() { vec![0.0] } else { store.mf };
        let mf = Buf { handle: client.create_from_slice(f32::as_bytes(&mf_data)), len: mf_data.len() };
        let wt = upload_u32(&client, &wt);
        let no_seq = Buf { handle: client.create_from_slice(f32::as_bytes(&[0.0f32])), len: 1 };
        let cnt = upload_u32(&client, &vec![0u32; kernel::CNT * nworld]);
        let rec = record_buffer(&client, 1, nworld);
        let mut p = GpuPhysics {
            client,
            models,
            layout,
            world_slot,
            slots,
            base,
            mi,
            mf,
            wt,
            d,
            gather,
            no_seq,
            rec,
            cnt,
            solver_chunk: u32::MAX,
            rk4,
            fault: None,
            found: vec![Vec::new(); nworld],
            warnings: Vec::new(),
        };
        let all: Vec<usize> = (0..nworld).collect();
        p.reset(&all).expect("every world exists");
        Ok(p)
    }

    /// Sets how many constraint-solver iterations one launch of the solve
    /// kernel runs (at least 1; all of them by default, so a step is three
    /// launches). Results do not depend on it. Mesa's lavapipe ends a
    /// shader's loops after 65535 iterations in all, so on a CPU adapter
    /// [`GpuPhysics::from_models`] sets a few per launch and the host
    /// relaunches until every world's solve is done (one read-back per
    /// launch). A launch cut short all the same is reported as a device
    /// failure (`PhysicsError::Device`), never as a state.
    pub fn set_solver_iterations_per_launch(&mut self, n: u32) {
        self.solver_chunk = n.max(1);
    }

    /// Why the batch's device state is no longer trusted (a launch that the
    /// device cut short), if it is not: every later call then fails with
    /// `PhysicsError::Device`.
    pub fn fault(&self) -> Option<&str> {
        self.fault.as_deref()
    }

    fn check_fault(&self) -> Result<(), PhysicsError> {
        match &self.fault {
            Some(f) => Err(PhysicsError::Device(f.clone())),
            None => Ok(()),
        }
    }

    /// The compute client (device) of the batch.
    pub fn client(&self) -> &ComputeClient<R> {
        &self.client
    }

    /// The device buffer that holds every world's `Data` (f32) and its
    /// length in numbers, for kernels of other crates that read or write
    /// worlds in place (the device environment runtime, `mxt-gpu-env`):
    /// with [`GpuPhysics::field_start`] they find a world's arrays in it.
    pub fn data_buffer(&self) -> (Handle, usize) {
        (self.d.handle.clone(), self.d.len)
    }

    /// Where `field` of world `w` starts in [`GpuPhysics::data_buffer`]
    /// (the field's values follow contiguously, `field.size(model)` of them).
    pub fn field_start(&self, w: usize, field: Field) -> Result<usize, PhysicsError> {
        self.check_worlds(&[w])?;
        Ok(self.base[w] + self.slots[self.world_slot[w]].data_offsets[data_index(field)])
    }

    /// `Err` once the device's state is no longer trusted ([`GpuPhysics::fault`]).
    pub fn check(&self) -> Result<(), PhysicsError> {
        self.check_fault()
    }

    fn cubes(&self, n: usize) -> CubeCount {
        CubeCount::Static((n as u32).div_ceil(CUBE).max(1), 1, 1)
    }

    /// The instabilities reported by the last step call, in world order.
    pub fn warnings(&self) -> &[Instability] {
        &self.warnings
    }

    /// Runs `forward` (every stage, the constraint solve included; no
    /// integration, no checks) on every world's current state: after it,
    /// [`GpuPhysics::read_data`] gives `qM`, `qacc`, `efc`, ... of the state
    /// as it is.
    pub fn forward(&mut self) {
        self.launch_pre(None, 0, kernel::MODE_FORWARD, true);
        self.launch_solve(kernel::MODE_FORWARD);
        self.launch_post(kernel::MODE_FORWARD, false);
    }

    /// The first `len` numbers of slab array `k` of every world, world
    /// after world (gathered on the device; `len` at most the array's).
    fn per_world(&self, k: usize, len: usize) -> Vec<f32> {
        let n = self.models.len();
        let mut tab = Vec::with_capacity(3 * n);
        for w in 0..n {
            let s = &self.slots[self.world_slot[w]];
            tab.extend([(self.base[w] + s.data_offsets[k]) as u32, (len * w) as u32, len as u32]);
        }
        let tab = upload_u32(&self.client, &tab);
        let dst = Buf { handle: self.client.empty(4 * (len * n).max(1)), len: (len * n).max(1) };
        kernel::gather_kernel::launch::<R>(
            &self.client,
            self.cubes(n),
            CubeDim::new_1d(CUBE),
            self.d.arg(),
            tab.arg(),
            dst.arg(),
            n as u32,
        );
        self.download(&dst)
    }

    /// Per world: constraint rows of the last `forward` (`nefc`), rows that
    /// did not fit `nefc_max`, solver iterations, whether the solve started
    /// from the warm start.
    pub fn solver_counts(&self) -> Result<Vec<SolverCounts>, PhysicsError> {
        self.check_fault()?;
        let v = self.per_world(layout::D_NEFC - layout::D_FIRST, layout::NEFC_LEN);
        Ok(v.chunks_exact(layout::NEFC_LEN)
            .map(|c| SolverCounts {
                nefc: c[layout::N_NEFC] as usize,
                overflow: c[layout::N_OVERFLOW] as usize,
                niter: c[layout::N_NITER] as usize,
                warmstarted: c[layout::N_WARMSTARTED] != 0.0,
                cost: c[layout::N_COST] as f64,
            })
            .collect())
    }

    /// Runs `kinematics`, the geom frames and the collision pass
    /// (`fwd_collision`) on every world's current state: after it,
    /// [`GpuPhysics::read_data`] gives `geom_xpos`, `geom_xmat`, `ncon`
    /// (`[ncon, dropped]` per world) and `contact` (`ncon_max` records of
    /// `layout::CON_STRIDE` numbers per world, the first `ncon` filled), and
    /// [`Physics::contacts`] the counts.
    pub fn collision(&mut self) {
        let n = self.models.len();
        collide::collision_kernel::launch::<R>(
            &self.client,
            self.cubes(n),
            CubeDim::new_1d(CUBE),
            self.mi.arg(),
            self.mf.arg(),
            self.wt.arg(),
            self.d.arg(),
            n as u32,
        );
    }

    /// Any device `Data` array of every world by its MuJoCo name (`qM`,
    /// `qLD`, `qfrc_bias`, `qfrc_passive`, `qfrc_actuator`, `qacc_smooth`,
    /// `cdof`, `cinert`, `xmat`, ... as in [`layout::data_fields`]), world
    /// after world, as f64. Copies the whole device state back: for tests
    /// and debugging, not the hot path. `None` for a name the device does
    /// not hold.
    pub fn read_data(&self, name: &str) -> Option<Vec<f64>> {
        let k = data_fields(&self.models[0]).iter().position(|(n, _)| *n == name)?;
        let all = self.download(&self.d);
        let mut out = Vec::new();
        for (w, m) in self.models.iter().enumerate() {
            let s = &self.slots[self.world_slot[w]];
            let len = data_fields(m)[k].1;
            let at = self.base[w] + s.data_offsets[k];
            out.extend(all[at..at + len].iter().map(|&x| x as f64));
        }
        Some(out)
    }

    fn download(&self, b: &Buf) -> Vec<f32> {
        let bytes = self.client.read_one(b.handle.clone()).expect("device read");
        f32::from_bytes(&bytes)[..b.len].to_vec()
    }

    fn launch_pre(&self, seq: Option<&Buf>, k: usize, mode: u32, first: bool) {
        let nworld = self.models.len();
        kernel::pre_kernel::launch::<R>(
            &self.client,
            self.cubes(nworld),
            CubeDim::new_1d(CUBE),
            self.mi.arg(),
            self.mf.arg(),
            self.wt.arg(),
            self.d.arg(),
            seq.unwrap_or(&self.no_seq).arg(),
            self.rec.arg(),
            self.cnt.arg(),
            nworld as u32,
            k as u32,
            self.layout.len(Field::Ctrl) as u32,
            seq.is_some() as u32,
            mode,
            first as u32,
            self.record_cap() as u32,
        );
    }

    /// Instability records per world that `rec` holds.
    fn record_cap(&self) -> usize {
        self.rec.len / (4 * self.models.len())
    }

    /// The solve kernel until every taking-part world's solve is done: one
    /// launch when all iterations fit one, else launches of
    /// `solver_chunk` iterations with a read-back of the pending flags.
    fn launch_solve(&mut self, mode: u32) {
        let nworld = self.models.len();
        let most = self.models.iter().map(|m| m.opt.iterations as usize).max().unwrap_or(0).max(1);
        let chunk = (self.solver_chunk as usize).min(most);
        let launches = most.div_ceil(chunk);
        for l in 0..launches {
            kernel::solve_kernel::launch::<R>(
                &self.client,
                self.cubes(nworld),
                CubeDim::new_1d(CUBE),
                self.mi.arg(),
                self.mf.arg(),
                self.wt.arg(),
                self.d.arg(),
                self.cnt.arg(),
                nworld as u32,
                chunk as u32,
                mode,
            );
            if launches > 1 && l + 1 < launches {
                let cnt = self.counts();
                if (0..nworld).all(|w| cnt[kernel::CNT * w + kernel::CNT_PENDING] == 0) {
                    break;
                }
            }
        }
    }

    fn launch_post(&self, mode: u32, final_check: bool) {
        let nworld = self.models.len();
        kernel::post_kernel::launch::<R>(
            &self.client,
            self.cubes(nworld),
            CubeDim::new_1d(CUBE),
            self.mi.arg(),
            self.mf.arg(),
            self.wt.arg(),
            self.d.arg(),
            self.rec.arg(),
            self.cnt.arg(),
            nworld as u32,
            mode,
            final_check as u32,
            self.record_cap() as u32,
        );
    }

    fn counts(&self) -> Vec<u32> {
        u32::from_bytes(&self.client.read_one(self.cnt.handle.clone()).expect("device read")).to_vec()
    }

    /// Runs `n` steps (per step: the first pass, the redo pass of worlds
    /// whose `qacc` was bad, then, when a world uses RK4, the `forward`
    /// passes of its three later stages) with controls from `seq`
    /// (uploaded) when given, and collects the instabilities (one
    /// read-back per call).
    fn run(&mut self, n: usize, seq: Option<&Buf>) -> &[Instability] {
        for f in &mut self.found {
            f.clear();
        }
        self.warnings.clear();
        if n == 0 || self.fault.is_some() {
            return &self.warnings;
        }
        let nworld = self.models.len();
        let cap = record_cap(n);
        if self.rec.len < 4 * cap * nworld {
            self.rec = record_buffer(&self.client, n, nworld);
        }
        let cap = self.record_cap();
        for k in 0..n {
            self.launch_pre(seq, k, kernel::MODE_STEP, k == 0);
            self.launch_solve(kernel::MODE_STEP);
            self.launch_post(kernel::MODE_STEP, false);
            self.launch_pre(seq, k, kernel::MODE_REDO, false);
            self.launch_solve(kernel::MODE_REDO);
            self.launch_post(kernel::MODE_REDO, k + 1 == n && !self.rk4);
            if self.rk4 {
                for mode in [kernel::MODE_RK1, kernel::MODE_RK2, kernel::MODE_RK3] {
                    self.launch_pre(seq, k, mode, false);
                    self.launch_solve(mode);
                    self.launch_post(mode, k + 1 == n && mode == kernel::MODE_RK3);
                }
            }
        }
        let counts = self.counts();
        // A device that stops long loops (lavapipe ends a shader's loops
        // after 65535 iterations in all) would leave steps undone: never
        // silently. The state is then not trusted any more.
        if let Some(w) = (0..nworld).find(|&w| counts[kernel::CNT * w + kernel::CNT_STEPS] as usize != n) {
            self.fault = Some(format!(
                "world {w} ('{}') completed {} of {n} steps: the device cut a kernel's loops short \
                 (lavapipe stops a shader after 65535 loop iterations); lower set_solver_iterations_per_launch",
                self.models[w].name,
                counts[kernel::CNT * w + kernel::CNT_STEPS]
            ));
            return &self.warnings;
        }
        if (0..nworld).any(|w| counts[kernel::CNT * w] > 0) {
            let rec = self.download(&self.rec);
            for w in 0..nworld {
                for r in 0..(counts[kernel::CNT * w] as usize).min(cap) {
                    let e = &rec[4 * (w * cap + r)..4 * (w * cap + r) + 4];
                    let field = match e[0] as u32 {
                        FIELD_QPOS => Field::Qpos,
                        FIELD_QVEL => Field::Qvel,
                        FIELD_QACC => Field::Qacc,
                        _ => unreachable!("record field codes are qpos, qvel, qacc"),
                    };
                    self.found[w].push(Instability {
                        world: w,
                        model: self.models[w].name.clone(),
                        time: e[3] as f64,
                        field,
                        index: e[1] as usize,
                        value: e[2] as f64,
                    });
                }
            }
        }
        for f in &self.found {
            self.warnings.extend_from_slice(f);
        }
        &self.warnings
    }

    fn check_worlds(&self, worlds: &[usize]) -> Result<(), PhysicsError> {
        match worlds.iter().find(|&&w| w >= self.models.len()) {
            Some(&world) => Err(PhysicsError::NoWorld { world, nworld: self.models.len() }),
            None => Ok(()),
        }
    }

    /// Device bytes per world, averaged over the batch: the worlds' data
    /// slabs and the model store, plus the per-world tables (world table,
    /// gather tables, step counts, and the instability records as the
    /// largest step call so far sized them).
    pub fn bytes_per_world(&self) -> usize {
        let tables = self.wt.len + self.gather.iter().map(|g| g.len).sum::<usize>() + self.cnt.len + self.rec.len;
        let words = self.d.len + self.mi.len + self.mf.len + tables;
        (4 * words).div_ceil(self.models.len())
    }
}

/// Records per world and call of `n` steps: each step finds at most 3 bad
/// values (qpos, qvel, qacc), the final check 2.
fn record_cap(n: usize) -> usize {
    3 * n + 2
}

fn record_buffer<R: Runtime>(client: &ComputeClient<R>, n: usize, nworld: usize) -> Buf {
    let zeros = vec![0.0f32; 4 * record_cap(n) * nworld];
    Buf { handle: client.create_from_slice(f32::as_bytes(&zeros)), len: zeros.len() }
}

fn upload_u32<R: Runtime>(client: &ComputeClient<R>, v: &[u32]) -> Buf {
    let data = if v.is_empty() { vec![0u32] } else { v.to_vec() };
    Buf { handle: client.create_from_slice(u32::as_bytes(&data)), len: data.len() }
}

impl<R: Runtime> Physics for GpuPhysics<R> {
    fn nworld(&self) -> usize {
        self.models.len()
    }

    fn model(&self, w: usize) -> &Model {
        &self.models[w]
    }

    fn layout(&self) -> &Layout {
        &self.layout
    }

    fn step(&mut self, n: usize) -> &[Instability] {
        self.run(n, None)
    }

    fn rollout(&mut self, ctrl: &[f64], n: usize) -> Result<&[Instability], PhysicsError> {
        self.check_fault()?;
        let per_step = self.layout.len(Field::Ctrl);
        if ctrl.len() != n * per_step {
            return Err(PhysicsError::Length { field: "ctrl sequence", expected: n * per_step, got: ctrl.len() });
        }
        let v: Vec<f32> = if ctrl.is_empty() { vec![0.0] } else { ctrl.iter().map(|&x| x as f32).collect() };
        let seq = Buf { handle: self.client.create_from_slice(f32::as_bytes(&v)), len: v.len() };
        self.run(n, Some(&seq));
        self.check_fault()?;
        Ok(&self.warnings)
    }

    fn reset(&mut self, worlds: &[usize]) -> Result<(), PhysicsError> {
        self.check_fault()?;
        self.check_worlds(worlds)?;
        if worlds.is_empty() {
            return Ok(());
        }
        let list: Vec<u32> = worlds.iter().map(|&w| w as u32).collect();
        let list = upload_u32(&self.client, &list);
        kernel::reset_kernel::launch::<R>(
            &self.client,
            self.cubes(worlds.len()),
            CubeDim::new_1d(CUBE),
            self.mi.arg(),
            self.mf.arg(),
            self.wt.arg(),
            self.d.arg(),
            list.arg(),
            worlds.len() as u32,
        );
        Ok(())
    }

    fn write(&mut self, field: Field, worlds: &[usize], values: &[f64]) -> Result<(), PhysicsError> {
        self.check_fault()?;
        if !field.writable() {
            return Err(PhysicsError::ReadOnly { field: field.name() });
        }
        self.check_worlds(worlds)?;
        let expected: usize = worlds.iter().map(|&w| field.size(&self.models[w])).sum();
        if values.len() != expected {
            return Err(PhysicsError::Length { field: field.name(), expected, got: values.len() });
        }
        if expected == 0 {
            return Ok(());
        }
        let k = data_index(field);
        let mut idx = Vec::with_capacity(expected);
        for &w in worlds {
            let at = self.base[w] + self.slots[self.world_slot[w]].data_offsets[k];
            idx.extend((0..field.size(&self.models[w])).map(|i| (at + i) as u32));
        }
        let vals: Vec<f32> = values.iter().map(|&x| x as f32).collect();
        let idx = upload_u32(&self.client, &idx);
        let vals = Buf { handle: self.client.create_from_slice(f32::as_bytes(&vals)), len: vals.len() };
        kernel::scatter_kernel::launch::<R>(
            &self.client,
            self.cubes(expected),
            CubeDim::new_1d(CUBE),
            self.d.arg(),
            idx.arg(),
            vals.arg(),
            expected as u32,
        );
        Ok(())
    }

    fn read(&self, field: Field, out: &mut [f64]) -> Result<(), PhysicsError> {
        self.check_fault()?;
        let expected = self.layout.len(field);
        if out.len() != expected {
            return Err(PhysicsError::Length { field: field.name(), expected, got: out.len() });
        }
        if expected == 0 {
            return Ok(());
        }
        let n = self.models.len();
        let dst = Buf { handle: self.client.empty(4 * expected), len: expected };
        let tab = &self.gather[field as usize];
        kernel::gather_kernel::launch::<R>(
            &self.client,
            self.cubes(n),
            CubeDim::new_1d(CUBE),
            self.d.arg(),
            tab.arg(),
            dst.arg(),
            n as u32,
        );
        for (o, &x) in out.iter_mut().zip(&self.download(&dst)) {
            *o = x as f64;
        }
        Ok(())
    }

    fn kinematics(&mut self) {
        let n = self.models.len();
        kernel::kinematics_kernel::launch::<R>(
            &self.client,
            self.cubes(n),
            CubeDim::new_1d(CUBE),
            self.mi.arg(),
            self.mf.arg(),
            self.wt.arg(),
            self.d.arg(),
            n as u32,
        );
    }

    fn contacts(&self, ncon: &mut [usize], dropped: &mut [usize]) -> Result<(), PhysicsError> {
        let n = self.models.len();
        for (name, got) in [("ncon", ncon.len()), ("dropped contacts", dropped.len())] {
            if got != n {
                return Err(PhysicsError::Length { field: name, expected: n, got });
            }
        }
        self.check_fault()?;
        let v = self.per_world(layout::D_NCON - layout::D_FIRST, 2);
        for w in 0..n {
            ncon[w] = v[2 * w] as usize;
            dropped[w] = v[2 * w + 1] as usize;
        }
        Ok(())
    }
}

#[allow(dead_code)]
const _: () = assert!(NDATA == 51);
