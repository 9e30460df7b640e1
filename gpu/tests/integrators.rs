//! The implicitfast and RK4 integrators of GpuPhysics against CpuPhysics
//! (f64, itself exact to MuJoCo: `tests/sim_parity.rs`): catalogue
//! environments and random models (free, ball, hinge and slide joints,
//! affine actuators) with their integrator switched, constraint-free and
//! with limits and contacts; a batch mixing Euler, implicitfast and RK4
//! worlds; the redo of a bad state; the refusal of `implicit`.
//!
//! These run on whatever device wgpu finds (lavapipe in CI). Without one
//! they fail with `GpuError::NoDevice`'s message.

use std::sync::Arc;

use mxt_compiler::compose::compile_env;
use mxt_compiler::mjcf::read_mjcf_str;
use mxt_gpu::{GpuError, GpuPhysics};
use mxt_oracle::randgen::{random_mjcf_with, GenOptions};
use mxt_scene::scene::{Integrator, JointType};
use mxt_sim::model::disable;
use mxt_sim::physics::{Field, Physics};
use mxt_sim::rng::Rng;
use mxt_sim::{CpuPhysics, Model};

/// Catalogue environments; ant_push_4's box is a standalone free body
/// (implicitfast's exact gyroscopic solve).
const ENVS: [&str; 4] = ["ant_reach_4", "ant_push_4", "claw_reach_4", "worm_touch_4"];

fn catalogue(name: &str, integrator: Integrator, constraints: bool) -> Model {
    let scene = compile_env(name).unwrap_or_else(|e| panic!("compiling {name}: {e}"));
    let mut m = Model::from_scene(&scene).unwrap_or_else(|e| panic!("building {name}: {e}"));
    if !constraints {
        m.opt.disableflags |= disable::CONSTRAINT;
    }
    m.opt.integrator = integrator;
    m
}

/// Random constraint-free models of the generator's gentle kind (the one
/// the CPU's trajectories are checked against MuJoCo with), those the GPU
/// accepts.
fn random_models(integrator: Integrator, n: u64) -> Vec<Model> {
    let name = match integrator {
        Integrator::Euler => "Euler",
        Integrator::ImplicitFast => "implicitfast",
        Integrator::RK4 => "RK4",
        Integrator::Implicit => "implicit",
    };
    let opts = GenOptions { integrator: Some(name), gentle: true, max_bodies: 6, tendons: false, ..GenOptions::default() };
    let ms: Vec<Model> = (0..n)
        .map(|seed| {
            let xml = random_mjcf_with(2000 + seed, &opts);
            let what = format!("random {name} {seed}");
            let scene = read_mjcf_str(&xml, &what).unwrap_or_else(|e| panic!("{what}: {e}"));
            Model::from_scene(&scene).unwrap_or_else(|e| panic!("{what}: {e}"))
        })
        .filter(|m| mxt_gpu::unsupported(m).is_none())
        .collect();
    assert!(ms.len() as u64 >= n / 2, "only {} of {n} random models accepted", ms.len());
    ms
}

fn gpu(models: Vec<Arc<Model>>) -> GpuPhysics {
    GpuPhysics::from_models(models).unwrap_or_else(|e| panic!("{e}"))
}

fn f32ed(v: &[f64]) -> Vec<f64> {
    v.iter().map(|&x| x as f32 as f64).collect()
}

/// A random state per world, rounded to f32: qpos0 moved (quaternions kept
/// unit), velocities in [-0.5, 0.5], controls in [-0.5, 0.5].
fn random_state(models: &[Arc<Model>], seed: u64) -> [Vec<f64>; 3] {
    let (mut qpos, mut qvel, mut ctrl) = (Vec::new(), Vec::new(), Vec::new());
    for (w, m) in models.iter().enumerate() {
        let mut r = Rng::new(seed * 1000 + w as u64);
        let mut q = m.qpos0.clone();
        for x in q.iter_mut() {
            *x += r.range(-0.2, 0.2);
        }
        for j in 0..m.njnt {
            let a = m.jnt_qposadr[j];
            let qa = match m.jnt_type[j] {
                JointType::Free => a + 3,
                JointType::Ball => a,
                _ => continue,
            };
            let n = q[qa..qa + 4].iter().map(|x| x * x).sum::<f64>().sqrt();
            q[qa..qa + 4].iter_mut().for_each(|x| *x /= n);
        }
        qpos.extend(q);
        qvel.extend((0..m.nv).map(|_| r.range(-0.5, 0.5)));
        ctrl.extend((0..m.nu).map(|_| r.range(-0.5, 0.5)));
    }
    [f32ed(&qpos), f32ed(&qvel), f32ed(&ctrl)]
}

