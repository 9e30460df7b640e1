//! GpuPhysics against CpuPhysics on a mixed batch of catalogue environments
//! (constraints disabled), determinism, state round trips and refusals.
//!
//! These run on whatever device wgpu finds (lavapipe in CI). Without one
//! they fail with `GpuError::NoDevice`'s message.

use std::sync::Arc;

use mxt_compiler::compose::compile_env;
use mxt_gpu::{GpuError, GpuPhysics};
use mxt_scene::scene::JointType;
use mxt_sim::model::disable;
use mxt_sim::physics::{Field, Physics, PhysicsError};
use mxt_sim::rng::Rng;
use mxt_sim::{CpuPhysics, Model};

const ENVS: [&str; 4] = ["ant_reach_4", "centipede_touch_4", "claw_reach_4", "worm_touch_4"];

/// A catalogue environment with its constraints disabled.
fn env(name: &str) -> Arc<Model> {
    let scene = compile_env(name).unwrap_or_else(|e| panic!("compiling {name}: {e}"));
    let mut m = Model::from_scene(&scene).unwrap_or_else(|e| panic!("building {name}: {e}"));
    m.opt.disableflags |= disable::CONSTRAINT;
    Arc::new(m)
}

/// `per` worlds of each of the four environments, interleaved.
fn mixed(per: usize) -> Vec<Arc<Model>> {
    let ms: Vec<_> = ENVS.iter().map(|n| env(n)).collect();
    (0..per * ms.len()).map(|w| ms[w % ms.len()].clone()).collect()
}

fn gpu(models: Vec<Arc<Model>>) -> GpuPhysics {
    match GpuPhysics::from_models(models) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    }
}

/// Rounds to f32 and back, so both backends start from the same numbers.
fn f32ed(v: &[f64]) -> Vec<f64> {
    v.iter().map(|&x| x as f32 as f64).collect()
}

/// A random state per world: qpos0 moved a little (quaternions kept
/// unit), moderate velocities, controls in [-0.5, 0.5].
fn random_state(models: &[Arc<Model>], seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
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
    (f32ed(&qpos), f32ed(&qvel), f32ed(&ctrl))
}

/// Writes the same state into both batches (every world).
fn set_state(p: &mut dyn Physics, s: &(Vec<f64>, Vec<f64>, Vec<f64>)) {
    let all: Vec<usize> = (0..p.nworld()).collect();
    p.write(Field::Qpos, &all, &s.0).expect("qpos");
    p.write(Field::Qvel, &all, &s.1).expect("qvel");
    p.write(Field::Ctrl, &all, &s.2).expect("ctrl");
}

fn read(p: &dyn Physics, f: Field) -> Vec<f64> {
    let mut v = vec![0.0; p.layout().len(f)];
    p.read(f, &mut v).expect("read");
    v
}

/// Worst over worlds of `max|a - b| / max(max|b|, 1e-6)` on each world's slice.
fn rel_err(a: &[f64], b: &[f64], ranges: impl Iterator<Item = std::ops::Range<usize>>) -> f64 {
    let mut worst: f64 = 0.0;
    for r in ranges {
        let scale = b[r.clone()].iter().fold(0.0f64, |s, x| s.max(x.abs())).max(1e-6);
        let diff = a[r.clone()].iter().zip(&b[r]).fold(0.0f64, |s, (x, y)| s.max((x - y).abs()));
        assert!(diff.is_finite(), "non-finite difference");
        worst = worst.max(diff / scale);
    }
    worst
}

fn field_err(g: &dyn Physics, c: &dyn Physics, f: Field) -> f64 {
    let (a, b) = (read(g, f), read(c, f));
    rel_err(&a, &b, (0..g.nworld()).map(|w| g.layout().range(f, w)))
}

#[test]
fn one_forward_and_one_step_match_the_cpu() {
    let models = mixed(3);
    let mut g = gpu(models.clone());
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    let s = random_state(&models, 1);
    set_state(&mut g, &s);
    set_state(&mut c, &s);

    // Forward from the shared state: qM, qacc and the forces.
    g.forward();
    for (d, m) in c.data_mut().iter_mut().zip(&models) {
        mxt_sim::forward(m, d);
    }
    let mut offs = vec![0];
    for name in ["qM", "qfrc_bias", "qfrc_passive", "qfrc_actuator", "qacc", "xpos", "cvel"] {
        let gv = g.read_data(name).expect(name);
        let mut cv = Vec::new();
        offs.truncate(1);
        for d in c.data() {
            let x = d.field(name).expect(name);
            cv.extend_from_slice(x);
            offs.push(offs.last().unwrap() + x.len());
        }
        let e = rel_err(&gv, &cv, offs.windows(2).map(|w| w[0]..w[1]));
        println!("forward {name}: {e:.2e}");
        assert!(e < 5e-4, "{name}: relative error {e:.2e}");
    }

    // One step from it.
    assert!(g.step(1).is_empty());
    assert!(c.step(1).is_empty());
    for f in [Field::Qpos, Field::Qvel, Field::Time] {
        let e = field_err(&g, &c, f);
        println!("1 step {f}: {e:.2e}");
        assert!(e < 5e-4, "{f}: relative error {e:.2e} after one step");
    }
    // Kinematics of the stepped state.
    g.kinematics();
    c.kinematics();
    for f in [Field::Xpos, Field::Xquat, Field::Xipos, Field::SubtreeCom, Field::Cvel] {
        let e = field_err(&g, &c, f);
        println!("kinematics {f}: {e:.2e}");
        assert!(e < 5e-4, "{f}: relative error {e:.2e}");
    }
}

