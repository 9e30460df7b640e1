//! Force stages: `passive` (joint springs and dampers, MuJoCo's
//! `mj_passive`), `transmission` (`mj_transmission`), `actuation`
//! (`mj_fwdActuation`), and the Cartesian applied forces.

use mxt_scene::scene::{BiasType, GainType, JointType};

use crate::data::Data;
use crate::model::{disable, Model, TrnType, NBIAS, NGAIN};
use mxt_math::{add, cross, normalize4, q4, sub, sub_quat, v3};

use crate::spatial::dot6;

/// Joint springs (towards `qpos_spring`), dof dampers, then the tendons'
/// springs and dampers: `qfrc_spring`, `qfrc_damper`, and their sum
/// `qfrc_passive`.
pub fn passive(m: &Model, d: &mut Data) {
    d.qfrc_spring.fill(0.0);
    d.qfrc_damper.fill(0.0);
    let spring = !m.disabled(disable::SPRING);
    let damper = !m.disabled(disable::DAMPER);
    if spring {
        for j in 0..m.njnt {
            let k = m.jnt_stiffness[j];
            if k == 0.0 {
                continue;
            }
            let qa = m.jnt_qposadr[j];
            let da = m.jnt_dofadr[j];
            match m.jnt_type[j] {
                JointType::Free => {
                    for t in 0..3 {
                        d.qfrc_spring[da + t] = -k * (d.qpos[qa + t] - m.qpos_spring[qa + t]);
                    }
                    ball_spring(d, m, qa + 3, da + 3, k);
                }
                JointType::Ball => ball_spring(d, m, qa, da, k),
                JointType::Hinge | JointType::Slide => {
                    d.qfrc_spring[da] = -k * (d.qpos[qa] - m.qpos_spring[qa]);
                }
            }
        }
    }
    if damper {
        for i in 0..m.nv {
            let b = m.dof_damping[i];
            if b != 0.0 {
                d.qfrc_damper[i] = -b * d.qvel[i];
            }
        }
    }
    crate::tendon::tendon_passive(m, d);
    for i in 0..m.nv {
        d.qfrc_passive[i] = d.qfrc_spring[i] + d.qfrc_damper[i];
    }
}

#[inline]
fn ball_spring(d: &mut Data, m: &Model, qa: usize, da: usize, k: f64) {
    let mut q = q4(&d.qpos[qa..]);
    normalize4(&mut q);
    let dif = sub_quat(q, q4(&m.qpos_spring[qa..]));
    for t in 0..3 {
        d.qfrc_spring[da + t] = -k * dif[t];
    }
}

/// Actuator lengths and moment arms: `gear * qpos` and `gear` for joint
/// transmissions (hinges and slides), `gear * ten_length` and
/// `gear * ten_J` (over the tendon's dofs) for tendon transmissions.
pub fn transmission(m: &Model, d: &mut Data) {
    for i in 0..m.nu {
        let id = m.actuator_trnid[i];
        let gear = m.actuator_gear[6 * i];
        let adr = d.moment_rowadr[i];
        match m.actuator_trntype[i] {
            TrnType::Joint => {
                d.actuator_length[i] = d.qpos[m.jnt_qposadr[id]] * gear;
                d.moment_colind[adr] = m.jnt_dofadr[id];
                d.actuator_moment[adr] = gear;
            }
            TrnType::Tendon => {
                d.actuator_length[i] = d.ten_length[id] * gear;
                let jadr = m.ten_J_rowadr[id];
                for (k, &dof) in m.tendon_cols(id).iter().enumerate() {
                    d.moment_colind[adr + k] = dof;
                    d.actuator_moment[adr + k] = d.ten_J[jadr + k] * gear;
                }
            }
        }
    }
}

/// Actuator velocities: moment arms times `qvel`.
pub fn actuator_velocity(m: &Model, d: &mut Data) {
    // MuJoCo leaves them zero when actuation is off.
    if m.disabled(disable::ACTUATION) {
        d.actuator_velocity.fill(0.0);
        return;
    }
    for i in 0..m.nu {
        let mut v = 0.0;
        for k in 0..d.moment_rownnz[i] {
            let a = d.moment_rowadr[i] + k;
            v += d.actuator_moment[a] * d.qvel[d.moment_colind[a]];
        }
        d.actuator_velocity[i] = v;
    }
}