fn set_state(p: &mut dyn Physics, s: &[Vec<f64>; 3]) {
    let all: Vec<usize> = (0..p.nworld()).collect();
    for (f, v) in [Field::Qpos, Field::Qvel, Field::Ctrl].into_iter().zip(s) {
        p.write(f, &all, v).expect("write");
    }
}

fn read(p: &dyn Physics, f: Field) -> Vec<f64> {
    let mut v = vec![0.0; p.layout().len(f)];
    p.read(f, &mut v).expect("read");
    v
}

/// Worst over worlds of `max|a - b| / max(max|b|, 1e-6)` on each world's
/// slice, and the world that gave it.
fn rel_err(a: &[f64], b: &[f64], ranges: impl Iterator<Item = std::ops::Range<usize>>) -> (f64, usize) {
    let mut worst = (0.0f64, 0);
    for (w, r) in ranges.enumerate() {
        let scale = b[r.clone()].iter().fold(0.0f64, |s, x| s.max(x.abs())).max(1e-6);
        let diff = a[r.clone()].iter().zip(&b[r]).fold(0.0f64, |s, (x, y)| s.max((x - y).abs()));
        assert!(diff.is_finite(), "non-finite difference in world {w}");
        if diff / scale > worst.0 {
            worst = (diff / scale, w);
        }
    }
    worst
}

fn field_err(g: &dyn Physics, c: &dyn Physics, f: Field) -> (f64, usize) {
    let (a, b) = (read(g, f), read(c, f));
    rel_err(&a, &b, (0..g.nworld()).map(|w| g.layout().range(f, w)))
}

/// A device array (`read_data`) against the CPU's of the same name, per world.
fn data_err(g: &GpuPhysics, c: &CpuPhysics, name: &str) -> (f64, usize) {
    let gv = g.read_data(name).expect(name);
    let mut cv = Vec::new();
    let mut offs = vec![0];
    for d in c.data() {
        let x = d.field(name).expect(name);
        cv.extend_from_slice(x);
        offs.push(offs.last().unwrap() + x.len());
    }
    assert_eq!(gv.len(), cv.len(), "{name}: lengths");
    rel_err(&gv, &cv, offs.windows(2).map(|w| w[0]..w[1]))
}

/// Seeded controls in [-0.3, 0.3] for `n` steps of the batch.
fn controls(p: &dyn Physics, n: usize, seed: u64) -> Vec<f64> {
    let mut r = Rng::new(seed);
    f32ed(&(0..n * p.layout().len(Field::Ctrl)).map(|_| r.range(-0.3, 0.3)).collect::<Vec<_>>())
}

/// The constraint-free batch of one integrator: the catalogue
/// environments and random models, one world each.
fn smooth_batch(integrator: Integrator) -> Vec<Arc<Model>> {
    let mut ms: Vec<Model> = ENVS.iter().map(|n| catalogue(n, integrator, false)).collect();
    ms.extend(random_models(integrator, 8));
    ms.into_iter().map(Arc::new).collect()
}

