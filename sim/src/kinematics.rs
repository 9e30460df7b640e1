//! Position stages: `kinematics` (MuJoCo's `mj_kinematics`) and `com_pos`
//! (`mj_comPos`).

use mxt_scene::scene::JointType;

use crate::data::Data;
use crate::model::Model;
use mxt_math::{add, add_scaled, axis_angle2quat, cross, m9, mat_vec, mul_quat, normalize4, q4, quat2mat, rot_vec_quat, sub, v3, MINVAL};

use crate::spatial::inert_com;

/// Global frames of bodies, joints (anchor and axis), inertial frames, geoms
/// and sites from `qpos` and the mocap poses.
pub fn kinematics(m: &Model, d: &mut Data) {
    d.xpos[0..3].fill(0.0);
    d.xquat[0..4].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
    d.xmat[0..9].copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    d.xipos[0..3].fill(0.0);
    d.ximat[0..9].copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);

    for i in 1..m.nbody {
        let mut xpos;
        let mut xquat;
        let jntadr = m.body_jntadr[i];
        if m.body_jntnum[i] == 1 && m.jnt_type[jntadr as usize] == JointType::Free {
            // A free joint sets the pose directly.
            let jid = jntadr as usize;
            let q = &d.qpos[m.jnt_qposadr[jid]..];
            xpos = v3(q);
            xquat = q4(&q[3..]);
            normalize4(&mut xquat);
            d.xanchor[3 * jid..3 * jid + 3].copy_from_slice(&xpos);
            d.xaxis[3 * jid..3 * jid + 3].copy_from_slice(&m.jnt_axis[3 * jid..3 * jid + 3]);
        } else {
            let pid = m.body_parentid[i];
            let mocap = m.body_mocapid[i];
            let (bpos, bquat) = if mocap >= 0 {
                let k = mocap as usize;
                (v3(&d.mocap_pos[3 * k..]), q4(&d.mocap_quat[4 * k..]))
            } else {
                (v3(&m.body_pos[3 * i..]), q4(&m.body_quat[4 * i..]))
            };
            if pid > 0 {
                xpos = add(mat_vec(m9(&d.xmat[9 * pid..]), bpos), v3(&d.xpos[3 * pid..]));
                xquat = mul_quat(q4(&d.xquat[4 * pid..]), bquat);
            } else {
                xpos = bpos;
                xquat = bquat;
            }
            for jid in (jntadr.max(0) as usize)..(jntadr.max(0) as usize + m.body_jntnum[i]) {
                let qadr = m.jnt_qposadr[jid];
                let jpos = v3(&m.jnt_pos[3 * jid..]);
                let jaxis = v3(&m.jnt_axis[3 * jid..]);
                let xaxis = rot_vec_quat(jaxis, xquat);
                let xanchor = add(rot_vec_quat(jpos, xquat), xpos);
                match m.jnt_type[jid] {
                    JointType::Slide => {
                        let s = d.qpos[qadr] - m.qpos0[qadr];
                        xpos = add_scaled(xpos, xaxis, s);
                    }
                    kind @ (JointType::Ball | JointType::Hinge) => {
                        let qloc = if kind == JointType::Ball {
                            let mut q = q4(&d.qpos[qadr..]);
                            normalize4(&mut q);
                            q
                        } else {
                            axis_angle2quat(jaxis, d.qpos[qadr] - m.qpos0[qadr])
                        };
                        xquat = mul_quat(xquat, qloc);
                        // Rotation about the anchor, not the body origin.
                        xpos = sub(xanchor, rot_vec_quat(jpos, xquat));
                    }
                    JointType::Free => unreachable!("free joints are alone in their body (checked in Model::from_scene)"),
                }
                d.xanchor[3 * jid..3 * jid + 3].copy_from_slice(&xanchor);
                d.xaxis[3 * jid..3 * jid + 3].copy_from_slice(&xaxis);
            }
        }
        normalize4(&mut xquat);
        d.xpos[3 * i..3 * i + 3].copy_from_slice(&xpos);
        d.xquat[4 * i..4 * i + 4].copy_from_slice(&xquat);
        let xmat = quat2mat(xquat);
        d.xmat[9 * i..9 * i + 9].copy_from_slice(&xmat);

        // Inertial frame.
        d.xipos[3 * i..3 * i + 3].copy_from_slice(&add(mat_vec(xmat, v3(&m.body_ipos[3 * i..])), xpos));
        let iq = mul_quat(xquat, q4(&m.body_iquat[4 * i..]));
        d.ximat[9 * i..9 * i + 9].copy_from_slice(&quat2mat(iq));
    }

    for g in 0..m.ngeom {
        let b = m.geom_bodyid[g];
        let (pos, mat) = frame_in_body(d, b, &m.geom_pos[3 * g..3 * g + 3], &m.geom_quat[4 * g..4 * g + 4]);
        d.geom_xpos[3 * g..3 * g + 3].copy_from_slice(&pos);
        d.geom_xmat[9 * g..9 * g + 9].copy_from_slice(&mat);
    }
    for s in 0..m.nsite {
        let b = m.site_bodyid[s];
        let (pos, mat) = frame_in_body(d, b, &m.site_pos[3 * s..3 * s + 3], &m.site_quat[4 * s..4 * s + 4]);
        d.site_xpos[3 * s..3 * s + 3].copy_from_slice(&pos);
        d.site_xmat[9 * s..9 * s + 9].copy_from_slice(&mat);
    }
}

