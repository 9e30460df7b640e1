//! Views of MxT-Bench environments: the world of an `mxt_env::Env` with a
//! translucent marker around each goal.

use mxt_env::{Env, EnvTask};
use mxt_scene::scene::Scene;

use crate::{Appearance, Marker, Options, Renderer, Result, View};

/// The smallest marker radius (metres): a goal's success radius is often
/// the size of its ball, which a marker of that size would hide inside.
pub const MIN_MARKER_RADIUS: f64 = 0.25;
/// Marker colour: translucent gold, apart from the agents' and balls' colours.
pub const MARKER_RGBA: [f32; 4] = [1.0, 0.8, 0.15, 0.35];

/// One marker per goal slot at the goal body's position, of the slot's
/// success radius `d_min` (at least [`MIN_MARKER_RADIUS`]).
pub fn goal_markers(task: &EnvTask) -> Vec<Marker> {
    task.goals()
        .into_iter()
        .zip(task.goal_ids())
        .map(|(pos, g)| Marker { pos, radius: g.d_min.max(MIN_MARKER_RADIUS), rgba: MARKER_RGBA })
        .collect()
}

/// The view of `env`'s current state with its goal markers.
pub fn view(env: &Env, track_body: usize) -> View {
    View::of_data(env.model(), env.data(), track_body).with_markers(goal_markers(env))
}

/// A renderer of the environment built from `scene`.
pub fn renderer(scene: &Scene, env: &Env, opts: &Options) -> Result<Renderer> {
    Renderer::new(env.model(), &Appearance::of_scene(scene), opts)
}

/// Which control steps of a clip are drawn: every `stride`-th, `frames` in all.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clip {
    /// Control steps between frames.
    pub stride: usize,
    /// Frames, the start state included.
    pub frames: usize,
    /// Frames per second of simulated time (`1 / (stride * control_dt)`).
    pub fps: f64,
}

/// The longest clip (simulated seconds).
pub const MAX_SECONDS: f64 = 3600.0;

impl Clip {
    /// A clip of `seconds` at `fps` frames per second (`None`: one frame per
    /// control step of `control_dt` seconds; otherwise every round(rate / fps)
    /// steps, so at most the control rate). `seconds = None` leaves `frames`
    /// at `usize::MAX` (all there is).
    pub fn new(control_dt: f64, seconds: Option<f64>, fps: Option<f64>) -> Result<Clip> {
        let invalid = |m: String| crate::RenderError::Invalid(m);
        if !(control_dt.is_finite() && control_dt > 0.0) {
            return Err(invalid(format!("control step {control_dt} s: must be positive")));
        }
        let rate = 1.0 / control_dt;
        // For messages: 1 / 0.05 prints as 20, not 19.999999999999996.
        let shown = |v: f64| (v * 1e6).round() / 1e6;
        let stride = match fps {
            None => 1,
            Some(f) if !(f.is_finite() && f > 0.0) => return Err(invalid(format!("{f} frames per second: must be positive"))),
            Some(f) if f > rate * (1.0 + 1e-9) => {
                return Err(invalid(format!(
                    "{f} frames per second: frames are drawn at control steps ({} s), so at most {} per second",
                    shown(control_dt),
                    shown(rate)
                )))
            }
            Some(f) => (rate / f).round().max(1.0) as usize,
        };
        let fps = rate / stride as f64;
        let frames = match seconds {
            None => usize::MAX,
            Some(s) if !(s.is_finite() && (0.0..=MAX_SECONDS).contains(&s)) => {
                return Err(invalid(format!("{s} seconds: must be 0 to {MAX_SECONDS}")))
            }
            Some(s) => (s * fps).round() as usize + 1,
        };
        Ok(Clip { stride, frames, fps })
    }
}

/// What [`run_clip`] ran.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ClipStats {
    pub frames: usize,
    pub steps: u64,
    /// Episodes begun (the first included).
    pub episodes: u64,
    /// Episodes ended by a diverged simulation.
    pub diverged: u64,
}

/// Runs `env` under `act` and hands each drawn frame to `frame`: episode
/// `k` starts from `seed_of(k)`, an ended episode (success, length, or a
/// diverged simulation, which `warn` hears of) is followed by the next.
pub fn run_clip<E: From<crate::RenderError> + From<mxt_compiler::Error>>(
    env: &mut Env,
    renderer: &mut Renderer,
    clip: &Clip,
    seed_of: &dyn Fn(u64) -> u64,
    act: &mut dyn FnMut(&Env) -> std::result::Result<Vec<f64>, E>,
    frame: &mut dyn FnMut(crate::Image) -> std::result::Result<(), E>,
    warn: &mut dyn FnMut(&str),
) -> std::result::Result<ClipStats, E> {
    let track = renderer.track_body();
    let mut stats = ClipStats { episodes: 1, ..ClipStats::default() };
    env.reset(seed_of(0));
    for k in 0..clip.frames {
        if k > 0 {
            for _ in 0..clip.stride {
                let action = act(env)?;
                let step = env.step(&action)?;
                stats.steps += 1;
                if let Some(bad) = &step.instability {
                    stats.diverged += 1;
                    warn(&format!("{bad}; the next episode starts"));
                }
                if step.terminated || step.truncated {
                    env.reset(seed_of(stats.episodes));
                    stats.episodes += 1;
                }
            }
        }
        frame(renderer.render(&view(env, track))?)?;
        stats.frames += 1;
    }
    Ok(stats)
}
