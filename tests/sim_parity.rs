//! mxt-sim against MuJoCo, stage by stage (each stage from MuJoCo's own
//! inputs) and over trajectories: scenes built in Rust, every unimal fixture,
//! random models from `mxt_oracle::randgen`, catalogue environments; the
//! sensors of every model that has them (`compare_sensors`).

mod common;

use std::path::PathBuf;

use common::{Oracle, Worst};
use mxt_compiler::mjcf::{read_mjcf_str, write_mjcf};
use mxt_compiler::scene::{Actuator, BiasType, Body, GainType, Geom, GeomType, Integrator, Joint, JointType, Scene};
use mxt_oracle::parity::{compare_model, compare_sensors, compare_stages, compare_trajectory, random_state};
use mxt_oracle::randgen::{random_mjcf_with, GenOptions};
use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};

/// Stage tolerance: relative error per field.
const STAGE_TOL: f64 = 1e-9;
/// Trajectory tolerance on qpos and qvel.
const TRAJ_TOL: f64 = 1e-6;

/// A model loaded in the test oracle, as the parity harness's reference.
type OracleRef<'a> = mxt_oracle::client::Loaded<'a>;

/// Loads `xml` in both simulators and compares the stages on `states` random states.
fn check_model(o: &mut Oracle, xml: &str, what: &str, states: usize, seed: u64, worst: &mut Worst) {
    let scene = read_mjcf_str(xml, what).unwrap_or_else(|e| panic!("{what}: mxt cannot read it: {e}"));
    check_scene(o, &scene, xml, what, states, seed, worst);
}

/// Compares `scene` (in mxt) with `xml` (in MuJoCo) on `states` random states.
fn check_scene(o: &mut Oracle, scene: &Scene, xml: &str, what: &str, states: usize, seed: u64, worst: &mut Worst) {
    let handle = o.load_xml(xml);
    check_loaded(o, scene, handle, what, states, seed, worst);
}

/// As [`check_scene`] with the model already loaded in MuJoCo (`handle`, freed here).
fn check_loaded(o: &mut Oracle, scene: &Scene, handle: common::Model, what: &str, states: usize, seed: u64, worst: &mut Worst) {
    let model = Model::from_scene(scene).unwrap_or_else(|e| panic!("{what}: Model::from_scene: {e}"));
    assert_eq!((model.nq, model.nv, model.nu, model.nbody), (handle.nq, handle.nv, handle.nu, handle.nbody), "{what}: sizes");
    let mut d = Data::new(&model);
    let mut rng = Rng::new(seed);
    {
        let mut r = OracleRef::new(&mut *o, handle);
        let rows = compare_model(&model, &mut r).unwrap_or_else(|e| panic!("{what}: {e}"));
        worst.add(&rows, what);
        for k in 0..states {
            let state = random_state(&model, &mut rng);
            let rows = compare_stages(&model, &mut d, &mut r, &state).unwrap_or_else(|e| panic!("{what}: {e}"));
            worst.add(&rows, &format!("{what} state {k}"));
            if model.nsensor > 0 {
                let rows = compare_sensors(&model, &mut d, &mut r, &state).unwrap_or_else(|e| panic!("{what}: {e}"));
                worst.add(&rows, &format!("{what} state {k}"));
            }
        }
    }
    o.free(handle);
}

/// Flags that turn off what mxt does not simulate yet.
fn without_constraints(xml: &str) -> String {
    // Add the flags inside <option> (creating it when absent).
    let flag = r#"<flag contact="disable" limit="disable" frictionloss="disable"/>"#;
    if let Some(i) = xml.find("<option") {
        let end = i + xml[i..].find('>').expect("option tag closes");
        if xml[..end].ends_with('/') {
            format!("{}>{flag}</option>{}", &xml[..end - 1], &xml[end + 1..])
        } else if let Some(fi) = xml[end..].find("<flag") {
            let fi = end + fi + "<flag".len();
            format!("{} contact=\"disable\" limit=\"disable\" frictionloss=\"disable\"{}", &xml[..fi], &xml[fi..])
        } else {
            format!("{}>{flag}{}", &xml[..end], &xml[end + 1..])
        }
    } else {
        let i = xml.find("<worldbody").expect("a worldbody");
        format!("{}<option>{flag}</option>{}", &xml[..i], &xml[i..])
    }
}