/// One step from a shared random state (with implicitfast's `qDeriv` and
/// factor), then 100 steps under seeded controls, GPU against CPU.
fn check_smooth(integrator: Integrator) {
    let models = smooth_batch(integrator);
    let free: Vec<&str> = models.iter().filter(|m| !m.free_standalone.is_empty()).map(|m| m.name.as_str()).collect();
    println!("{integrator:?}: {} worlds, standalone free bodies in {free:?}", models.len());
    assert!(!free.is_empty(), "a standalone free body");
    assert!(models.iter().any(|m| m.jnt_type.contains(&JointType::Ball)), "a ball joint");
    let name = |w: usize| models[w].name.clone();
    let mut g = gpu(models.clone());
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    let s = random_state(&models, 1);
    set_state(&mut g, &s);
    set_state(&mut c, &s);
    assert!(g.step(1).is_empty());
    assert!(c.step(1).is_empty());
    let mut fields = vec!["qpos", "qvel", "qacc"];
    if integrator == Integrator::ImplicitFast {
        fields.extend(["qDeriv", "qH", "qHDiagInv"]);
    }
    for f in fields {
        let (e, w) = data_err(&g, &c, f);
        println!("{integrator:?}, 1 step, {f}: {e:.2e} ({})", name(w));
        assert!(e < 5e-4, "{integrator:?}: {f} relative error {e:.2e} after one step ({})", name(w));
    }
    let (e, _) = field_err(&g, &c, Field::Time);
    assert!(e < 1e-6, "time {e:.2e}");

    let n = 100;
    let seq = controls(&g, n, 7);
    let mut worst = [(0.0f64, 0usize); 2];
    for (k, chunk) in seq.chunks(50 * g.layout().len(Field::Ctrl)).enumerate() {
        assert!(g.rollout(chunk, 50).expect("gpu").is_empty());
        assert!(c.rollout(chunk, 50).expect("cpu").is_empty());
        for (i, f) in [Field::Qpos, Field::Qvel].into_iter().enumerate() {
            let e = field_err(&g, &c, f);
            println!("{integrator:?}, after {} steps, {f}: {:.2e} ({})", 50 * (k + 1) + 1, e.0, name(e.1));
            if e.0 > worst[i].0 {
                worst[i] = e;
            }
        }
    }
    // The bounds of Euler's 200 steps (tests/parity.rs): f32 rounding grows
    // along the trajectory, a wrong term gives errors of order 1e-2 to 1.
    assert!(worst[0].0 < 5e-5, "{integrator:?}: qpos drifted: {:.2e} ({})", worst[0].0, name(worst[0].1));
    assert!(worst[1].0 < 1e-4, "{integrator:?}: qvel drifted: {:.2e} ({})", worst[1].0, name(worst[1].1));
}

#[test]
fn implicitfast_steps_match_the_cpu() {
    check_smooth(Integrator::ImplicitFast);
}

#[test]
fn rk4_steps_match_the_cpu() {
    check_smooth(Integrator::RK4);
}

/// A standalone free box of unequal half sizes tumbling at about 10 rad/s
/// and a ball-jointed capsule spinning as fast: implicitfast's exact
/// gyroscopic solve of the box, RK4's rotations of 0.1 rad per step (its
/// RKMK correction), with Euler beside them, one world each in one batch.
const SPINNING: &str = r#"<mujoco model="spinning">
  <option timestep="0.01"/>
  <worldbody>
    <body name="box" pos="0 0 1">
      <joint name="free" type="free"/>
      <geom type="box" size="0.3 0.12 0.05" density="800"/>
    </body>
    <body name="top" pos="1 0 1">
      <joint name="ball" type="ball" damping="0.002"/>
      <geom type="capsule" fromto="0 0 0 0.2 0.05 0.3" size="0.04"/>
      <geom type="box" pos="0.2 0.05 0.3" size="0.1 0.03 0.02"/>
    </body>
  </worldbody>
</mujoco>"#;

#[test]
fn fast_spinning_bodies_match_the_cpu() {
    let scene = read_mjcf_str(SPINNING, "spinning").expect("mjcf");
    let base = Model::from_scene(&scene).expect("model");
    assert_eq!(base.free_standalone, vec![1]);
    let models: Vec<Arc<Model>> = [Integrator::Euler, Integrator::ImplicitFast, Integrator::RK4]
        .into_iter()
        .map(|i| {
            let mut m = base.clone();
            m.opt.disableflags |= disable::CONSTRAINT;
            m.opt.integrator = i;
            Arc::new(m)
        })
        .collect();
    let mut g = gpu(models.clone());
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    let qvel: Vec<f64> = (0..3).flat_map(|_| [0.3, -0.2, 0.1, 6.0, -3.0, 8.0, 5.0, 4.0, -9.0]).collect();
    let all = [0, 1, 2];
    for p in [&mut g as &mut dyn Physics, &mut c] {
        p.write(Field::Qvel, &all, &qvel).expect("qvel");
    }
    // After one step the bounds of tests/parity.rs, after 20 those of its
    // 200 steps (measured on lavapipe: 1e-7 to 2.5e-7, then 2.5e-7 to
    // 1.8e-6; the RKMK term's sign flipped gives 1.3e-3 after 20 steps, the
    // box's gyroscopic derivative flipped 5e-3 after one).
    for (n, bounds) in [(1, [5e-4, 5e-4]), (19, [5e-5, 1e-4])] {
        assert!(g.step(n).is_empty());
        assert!(c.step(n).is_empty());
        for (f, bound) in [Field::Qpos, Field::Qvel].into_iter().zip(bounds) {
            let (a, b) = (read(&g, f), read(&c, f));
            for (w, m) in models.iter().enumerate() {
                let r = g.layout().range(f, w);
                let (e, _) = rel_err(&a[r.clone()], &b[r.clone()], std::iter::once(0..r.len()));
                println!("spinning {:?}, {f} after {} steps: {e:.2e}", m.opt.integrator, if n == 1 { 1 } else { 20 });
                assert!(e < bound, "spinning {:?}: {f} relative error {e:.2e}", m.opt.integrator);
            }
        }
    }
}

