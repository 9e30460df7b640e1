//! Rendered frames: a fixed state of ant_reach_4 matches the committed
//! reference within a small per-pixel tolerance (and the same frame without
//! the agent does not), and a rollout's frames differ from one another.
//!
//! These need a Vulkan device (the GPU, or Mesa's lavapipe:
//! `apt-get install mesa-vulkan-drivers`); without one they fail, saying so.
//!
//! Regenerate the reference (after a deliberate change to the renderer,
//! looking at the new image first):
//!
//!     MXT_RENDER_BLESS=1 cargo test -p mxt-render --test image

use std::path::PathBuf;

use mxt_env::{Env, EnvConfig};
use mxt_render::{Appearance, Image, Options, Renderer};

const REFERENCE: &str = "tests/data/ant_reach_4_160x120.png";
/// Channel difference a pixel may have (drivers round blending and edges differently).
const TOLERANCE: u8 = 12;
/// Pixels allowed over the tolerance: edge pixels, where multisampling differs most.
const MAX_OVER: usize = 160 * 120 / 100;

fn env() -> (mxt_compiler::scene::Scene, Env) {
    let scene = mxt_compiler::compose::compile_env("ant_reach_4").unwrap();
    let env = Env::new(&scene, &EnvConfig::default()).unwrap();
    (scene, env)
}

fn renderer(appearance: &Appearance, env: &Env, opts: &Options) -> Renderer {
    Renderer::new(env.model(), appearance, opts).unwrap_or_else(|e| panic!("{e}\n(the image tests need a Vulkan device; they never skip)"))
}

/// The fixed state: the reset of seed 3, with the hips and knees bent by hand.
fn fixed_state(env: &mut Env) {
    env.reset(3);
    let d = env.data_mut();
    // qpos: the free joint (7), then hip and ankle of each of the four legs.
    for (k, q) in d.qpos.iter_mut().skip(7).enumerate() {
        *q = if k % 2 == 0 { 0.3 * (k as f64 - 3.0) / 3.0 } else { 0.6 };
    }
    d.qpos[2] = 0.65;
    env.sync();
}

fn small() -> Options {
    Options { width: 160, height: 120, ..Options::default() }
}

#[test]
fn a_fixed_state_matches_the_reference_and_needs_the_agent() {
    let (scene, mut env) = env();
    fixed_state(&mut env);
    let opts = small();
    let mut r = renderer(&Appearance::of_scene(&scene), &env, &opts);
    let track = r.track_body();
    let frame = r.render(&mxt_render::env::view(&env, track)).unwrap();
    assert_eq!(r.render(&mxt_render::env::view(&env, track)).unwrap(), frame, "the same state drew different pixels");
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(REFERENCE);
    if std::env::var_os("MXT_RENDER_BLESS").is_some() {
        std::fs::write(&path, frame.to_png().unwrap()).unwrap();
        eprintln!("wrote {} (rendered on {})", path.display(), r.adapter());
    }
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e} (MXT_RENDER_BLESS=1 writes it)", path.display()));
    let reference = Image::from_png(&bytes).unwrap();
    let (max, over) = frame.compare(&reference, TOLERANCE).unwrap();
    if over > MAX_OVER {
        let got = std::env::temp_dir().join("mxt-render-ant_reach_4-got.png");
        std::fs::write(&got, frame.to_png().unwrap()).unwrap();
        panic!(
            "{over} pixels differ from {} by more than {TOLERANCE} (largest {max}; at most {MAX_OVER} may) on {}; this frame is {}",
            path.display(),
            r.adapter(),
            got.display()
        );
    }
    // Without the agent's geoms the frame is far from the reference: the
    // comparison would catch a body that is not drawn.
    let agent: Vec<usize> = (1..env.model().nbody).filter(|&b| env.model().body_rootid[b] == track).collect();
    let hidden = Appearance::of_scene(&scene).hiding_bodies(env.model(), &agent);
    let mut r2 = renderer(&hidden, &env, &opts);
    let bare = r2.render(&mxt_render::env::view(&env, track)).unwrap();
    let (_, over_bare) = bare.compare(&reference, TOLERANCE).unwrap();
    assert!(over_bare > 5 * MAX_OVER, "the frame without the agent differs in only {over_bare} pixels");
    // The agent is in the middle of the picture, the sky at the top, the ground at the bottom.
    let (w, h) = (opts.width, opts.height);
    assert_ne!(frame.pixel(w / 2, h / 2), bare.pixel(w / 2, h / 2), "nothing drawn at the centre");
    let sky = frame.pixel(w / 2, 0);
    let ground = frame.pixel(w / 2, h - 1);
    assert!(sky[2] > ground[2] || sky != ground, "sky {sky:?} and ground {ground:?}");
}