/// A few scenes built through the scene API (so they exercise `write_mjcf`
/// and `compiled::compile` but not the MJCF reader).
fn built_scenes() -> Vec<Scene> {
    let mut out = Vec::new();

    // A free torso with a ball-and-slide limb, a hinge chain and a mocap body.
    let mut s = Scene::new("built_tree");
    s.option.flags.contact = false;
    s.option.flags.limit = false;
    s.option.gravity = [0.3, -0.2, -9.81];
    let mut torso = Body::new("torso", 0);
    torso.pos = [0.1, -0.2, 1.0];
    torso.quat = [0.9, 0.1, -0.3, 0.2];
    torso.quat = mxt_math::quat_normalize(torso.quat);
    torso.joints.push(Joint::new("root", JointType::Free));
    let mut g = Geom::new(GeomType::Box, [0.2, 0.1, 0.05]);
    g.pos = [0.02, 0.0, 0.01];
    torso.geoms.push(g);
    torso.geoms.push(Geom::new(GeomType::Sphere, [0.08, 0.0, 0.0]));
    let t = s.push_body(torso);
    let mut limb = Body::new("limb", t);
    limb.pos = [0.3, 0.0, 0.0];
    limb.quat = mxt_math::quat_normalize([0.7, 0.0, 0.7, 0.1]);
    let mut ball = Joint::new("shoulder", JointType::Ball);
    ball.pos = [-0.05, 0.01, 0.0];
    ball.damping = 0.3;
    ball.stiffness = 0.7;
    ball.armature = 0.01;
    limb.joints.push(ball);
    let mut slide = Joint::new("extend", JointType::Slide);
    slide.axis = mxt_math::normalize_or_keep([0.2, 1.0, 0.1]);
    slide.stiffness = 2.0;
    slide.springref = 0.1;
    slide.ref_ = 0.05;
    limb.joints.push(slide);
    let mut cap = Geom::new(GeomType::Capsule, [0.04, 0.0, 0.0]);
    cap.fromto = Some([0.0, 0.0, 0.0, 0.3, 0.05, -0.1]);
    limb.geoms.push(cap);
    let l = s.push_body(limb);
    let mut fore = Body::new("fore", l);
    fore.pos = [0.3, 0.05, -0.1];
    let mut h1 = Joint::new("elbow", JointType::Hinge);
    h1.axis = mxt_math::normalize_or_keep([0.0, 1.0, 1.0]);
    h1.pos = [0.0, 0.02, 0.0];
    h1.damping = 0.5;
    h1.armature = 0.02;
    h1.ref_ = 0.3;
    h1.springref = -0.2;
    h1.stiffness = 1.5;
    fore.joints.push(h1);
    let mut h2 = Joint::new("wrist", JointType::Hinge);
    h2.axis = [1.0, 0.0, 0.0];
    fore.joints.push(h2);
    let mut cyl = Geom::new(GeomType::Cylinder, [0.03, 0.1, 0.0]);
    cyl.quat = mxt_math::quat_normalize([0.5, 0.5, 0.5, 0.5]);
    fore.geoms.push(cyl);
    let mut ell = Geom::new(GeomType::Ellipsoid, [0.05, 0.03, 0.02]);
    ell.pos = [0.0, 0.0, -0.1];
    ell.mass = Some(0.3);
    fore.geoms.push(ell);
    s.push_body(fore);
    let mut mocap = Body::new("target", 0);
    mocap.mocap = true;
    mocap.pos = [1.0, 1.0, 0.5];
    let mut mg = Geom::new(GeomType::Sphere, [0.05, 0.0, 0.0]);
    mg.contype = 0;
    mg.conaffinity = 0;
    mocap.geoms.push(mg);
    s.push_body(mocap);
    s.actuators.push(Actuator::motor("m_elbow", "elbow", 2.0));
    let mut pos_act = Actuator::motor("p_wrist", "wrist", 1.0);
    pos_act.gainprm[0] = 3.0;
    pos_act.biastype = BiasType::Affine;
    pos_act.biasprm[1] = -3.0;
    pos_act.biasprm[2] = -0.2;
    pos_act.ctrllimited = true;
    pos_act.ctrlrange = [-0.5, 0.5];
    s.actuators.push(pos_act);
    let mut gen = Actuator::motor("g_extend", "extend", -1.5);
    gen.gaintype = GainType::Affine;
    gen.gainprm[..3].copy_from_slice(&[1.0, 0.3, -0.2]);
    gen.biastype = BiasType::Affine;
    gen.biasprm[..3].copy_from_slice(&[0.1, -1.0, -0.1]);
    gen.forcelimited = true;
    gen.forcerange = [-0.4, 0.6];
    s.actuators.push(gen);
    out.push(s.clone());

    // The same tree under RK4 and implicitfast with other flags.
    let mut s2 = s.clone();
    s2.model = "built_tree_rk4".into();
    s2.option.integrator = Integrator::RK4;
    s2.option.flags.gravity = false;
    s2.option.flags.clampctrl = false;
    out.push(s2);
    let mut s3 = s;
    s3.model = "built_tree_implicitfast".into();
    s3.option.integrator = Integrator::ImplicitFast;
    s3.option.flags.spring = false;
    out.push(s3);

    // A standalone free body (a jointless child welded on, centre of mass off
    // the joint) spinning fast under implicitfast, which integrates its
    // gyroscopic force implicitly.
    let mut s4 = Scene::new("built_spinner");
    s4.option.integrator = Integrator::ImplicitFast;
    s4.option.timestep = 0.01;
    s4.option.flags.contact = false;
    let mut top = Body::new("top", 0);
    top.pos = [0.0, 0.0, 1.0];
    let mut free = Joint::new("spin", JointType::Free);
    free.damping = 0.05;
    top.joints.push(free);
    let mut g = Geom::new(GeomType::Box, [0.3, 0.1, 0.02]);
    g.pos = [0.05, 0.02, 0.0];
    top.geoms.push(g);
    let t = s4.push_body(top);
    let mut knob = Body::new("knob", t);
    knob.pos = [0.0, 0.2, 0.1];
    knob.geoms.push(Geom::new(GeomType::Sphere, [0.05, 0.0, 0.0]));
    s4.push_body(knob);
    out.push(s4);
    out
}