/// The control an actuator applies: `ctrl` clamped to `ctrlrange` when the
/// actuator is ctrllimited and clampctrl is enabled.
#[inline]
pub fn effective_ctrl(m: &Model, d: &Data, i: usize) -> f64 {
    let c = d.ctrl[i];
    if m.actuator_ctrllimited[i] && !m.disabled(disable::CLAMPCTRL) {
        let (lo, hi) = (m.actuator_ctrlrange[2 * i], m.actuator_ctrlrange[2 * i + 1]);
        c.max(lo).min(hi)
    } else {
        c
    }
}

/// An actuator's force before force limits: `gain * ctrl + bias`.
#[inline]
pub fn raw_force(m: &Model, d: &Data, i: usize) -> f64 {
    let ctrl = effective_ctrl(m, d, i);
    let len = d.actuator_length[i];
    let vel = d.actuator_velocity[i];
    let gp = &m.actuator_gainprm[NGAIN * i..NGAIN * i + 3];
    let gain = match m.actuator_gaintype[i] {
        GainType::Fixed => gp[0],
        GainType::Affine => gp[0] + gp[1] * len + gp[2] * vel,
    };
    let bp = &m.actuator_biasprm[NBIAS * i..NBIAS * i + 3];
    let bias = match m.actuator_biastype[i] {
        BiasType::None => 0.0,
        BiasType::Affine => bp[0] + bp[1] * len + bp[2] * vel,
    };
    gain * ctrl + bias
}

/// Whether actuator `i`'s force is held at a force limit (its velocity
/// derivative is then zero).
#[inline]
pub fn force_clamped(m: &Model, d: &Data, i: usize) -> bool {
    if !m.actuator_forcelimited[i] {
        return false;
    }
    let f = raw_force(m, d, i);
    f < m.actuator_forcerange[2 * i] || f > m.actuator_forcerange[2 * i + 1]
}

/// Actuator forces (gain * ctrl + bias, force-limited) and `qfrc_actuator`.
pub fn actuation(m: &Model, d: &mut Data) {
    d.qfrc_actuator.fill(0.0);
    if m.nu == 0 || m.disabled(disable::ACTUATION) {
        d.actuator_force.fill(0.0);
        return;
    }
    for i in 0..m.nu {
        let mut force = raw_force(m, d, i);
        if m.actuator_forcelimited[i] {
            force = force.max(m.actuator_forcerange[2 * i]).min(m.actuator_forcerange[2 * i + 1]);
        }
        d.actuator_force[i] = force;
    }
    for i in 0..m.nu {
        let f = d.actuator_force[i];
        for k in 0..d.moment_rownnz[i] {
            let a = d.moment_rowadr[i] + k;
            d.qfrc_actuator[d.moment_colind[a]] += d.actuator_moment[a] * f;
        }
    }
}

/// Adds to `qfrc` the joint-space force of a Cartesian force and torque
/// applied at `point` on body `body` (MuJoCo's `mj_applyFT`).
pub fn apply_ft(m: &Model, d: &Data, force: &[f64], torque: &[f64], point: &[f64], body: usize, qfrc: &mut [f64]) {
    if body == 0 {
        return;
    }
    // The wrench about the tree's reference point (the root's subtree com).
    let r = m.body_rootid[body];
    let off = sub(v3(point), v3(&d.subtree_com[3 * r..]));
    let mom = add(v3(torque), cross(off, v3(force)));
    let wrench = [mom[0], mom[1], mom[2], force[0], force[1], force[2]];
    // Walk the dofs that move the body: its own and its ancestors'.
    let mut dof = m.last_dof_of_body(body);
    while dof >= 0 {
        let j = dof as usize;
        qfrc[j] += dot6(&d.cdof[6 * j..6 * j + 6], &wrench);
        dof = m.dof_parentid[j];
    }
}

/// Adds the joint-space forces of `xfrc_applied` to `qfrc`.
pub fn xfrc_accumulate(m: &Model, d: &Data, qfrc: &mut [f64]) {
    for b in 1..m.nbody {
        let f = &d.xfrc_applied[6 * b..6 * b + 6];
        if f.iter().all(|&x| x == 0.0) {
            continue;
        }
        apply_ft(m, d, &f[0..3], &f[3..6], &d.xipos[3 * b..3 * b + 3], b, qfrc);
    }
}