/// Global position and rotation matrix of a frame given in body `b`.
#[inline]
fn frame_in_body(d: &Data, b: usize, pos: &[f64], quat: &[f64]) -> ([f64; 3], [f64; 9]) {
    let xp = add(mat_vec(m9(&d.xmat[9 * b..]), v3(pos)), v3(&d.xpos[3 * b..]));
    (xp, quat2mat(mul_quat(q4(&d.xquat[4 * b..]), q4(quat))))
}

/// Subtree centres of mass, com-based body inertias (`cinert`) and motion
/// axes of the dofs (`cdof`), all relative to the subtree com of each
/// body's root (MuJoCo's `mj_comPos`).
pub fn com_pos(m: &Model, d: &mut Data) {
    // Mass-weighted positions, accumulated from the leaves.
    for i in 0..m.nbody {
        for k in 0..3 {
            d.subtree_com[3 * i + k] = d.xipos[3 * i + k] * m.body_mass[i];
        }
    }
    for i in (1..m.nbody).rev() {
        let p = m.body_parentid[i];
        for k in 0..3 {
            d.subtree_com[3 * p + k] += d.subtree_com[3 * i + k];
        }
    }
    for i in 0..m.nbody {
        if m.body_subtreemass[i] < MINVAL {
            for k in 0..3 {
                d.subtree_com[3 * i + k] = d.xipos[3 * i + k];
            }
        } else {
            let inv = 1.0 / m.body_subtreemass[i];
            for k in 0..3 {
                d.subtree_com[3 * i + k] *= inv;
            }
        }
    }

    d.cinert[0..10].fill(0.0);
    for i in 1..m.nbody {
        let r = m.body_rootid[i];
        let dif = sub(v3(&d.xipos[3 * i..]), v3(&d.subtree_com[3 * r..]));
        inert_com(&m.body_inertia[3 * i..3 * i + 3], &d.ximat[9 * i..9 * i + 9], &dif, m.body_mass[i], &mut d.cinert[10 * i..10 * i + 10]);
    }

    for i in 1..m.nbody {
        if m.body_jntnum[i] == 0 {
            continue;
        }
        let r = m.body_rootid[i];
        let com = v3(&d.subtree_com[3 * r..]);
        let j0 = m.body_jntadr[i] as usize;
        for jid in j0..j0 + m.body_jntnum[i] {
            let da = m.jnt_dofadr[jid];
            let offset = sub(com, v3(&d.xanchor[3 * jid..]));
            let xmat = m9(&d.xmat[9 * i..]);
            let rot_dofs = |cdof: &mut [f64], first: usize| {
                // The body frame's axes: the local angular velocity of ball
                // and free joints is expressed in the child frame.
                for k in 0..3 {
                    let axis = [xmat[k], xmat[3 + k], xmat[6 + k]];
                    let lin = cross(axis, offset);
                    cdof[6 * (first + k)..6 * (first + k) + 6].copy_from_slice(&[axis[0], axis[1], axis[2], lin[0], lin[1], lin[2]]);
                }
            };
            match m.jnt_type[jid] {
                JointType::Free => {
                    d.cdof[6 * da..6 * da + 18].fill(0.0);
                    for k in 0..3 {
                        d.cdof[6 * (da + k) + 3 + k] = 1.0;
                    }
                    rot_dofs(&mut d.cdof, da + 3);
                }
                JointType::Ball => rot_dofs(&mut d.cdof, da),
                JointType::Slide => {
                    let ax = &d.xaxis[3 * jid..3 * jid + 3];
                    let v = [0.0, 0.0, 0.0, ax[0], ax[1], ax[2]];
                    d.cdof[6 * da..6 * da + 6].copy_from_slice(&v);
                }
                JointType::Hinge => {
                    let ax = v3(&d.xaxis[3 * jid..]);
                    let lin = cross(ax, offset);
                    d.cdof[6 * da..6 * da + 6].copy_from_slice(&[ax[0], ax[1], ax[2], lin[0], lin[1], lin[2]]);
                }
            }
        }
    }
}
