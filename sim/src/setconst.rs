//! MuJoCo's `engine_setconst`: the constants a model derives from its
//! other fields at `qpos0`, computed once when it is built and again when a
//! user calls [`setconst`] after editing it (MuJoCo's `mj_setConst`).
//!
//! - [`setconst`] (`mj_setConst`): `body_subtreemass`, `geom_rbound`,
//!   `dof_invweight0` and `body_invweight0`;
//! - [`set_stat`]: `stat_meaninertia`, which MuJoCo 4.0.1 computes in its
//!   compiler only (`mj_setConst` leaves `m.stat` alone; checked with the
//!   Python bindings), so [`setconst`] leaves it too.
//!
//! See docs/sim.md, "Editing a Model".

use crate::data::Data;
use crate::inertia::{crb, factor_m, solve_m};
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
}

/// `stat_meaninertia`: the mean diagonal of the inertia at `qpos0` (what
/// MuJoCo's compiler puts in `m.stat.meaninertia`), 1 for a model without dofs.
pub fn set_stat(m: &mut Model) {
    let nv = m.nv;
    m.stat_meaninertia = 1.0;
    if nv > 0 {
        let mut d = Data::scratch(m);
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

fn invweight0(m: &mut Model) {
    let nv = m.nv;
    let mut d = Data::scratch(m);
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
        // Clear only the columns this body's chain wrote (the rest stay 0).
        clear_chain(m, b, &mut jac);
    }
    m.dof_invweight0 = dof_w;
    m.body_invweight0 = body_w;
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
