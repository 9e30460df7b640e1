//! Newton's Hessian by structure: rows on one ancestor chain go into the
//! tree-sparse factor, rows between trees make a dense block over just the
//! trees they couple, and a block over the limit is left out (an inexact
//! Newton step that still reaches the minimum). Every variant must land on
//! the same `qacc` as a tightly converged CG solve of the same rows.

use mxt_compiler::scene::{Body, Geom, GeomType, Joint, JointType, Scene, Solver};
use mxt_sim::{Data, Model};

/// `towers` towers of `height` boxes each, every box resting on the one
/// below, plus `loose` single boxes on the plane, all slightly interpenetrating so
/// that the first `forward` already has contacts.
fn scene(towers: usize, height: usize, loose: usize) -> Scene {
    let mut s = Scene::new("towers");
    s.bodies[0].geoms.push(Geom::new(GeomType::Plane, [20.0, 20.0, 0.1]));
    let mut n = 0;
    let mut add = |s: &mut Scene, x: f64, z: f64| {
        let mut b = Body::new(format!("b{n}"), 0);
        b.pos = [x, 0.01 * (n % 3) as f64, z];
        b.joints.push(Joint::new(format!("j{n}"), JointType::Free));
        b.geoms.push(Geom::new(GeomType::Box, [0.1, 0.1, 0.1]));
        s.push_body(b);
        n += 1;
    };
    for t in 0..towers {
        for k in 0..height {
            add(&mut s, t as f64 * 0.5, 0.099 + 0.199 * k as f64);
        }
    }
    for l in 0..loose {
        add(&mut s, -1.0 - l as f64 * 0.5, 0.099);
    }
    s
}

/// `qacc`, the dense block size, whether the Hessian was partial and the iterations
/// of one `forward` with `solver`; `spare` (when given) is the memory beyond the
/// `Data` that the dense block may use.
fn solve(s: &Scene, solver: Solver, spare: Option<usize>) -> (Vec<f64>, usize, bool, usize) {
    let mut s = s.clone();
    s.option.solver = solver;
    if solver == Solver::CG {
        s.option.tolerance = 1e-14;
        s.option.iterations = 5000;
        s.option.ls_iterations = 100;
    } else {
        s.option.tolerance = 1e-12;
        s.option.iterations = 500;
    }
    let mut m = Model::from_scene(&s).expect("model");
    if let Some(spare) = spare {
        m.memory_limit = m.memory_per_world() + spare;
    }
    let mut d = Data::try_new(&m).expect("data");
    mxt_sim::forward(&m, &mut d);
    assert!(!d.contact.is_empty(), "no contacts");
    let st = &d.solver_stats;
    (d.qacc.clone(), st.dense_dofs, st.partial_hessian, d.solver_niter)
}

fn assert_close(a: &[f64], b: &[f64], what: &str) {
    let scale = b.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    let gap = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(gap <= 1e-6 * scale, "{what}: qacc differs by {gap} (scale {scale})");
}

#[test]
fn boxes_on_the_floor_use_the_tree_sparse_factor_only() {
    let s = scene(0, 0, 4);
    let (newton, nb, partial, _) = solve(&s, Solver::Newton, None);
    assert_eq!((nb, partial), (0, false));
    let (cg, _, _, _) = solve(&s, Solver::CG, None);
    assert_close(&newton, &cg, "floor");
}

#[test]
fn a_stack_gets_a_dense_block_over_its_own_dofs_only() {
    // One tower of 3 (18 coupled dofs) beside 5 loose boxes (30 tree-sparse dofs).
    let s = scene(1, 3, 5);
    let (newton, nb, partial, _) = solve(&s, Solver::Newton, None);
    assert_eq!((nb, partial), (18, false));
    let (cg, _, _, _) = solve(&s, Solver::CG, None);
    assert_close(&newton, &cg, "tower");

    // Two towers are two islands, but one block holds every coupled tree.
    let s = scene(2, 2, 1);
    let (newton, nb, _, _) = solve(&s, Solver::Newton, None);
    assert_eq!(nb, 24);
    let (cg, _, _, _) = solve(&s, Solver::CG, None);
    assert_close(&newton, &cg, "two towers");
}

#[test]
fn a_block_over_the_memory_limit_is_left_out_and_the_solve_still_converges() {
    let s = scene(1, 6, 2);
    let (full, nb, partial, iters_full) = solve(&s, Solver::Newton, None);
    assert_eq!((nb, partial), (36, false));
    // Room for a block of 30 dofs only.
    let (inexact, nb, partial, iters) = solve(&s, Solver::Newton, Some(30 * 30 * 8));
    assert_eq!((nb, partial), (0, true));
    assert_close(&inexact, &full, "partial Hessian");
    assert!(iters >= iters_full, "{iters} < {iters_full}");
}