/// The random models' options of these tests (with sensors and keyframes,
/// which leave the rest of each model as it was).
fn gen_options() -> GenOptions {
    GenOptions { sensors: true, keyframes: true, ..GenOptions::default() }
}

#[test]
fn built_scenes_match_mujoco_stage_by_stage() {
    let mut o = Oracle::start();
    let mut worst = Worst::default();
    for scene in built_scenes() {
        let xml = write_mjcf(&scene);
        check_scene(&mut o, &scene, &xml, &scene.model, 5, 1, &mut worst);
    }
    worst.check("built scenes", STAGE_TOL);
}

fn unimal_fixtures() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/unimals");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "xml"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no unimal fixtures in {}", dir.display());
    files
}

#[test]
fn unimal_fixtures_match_mujoco_stage_by_stage() {
    let mut o = Oracle::start();
    let mut worst = Worst::default();
    let files = unimal_fixtures();
    for (k, path) in files.iter().enumerate() {
        let xml = std::fs::read_to_string(path).expect("fixture readable");
        let xml = without_constraints(&xml);
        let name = path.file_name().expect("file name").to_string_lossy().to_string();
        check_model(&mut o, &xml, &name, 2, k as u64, &mut worst);
    }
    println!("{} unimal fixtures", files.len());
    worst.check("unimal fixtures", STAGE_TOL);
}

#[test]
fn random_models_match_mujoco_stage_by_stage() {
    let mut o = Oracle::start();
    let mut worst = Worst::default();
    let opts = gen_options();
    for seed in 0..120 {
        let xml = random_mjcf_with(seed, &opts);
        check_model(&mut o, &xml, &format!("random seed {seed}"), 2, seed, &mut worst);
    }
    worst.check("random models", STAGE_TOL);
}

/// Runs `steps` steps in both simulators from a random state and checks qpos and qvel.
fn check_trajectory(o: &mut Oracle, xml: &str, what: &str, steps: usize, seed: u64) -> (f64, f64) {
    let scene = read_mjcf_str(xml, what).unwrap_or_else(|e| panic!("{what}: {e}"));
    let model = Model::from_scene(&scene).unwrap_or_else(|e| panic!("{what}: {e}"));
    let handle = o.load_xml(xml);
    let mut d = Data::new(&model);
    let mut rng = Rng::new(seed);
    let mut state = random_state(&model, &mut rng);
    // Moderate speeds and gentle controls keep the comparison about the
    // integrator: with limits off, full controls wind joints up until free
    // bodies spin fast enough for explicit gyroscopic terms to diverge.
    state.scale_inputs(0.3, 0.1);
    let errs = {
        let mut r = OracleRef::new(&mut *o, handle);
        compare_trajectory(&model, &mut d, &mut r, &state, steps, 100).unwrap_or_else(|e| panic!("{what}: {e}"))
    };
    o.free(handle);
    errs
}