/// Seeded controls in [-0.3, 0.3] for `n` steps of the batch.
fn controls(p: &dyn Physics, n: usize, seed: u64) -> Vec<f64> {
    let mut r = Rng::new(seed);
    f32ed(&(0..n * p.layout().len(Field::Ctrl)).map(|_| r.range(-0.3, 0.3)).collect::<Vec<_>>())
}

#[test]
fn two_hundred_steps_stay_close_to_the_cpu() {
    let models = mixed(2);
    let mut g = gpu(models.clone());
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    let n = 200;
    let seq = controls(&g, n, 7);
    let mut worst = [0.0f64; 2];
    for (k, chunk) in seq.chunks(50 * g.layout().len(Field::Ctrl)).enumerate() {
        assert!(g.rollout(chunk, 50).expect("gpu").is_empty());
        assert!(c.rollout(chunk, 50).expect("cpu").is_empty());
        for (i, f) in [Field::Qpos, Field::Qvel].into_iter().enumerate() {
            let e = field_err(&g, &c, f);
            println!("after {} steps {f}: {e:.2e}", 50 * (k + 1));
            worst[i] = worst[i].max(e);
        }
    }
    // f32 rounding (1e-7 relative per operation) grows along the
    // trajectory: measured on lavapipe 1.3e-6 (qpos) and 2.4e-6 (qvel)
    // after 200 steps (docs/gpu.md); the bounds leave a factor of about 40.
    assert!(worst[0] < 5e-5, "qpos drifted: {:.2e}", worst[0]);
    assert!(worst[1] < 1e-4, "qvel drifted: {:.2e}", worst[1]);
}

#[test]
fn two_runs_are_bit_identical() {
    let models = mixed(2);
    let mut a = gpu(models.clone());
    let mut b = gpu(models.clone());
    let seq = controls(&a, 60, 3);
    let s = random_state(&models, 2);
    set_state(&mut a, &s);
    set_state(&mut b, &s);
    a.rollout(&seq, 60).expect("a");
    b.rollout(&seq, 60).expect("b");
    a.kinematics();
    b.kinematics();
    for f in Field::ALL {
        let (x, y) = (read(&a, f), read(&b, f));
        assert!(x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits()), "{f} differs between runs");
    }
}

#[test]
fn writes_reads_and_resets_round_trip() {
    let models = mixed(1);
    let mut g = gpu(models.clone());
    let layout = g.layout().clone();
    // The start is every world's reference state.
    let q0: Vec<f64> = f32ed(&models.iter().flat_map(|m| m.qpos0.clone()).collect::<Vec<_>>());
    assert_eq!(read(&g, Field::Qpos), q0);
    assert!(read(&g, Field::Qvel).iter().all(|&x| x == 0.0));

    // Writes of chosen worlds, in the order given.
    let worlds = [2, 0];
    for f in [Field::Qpos, Field::Qvel, Field::Ctrl, Field::QfrcApplied, Field::Time] {
        let n: usize = worlds.iter().map(|&w| layout.range(f, w).len()).sum();
        let vals = f32ed(&(0..n).map(|k| 0.25 + k as f64 * 0.01).collect::<Vec<_>>());
        g.write(f, &worlds, &vals).expect("write");
        let back = read(&g, f);
        let mut at = 0;
        for &w in &worlds {
            let r = layout.range(f, w);
            assert_eq!(&back[r.clone()], &vals[at..at + r.len()], "{f} of world {w}");
            at += r.len();
        }
    }
    let time = read(&g, Field::Time);
    assert_eq!(time[1], 0.0, "world 1 untouched");

    // Reset of one world.
    g.reset(&[2]).expect("reset");
    assert_eq!(read(&g, Field::Qpos)[layout.range(Field::Qpos, 2)], q0[layout.range(Field::Qpos, 2)]);
    assert_eq!(read(&g, Field::Time)[2], 0.0);
    assert!(read(&g, Field::Ctrl)[layout.range(Field::Ctrl, 2)].iter().all(|&x| x == 0.0));
    assert!(read(&g, Field::Time)[0] > 0.0, "world 0 keeps its written time");

    // Bad calls are errors.
    assert!(matches!(g.write(Field::Xpos, &[0], &[0.0]), Err(PhysicsError::ReadOnly { .. })));
    assert!(matches!(g.write(Field::Qpos, &[9], &[0.0]), Err(PhysicsError::NoWorld { world: 9, nworld: 4 })));
    assert!(matches!(g.write(Field::Qpos, &[1], &[0.0]), Err(PhysicsError::Length { .. })));
    assert!(matches!(g.read(Field::Qvel, &mut [0.0; 2]), Err(PhysicsError::Length { .. })));
    assert!(matches!(g.rollout(&[0.0; 3], 2), Err(PhysicsError::Length { .. })));
    assert!(g.reset(&[4]).is_err());
    let (mut ncon, mut dropped) = (vec![9; 4], vec![9; 4]);
    g.contacts(&mut ncon, &mut dropped).expect("contacts");
    assert_eq!((ncon, dropped), (vec![0; 4], vec![0; 4]));
}

