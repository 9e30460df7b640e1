//! `mxt.render` (a clip of an environment under a Python policy, as numpy
//! frames) and the renderer behind `mxt.Env.render` (one frame of the
//! current state), both through mxt-render as `mxt render` draws.

use mxt_env::{episode_seed, Env};
use mxt_render::env::{run_clip, Clip};
use mxt_render::{Appearance, Camera, CameraMode, Options, RenderError, Renderer, View};
use mxt_sim::Model;
use mxt_unimal::EnvResolver;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::env::PyEnvInfo;
use crate::eval::{build_envs, call_one, Raised};
use crate::util::{copy_nd, guard, mxt_err, NoDeviceError, OrRaise};

/// The most bytes of frames `mxt.render` returns at once.
const MAX_BYTES: usize = 4 << 30;

/// A render error as Python sees it: no device is `mxt.NoDeviceError`, a
/// size or camera out of range a `ValueError`, the rest `mxt.MxtError`.
pub fn render_err(e: RenderError) -> PyErr {
    match e {
        RenderError::NoAdapter(_) => NoDeviceError::new_err(e.to_string()),
        RenderError::Invalid(_) => PyValueError::new_err(e.to_string()),
        other => mxt_err(other),
    }
}

/// Size and camera of a render call.
pub fn options(width: u32, height: u32, camera: &str, distance: Option<f64>, azimuth: f64, elevation: f64) -> PyResult<Options> {
    let mode = match camera {
        "track" => CameraMode::Track,
        "fixed" => CameraMode::Fixed,
        other => return Err(PyValueError::new_err(format!("camera='{other}': use 'track' or 'fixed'"))),
    };
    let opts = Options { width, height, camera: Camera { mode, distance, azimuth, elevation, ..Camera::default() } };
    opts.check().map_err(render_err)?;
    Ok(opts)
}

/// A renderer of one environment, rebuilt when the options change.
pub struct EnvRenderer {
    appearance: Appearance,
    current: Option<(Options, Renderer)>,
}

impl EnvRenderer {
    /// A renderer drawing geoms as `appearance` says; the device opens at the first frame.
    pub fn new(appearance: Appearance) -> EnvRenderer {
        EnvRenderer { appearance, current: None }
    }

    /// One frame of `env`'s current state, `(height, width, 3)` uint8.
    pub fn frame<'py>(&mut self, py: Python<'py>, env: &Env, opts: Options) -> PyResult<Bound<'py, PyAny>> {
        self.frame_of(py, env.model(), opts, |track| Ok(mxt_render::env::view(env, track)))
    }

    /// One frame of a world of `model`, its view built by `view` from the
    /// body the camera tracks.
    pub fn frame_of<'py>(
        &mut self,
        py: Python<'py>,
        model: &Model,
        opts: Options,
        view: impl FnOnce(usize) -> Result<View, RenderError>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if self.current.as_ref().is_none_or(|(o, _)| *o != opts) {
            self.current = None;
            let r = py.detach(|| Renderer::new(model, &self.appearance, &opts)).map_err(render_err)?;
            self.current = Some((opts, r));
        }
        let Some((_, r)) = self.current.as_mut() else { return Err(mxt_err(anyhow::anyhow!("no renderer"))) };
        let view = view(r.track_body()).map_err(render_err)?;
        let img = py.detach(|| r.render(&view)).map_err(render_err)?;
        copy_nd(py, &img.rgb, &[img.height as usize, img.width as usize, 3])
    }
}

/// The colours of environment `name`'s geoms, from its scene.
fn appearance(name: &str) -> PyResult<Appearance> {
    Ok(Appearance::of_scene(&EnvResolver::load().or_raise()?.scene(name).or_raise()?))
}

/// Why a clip stopped: the renderer, or the environment (a policy's
/// exception waits in [`Raised`]).
enum Stop {
    Render(RenderError),
    Env(mxt_compiler::Error),
}

impl From<RenderError> for Stop {
    fn from(e: RenderError) -> Stop {
        Stop::Render(e)
    }
}

impl From<mxt_compiler::Error> for Stop {
    fn from(e: mxt_compiler::Error) -> Stop {
        Stop::Env(e)
    }
}

/// `seconds` of environment `name` under `policy(obs, info)` (`None`: zero
/// actions) as `(frames, height, width, 3)` uint8, as `mxt render` draws
/// them: episode k from `episode_seed(seed, 0, k)`, one frame per control
/// step or at `fps`.
#[pyfunction]
#[pyo3(signature = (name, policy=None, seconds=4.0, width=320, height=240, fps=None, seed=0, camera="track", distance=None, azimuth=135.0, elevation=-25.0, obs="mtg_v2", history=1, episode_length=None))]
#[allow(clippy::too_many_arguments)]
pub fn render<'py>(
    py: Python<'py>,
    name: String,
    policy: Option<Py<PyAny>>,
    seconds: f64,
    width: u32,
    height: u32,
    fps: Option<f64>,
    seed: u64,
    camera: &str,
    distance: Option<f64>,
    azimuth: f64,
    elevation: f64,
    obs: &str,
    history: usize,
    episode_length: Option<u32>,
) -> PyResult<Bound<'py, PyAny>> {
    guard(|| {
        let opts = options(width, height, camera, distance, azimuth, elevation)?;
        let mut env = build_envs(std::slice::from_ref(&name), obs, history, episode_length)?.remove(0);
        let control_dt = env.model().opt.timestep * f64::from(env.frame_skip());
        let clip = Clip::new(control_dt, Some(seconds), fps).map_err(render_err)?;
        let frame_bytes = 3 * width as usize * height as usize;
        if clip.frames.saturating_mul(frame_bytes) > MAX_BYTES {
            return Err(PyValueError::new_err(format!(
                "{} frames of {width}x{height} are more than {} GiB; render fewer seconds, a lower fps or a smaller size",
                clip.frames,
                MAX_BYTES >> 30
            )));
        }
        let info = Py::new(py, PyEnvInfo::of(&env))?;
        let look = appearance(&name)?;
        let mut r = py.detach(|| Renderer::new(env.model(), &look, &opts)).map_err(render_err)?;
        let mut raised = Raised::default();
        let mut buf = Vec::new();
        let mut frames = Vec::with_capacity(clip.frames * frame_bytes);
        let mut warnings = Vec::new();
        let result = py.detach(|| {
            run_clip::<Stop>(
                &mut env,
                &mut r,
                &clip,
                &|k| episode_seed(seed, 0, k),
                &mut |env| match &policy {
                    None => Ok(vec![0.0; env.action_dim()]),
                    Some(p) => Python::attach(|py| {
                        py.check_signals().map_err(|e| raised.keep(e))?;
                        call_one(py, p.bind(py), env, &info, &mut buf).map_err(|e| Stop::Env(raised.keep(e)))
                    }),
                },
                &mut |img| {
                    frames.extend_from_slice(&img.rgb);
                    Ok(())
                },
                &mut |w| warnings.push(format!("mxt: {w}")),
            )
        });
        if let Some(e) = raised.0.take() {
            return Err(e);
        }
        let stats = match result {
            Ok(s) => s,
            Err(Stop::Render(e)) => return Err(render_err(e)),
            Err(Stop::Env(e)) => return Err(mxt_err(e)),
        };
        for w in warnings {
            let msg = std::ffi::CString::new(w).unwrap_or_default();
            PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyRuntimeWarning>().into_any(), &msg, 1)?;
        }
        copy_nd(py, &frames, &[stats.frames, height as usize, width as usize, 3])
    })
}
