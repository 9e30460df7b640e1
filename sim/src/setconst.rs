//! MuJoCo's `engine_setconst`: the constants a model derives from its
//! other fields at `qpos0`, computed once when it is built and again when a
//! user calls [`setconst`] after editing it (MuJoCo's `mj_setConst`).
//!
//! - [`setconst`] (`mj_setConst`): `body_subtreemass`, `geom_rbound`,
//!   `dof_invweight0`, `body_invweight0`, and per tendon `tendon_length0`,
//!   `tendon_invweight0` and the automatic `tendon_lengthspring`;
//! - [`set_stat`]: `stat_meaninertia`, which MuJoCo 4.0.1 computes in its
//!   compiler only (`mj_setConst` leaves `m.stat` alone; checked with the
//!   Python bindings), so [`setconst`] leaves it too.
//!
//! See docs/sim.md, "Editing a Model".

use crate::data::Data;
use crate::inertia::{crb, factor_m, solve_ld_range};
use crate::kinematics::{com_pos, kinematics};
use crate::model::Model;
use mxt_scene::scene::JointType;

/// MuJoCo's `mj_setConst`: recomputes, from the model's current fields,
/// the subtree masses, the geoms' bounding radii and, at `qpos0`, the mean
/// diagonal of M^-1 per joint (`dof_invweight0`: the translational and the
/// rotational dofs of a free joint separately, the three of a ball
/// together) and, per body, the mean diagonal of `J M^-1 J'` for the
/// translational and rotational Jacobians of its centre of mass
/// (`body_invweight0`). Call it after editing masses, inertias, armature,
/// geom sizes or `qpos0` to have the constraint rows follow, as in MuJoCo.
pub fn setconst(m: &mut Model) {
    subtree_mass(m);
    rbound(m);
    invweight0(m);
    tendon_constants(m);
}

/// Per tendon: `tendon_length0` and `tendon_invweight0 = J M^-1 J'` at
/// `qpos0`, and the automatic spring lengths (`springlength` -1 -1: the
/// length at `qpos_spring`), as MuJoCo's `mj_setConst`.
fn tendon_constants(m: &mut Model) {
    if m.ntendon == 0 {
        return;
    }
    let nv = m.nv;
    let mut d = position_scratch(m);
    kinematics(m, &mut d);
    com_pos(m, &mut d);
    crate::tendon::tendon(m, &mut d);
    crb(m, &mut d);
    factor_m(m, &mut d);
    let mut row = vec![0.0; nv];
    let mut x = vec![0.0; nv];
    for t in 0..m.ntendon {
        m.tendon_length0[t] = d.ten_length[t];
        row.fill(0.0);
        for (dof, j) in crate::tendon::ten_j_row(m, &d, t) {
            row[dof] = j;
        }
        x.copy_from_slice(&row);
        crate::inertia::solve_m(m, &d, &mut x);
        m.tendon_invweight0[t] = row.iter().zip(&x).map(|(j, v)| j * v).sum();
    }
    d.qpos.copy_from_slice(&m.qpos_spring);
    kinematics(m, &mut d);
    com_pos(m, &mut d);
    crate::tendon::tendon(m, &mut d);
    for t in 0..m.ntendon {
        let spec = [m.tendon_springlength_spec[2 * t], m.tendon_springlength_spec[2 * t + 1]];
        if spec == [-1.0, -1.0] {
            m.tendon_lengthspring[2 * t..2 * t + 2].fill(d.ten_length[t]);
        } else {
            m.tendon_lengthspring[2 * t..2 * t + 2].copy_from_slice(&spec);
        }
    }
}

/// `stat_meaninertia`: the mean diagonal of the inertia at `qpos0` (what
/// MuJoCo's compiler puts in `m.stat.meaninertia`), 1 for a model without dofs.
pub fn set_stat(m: &mut Model) {
    let nv = m.nv;
    m.stat_meaninertia = 1.0;
    if nv > 0 {
        let mut d = position_scratch(m);
        kinematics(m, &mut d);
        com_pos(m, &mut d);
        crb(m, &mut d);
        m.stat_meaninertia = (0..nv).map(|i| d.qM[m.dof_Madr[i]]).sum::<f64>() / nv as f64;
    }
}

/// `body_subtreemass` from `body_mass` (children come after parents).
fn subtree_mass(m: &mut Model) {
    let nbody = m.nbody;
    m.body_subtreemass.resize(nbody, 0.0);
    m.body_subtreemass.copy_from_slice(&m.body_mass[..nbody]);
    for i in (1..nbody).rev() {
        let p = m.body_parentid[i];
        m.body_subtreemass[p] += m.body_subtreemass[i];
    }
}

/// `geom_rbound` from `geom_type` and `geom_size`.
fn rbound(m: &mut Model) {
    m.geom_rbound.resize(m.ngeom, 0.0);
    for g in 0..m.ngeom {
        let s = &m.geom_size[3 * g..3 * g + 3];
        m.geom_rbound[g] = crate::collision::GeomShape { kind: m.geom_type[g], size: [s[0], s[1], s[2]] }.rbound();
    }
}

