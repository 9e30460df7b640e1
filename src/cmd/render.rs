//! `mxt render ENV --policy zero|random|POLICY --seconds S --out FILE`:
//! runs an environment under a policy and draws it, headless, through
//! mxt-render (wgpu on Vulkan: the GPU, or lavapipe without one) into a
//! GIF, an MP4 (through ffmpeg), one PNG, or numbered PNG frames;
//! `--from FILE.mcap` draws a recorded rollout instead (docs/render.md).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use mxt_env::{episode_seed, Env, EnvConfig};
use mxt_record::{body_names, RolloutReader};
use mxt_render::env::{run_clip, Clip};
use mxt_render::{Appearance, Camera, CameraMode, FrameSink, Marker, Options, Output, Renderer, View};
use mxt_unimal::EnvResolver;

use crate::pipeline::evaluate::Policy;

#[derive(clap::Args)]
pub struct Args {
    /// Environment name (`mxt list`). With `--from`: which recorded
    /// environment of the file to draw (default: the first).
    #[arg(required_unless_present = "from")]
    pub env: Option<String>,
    /// `zero`, `random`, a `mxt train-bc` checkpoint or a PPO expert
    /// (`expert.mxtppo`, `policy.mxtexp`).
    #[arg(long, default_value = "zero", conflicts_with = "from")]
    pub policy: String,
    /// Simulated seconds to draw (default 4; with `--from`, the whole recording).
    #[arg(long, allow_hyphen_values = true)]
    pub seconds: Option<f64>,
    /// `FILE.gif`, `FILE.mp4` (needs ffmpeg), `FILE.png` (one frame),
    /// `frame_%04d.png` or `DIR/` (one PNG per frame).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    #[arg(long, default_value_t = 240)]
    pub height: u32,
    /// Frames per second of simulated time (default: one per control step);
    /// frames are taken every round(control rate / fps) control steps.
    #[arg(long, allow_hyphen_values = true)]
    pub fps: Option<f64>,
    /// Seed of the episodes' resets (episode k: `episode_seed(seed, 0, k)`) and of `random`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// `track` (follow the agent's root body) or `fixed` (look at where it starts).
    #[arg(long, default_value = "track")]
    pub camera: String,
    /// Camera distance in metres (default: from the agent's size).
    #[arg(long, allow_hyphen_values = true)]
    pub distance: Option<f64>,
    /// Camera azimuth in degrees (0 looks along +x, 90 along +y).
    #[arg(long, default_value_t = 135.0, allow_hyphen_values = true)]
    pub azimuth: f64,
    /// Camera elevation in degrees (negative looks down).
    #[arg(long, default_value_t = -25.0, allow_hyphen_values = true)]
    pub elevation: f64,
    /// Draw a rollout recorded by `mxt rollout` instead of running one.
    #[arg(long)]
    pub from: Option<PathBuf>,
    /// With `--from`: only this episode (index within its environment).
    #[arg(long, requires = "from")]
    pub episode: Option<u64>,
}

fn options(args: &Args) -> anyhow::Result<Options> {
    let mode = match args.camera.as_str() {
        "track" => CameraMode::Track,
        "fixed" => CameraMode::Fixed,
        other => bail!("--camera '{other}': use track or fixed"),
    };
    let opts = Options {
        width: args.width,
        height: args.height,
        camera: Camera { mode, distance: args.distance, azimuth: args.azimuth, elevation: args.elevation, ..Camera::default() },
    };
    opts.check()?;
    Ok(opts)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let opts = options(&args)?;
    let output = Output::parse(&args.out)?;
    let seconds = args.seconds;
    let resolver = EnvResolver::load()?;
    let started = Instant::now();
    let (what, written, frames, adapter) = match &args.from {
        Some(file) => from_recording(&args, &resolver, file, &opts, output, seconds)?,
        None => live(&args, &resolver, &opts, output, seconds.unwrap_or(4.0))?,
    };
    let secs = started.elapsed().as_secs_f64();
    println!(
        "rendered {frames} frames of {what} ({}x{}, on {adapter}) into {} ({} bytes, {} file{}) in {secs:.1} s ({:.1} ms per frame)",
        opts.width,
        opts.height,
        written.files.first().map_or_else(|| args.out.display().to_string(), |f| f.display().to_string()),
        written.bytes,
        written.files.len(),
        if written.files.len() == 1 { "" } else { "s" },
        1000.0 * secs / frames.max(1) as f64
    );
    Ok(())
}

