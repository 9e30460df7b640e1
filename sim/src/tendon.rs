//! Fixed tendons (MuJoCo's `mj_tendon` and the tendon parts of
//! `mj_fwdVelocity` and `mj_passive`): a tendon's length is
//! `sum coef * qpos` over its joints, its Jacobian `ten_J` holds the
//! coefficients at the joints' dofs (row-sparse, `Model::ten_J_colind`),
//! and its velocity is `ten_J qvel`. Transmissions, friction loss, limits
//! and the spring-damper read these (see `forces.rs`, `constraint.rs`).

use crate::data::Data;
use crate::model::{disable, Model};

/// `ten_length` and `ten_J` from `qpos` (position stage, after `com_pos`
/// as in MuJoCo).
pub fn tendon(m: &Model, d: &mut Data) {
    for t in 0..m.ntendon {
        let mut length = 0.0;
        let (adr, cols) = (m.ten_J_rowadr[t], m.tendon_cols(t));
        let a = m.tendon_adr[t];
        for w in a..a + m.tendon_num[t] {
            let j = m.wrap_objid[w];
            let coef = m.wrap_prm[w];
            length += coef * d.qpos[m.jnt_qposadr[j]];
            // The model refuses repeated joints, so each dof has one term.
            if let Ok(k) = cols.binary_search(&m.jnt_dofadr[j]) {
                d.ten_J[adr + k] = coef;
            }
        }
        d.ten_length[t] = length;
    }
}

/// Tendon `t`'s `ten_J` row: (dof, value) pairs, dofs ascending.
pub fn ten_j_row<'a>(m: &'a Model, d: &'a Data, t: usize) -> impl Iterator<Item = (usize, f64)> + 'a {
    let adr = m.ten_J_rowadr[t];
    m.tendon_cols(t).iter().enumerate().map(move |(k, &dof)| (dof, d.ten_J[adr + k]))
}

/// `ten_velocity = ten_J qvel` (velocity stage, first as in MuJoCo).
pub fn tendon_velocity(m: &Model, d: &mut Data) {
    for t in 0..m.ntendon {
        let v = ten_j_row(m, d, t).map(|(dof, j)| j * d.qvel[dof]).sum();
        d.ten_velocity[t] = v;
    }
}

/// Adds the tendons' springs (slack between the two `tendon_lengthspring`
/// lengths) to `qfrc_spring` and their dampers to `qfrc_damper`, each
/// through `ten_J'` (after the joints' own, as in MuJoCo's `mj_passive`).
pub fn tendon_passive(m: &Model, d: &mut Data) {
    let spring = !m.disabled(disable::SPRING);
    let damper = !m.disabled(disable::DAMPER);
    for t in 0..m.ntendon {
        let (k, b) = (m.tendon_stiffness[t], m.tendon_damping[t]);
        let (adr, cols) = (m.ten_J_rowadr[t], m.tendon_cols(t));
        if spring && k != 0.0 {
            let (lo, hi) = (m.tendon_lengthspring[2 * t], m.tendon_lengthspring[2 * t + 1]);
            let len = d.ten_length[t];
            let f = if len > hi {
                -k * (len - hi)
            } else if len < lo {
                -k * (len - lo)
            } else {
                0.0
            };
            if f != 0.0 {
                for (p, &dof) in cols.iter().enumerate() {
                    d.qfrc_spring[dof] += d.ten_J[adr + p] * f;
                }
            }
        }
        if damper && b != 0.0 {
            let f = -b * d.ten_velocity[t];
            if f != 0.0 {
                for (p, &dof) in cols.iter().enumerate() {
                    d.qfrc_damper[dof] += d.ten_J[adr + p] * f;
                }
            }
        }
    }
}
