//! Unit tests of the solvers on hand-made rows with closed-form answers.

use super::*;
use crate::efc::Efc;
use crate::Data;
use mxt_scene::scene::{Body, Geom, GeomType, Joint, JointType, Scene};

const G: f64 = 9.81;

/// A 1 kg box on three slide joints (x, y, z): M = I * mass.
fn slider() -> (Model, Data) {
    let mut s = Scene::new("slider");
    s.option.gravity = [0.0, 0.0, -G];
    let mut b = Body::new("box", 0);
    for (name, axis) in [("x", [1.0, 0.0, 0.0]), ("y", [0.0, 1.0, 0.0]), ("z", [0.0, 0.0, 1.0])] {
        let mut j = Joint::new(name, JointType::Slide);
        j.axis = axis;
        b.joints.push(j);
    }
    b.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
    s.push_body(b);
    let m = Model::from_scene(&s).expect("model");
    let mut d = Data::new(&m);
    crate::forward(&m, &mut d);
    (m, d)
}

fn mass(m: &Model, d: &Data) -> f64 {
    d.qM[m.dof_Madr[0]]
}

/// One row: (type, J, R, aref, frictionloss, id).
type RowSpec = (ConstraintType, [f64; 3], f64, f64, f64, usize);

fn set_rows(m: &Model, d: &mut Data, rows: &[RowSpec]) {
    let mut e = Efc::with_capacity(rows.len(), m.nv);
    let mut dense = Vec::new();
    for (i, &(t, j, r, aref, fl, id)) in rows.iter().enumerate() {
        e.efc_type[i] = t;
        dense.extend_from_slice(&j);
        e.efc_R[i] = r;
        e.efc_D[i] = 1.0 / r;
        e.efc_aref[i] = aref;
        e.efc_frictionloss[i] = fl;
        e.efc_id[i] = id;
    }
    e.nefc = rows.len();
    assert!(e.set_rows_dense(&dense));
    d.efc = e;
}