/// Runs the environment under the policy, one frame every `stride` control steps.
fn live(
    args: &Args,
    resolver: &EnvResolver,
    opts: &Options,
    output: Output,
    seconds: f64,
) -> anyhow::Result<(String, mxt_render::encode::Written, usize, String)> {
    let name = args.env.as_deref().unwrap_or_default();
    let mut policy = match args.policy.as_str() {
        "zero" | "random" => Policy::named(&args.policy, args.seed)?,
        path if Path::new(path).is_file() => Policy::named(path, args.seed)?,
        path => bail!("--policy '{path}': not zero, random or an existing policy file"),
    };
    let scene = resolver.scene(name)?;
    let cfg = policy.env_config(&EnvConfig::default());
    let mut env = Env::new(&scene, &cfg).with_context(|| format!("environment '{name}'"))?;
    let control_dt = env.model().opt.timestep * f64::from(env.frame_skip());
    let clip = Clip::new(control_dt, Some(seconds), args.fps)?;
    // The output first: a missing ffmpeg fails before the device opens.
    let mut sink = FrameSink::create(output, clip.fps)?;
    let mut renderer = Renderer::new(env.model(), &Appearance::of_scene(&scene), opts)?;
    let seed = args.seed;
    let stats = run_clip::<anyhow::Error>(
        &mut env,
        &mut renderer,
        &clip,
        &|k| episode_seed(seed, 0, k),
        &mut |env| Ok(policy.act(&[env])?.pop().unwrap_or_default()),
        &mut |img| Ok(sink.push(&img)?),
        &mut |w| eprintln!("warning: {w}"),
    )?;
    let (episodes, fps, frames) = (stats.episodes, clip.fps, stats.frames);
    let what = format!("{name} with policy {} ({episodes} episode{}, {fps} fps)", args.policy, if episodes == 1 { "" } else { "s" });
    Ok((what, sink.finish()?, frames, renderer.adapter().to_string()))
}

/// Draws the recorded frames of one environment of a rollout file.
fn from_recording(
    args: &Args,
    resolver: &EnvResolver,
    file: &Path,
    opts: &Options,
    output: Output,
    seconds: Option<f64>,
) -> anyhow::Result<(String, mxt_render::encode::Written, usize, String)> {
    let reader = RolloutReader::open(file)?;
    let infos = reader.envs();
    let index = match &args.env {
        None => 0,
        Some(name) => infos.iter().position(|e| e.name == *name).with_context(|| {
            let names: Vec<&str> = infos.iter().map(|e| e.name.as_str()).collect();
            format!("{}: no environment '{name}' recorded (it holds: {})", file.display(), names.join(", "))
        })?,
    };
    let info = infos.get(index).with_context(|| format!("{}: no environment recorded", file.display()))?;
    let scene = resolver.scene(&info.name).with_context(|| format!("{}: building its environment '{}'", file.display(), info.name))?;
    let env = Env::new(&scene, &EnvConfig::default()).with_context(|| format!("environment '{}'", info.name))?;
    let model = env.model();
    if body_names(model) != info.bodies {
        bail!(
            "{}: the recorded bodies of '{}' ({}) are not those this mxt builds for it ({}); was it recorded by another version?",
            file.display(),
            info.name,
            info.bodies.len(),
            model.nbody - 1
        );
    }
    let clip = Clip::new(info.control_dt, seconds, args.fps)?;
    let (stride, fps) = (clip.stride, clip.fps);
    let radii: Vec<f64> = env.goal_ids().iter().map(|g| g.d_min.max(mxt_render::env::MIN_MARKER_RADIUS)).collect();
    let mut sink = FrameSink::create(output, fps)?;
    let mut renderer = Renderer::new(model, &Appearance::of_scene(&scene), opts)?;
    let track = renderer.track_body();
    let mut episodes = 0;
    let mut frames = 0;
    let mut k = 0usize;
    'episodes: for ep in reader.episodes().filter(|e| e.env == index && args.episode.is_none_or(|want| e.index == want)) {
        episodes += 1;
        let markers: Vec<Marker> =
            ep.goals.iter().zip(&radii).map(|(g, &radius)| Marker { pos: g.pos, radius, rgba: mxt_render::env::MARKER_RGBA }).collect();
        for frame in ep.steps.iter().map(|s| &s.frame).chain(ep.final_frame.as_ref()) {
            if frames >= clip.frames {
                break 'episodes;
            }
            if k.is_multiple_of(stride) {
                let xpos: Vec<[f64; 3]> = frame.poses.iter().map(|p| p.pos).collect();
                let xquat: Vec<[f64; 4]> = frame.poses.iter().map(|p| p.quat).collect();
                let view = View::of_bodies(model, &xpos, &xquat, track)?.with_markers(markers.clone());
                sink.push(&renderer.render(&view)?)?;
                frames += 1;
            }
            k += 1;
        }
    }
    if frames == 0 {
        match args.episode {
            Some(e) => bail!("{}: environment '{}' has no episode {e}", file.display(), info.name),
            None => bail!("{}: environment '{}' has no recorded frames", file.display(), info.name),
        }
    }
    let what = format!("{} from {} ({episodes} episode{}, {fps} fps)", info.name, file.display(), if episodes == 1 { "" } else { "s" });
    Ok((what, sink.finish()?, frames, renderer.adapter().to_string()))
}
