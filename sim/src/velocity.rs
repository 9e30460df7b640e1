//! Velocity stages: `com_vel` (body velocities `cvel` and dof-axis rates
//! `cdof_dot`, MuJoCo's `mj_comVel`) and `rne` (the bias force
//! `qfrc_bias` = Coriolis, centrifugal and gravity terms, `mj_rne` without
//! acceleration).

use mxt_scene::scene::JointType;

use crate::data::Data;
use crate::model::{disable, Model};
use crate::spatial::{cross_force, cross_motion, dot6, mul_inert_vec};

/// Body spatial velocities and time derivatives of the dof axes.
pub fn com_vel(m: &Model, d: &mut Data) {
    d.cvel[0..6].fill(0.0);
    for i in 1..m.nbody {
        let p = m.body_parentid[i];
        let mut cvel = [d.cvel[6 * p], d.cvel[6 * p + 1], d.cvel[6 * p + 2], d.cvel[6 * p + 3], d.cvel[6 * p + 4], d.cvel[6 * p + 5]];
        let bda = m.body_dofadr[i];
        if bda >= 0 {
            let bda = bda as usize;
            let n = m.body_dofnum[i];
            let mut j = 0;
            while j < n {
                let dof = bda + j;
                match m.jnt_type[m.dof_jntid[dof]] {
                    JointType::Free => {
                        // Translations move the axes of nothing; rotations follow below.
                        d.cdof_dot[6 * dof..6 * dof + 18].fill(0.0);
                        add_dof_vel(&d.cdof, &d.qvel, dof, 3, &mut cvel);
                        let r = dof + 3;
                        for k in 0..3 {
                            let cd = cross_motion(&cvel, &d.cdof[6 * (r + k)..6 * (r + k) + 6]);
                            d.cdof_dot[6 * (r + k)..6 * (r + k) + 6].copy_from_slice(&cd);
                        }
                        add_dof_vel(&d.cdof, &d.qvel, r, 3, &mut cvel);
                        j += 6;
                    }
                    JointType::Ball => {
                        // All three axes move with the velocity before this joint.
                        for k in 0..3 {
                            let cd = cross_motion(&cvel, &d.cdof[6 * (dof + k)..6 * (dof + k) + 6]);
                            d.cdof_dot[6 * (dof + k)..6 * (dof + k) + 6].copy_from_slice(&cd);
                        }
                        add_dof_vel(&d.cdof, &d.qvel, dof, 3, &mut cvel);
                        j += 3;
                    }
                    JointType::Hinge | JointType::Slide => {
                        // cdof x cdof = 0, so the velocity before this dof gives the same rate.
                        let cd = cross_motion(&cvel, &d.cdof[6 * dof..6 * dof + 6]);
                        d.cdof_dot[6 * dof..6 * dof + 6].copy_from_slice(&cd);
                        add_dof_vel(&d.cdof, &d.qvel, dof, 1, &mut cvel);
                        j += 1;
                    }
                }
            }
        }
        d.cvel[6 * i..6 * i + 6].copy_from_slice(&cvel);
    }
}

#[inline]
fn add_dof_vel(cdof: &[f64], qvel: &[f64], first: usize, n: usize, cvel: &mut [f64; 6]) {
    let mut tmp = [0.0; 6];
    for k in 0..n {
        let c = &cdof[6 * (first + k)..6 * (first + k) + 6];
        let v = qvel[first + k];
        for t in 0..6 {
            tmp[t] += c[t] * v;
        }
    }
    for t in 0..6 {
        cvel[t] += tmp[t];
    }
}

/// Bias forces `qfrc_bias`: recursive Newton-Euler with zero joint
/// acceleration, gravity as an acceleration of the world.
pub fn rne(m: &Model, d: &mut Data) {
    d.rne_cacc[0..6].fill(0.0);
    if !m.disabled(disable::GRAVITY) {
        for k in 0..3 {
            d.rne_cacc[3 + k] = -m.opt.gravity[k];
        }
    }
    for i in 1..m.nbody {
        let p = m.body_parentid[i];
        let mut acc = [
            d.rne_cacc[6 * p],
            d.rne_cacc[6 * p + 1],
            d.rne_cacc[6 * p + 2],
            d.rne_cacc[6 * p + 3],
            d.rne_cacc[6 * p + 4],
            d.rne_cacc[6 * p + 5],
        ];
        let bda = m.body_dofadr[i];
        if bda >= 0 {
            let bda = bda as usize;
            let mut tmp = [0.0; 6];
            for k in 0..m.body_dofnum[i] {
                let c = &d.cdof_dot[6 * (bda + k)..6 * (bda + k) + 6];
                let v = d.qvel[bda + k];
                for t in 0..6 {
                    tmp[t] += c[t] * v;
                }
            }
            for t in 0..6 {
                acc[t] += tmp[t];
            }
        }
        d.rne_cacc[6 * i..6 * i + 6].copy_from_slice(&acc);
        let inert = &d.cinert[10 * i..10 * i + 10];
        let cvel = &d.cvel[6 * i..6 * i + 6];
        let f1 = mul_inert_vec(inert, &acc);
        let iv = mul_inert_vec(inert, cvel);
        let f2 = cross_force(cvel, &iv);
        for t in 0..6 {
            d.cfrc_body[6 * i + t] = f1[t] + f2[t];
        }
    }
    d.cfrc_body[0..6].fill(0.0);
    for i in (1..m.nbody).rev() {
        let p = m.body_parentid[i];
        if p > 0 {
            for t in 0..6 {
                d.cfrc_body[6 * p + t] += d.cfrc_body[6 * i + t];
            }
        }
    }
    for j in 0..m.nv {
        let b = m.dof_bodyid[j];
        d.qfrc_bias[j] = dot6(&d.cdof[6 * j..6 * j + 6], &d.cfrc_body[6 * b..6 * b + 6]);
    }
}