fn set_contact(d: &mut Data, dim: u32, friction: f64, mu: f64) {
    let c = Contact {
        dist: 0.0,
        pos: [0.0; 3],
        frame: [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        includemargin: 0.0,
        friction: [friction, friction, 0.005, 0.0001, 0.0001],
        solref: [0.02, 1.0],
        solreffriction: [0.0, 0.0],
        solimp: [0.9, 0.95, 0.001, 0.5, 2.0],
        mu,
        dim,
        geom: [0, 1],
        exclude: 0,
        efc_address: 0,
    };
    d.contact = crate::collision::Contacts::with_capacity(1);
    d.contact.set_from(&[c]);
}

const SOLVERS: [Solver; 3] = [Solver::Newton, Solver::CG, Solver::PGS];

fn solve_with(m: &mut Model, d: &mut Data, solver: Solver) {
    m.opt.solver = solver;
    m.opt.iterations = 1000;
    d.qacc_warmstart.fill(0.0);
    solve(m, d);
}

#[test]
fn a_resting_box_is_held_by_its_contact() {
    let (mut m, mut d) = slider();
    let r = 1e-4;
    set_rows(&m, &mut d, &[(ConstraintType::ContactFrictionless, [0.0, 0.0, 1.0], r, 0.0, 0.0, 0)]);
    let mm = mass(&m, &d);
    for solver in SOLVERS {
        solve_with(&mut m, &mut d, solver);
        // min 0.5 M (a + g)^2 + 0.5 a^2 / R over a < 0: a = -M g / (M + 1/R).
        let want = -mm * G / (mm + 1.0 / r);
        assert!((d.qacc[2] - want).abs() < 1e-7, "{solver:?}: qacc {:?}, want {want}", d.qacc);
        assert!((d.efc.efc_force[0] - (-want / r)).abs() < 1e-3, "{solver:?}: force {}", d.efc.efc_force[0]);
        assert_eq!(d.efc.efc_state[0], ConstraintState::Quadratic, "{solver:?}");
        assert!((d.qfrc_constraint[2] - d.efc.efc_force[0]).abs() < 1e-12);
        assert!(d.solver_niter >= 1);
    }
}

#[test]
fn a_limit_that_is_not_pushed_makes_no_force() {
    let (mut m, mut d) = slider();
    // Gravity pulls away from this limit (row along -z would be pushed; +z row is not).
    set_rows(&m, &mut d, &[(ConstraintType::LimitJoint, [0.0, 0.0, -1.0], 1e-4, 0.0, 0.0, 2)]);
    for solver in SOLVERS {
        solve_with(&mut m, &mut d, solver);
        assert!((d.qacc[2] + G).abs() < 1e-9, "{solver:?}: {:?}", d.qacc);
        assert_eq!(d.efc.efc_force[0], 0.0, "{solver:?}");
        assert_eq!(d.efc.efc_state[0], ConstraintState::Satisfied, "{solver:?}");
    }
    // The same limit on the other side holds the box.
    set_rows(&m, &mut d, &[(ConstraintType::LimitJoint, [0.0, 0.0, 1.0], 1e-4, 0.0, 0.0, 2)]);
    for solver in SOLVERS {
        solve_with(&mut m, &mut d, solver);
        assert!(d.qacc[2].abs() < 1e-2 && d.efc.efc_force[0] > 0.0, "{solver:?}: {:?}", d.qacc);
    }
}

#[test]
fn friction_loss_stops_a_sliding_joint() {
    let (mut m, mut d) = slider();
    let mm = mass(&m, &d);
    let r = 1e-6;
    // Push along x with 2 N against 5 N of friction loss: it sticks.
    d.qfrc_smooth[0] = 2.0;
    d.qacc_smooth[0] = 2.0 / mm;
    set_rows(&m, &mut d, &[(ConstraintType::FrictionDof, [1.0, 0.0, 0.0], r, 0.0, 5.0, 0)]);
    for solver in SOLVERS {
        solve_with(&mut m, &mut d, solver);
        assert!(d.qacc[0].abs() < 1e-4, "{solver:?}: {:?}", d.qacc);
        assert!((d.efc.efc_force[0] + 2.0).abs() < 1e-3, "{solver:?}: {}", d.efc.efc_force[0]);
        assert_eq!(d.efc.efc_state[0], ConstraintState::Quadratic, "{solver:?}");
    }
    // 8 N against 5 N: it slides with 3 N net and the row saturates.
    d.qfrc_smooth[0] = 8.0;
    d.qacc_smooth[0] = 8.0 / mm;
    for solver in SOLVERS {
        solve_with(&mut m, &mut d, solver);
        assert!((d.qacc[0] - 3.0 / mm).abs() < 1e-6, "{solver:?}: {:?}", d.qacc);
        assert!((d.efc.efc_force[0] + 5.0).abs() < 1e-9, "{solver:?}: {}", d.efc.efc_force[0]);
        assert_eq!(d.efc.efc_state[0], ConstraintState::LinearPos, "{solver:?}");
    }
}

/// Elliptic condim-3 contact under a sideways push: sticks below mu N, slides above.
#[test]
fn an_elliptic_cone_sticks_then_slides() {
    let (mut m, mut d) = slider();
    let mm = mass(&m, &d);
    let (fr, r) = (0.5, 1e-6);
    let normal = ConstraintType::ContactElliptic;
    // Friction rows: R_j = R0 (mu / friction)^2 with mu = friction (impratio 1), as MuJoCo.
    let rows =
        [(normal, [0.0, 0.0, 1.0], r, 0.0, 0.0, 0), (normal, [1.0, 0.0, 0.0], r, 0.0, 0.0, 0), (normal, [0.0, 1.0, 0.0], r, 0.0, 0.0, 0)];
    set_rows(&m, &mut d, &rows);
    set_contact(&mut d, 3, fr, fr);
    let weight = mm * G;
    for (push, sticks) in [(0.3 * weight, true), (0.8 * weight, false)] {
        d.qfrc_smooth[0] = push;
        d.qacc_smooth[0] = push / mm;
        for solver in SOLVERS {
            solve_with(&mut m, &mut d, solver);
            let f = &d.efc.efc_force;
            if sticks {
                assert!((f[0] - weight).abs() < 1e-3 * weight, "{solver:?}: normal {}", f[0]);
                assert!(d.qacc[0].abs() < 1e-3, "{solver:?}: {:?}", d.qacc);
                assert!((f[1] + push).abs() < 1e-3 * weight, "{solver:?}: {:?}", &f[..3]);
            } else {
                // The soft cone couples sliding to the normal (MuJoCo's cone
                // cost penalizes N - mu T), so the normal force exceeds the weight.
                assert!(f[0] > weight * (1.0 - 1e-6), "{solver:?}: normal {}", f[0]);
                let slide = (push - fr * f[0]) / mm;
                assert!((d.qacc[0] - slide).abs() < 1e-2 * slide, "{solver:?}: {:?} want {slide}", d.qacc);
                assert!((f[1] + fr * f[0]).abs() < 1e-3 * weight, "{solver:?}: {:?}", &f[..3]);
                assert_eq!(d.efc.efc_state[0], ConstraintState::Cone, "{solver:?}");
            }
        }
    }
}

/// The cost the solvers report is `constraint_cost` at their answer, and
/// Newton's answer has zero gradient (checked by finite differences).
#[test]
fn newton_stops_at_the_minimum_of_constraint_cost() {
    let (mut m, mut d) = slider();
    let normal = ConstraintType::ContactElliptic;
    let rows = [
        (normal, [0.0, 0.0, 1.0], 1e-3, 0.1, 0.0, 0),
        (normal, [1.0, 0.0, 0.3], 1e-3, 0.0, 0.0, 0),
        (normal, [0.0, 1.0, 0.0], 1e-3, 0.0, 0.0, 0),
    ];
    set_rows(&m, &mut d, &rows);
    set_contact(&mut d, 3, 0.7, 0.7);
    d.qfrc_smooth[0] = 4.0;
    d.qfrc_smooth[1] = -1.0;
    let mm = mass(&m, &d);
    d.qacc_smooth[0] = 4.0 / mm;
    d.qacc_smooth[1] = -1.0 / mm;
    solve_with(&mut m, &mut d, Solver::Newton);
    let qacc = d.qacc.clone();
    let c0 = constraint_cost(&m, &d, &qacc);
    assert!((c0 - d.solver_stats.cost).abs() < 1e-9 * c0.abs().max(1.0), "{c0} vs {}", d.solver_stats.cost);
    for k in 0..3 {
        let h = 1e-5;
        let mut p = qacc.clone();
        p[k] += h;
        let mut q = qacc.clone();
        q[k] -= h;
        let g = (constraint_cost(&m, &d, &p) - constraint_cost(&m, &d, &q)) / (2.0 * h);
        assert!(g.abs() < 1e-5, "gradient {k}: {g}");
    }
}

#[test]
fn no_rows_leave_the_smooth_acceleration() {
    let (m, mut d) = slider();
    d.efc.clear();
    solve(&m, &mut d);
    assert_eq!(d.qacc, d.qacc_smooth);
    assert!(d.qfrc_constraint.iter().all(|&x| x == 0.0));
    assert_eq!(d.solver_niter, 0);
}
