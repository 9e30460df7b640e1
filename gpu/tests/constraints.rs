//! Constraint rows and the solvers of GpuPhysics against CpuPhysics (f64)
//! on catalogue environments with their joint limits and added friction
//! loss: the rows one by one, the solve judged by the CPU's cost of the
//! GPU's `qacc`, and stepping. Contacts are off here (`tests/collision.rs`
//! covers them).

use std::sync::Arc;

use mxt_compiler::compose::compile_env;
use mxt_gpu::GpuPhysics;
use mxt_scene::scene::{JointType, Solver};
use mxt_sim::model::disable;
use mxt_sim::physics::{Field, Physics};
use mxt_sim::rng::Rng;
use mxt_sim::{CpuPhysics, Model};

use mxt_gpu::layout::{EFC_STRIDE, E_AREF, E_D, E_ID, E_POS, E_R, E_TYPE};

const ENVS: [&str; 4] = ["ant_reach_4", "centipede_touch_4", "claw_reach_4", "worm_touch_4"];

/// A catalogue environment without contacts, with friction loss on every
/// third dof (the catalogue has none), solved by `solver`.
fn env(name: &str, solver: Solver) -> Arc<Model> {
    let scene = compile_env(name).unwrap_or_else(|e| panic!("compiling {name}: {e}"));
    let mut m = Model::from_scene(&scene).unwrap_or_else(|e| panic!("building {name}: {e}"));
    m.opt.disableflags |= disable::CONTACT;
    m.opt.solver = solver;
    for k in (0..m.nv).step_by(3) {
        m.dof_frictionloss[k] = 0.4;
    }
    Arc::new(m)
}

fn batch(solver: Solver, per: usize) -> Vec<Arc<Model>> {
    let ms: Vec<_> = ENVS.iter().map(|n| env(n, solver)).collect();
    (0..per * ms.len()).map(|w| ms[w % ms.len()].clone()).collect()
}

fn gpu(models: Vec<Arc<Model>>) -> GpuPhysics {
    GpuPhysics::from_models(models).unwrap_or_else(|e| panic!("{e}"))
}

/// A random state per world, rounded to f32: hinges pushed well past their
/// limits (+-0.8 rad around qpos0), velocities in [-1, 1], controls in [-1, 1].
fn random_state(models: &[Arc<Model>], seed: u64) -> [Vec<f64>; 3] {
    let (mut qpos, mut qvel, mut ctrl) = (Vec::new(), Vec::new(), Vec::new());
    for (w, m) in models.iter().enumerate() {
        let mut r = Rng::new(seed * 1000 + w as u64);
        let mut q = m.qpos0.clone();
        for j in 0..m.njnt {
            if m.jnt_type[j] == JointType::Hinge {
                q[m.jnt_qposadr[j]] += r.range(-0.8, 0.8);
            }
        }
        qpos.extend(q);
        qvel.extend((0..m.nv).map(|_| r.range(-1.0, 1.0)));
        ctrl.extend((0..m.nu).map(|_| r.range(-1.0, 1.0)));
    }
    [qpos, qvel, ctrl].map(|v| v.iter().map(|&x| x as f32 as f64).collect())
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

fn max_abs(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0f64, |s, x| s.max(x.abs()))
}

/// `max|a - b| / max(max|b|, floor)`.
fn rel(a: &[f64], b: &[f64], floor: f64) -> f64 {
    assert_eq!(a.len(), b.len());
    let diff = max_abs(a.iter().zip(b).map(|(x, y)| x - y));
    assert!(diff.is_finite(), "non-finite difference");
    diff / max_abs(b.iter().copied()).max(floor)
}

/// Per world: the rows match the CPU's (types and ids exactly; distances,
/// Jacobians, R, D, aref within 5e-4 of each quantity's largest magnitude),
/// and the GPU's qacc costs at most 1.025 times the CPU's optimum in the
/// CPU's own (f64) problem, and lies within 2e-2 of the largest |qacc|.
/// Returns the worst (row error, qacc error, cost ratio excess).
fn check_forward(g: &GpuPhysics, c: &CpuPhysics) -> (f64, f64, f64) {
    let counts = g.solver_counts().expect("counts");
    let efc = g.read_data("efc").expect("efc");
    let jac = g.read_data("efc_J").expect("efc_J");
    let qacc = g.read_data("qacc").expect("qacc");
    let (mut at_e, mut at_j, mut at_q) = (0, 0, 0);
    let mut worst = (0.0f64, 0.0f64, f64::NEG_INFINITY);
    for (w, d) in c.data().iter().enumerate() {
        let m = c.model_arc(w);
        let (nv, cap) = (m.nv, m.nefc_max);
        let n = d.efc.nefc;
        assert_eq!(counts[w].nefc, n, "world {w} ({}): nefc", m.name);
        assert!(n > 0, "world {w}: the state should make rows");
        let rows = &efc[at_e..at_e + EFC_STRIDE * cap];
        let j = &jac[at_j..at_j + nv * cap];
        for i in 0..n {
            let r = &rows[EFC_STRIDE * i..EFC_STRIDE * (i + 1)];
            assert_eq!(r[E_TYPE] as i32, d.efc.efc_type[i].code(), "world {w} row {i}: type");
            assert_eq!(r[E_ID] as usize, d.efc.efc_id[i], "world {w} row {i}: id");
        }
        let pick = |k: usize| (0..n).map(|i| rows[EFC_STRIDE * i + k]).collect::<Vec<_>>();
        let mut e: f64 = 0.0;
        e = e.max(rel(&pick(E_POS), &d.efc.efc_pos[..n], 1e-6));
        e = e.max(rel(&pick(E_R), &d.efc.efc_R[..n], 1e-12));
        e = e.max(rel(&pick(E_D), &d.efc.efc_D[..n], 1e-12));
        e = e.max(rel(&pick(E_AREF), &d.efc.efc_aref[..n], 1e-6));
        let dense: Vec<f64> = (0..n).flat_map(|i| (0..nv).map(move |k| (i, k))).map(|(i, k)| d.efc.j_at(i, k)).collect();
        e = e.max(rel(&j[..n * nv], &dense, 1e-6));
        let qg = &qacc[at_q..at_q + nv];
        let eq = rel(qg, &d.qacc, 1e-6);
        let cost_cpu = mxt_sim::solver::constraint_cost(m, d, &d.qacc);
        let cost_gpu = mxt_sim::solver::constraint_cost(m, d, qg);
        // Excess over the allowed 1.025 x (costs may be negative: judged on |cost|).
        let excess = (cost_gpu - cost_cpu) / cost_cpu.abs().max(1e-9) - 0.025;
        worst = (worst.0.max(e), worst.1.max(eq), worst.2.max(excess));
        at_e += EFC_STRIDE * cap;
        at_j += nv * cap;
        at_q += nv;
    }
    worst
}