#[test]
fn unimal_trajectories_match_mujoco_euler() {
    let mut o = Oracle::start();
    let files = unimal_fixtures();
    let mut worst = (0.0f64, String::new());
    for (k, path) in files.iter().enumerate() {
        let xml = without_constraints(&std::fs::read_to_string(path).expect("fixture readable"));
        let name = path.file_name().expect("file name").to_string_lossy().to_string();
        let (ep, ev) = check_trajectory(&mut o, &xml, &name, 1000, k as u64);
        println!("{name}: qpos {ep:.2e} qvel {ev:.2e}");
        if ep.max(ev) > worst.0 || ep.max(ev).is_nan() {
            worst = (ep.max(ev), name);
        }
    }
    assert!(worst.0 <= TRAJ_TOL, "worst trajectory error {:.3e} on {}", worst.0, worst.1);
}

#[test]
fn random_trajectories_match_mujoco_for_each_integrator() {
    let mut o = Oracle::start();
    for integrator in ["Euler", "implicitfast", "RK4"] {
        let opts = GenOptions { integrator: Some(integrator), gentle: true, max_bodies: 6, ..GenOptions::default() };
        let mut worst = (0.0f64, 0u64);
        for seed in 0..20 {
            let xml = random_mjcf_with(1000 + seed, &opts);
            let (ep, ev) = check_trajectory(&mut o, &xml, &format!("{integrator} seed {seed}"), 1000, seed);
            println!("{integrator} seed {seed}: qpos {ep:.2e} qvel {ev:.2e}");
            if ep.max(ev) > worst.0 || ep.max(ev).is_nan() {
                worst = (ep.max(ev), 1000 + seed);
            }
        }
        assert!(worst.0 <= TRAJ_TOL, "{integrator}: worst trajectory error {:.3e} on generator seed {}", worst.0, worst.1);
    }
}

#[test]
fn built_scene_trajectories_match_mujoco() {
    let mut o = Oracle::start();
    for scene in built_scenes() {
        let xml = write_mjcf(&scene);
        let model = Model::from_scene(&scene).expect("built scene compiles");
        let handle = o.load_xml(&xml);
        let mut d = Data::new(&model);
        let mut rng = Rng::new(5);
        let state = random_state(&model, &mut rng);
        let (ep, ev) = {
            let mut r = OracleRef::new(&mut o, handle);
            // One step first: integrator differences show before any chaos can.
            let one = compare_trajectory(&model, &mut d, &mut r, &state, 1, 1).expect("one step");
            println!("{}: one step qpos {:.2e} qvel {:.2e}", scene.model, one.0, one.1);
            compare_trajectory(&model, &mut d, &mut r, &state, 1000, 100).expect("trajectory")
        };
        o.free(handle);
        println!("{}: 1000 steps qpos {ep:.2e} qvel {ev:.2e}", scene.model);
        assert!(ep.max(ev) <= TRAJ_TOL, "{}: trajectory error qpos {ep:.3e} qvel {ev:.3e}", scene.model);
    }
}

/// One catalogue environment per (morphology family, task family, variant),
/// variant being plain, mass, size or missing limbs; unimals are composed by
/// another crate and are covered by the fixtures test.
fn catalogue_sample() -> Vec<String> {
    use mxt_compiler::catalogue::{Catalogue, Morphology};
    let cat = Catalogue::load().expect("catalogue loads");
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for name in cat.names() {
        let entry = cat.entry(name).expect("listed name has an entry");
        let Morphology::Procedural(spec) = &entry.spec.morphology else { continue };
        let variant = if !spec.missing.is_empty() {
            "missing"
        } else if spec.mass.is_some() {
            "mass"
        } else if spec.size.is_some() {
            "size"
        } else {
            "plain"
        };
        if seen.insert((format!("{:?}", spec.family), entry.spec.task.clone(), variant)) {
            out.push(name.to_string());
        }
    }
    out
}