/// A `Data` for the position stages, without the solver's scratch (which
/// for Newton is a dense nv x nv Hessian: 28.8 GB at nv = 60,000).
fn position_scratch(m: &mut Model) -> Data {
    let solver = std::mem::replace(&mut m.opt.solver, mxt_scene::scene::Solver::CG);
    let d = Data::scratch(m);
    m.opt.solver = solver;
    d
}

/// `dof_invweight0` and `body_invweight0`. The solves with M run on the
/// kinematic tree concerned only (M is block-diagonal by tree), which gives
/// the full solves' numbers bit for bit in O(nv x tree size) instead of
/// O(nv^2) (10,000 free bodies: 60,000 solves of 6 dofs, not of 60,000).
fn invweight0(m: &mut Model) {
    let (minv_diag, body_w) = inverse_diagonals(m);
    let nv = m.nv;
    let mut dof_w = vec![0.0; nv];
    for j in 0..m.njnt {
        let a = m.jnt_dofadr[j];
        let mean = |r: std::ops::Range<usize>| r.clone().map(|i| minv_diag[i]).sum::<f64>() / r.len() as f64;
        match m.jnt_type[j] {
            JointType::Free => {
                let (t, r) = (mean(a..a + 3), mean(a + 3..a + 6));
                dof_w[a..a + 3].fill(t);
                dof_w[a + 3..a + 6].fill(r);
            }
            JointType::Ball => {
                let r = mean(a..a + 3);
                dof_w[a..a + 3].fill(r);
            }
            JointType::Hinge | JointType::Slide => dof_w[a] = minv_diag[a],
        }
    }
    m.dof_invweight0 = dof_w;
    m.body_invweight0 = body_w;
}

/// The diagonal of M^-1 and, per body, the means of the translational and
/// rotational diagonals of `J M^-1 J'` of its centre of mass, at `qpos0`.
fn inverse_diagonals(m: &mut Model) -> (Vec<f64>, Vec<f64>) {
    let nv = m.nv;
    let mut d = position_scratch(m);
    kinematics(m, &mut d);
    com_pos(m, &mut d);
    crb(m, &mut d);
    factor_m(m, &mut d);
    let solve = |x: &mut [f64], dofs: std::ops::Range<usize>| solve_ld_range(m, &d.qLD, &d.qLDiagInv, x, dofs);
    // Outside the range being solved, `x` holds stale values never read.
    let mut x = vec![0.0; nv];
    let mut minv_diag = vec![0.0; nv];
    for i in 0..nv {
        let t = m.tree_dofs(m.dof_treeid[i]);
        x[t.clone()].fill(0.0);
        x[i] = 1.0;
        solve(&mut x, t);
        minv_diag[i] = x[i];
    }
    let mut body_w = vec![0.0; 2 * m.nbody];
    let mut jac = vec![0.0; 6 * nv];
    for b in 1..m.nbody {
        let point = [d.xipos[3 * b], d.xipos[3 * b + 1], d.xipos[3 * b + 2]];
        crate::constraint::add_point_jac(m, &d.subtree_com, &d.cdof, b, &point, 1.0, &mut jac);
        // The body's Jacobian is zero outside its tree's dofs (none for a
        // body welded to the world).
        let t = match m.last_dof_of_body(b) {
            dof if dof >= 0 => m.tree_dofs(m.dof_treeid[dof as usize]),
            _ => 0..0,
        };
        let mut diag = [0.0; 6];
        for (r, v) in diag.iter_mut().enumerate() {
            let row = &jac[r * nv..(r + 1) * nv];
            x[t.clone()].copy_from_slice(&row[t.clone()]);
            solve(&mut x, t.clone());
            // The full dot product over all nv dofs adds +0 terms before and
            // after the tree; one of each keeps its sign of zero exactly.
            let before = (t.start > 0).then_some(0.0);
            let after = (t.end < nv).then_some(0.0);
            *v = before.into_iter().chain(t.clone().map(|i| row[i] * x[i])).chain(after).sum();
        }
        body_w[2 * b] = (diag[0] + diag[1] + diag[2]) / 3.0;
        body_w[2 * b + 1] = (diag[3] + diag[4] + diag[5]) / 3.0;
        // Clear only the columns this body's chain wrote (the rest stay 0).
        clear_chain(m, b, &mut jac);
    }
    (minv_diag, body_w)
}