/// 40 steps of the catalogue environments as compiled (contacts, limits)
/// from their reference states under random controls: each RK4 stage and
/// the implicitfast step solve their constraints as the CPU does. One
/// solver iteration per launch gives the same bits as the default.
#[test]
fn constrained_steps_match_the_cpu_whatever_the_solver_launches() {
    let mut models = Vec::new();
    for integrator in [Integrator::ImplicitFast, Integrator::RK4] {
        for name in ["ant_reach_4", "ant_push_4", "worm_touch_4"] {
            models.push(Arc::new(catalogue(name, integrator, true)));
        }
    }
    let mut g = gpu(models.clone());
    let mut one = gpu(models.clone());
    one.set_solver_iterations_per_launch(1);
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    let n = 40;
    let nu = g.layout().len(Field::Ctrl);
    let mut r = Rng::new(5);
    let seq = f32ed(&(0..n * nu).map(|_| r.range(-1.0, 1.0)).collect::<Vec<_>>());
    // Settle onto the floor first: contacts in every world.
    for p in [&mut g as &mut dyn Physics, &mut one, &mut c] {
        assert!(p.rollout(&seq, n).expect("rollout").is_empty());
    }
    let contacts = |p: &dyn Physics| {
        let (mut ncon, mut dropped) = (vec![0; models.len()], vec![0; models.len()]);
        p.contacts(&mut ncon, &mut dropped).expect("contacts");
        ncon
    };
    let ncon = contacts(&g);
    assert_eq!(ncon, contacts(&c), "contacts per world");
    println!("contacts per world: {ncon:?}");
    assert!(ncon.iter().filter(|&&k| k > 0).count() >= 4, "the worlds touch the floor: {ncon:?}");
    let rows = g.solver_counts().expect("counts");
    for (w, d) in c.data().iter().enumerate() {
        assert_eq!(rows[w].nefc, d.efc.nefc, "{}: rows", models[w].name);
    }
    for f in [Field::Qpos, Field::Qvel] {
        let (e, w) = field_err(&g, &c, f);
        println!("constrained, after {n} steps, {f}: {e:.2e} ({} {:?})", models[w].name, models[w].opt.integrator);
        // Measured 3e-6 (lavapipe): the solve stops at f32's resolution
        // of the cost, so constraints add more than rounding.
        assert!(e < 1e-3, "{f}: relative error {e:.2e} ({} {:?})", models[w].name, models[w].opt.integrator);
    }
    for f in Field::ALL {
        let (x, y) = (read(&g, f), read(&one, f));
        assert!(x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits()), "{f} depends on the solver launches");
    }
}