/// A catalogue scene with the constraint stages off, and its MJCF.
fn catalogue_scene(name: &str) -> (Scene, String) {
    let mut scene = mxt_compiler::compose::compile_env(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    scene.option.flags.contact = false;
    scene.option.flags.limit = false;
    scene.option.flags.frictionloss = false;
    let xml = write_mjcf(&scene);
    (scene, xml)
}

#[test]
fn catalogue_scenes_match_mujoco_stage_by_stage() {
    let mut o = Oracle::start();
    let mut worst = Worst::default();
    let names = catalogue_sample();
    assert!(names.len() >= 20, "catalogue sample too small: {names:?}");
    for (k, name) in names.iter().enumerate() {
        let (scene, xml) = catalogue_scene(name);
        check_scene(&mut o, &scene, &xml, name, 2, k as u64, &mut worst);
    }
    println!("{} catalogue environments: {names:?}", names.len());
    worst.check("catalogue scenes", STAGE_TOL);
}

#[test]
fn catalogue_trajectories_match_mujoco() {
    let mut o = Oracle::start();
    let names = catalogue_sample();
    // Every fifth of the sample: one of each morphology family among them.
    for name in names.iter().step_by(5) {
        let (scene, xml) = catalogue_scene(name);
        let model = Model::from_scene(&scene).unwrap_or_else(|e| panic!("{name}: {e}"));
        let handle = o.load_xml(&xml);
        let mut d = Data::new(&model);
        let mut rng = Rng::new(3);
        let mut state = random_state(&model, &mut rng);
        state.scale_inputs(0.3, 0.1);
        let (ep, ev) = {
            let mut r = OracleRef::new(&mut o, handle);
            compare_trajectory(&model, &mut d, &mut r, &state, 1000, 100).expect("trajectory")
        };
        o.free(handle);
        println!("{name}: qpos {ep:.2e} qvel {ev:.2e}");
        assert!(ep.max(ev) <= TRAJ_TOL, "{name}: trajectory error qpos {ep:.3e} qvel {ev:.3e}");
    }
}

/// The models of Gymnasium's MuJoCo environments and of dm_control's suite
/// that mxt simulates, as files in the installed packages.
fn package_models() -> Vec<(String, PathBuf)> {
    let gym = common::package_dir("gymnasium").join("envs/mujoco/assets");
    let suite = common::package_dir("dm_control").join("suite");
    let mut out = Vec::new();
    for f in [
        "ant",
        "half_cheetah",
        "hopper",
        "humanoid",
        "humanoidstandup",
        "inverted_double_pendulum",
        "inverted_pendulum",
        "point",
        "pusher",
        "reacher",
        "walker2d",
        "walker2d_v5",
    ] {
        out.push((format!("gymnasium/{f}"), gym.join(format!("{f}.xml"))));
    }
    for f in [
        "acrobot",
        "cartpole",
        "cheetah",
        "finger",
        "hopper",
        "humanoid",
        "humanoid_CMU",
        "lqr",
        "manipulator",
        "pendulum",
        "point_mass",
        "reacher",
        "stacker",
        "walker",
    ] {
        out.push((format!("dm_control/{f}"), suite.join(format!("{f}.xml"))));
    }
    out
}

/// Package models stage by stage (contacts off: some of them hold pairs
/// that need MuJoCo's general convex collider), read from their files (so
/// `<include>`s resolve) and again from mxt's re-emitted MJCF, which MuJoCo
/// must compile to the same physics.
#[test]
fn package_models_match_mujoco_stage_by_stage() {
    let mut o = Oracle::start();
    let mut worst = Worst::default();
    let (mut tendons, mut equalities) = (0, 0);
    let off = ["contact", "limit", "frictionloss"];
    for (k, (name, path)) in package_models().into_iter().enumerate() {
        let mut scene = mxt_compiler::mjcf::read_mjcf_file(&path).unwrap_or_else(|e| panic!("{name}: mxt cannot read it: {e}"));
        tendons += scene.tendons.len();
        equalities += scene.equalities.len();
        let f = &mut scene.option.flags;
        (f.contact, f.limit, f.frictionloss) = (false, false, false);
        let handle = o.load_path(&path);
        o.set_flags(handle, &off, &[]);
        check_loaded(&mut o, &scene, handle, &name, 2, k as u64, &mut worst);
        check_scene(&mut o, &scene, &write_mjcf(&scene), &format!("{name} (re-emitted)"), 1, k as u64, &mut worst);
    }
    assert!(tendons >= 4 && equalities >= 2, "the package models' tendons ({tendons}) or equalities ({equalities}) were not read");
    worst.check("package models", STAGE_TOL);
}