fn forward_matches(solver: Solver) {
    let models = batch(solver, 2);
    let mut g = gpu(models.clone());
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    for seed in 1..4 {
        let s = random_state(&models, seed);
        set_state(&mut g, &s);
        set_state(&mut c, &s);
        g.forward();
        for (w, d) in c.data_mut().iter_mut().enumerate() {
            mxt_sim::forward(&models[w], d);
        }
        let (rows, qacc, excess) = check_forward(&g, &c);
        eprintln!("{solver:?} seed {seed}: rows {rows:.2e}, qacc {qacc:.2e}, cost excess over 1.025x {excess:.2e}");
        assert!(rows < 5e-4, "rows differ by {rows:.2e}");
        assert!(qacc < 2e-2, "qacc differs by {qacc:.2e}");
        assert!(excess <= 0.0, "the GPU's solution costs more than 1.025 x the CPU's");
    }
}

#[test]
fn newton_rows_and_solution_match_the_cpu() {
    forward_matches(Solver::Newton);
}

#[test]
fn cg_rows_and_solution_match_the_cpu() {
    forward_matches(Solver::CG);
}

#[test]
fn steps_with_limits_and_friction_loss_stay_close_to_the_cpu() {
    let models = batch(Solver::Newton, 1);
    let mut g = gpu(models.clone());
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    let s = random_state(&models, 7);
    set_state(&mut g, &s);
    set_state(&mut c, &s);
    let nu = g.layout().len(Field::Ctrl);
    let mut r = Rng::new(3);
    let seq: Vec<f64> = (0..40 * nu).map(|_| r.range(-0.5, 0.5) as f32 as f64).collect();
    assert!(g.rollout(&seq, 40).expect("gpu").is_empty());
    assert!(c.rollout(&seq, 40).expect("cpu").is_empty());
    for f in [Field::Qpos, Field::Qvel] {
        let (a, b) = (read(&g, f), read(&c, f));
        for w in 0..g.nworld() {
            let rg = g.layout().range(f, w);
            let e = rel(&a[rg.clone()], &b[rg], 1e-6);
            eprintln!("{f:?} world {w}: {e:.2e} after 40 steps");
            assert!(e < 1e-2, "{f:?} of world {w} differs by {e:.2e} after 40 steps");
        }
    }
    // The same rows as the CPU's last step, and the warm start in use where the CPU used it.
    let counts = g.solver_counts().expect("counts");
    for (w, d) in c.data().iter().enumerate() {
        eprintln!("world {w}: {:?}; cpu nefc {} niter {} warm {}", counts[w], d.efc.nefc, d.solver_niter, d.solver_stats.warmstarted);
        assert_eq!(counts[w].nefc, d.efc.nefc, "world {w}");
        assert_eq!(counts[w].warmstarted, d.solver_stats.warmstarted, "world {w}");
    }
}

#[test]
fn rows_beyond_the_capacity_are_counted() {
    let mut m = (*env("ant_reach_4", Solver::Newton)).clone();
    m.nefc_max = 3;
    let m = Arc::new(m);
    let models = vec![m.clone(); 2];
    let mut g = gpu(models.clone());
    let mut c = CpuPhysics::from_models(models.clone()).expect("cpu");
    let s = random_state(&models, 2);
    set_state(&mut g, &s);
    set_state(&mut c, &s);
    g.forward();
    for (w, d) in c.data_mut().iter_mut().enumerate() {
        mxt_sim::forward(&models[w], d);
    }
    let counts = g.solver_counts().expect("counts");
    for (w, d) in c.data().iter().enumerate() {
        assert_eq!(counts[w].nefc, 3);
        assert!(d.efc.overflow > 0);
        assert_eq!(counts[w].overflow, d.efc.overflow, "world {w}");
    }
}

#[test]
fn runs_are_bit_identical_whatever_the_solver_launches() {
    let models = batch(Solver::Newton, 1);
    let mut a = gpu(models.clone());
    let mut b = gpu(models.clone());
    // One solver iteration per launch against the default.
    b.set_solver_iterations_per_launch(1);
    let s = random_state(&models, 5);
    set_state(&mut a, &s);
    set_state(&mut b, &s);
    let nu = a.layout().len(Field::Ctrl);
    let mut r = Rng::new(9);
    let seq: Vec<f64> = (0..20 * nu).map(|_| r.range(-1.0, 1.0)).collect();
    a.rollout(&seq, 20).expect("a");
    b.rollout(&seq, 20).expect("b");
    for f in Field::ALL {
        let (x, y) = (read(&a, f), read(&b, f));
        assert!(x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits()), "{f} differs between runs");
    }
}