#[test]
fn a_rollouts_frames_differ() {
    let (scene, mut env) = env();
    env.reset(1);
    let mut r = renderer(&Appearance::of_scene(&scene), &env, &small());
    let track = r.track_body();
    let mut rng = mxt_sim::rng::Rng::new(7);
    let mut frames = vec![r.render(&mxt_render::env::view(&env, track)).unwrap()];
    for _ in 0..3 {
        for _ in 0..5 {
            let a: Vec<f64> = (0..env.action_dim()).map(|_| rng.range(-1.0, 1.0)).collect();
            env.step(&a).unwrap();
        }
        frames.push(r.render(&mxt_render::env::view(&env, track)).unwrap());
    }
    for (i, a) in frames.iter().enumerate() {
        for b in &frames[i + 1..] {
            let (_, over) = a.compare(b, TOLERANCE).unwrap();
            assert!(over > 50, "two frames of the rollout differ in only {over} pixels");
        }
    }
}

/// Bad views and appearances are errors, not panics.
#[test]
fn mismatched_inputs_are_errors() {
    let (scene, env) = env();
    let mut r = renderer(&Appearance::of_scene(&scene), &env, &small());
    let mut view = mxt_render::env::view(&env, r.track_body());
    view.geom_xpos.pop();
    assert!(r.render(&view).is_err());
    let mut view = mxt_render::env::view(&env, r.track_body());
    view.geom_xmat[0] = f64::NAN;
    assert!(r.render(&view).is_err());
    let mut view = mxt_render::env::view(&env, r.track_body());
    view.markers[0].radius = -1.0;
    assert!(r.render(&view).is_err());
    let mut wrong = Appearance::of_scene(&scene);
    wrong.rgba.pop();
    assert!(Renderer::new(env.model(), &wrong, &small()).is_err());
    assert!(Renderer::new(env.model(), &Appearance::of_scene(&scene), &Options { width: 0, ..small() }).is_err());
    let xpos = vec![[0.0; 3]; env.model().nbody - 1];
    let xquat = vec![[1.0, 0.0, 0.0, 0.0]; env.model().nbody];
    assert!(mxt_render::View::of_bodies(env.model(), &xpos, &xquat, 1).is_err());
}

/// A view built from body poses alone (as a rollout file holds them) is the view of the data.
#[test]
fn body_poses_give_the_datas_geom_frames() {
    let (_, mut env) = env();
    fixed_state(&mut env);
    let (m, d) = (env.model(), env.data());
    let xpos: Vec<[f64; 3]> = (1..m.nbody).map(|b| [d.xpos[3 * b], d.xpos[3 * b + 1], d.xpos[3 * b + 2]]).collect();
    let xquat: Vec<[f64; 4]> = (1..m.nbody).map(|b| [d.xquat[4 * b], d.xquat[4 * b + 1], d.xquat[4 * b + 2], d.xquat[4 * b + 3]]).collect();
    let v = mxt_render::View::of_bodies(m, &xpos, &xquat, 1).unwrap();
    let of_data = mxt_render::View::of_data(m, d, 1);
    for (a, b) in v.geom_xpos.iter().zip(&of_data.geom_xpos).chain(v.geom_xmat.iter().zip(&of_data.geom_xmat)) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    assert_eq!(v.track, of_data.track);
}