/// Zeroes the Jacobian columns of the dofs that move `body`.
fn clear_chain(m: &Model, body: usize, jac: &mut [f64]) {
    let nv = m.nv;
    let mut dof = m.last_dof_of_body(body);
    while dof >= 0 {
        let j = dof as usize;
        for k in 0..6 {
            jac[k * nv + j] = 0.0;
        }
        dof = m.dof_parentid[j];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inertia::solve_m;

    /// `invweight0` with full solves over all nv dofs (how it was computed
    /// before the per-tree solves), as the reference.
    fn invweight0_full(m: &mut Model) -> (Vec<f64>, Vec<f64>) {
        let nv = m.nv;
        let mut d = position_scratch(m);
        kinematics(m, &mut d);
        com_pos(m, &mut d);
        crb(m, &mut d);
        factor_m(m, &mut d);
        let mut x = vec![0.0; nv];
        let mut minv_diag = vec![0.0; nv];
        for i in 0..nv {
            x.fill(0.0);
            x[i] = 1.0;
            solve_m(m, &d, &mut x);
            minv_diag[i] = x[i];
        }
        let mut body_w = vec![0.0; 2 * m.nbody];
        let mut jac = vec![0.0; 6 * nv];
        for b in 1..m.nbody {
            let point = [d.xipos[3 * b], d.xipos[3 * b + 1], d.xipos[3 * b + 2]];
            crate::constraint::add_point_jac(m, &d.subtree_com, &d.cdof, b, &point, 1.0, &mut jac);
            let mut diag = [0.0; 6];
            for (r, v) in diag.iter_mut().enumerate() {
                x.copy_from_slice(&jac[r * nv..(r + 1) * nv]);
                solve_m(m, &d, &mut x);
                *v = (0..nv).map(|i| jac[r * nv + i] * x[i]).sum();
            }
            body_w[2 * b] = (diag[0] + diag[1] + diag[2]) / 3.0;
            body_w[2 * b + 1] = (diag[3] + diag[4] + diag[5]) / 3.0;
            clear_chain(m, b, &mut jac);
        }
        (minv_diag, body_w)
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Free bodies, one welded to the world, a hinge chain between them,
    /// and a ball joint: trees of several sizes, and bodies without dofs.
    fn trees_scene() -> mxt_scene::scene::Scene {
        use mxt_scene::scene::{Body, Geom, GeomType, Joint, Scene};
        let mut s = Scene::new("trees");
        let mut fixed = Body::new("fixed", 0);
        fixed.geoms.push(Geom::new(GeomType::Box, [0.1, 0.2, 0.3]));
        s.push_body(fixed);
        for i in 0..3 {
            let mut b = Body::new(format!("free{i}"), 0);
            b.pos = [i as f64, 0.5, 1.0];
            b.quat = [0.9, 0.1, 0.3, 0.2];
            b.joints.push(Joint::new(format!("f{i}"), JointType::Free));
            b.geoms.push(Geom::new(GeomType::Capsule, [0.05, 0.2 + 0.1 * i as f64, 0.0]));
            let parent = s.push_body(b);
            let mut arm = Body::new(format!("arm{i}"), parent);
            arm.pos = [0.2, 0.0, 0.1];
            arm.joints.push(Joint::new(format!("h{i}"), if i == 1 { JointType::Ball } else { JointType::Hinge }));
            arm.geoms.push(Geom::new(GeomType::Sphere, [0.07, 0.0, 0.0]));
            let arm = s.push_body(arm);
            let mut tip = Body::new(format!("tip{i}"), arm);
            tip.pos = [0.0, 0.1, 0.0];
            tip.geoms.push(Geom::new(GeomType::Box, [0.03, 0.02, 0.01]));
            s.push_body(tip);
        }
        let mut fixed2 = Body::new("fixed2", 0);
        fixed2.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
        s.push_body(fixed2);
        s
    }

    #[test]
    fn per_tree_solves_match_full_solves_bit_for_bit() {
        // Trees whose dofs interleave (an arm added after the next free
        // body) take the full solves.
        let mut interleaved = trees_scene();
        let mut arm = mxt_scene::scene::Body::new("late_arm", 2);
        arm.joints.push(mxt_scene::scene::Joint::new("late_hinge", JointType::Slide));
        arm.geoms.push(mxt_scene::scene::Geom::new(mxt_scene::scene::GeomType::Sphere, [0.05, 0.0, 0.0]));
        interleaved.push_body(arm);
        let mut scenes = vec![("trees".to_string(), trees_scene()), ("interleaved".to_string(), interleaved)];
        for env in ["ant_reach_4", "centipede_touch_4", "claw_reach_4", "worm_push_4", "ant_push_4"] {
            scenes.push((env.to_string(), mxt_compiler::compose::compile_env(env).expect("env")));
        }
        for (name, scene) in scenes {
            let mut m = Model::from_scene(&scene).expect("model");
            assert!(m.nv > 6, "{name}");
            let per_tree = m.ntree > 1;
            if name == "trees" || name == "interleaved" {
                assert_eq!(per_tree, name == "trees", "{name}");
            }
            let (minv_diag, body_w) = invweight0_full(&mut m);
            let (tree_minv_diag, tree_body_w) = inverse_diagonals(&mut m);
            assert_eq!(bits(&tree_minv_diag), bits(&minv_diag), "{name}: diagonal of M^-1");
            assert_eq!(bits(&tree_body_w), bits(&body_w), "{name}: body_invweight0");
        }
    }
}