/// Euler, implicitfast and RK4 worlds in one batch: each world as the CPU
/// steps it, and bit for bit as in a batch of its own integrator alone;
/// a bad velocity in an RK4 world is reported and reset as on the CPU.
#[test]
fn a_batch_mixes_integrators() {
    let mut models = Vec::new();
    for name in ["ant_reach_4", "worm_touch_4"] {
        for integrator in [Integrator::Euler, Integrator::ImplicitFast, Integrator::RK4] {
            models.push(Arc::new(catalogue(name, integrator, false)));
        }
    }
    let s = random_state(&models, 3);
    let mut g = gpu(models.clone());
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    set_state(&mut g, &s);
    set_state(&mut c, &s);
    let n = 20;
    let seq = controls(&g, n, 11);
    assert!(g.rollout(&seq, n).expect("gpu").is_empty());
    assert!(c.rollout(&seq, n).expect("cpu").is_empty());
    for f in [Field::Qpos, Field::Qvel, Field::Time] {
        let (e, w) = field_err(&g, &c, f);
        println!("mixed, {f}: {e:.2e} ({} {:?})", models[w].name, models[w].opt.integrator);
        assert!(e < 5e-5, "{f}: relative error {e:.2e} ({} {:?})", models[w].name, models[w].opt.integrator);
    }
    // Alone: the RK4 worlds in a batch without RK4's passes for others,
    // the Euler and implicitfast worlds in one without any.
    let layout = g.layout().clone();
    for pick in [vec![2, 5], vec![0, 1, 3, 4]] {
        let sub: Vec<Arc<Model>> = pick.iter().map(|&w| models[w].clone()).collect();
        let mut a = gpu(sub.clone());
        let slice = |v: &[f64], f: Field| -> Vec<f64> { pick.iter().flat_map(|&w| v[layout.range(f, w)].to_vec()).collect() };
        let fields = [Field::Qpos, Field::Qvel, Field::Ctrl];
        let sub_state = [0, 1, 2].map(|k| slice(&s[k], fields[k]));
        set_state(&mut a, &sub_state);
        let sub_seq: Vec<f64> = seq
            .chunks(layout.len(Field::Ctrl))
            .flat_map(|step| pick.iter().flat_map(|&w| step[layout.range(Field::Ctrl, w)].to_vec()).collect::<Vec<_>>())
            .collect();
        assert!(a.rollout(&sub_seq, n).expect("alone").is_empty());
        for f in [Field::Qpos, Field::Qvel, Field::Time] {
            let (x, y) = (read(&a, f), slice(&read(&g, f), f));
            assert!(x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits()), "{f} of worlds {pick:?} differs from the mixed batch");
        }
    }

    // A NaN velocity in world 2 (RK4) and world 4 (implicitfast): reported,
    // reset, stepped on, as on the CPU.
    for p in [&mut g as &mut dyn Physics, &mut c] {
        for w in [2, 4] {
            let mut v = vec![0.1; models[w].nv];
            v[3] = f64::NAN;
            p.write(Field::Qvel, &[w], &v).expect("write");
        }
    }
    let wg = g.step(2).to_vec();
    let wc = c.step(2).to_vec();
    assert_eq!(wg.len(), 2, "{wg:?}");
    for (a, b) in wg.iter().zip(&wc) {
        assert_eq!((a.world, a.field, a.index), (b.world, b.field, b.index));
        assert!((a.time - b.time).abs() < 1e-5 && a.value.is_nan() && b.value.is_nan());
    }
    assert_eq!((wg[0].world, wg[0].field, wg[0].index), (2, Field::Qvel, 3));
    let (e, w) = field_err(&g, &c, Field::Qpos);
    assert!(e < 5e-4, "after the reset, qpos {e:.2e} ({})", models[w].name);
}

#[test]
fn the_implicit_integrator_is_refused() {
    let m = catalogue("ant_reach_4", Integrator::Implicit, false);
    let err =
        GpuPhysics::from_models(vec![Arc::new(catalogue("ant_reach_4", Integrator::RK4, false)), Arc::new(m)]).err().expect("refused");
    assert!(matches!(err, GpuError::Unsupported { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("model 'ant_reach_4'") && text.contains("the Implicit integrator"), "{text}");
}

#[test]
fn models_with_sensors_are_refused_by_name() {
    let mut scene = compile_env("ant_reach_4").expect("ant_reach_4");
    let torso = scene.bodies[1].name.clone();
    scene.sensors.push(mxt_scene::scene::Sensor::new(mxt_scene::scene::SensorType::SubtreeCom, mxt_scene::scene::ObjType::Body, torso));
    let build = |scene: &mxt_scene::scene::Scene| {
        let mut m = Model::from_scene(scene).expect("model");
        m.opt.disableflags |= disable::CONSTRAINT;
        m
    };
    let why = mxt_gpu::unsupported(&build(&scene)).expect("refused");
    assert!(why.contains("1 sensor(s)"), "{why}");
    // Without the sensor the same model is accepted (the refusal is about sensors only).
    scene.sensors.clear();
    assert_eq!(mxt_gpu::unsupported(&build(&scene)), None);
}