#[test]
fn bad_states_are_reported_and_reset() {
    let models = mixed(1);
    let mut g = gpu(models.clone());
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    for p in [&mut g as &mut dyn Physics, &mut c] {
        p.step(3);
        let mut v = vec![0.0; models[1].nv];
        v[4] = f64::NAN;
        p.write(Field::Qvel, &[1], &v).expect("write");
        let mut q = models[3].qpos0.clone();
        q[0] = 2e10;
        p.write(Field::Qpos, &[3], &q).expect("write");
    }
    let wg = g.step(2).to_vec();
    let wc = c.step(2).to_vec();
    assert_eq!(wg.len(), 2, "{wg:?}");
    assert_eq!(wg.len(), wc.len());
    for (a, b) in wg.iter().zip(&wc) {
        assert_eq!((a.world, a.field, a.index, &a.model), (b.world, b.field, b.index, &b.model));
        assert!((a.time - b.time).abs() < 1e-6);
        assert!(a.value.is_nan() == b.value.is_nan() && (a.value.is_nan() || (a.value - b.value).abs() < 1e3));
    }
    assert_eq!((wg[0].world, wg[0].field, wg[0].index), (1, Field::Qvel, 4));
    assert_eq!((wg[1].world, wg[1].field), (3, Field::Qpos));
    assert!(wg[0].to_string().contains("centipede_touch_4"), "{}", wg[0]);
    // Reset and stepped on: the same state as the CPU's, near enough.
    assert!(read(&g, Field::Qvel).iter().all(|x| x.is_finite()));
    assert!(field_err(&g, &c, Field::Qpos) < 5e-4);
    assert!(g.step(1).is_empty());
}

#[test]
fn pgs_and_the_implicit_integrator_are_refused() {
    let scene = compile_env("ant_reach_4").expect("compile");
    let m = Model::from_scene(&scene).expect("model");
    // The whole catalogue model, contacts and limits, is on the GPU.
    assert!(GpuPhysics::from_models(vec![env("worm_touch_4"), Arc::new(m.clone())]).is_ok());

    // Joint limits are on the GPU; the PGS solver is not.
    let mut limits = m.clone();
    limits.opt.disableflags |= disable::CONTACT;
    assert!(limits.jnt_limited.iter().any(|&l| l));
    assert!(GpuPhysics::from_models(vec![Arc::new(limits.clone())]).is_ok());
    limits.opt.solver = mxt_scene::scene::Solver::PGS;
    let err = GpuPhysics::from_models(vec![Arc::new(limits)]).err().expect("refused");
    assert!(err.to_string().contains("PGS"), "{err}");

    // implicitfast and RK4 are on the GPU (tests/integrators.rs); implicit,
    // which mxt-sim does not have either, is not.
    let mut other = m;
    other.opt.disableflags |= disable::CONSTRAINT;
    for integrator in [mxt_scene::scene::Integrator::ImplicitFast, mxt_scene::scene::Integrator::RK4] {
        other.opt.integrator = integrator;
        assert!(GpuPhysics::from_models(vec![Arc::new(other.clone())]).is_ok(), "{integrator:?}");
    }
    other.opt.integrator = mxt_scene::scene::Integrator::Implicit;
    let err = GpuPhysics::from_models(vec![Arc::new(other)]).err().expect("refused");
    assert!(err.to_string().contains("Implicit integrator"), "{err}");
    assert!(matches!(GpuPhysics::from_models(vec![]), Err(GpuError::Empty)));
}
