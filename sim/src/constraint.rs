//! Constraint assembly, as MuJoCo 4.0.1's `mj_collision`,
//! `mj_makeConstraint` (with its impedance pass) and `mj_referenceConstraint`.
//!
//! - [`fwd_collision`]: contacts into `d.contact` (position stage);
//! - [`make_constraint`]: the rows into `d.efc`, in MuJoCo's order
//!   (equalities, friction loss of dofs and tendons, joint and tendon
//!   limits, contacts), then [`project_rows`];
//! - [`project_rows`]: impedance (`efc_KBIP`), the diagonal approximation
//!   (`efc_diagApprox`), regularizer `efc_R` and `efc_D = 1 / R`, with
//!   MuJoCo's special rules for frictional rows and `impratio`;
//! - [`reference_constraint`]: `efc_vel = J qvel` and the reference
//!   acceleration `efc_aref` (velocity stage).
//!
//! [`max_rows`] gives the exact row bound (the constants the rows need at
//! qpos0 come from [`crate::setconst`]). Nothing here allocates per step.
//! Overflows of the contact and row buffers are counted in
//! `Data::warning_contactfull` and `Data::warning_cnstrfull`. See
//! `docs/constraints.md`.

use crate::collision::{CollisionOptions, ContactOverride};
use crate::data::Data;
use crate::efc::{ConstraintType, Efc};
use crate::model::{disable, enable, Model, NEQDATA};
use mxt_scene::scene::{Cone, EqualityKind, JointType};

/// MuJoCo's `mjMINVAL`.
const MINVAL: f64 = 1e-15;
/// MuJoCo's `mjMINIMP` and `mjMAXIMP`: bounds of the impedance.
const MINIMP: f64 = 0.0001;
const MAXIMP: f64 = 0.9999;

/// Rows one contact of dimension `condim` takes under `cone`.
pub fn contact_rows(condim: u32, cone: Cone) -> usize {
    let c = condim.max(1) as usize;
    if c == 1 {
        1
    } else {
        match cone {
            Cone::Pyramidal => 2 * (c - 1),
            Cone::Elliptic => c,
        }
    }
}

/// The rows that do not come from contacts, at most: a friction-loss row
/// per dof and per tendon, two limit rows per hinge, slide or tendon and
/// one per ball joint.
fn structural_rows(m: &Model) -> usize {
    // A tendon: one friction-loss row and two limit rows; an equality: one row.
    let mut n = m.nv + 3 * m.ntendon + m.neq;
    for j in 0..m.njnt {
        n += match m.jnt_type[j] {
            JointType::Hinge | JointType::Slide => 2,
            JointType::Ball => 1,
            JointType::Free => 0,
        };
    }
    n
}

/// The non-contact rows the model's current fields can produce at most:
/// one per equality, one per dof or tendon with friction loss, two per
/// limited hinge, slide or tendon, one per limited ball joint (the floor of
/// the capped row capacity).
pub fn fixed_rows(m: &Model) -> usize {
    let friction = m.dof_frictionloss.iter().chain(&m.tendon_frictionloss).filter(|&&f| f > 0.0).count();
    let tendon_limits = 2 * m.tendon_limited.iter().filter(|&&l| l).count();
    // Every equality: `Data::eq_active` may switch any of them on.
    let equalities = m.neq;
    let limits: usize = (0..m.njnt)
        .filter(|&j| m.jnt_limited[j])
        .map(|j| match m.jnt_type[j] {
            JointType::Hinge | JointType::Slide => 2,
            JointType::Ball => 1,
            JointType::Free => 0,
        })
        .sum();
    equalities + friction + limits + tendon_limits
}

/// Most rows one step can produce: a friction-loss row per dof, two limit
/// rows per hinge or slide and one per ball joint, and for each candidate
/// geom pair its most contacts times the rows of its condim (the pair's,
/// else the geoms' mixed) under either cone (so the cone option may change
/// between steps). The model's `nefc_max` is this, capped for large models
/// (see [`crate::model::capacity`]). In broadphase mode (many candidate
/// pairs, none stored) it is the cheaper bound of the most rows a contact
/// takes times `max_contacts`, which the cap is far below anyway.
pub fn max_rows(m: &Model) -> usize {
    let mut n = structural_rows(m);
    if m.collision.mode() == crate::collision::CollisionMode::Broadphase {
        let per = crate::model::capacity::MAX_ROWS_PER_CONTACT;
        return n.saturating_add(per.saturating_mul(m.collision.max_contacts()));
    }
    m.collision.for_each_candidate(|cand| {
        let [a, b] = cand.geom;
        let condim = crate::collision::CollisionTable::params(m, cand).condim;
        let per = contact_rows(condim, Cone::Pyramidal).max(contact_rows(condim, Cone::Elliptic));
        n = n.saturating_add(per * crate::collision::max_pair_contacts(m.geom_type[a], m.geom_type[b]));
    });
    n
}

/// Adds `sign` times the Jacobian of the point `point` moving with body
/// `body` into `jac` (6 x nv, row-major: translation x y z, then rotation
/// x y z), MuJoCo's `mj_jac` over the dofs that move the body.
pub(crate) fn add_point_jac(m: &Model, subtree_com: &[f64], cdof: &[f64], body: usize, point: &[f64; 3], sign: f64, jac: &mut [f64]) {
    let nv = m.nv;
    let r = m.body_rootid[body];
    let off = [point[0] - subtree_com[3 * r], point[1] - subtree_com[3 * r + 1], point[2] - subtree_com[3 * r + 2]];
    let mut dof = m.last_dof_of_body(body);
    while dof >= 0 {
        let j = dof as usize;
        let c = &cdof[6 * j..6 * j + 6];
        let lin = [c[3] + c[1] * off[2] - c[2] * off[1], c[4] + c[2] * off[0] - c[0] * off[2], c[5] + c[0] * off[1] - c[1] * off[0]];
        for k in 0..3 {
            jac[k * nv + j] += sign * lin[k];
            jac[(3 + k) * nv + j] += sign * c[k];
        }
        dof = m.dof_parentid[j];
    }
}

/// The collision options of the model's current flags.
pub fn collision_options(m: &Model) -> CollisionOptions {
    let override_ = m.enabled(enable::OVERRIDE).then_some(ContactOverride {
        margin: m.opt.o_margin,
        solref: m.opt.o_solref,
        solimp: m.opt.o_solimp,
        friction: m.opt.o_friction,
    });
    CollisionOptions { contact: !m.disabled(disable::CONTACT) && !m.disabled(disable::CONSTRAINT), override_ }
}

/// Collision detection (MuJoCo's `mj_collision`): fills `d.contact` from the
/// geom poses of the last `kinematics` and the model's `geom_*` and
/// `pair_*` fields as they are now. Contacts beyond the buffer
/// (`Model::ncon_max`) are counted in `d.contact.dropped()` and added to
/// `d.warning_contactfull` (MuJoCo's `mjWARN_CONTACTFULL`), never silently
/// lost.
pub fn fwd_collision(m: &Model, d: &mut Data) {
    let opt = collision_options(m);
    // The only errors are an overflow (counted in the buffer) and pose
    // arrays of the wrong length, which Data::new rules out.
    let _ = m.collision.collide(m, &d.geom_xpos, &d.geom_xmat, &opt, &mut d.contact);
    d.warning_contactfull.record(d.contact.dropped());
}

/// Starts a row; `None` (and the overflow counted) when the rows are full.
fn push_row(efc: &mut Efc, kind: ConstraintType, id: usize, pos: f64, margin: f64, frictionloss: f64) -> Option<usize> {
    let i = efc.nefc;
    if i >= efc.capacity {
        efc.overflow += 1;
        return None;
    }
    efc.nefc += 1;
    efc.efc_type[i] = kind;
    efc.efc_id[i] = id;
    efc.efc_pos[i] = pos;
    efc.efc_margin[i] = margin;
    efc.efc_frictionloss[i] = frictionloss;
    efc.efc_J_rownnz[i] = 0;
    Some(i)
}

/// The dofs that move exactly one of `b1` and `b2`, ascending, into
/// `cols`, with the sign of their Jacobian term in `sign` (-1 for `b1`'s,
/// +1 for `b2`'s); returns how many. The common ancestors' dofs are left
/// out: their two terms are computed identically and cancel to zero.
fn contact_chain(m: &Model, b1: usize, b2: usize, cols: &mut [usize], sign: &mut [f64]) -> usize {
    let (mut d1, mut d2) = (m.last_dof_of_body(b1), m.last_dof_of_body(b2));
    let mut n = 0;
    // Dofs are numbered parents first, so walking both chains from the
    // largest dof down meets the first common ancestor in both at once.
    while d1 != d2 {
        if d1 > d2 {
            (cols[n], sign[n]) = (d1 as usize, -1.0);
            d1 = m.dof_parentid[d1 as usize];
        } else {
            (cols[n], sign[n]) = (d2 as usize, 1.0);
            d2 = m.dof_parentid[d2 as usize];
        }
        n += 1;
    }
    cols[..n].reverse();
    sign[..n].reverse();
    n
}

/// The point Jacobian difference of a contact at `point` (MuJoCo's
/// `mj_jacDifPair`) over the columns `cols` (from [`contact_chain`]):
/// `jac` holds 6 rows of `stride` (translation x y z, rotation x y z).
#[allow(clippy::too_many_arguments)]
fn contact_point_jac(
    m: &Model,
    subtree_com: &[f64],
    cdof: &[f64],
    b1: usize,
    b2: usize,
    point: &[f64; 3],
    cols: &[usize],
    sign: &[f64],
    stride: usize,
    jac: &mut [f64],
) {
    let offset = |body: usize| {
        let r = m.body_rootid[body];
        [point[0] - subtree_com[3 * r], point[1] - subtree_com[3 * r + 1], point[2] - subtree_com[3 * r + 2]]
    };
    let (off1, off2) = (offset(b1), offset(b2));
    for (p, (&j, &s)) in cols.iter().zip(sign).enumerate() {
        let off = if s < 0.0 { &off1 } else { &off2 };
        let c = &cdof[6 * j..6 * j + 6];
        let lin = [c[3] + c[1] * off[2] - c[2] * off[1], c[4] + c[2] * off[0] - c[0] * off[2], c[5] + c[0] * off[1] - c[1] * off[0]];
        for k in 0..3 {
            jac[k * stride + p] = s * lin[k];
            jac[(3 + k) * stride + p] = s * c[k];
        }
    }
}

/// Component `k` of a contact's Jacobian at column `p` of `jd` (6 rows of
/// `stride`): `k` 0..3 are the translations along the frame's normal and
/// tangents, 3..6 the rotations about them.
#[inline]
fn contact_jac(jd: &[f64], stride: usize, frame: &[f64; 9], k: usize, p: usize) -> f64 {
    let (part, r) = if k < 3 { (0, k) } else { (3, k - 3) };
    frame[3 * r] * jd[part * stride + p] + frame[3 * r + 1] * jd[(part + 1) * stride + p] + frame[3 * r + 2] * jd[(part + 2) * stride + p]
}

/// Sets row `r` to the columns `cols` with values `value(p)` per column slot.
fn fill_row(efc: &mut Efc, r: usize, cols: &[usize], value: impl Fn(usize) -> f64) {
    let (slot_cols, slot_vals) = efc.row_slots_mut(r);
    for (p, &c) in cols.iter().enumerate() {
        slot_cols[p] = c;
        slot_vals[p] = value(p);
    }
    efc.efc_J_rownnz[r] = cols.len();
}

/// The constraint rows (MuJoCo's `mj_makeConstraint`): the active
/// equality constraints (joint and tendon couplings), friction loss of
/// dofs then of tendons, joint limits (hinge and slide: lower then upper;
/// ball: the rotation angle) then tendon limits (lower then upper), then
/// the contacts not in the gap (frictionless for
/// condim 1, else pyramidal or elliptic from `opt.cone`). Sets each
/// contact's `efc_address` and `mu`, then runs [`project_rows`]. Respects
/// the constraint, frictionloss, limit and contact disable flags.
pub fn make_constraint(m: &Model, d: &mut Data) {
    let nv = m.nv;
    let efc = &mut d.efc;
    efc.clear();
    for c in d.contact.as_mut_slice() {
        c.efc_address = usize::MAX;
        c.mu = 0.0;
    }
    if m.disabled(disable::CONSTRAINT) {
        return;
    }

    if !m.disabled(disable::EQUALITY) {
        for e in 0..m.neq {
            if d.eq_active[e] {
                equality_row(m, &d.qpos, &d.ten_length, &d.ten_J, efc, e);
            }
        }
    }

    if !m.disabled(disable::FRICTIONLOSS) {
        for i in 0..nv {
            let f = m.dof_frictionloss[i];
            if f > 0.0 {
                if let Some(r) = push_row(efc, ConstraintType::FrictionDof, i, 0.0, 0.0, f) {
                    efc.set_row(r, &[i], &[1.0]);
                    efc.nf += 1;
                }
            }
        }
        for t in 0..m.ntendon {
            let f = m.tendon_frictionloss[t];
            if f > 0.0 {
                if let Some(r) = push_row(efc, ConstraintType::FrictionTendon, t, 0.0, 0.0, f) {
                    fill_row(efc, r, m.tendon_cols(t), |p| d.ten_J[m.ten_J_rowadr[t] + p]);
                    efc.nf += 1;
                }
            }
        }
    }

    if !m.disabled(disable::LIMIT) {
        for j in 0..m.njnt {
            if !m.jnt_limited[j] {
                continue;
            }
            let (qa, da, margin) = (m.jnt_qposadr[j], m.jnt_dofadr[j], m.jnt_margin[j]);
            let range = [m.jnt_range[2 * j], m.jnt_range[2 * j + 1]];
            match m.jnt_type[j] {
                JointType::Hinge | JointType::Slide => {
                    let value = d.qpos[qa];
                    // Lower limit (side -1) first, then upper (side +1).
                    for (k, side) in [-1.0, 1.0].into_iter().enumerate() {
                        let dist = side * (range[k] - value);
                        if dist < margin {
                            if let Some(r) = push_row(efc, ConstraintType::LimitJoint, j, dist, margin, 0.0) {
                                efc.set_row(r, &[da], &[-side]);
                                efc.nl += 1;
                            }
                        }
                    }
                }
                JointType::Ball => {
                    let mut axis = mxt_math::quat2vel(mxt_math::q4(&d.qpos[qa..]), 1.0);
                    let angle = mxt_math::normalize3(&mut axis);
                    let dist = range[0].max(range[1]) - angle;
                    if dist < margin {
                        if let Some(r) = push_row(efc, ConstraintType::LimitJoint, j, dist, margin, 0.0) {
                            efc.set_row(r, &[da, da + 1, da + 2], &[-axis[0], -axis[1], -axis[2]]);
                            efc.nl += 1;
                        }
                    }
                }
                JointType::Free => {}
            }
        }
        for t in 0..m.ntendon {
            if !m.tendon_limited[t] {
                continue;
            }
            let (value, margin) = (d.ten_length[t], m.tendon_margin[t]);
            let range = [m.tendon_range[2 * t], m.tendon_range[2 * t + 1]];
            for (k, side) in [-1.0, 1.0].into_iter().enumerate() {
                let dist = side * (range[k] - value);
                if dist < margin {
                    if let Some(r) = push_row(efc, ConstraintType::LimitTendon, t, dist, margin, 0.0) {
                        fill_row(efc, r, m.tendon_cols(t), |p| -side * d.ten_J[m.ten_J_rowadr[t] + p]);
                        efc.nl += 1;
                    }
                }
            }
        }
    }

    if !m.disabled(disable::CONTACT) {
        let stride = efc.row_cap;
        if d.cons_jac.len() < 6 * stride {
            // Only when a caller replaced `d.efc` with rows of more columns.
            d.cons_jac.resize(6 * stride, 0.0);
        }
        let (jd, cols, sign) = (&mut d.cons_jac, &mut d.cons_cols, &mut d.cons_sign);
        let pyramidal = m.opt.cone == Cone::Pyramidal;
        for ci in 0..d.contact.len() {
            let c = d.contact.as_slice()[ci];
            if c.exclude != 0 {
                continue;
            }
            let dim = c.dim.max(1) as usize;
            let rows = contact_rows(c.dim, m.opt.cone);
            if efc.nefc + rows > efc.capacity {
                efc.overflow += rows;
                continue;
            }
            let (b1, b2) = (m.geom_bodyid[c.geom[0]], m.geom_bodyid[c.geom[1]]);
            let n = contact_chain(m, b1, b2, cols, sign);
            if n > stride {
                // Rows narrower than the model's (a caller's replacement): counted as lost.
                efc.overflow += rows;
                continue;
            }
            contact_point_jac(m, &d.subtree_com, &d.cdof, b1, b2, &c.pos, &cols[..n], &sign[..n], stride, jd);
            let cols = &cols[..n];
            // Every row of the contact has the chains' columns; `value(k, p)`
            // is component k of the frame-rotated Jacobian at column p.
            let value = |k: usize, p: usize| contact_jac(jd, stride, &c.frame, k, p);
            let adr = efc.nefc;
            if dim == 1 {
                if let Some(r) = push_row(efc, ConstraintType::ContactFrictionless, ci, c.dist, c.includemargin, 0.0) {
                    fill_row(efc, r, cols, |p| value(0, p));
                }
            } else if pyramidal {
                // Pyramid edges: normal +- friction times each tangential direction.
                for k in 1..dim {
                    let f = c.friction[k - 1];
                    for sign in [1.0, -1.0] {
                        if let Some(r) = push_row(efc, ConstraintType::ContactPyramidal, ci, c.dist, c.includemargin, 0.0) {
                            fill_row(efc, r, cols, |p| value(0, p) + sign * f * value(k, p));
                        }
                    }
                }
            } else {
                for k in 0..dim {
                    let (pos, margin) = if k == 0 { (c.dist, c.includemargin) } else { (0.0, 0.0) };
                    if let Some(r) = push_row(efc, ConstraintType::ContactElliptic, ci, pos, margin, 0.0) {
                        fill_row(efc, r, cols, |p| value(k, p));
                    }
                }
            }
            let con = &mut d.contact.as_mut_slice()[ci];
            con.efc_address = adr;
        }
    }
    // MuJoCo's mjWARN_CNSTRFULL: rows beyond `Model::nefc_max`.
    d.warning_cnstrfull.record(d.efc.overflow);
    project_rows(m, d);
}

/// `poly(y) = c0 + c1 y + ... + c4 y^4` and its derivative.
fn poly(c: &[f64], y: f64) -> (f64, f64) {
    let (y2, y3) = (y * y, y * y * y);
    (c[0] + c[1] * y + c[2] * y2 + c[3] * y3 + c[4] * y3 * y, c[1] + 2.0 * c[2] * y + 3.0 * c[3] * y2 + 4.0 * c[4] * y3)
}

/// The row of equality constraint `e` (joint or tendon coupling):
/// `pos = x1 - x1_0 - poly(x2 - x2_0)`, `J = J1 - poly'(x2 - x2_0) J2`
/// (`pos = x1 - x1_0 - c0`, `J = J1` without a second object).
fn equality_row(m: &Model, qpos: &[f64], ten_length: &[f64], ten_J: &[f64], efc: &mut Efc, e: usize) {
    let c = &m.eq_data[NEQDATA * e..NEQDATA * e + 5];
    let (id1, id2) = (m.eq_obj1id[e], m.eq_obj2id[e]);
    // Each object: its value relative to qpos0 and its Jacobian row (columns ascending, values).
    let (x1, x2) = match m.eq_type[e] {
        EqualityKind::Joint => {
            let rel = |j: usize| qpos[m.jnt_qposadr[j]] - m.qpos0[m.jnt_qposadr[j]];
            (rel(id1), (id2 >= 0).then(|| rel(id2 as usize)))
        }
        EqualityKind::Tendon => {
            let rel = |t: usize| ten_length[t] - m.tendon_length0[t];
            (rel(id1), (id2 >= 0).then(|| rel(id2 as usize)))
        }
    };
    let (pos, slope) = match x2 {
        Some(y) => {
            let (p, dp) = poly(c, y);
            (x1 - p, dp)
        }
        None => (x1 - c[0], 0.0),
    };
    let Some(r) = push_row(efc, ConstraintType::Equality, e, pos, 0.0, 0.0) else { return };
    let one = [1.0];
    let row = |id: usize| -> (&[usize], &[f64]) {
        match m.eq_type[e] {
            EqualityKind::Joint => (std::slice::from_ref(&m.jnt_dofadr[id]), &one[..]),
            EqualityKind::Tendon => {
                let a = m.ten_J_rowadr[id];
                (m.tendon_cols(id), &ten_J[a..a + m.ten_J_rownnz[id]])
            }
        }
    };
    let (c1, v1) = row(id1);
    let (c2, v2) = if id2 >= 0 { row(id2 as usize) } else { (&[][..], &[][..]) };
    // Merge the two sparse rows, columns ascending.
    let (cols, vals) = efc.row_slots_mut(r);
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < c1.len() || j < c2.len() {
        let take1 = j >= c2.len() || (i < c1.len() && c1[i] <= c2[j]);
        let take2 = i >= c1.len() || (j < c2.len() && c2[j] <= c1[i]);
        let col = if take1 { c1[i] } else { c2[j] };
        let mut v = 0.0;
        if take1 {
            v += v1[i];
            i += 1;
        }
        if take2 {
            v -= slope * v2[j];
            j += 1;
        }
        cols[n] = col;
        vals[n] = v;
        n += 1;
    }
    efc.efc_J_rownnz[r] = n;
    efc.ne += 1;
}

/// Impedance of a row at distance `pos` with margin `margin` under
/// `solimp` (MuJoCo's sigmoid between dmin and dmax over `width`, with
/// `midpoint` and `power`), and its derivative with respect to `pos`.
pub fn impedance(solimp: &[f64], pos: f64, margin: f64) -> (f64, f64) {
    let dmin = solimp[0].clamp(MINIMP, MAXIMP);
    let dmax = solimp[1].clamp(MINIMP, MAXIMP);
    let width = solimp[2].max(MINVAL);
    let mid = solimp[3].clamp(MINIMP, MAXIMP);
    let power = solimp[4].max(1.0);
    let x = (pos - margin) / width;
    let xa = x.abs();
    if xa >= 1.0 {
        return (dmax, 0.0);
    }
    let (y, yp) = if power == 1.0 {
        (xa, 1.0)
    } else if xa <= mid {
        let a = 1.0 / mid.powf(power - 1.0);
        (a * xa.powf(power), power * a * xa.powf(power - 1.0))
    } else {
        let b = 1.0 / (1.0 - mid).powf(power - 1.0);
        (1.0 - b * (1.0 - xa).powf(power), power * b * (1.0 - xa).powf(power - 1.0))
    };
    let sign = if x >= 0.0 { 1.0 } else { -1.0 };
    (dmin + y * (dmax - dmin), yp * sign * (dmax - dmin) / width)
}

/// Stiffness and damping of `solref` (MuJoCo's two formats: positive
/// `timeconst, dampratio`, the time constant raised to twice the timestep
/// unless the refsafe flag is off; non-positive: direct `-stiffness,
/// -damping`), both scaled by the impedance's `dmax`.
pub fn stiffness_damping(m: &Model, solref: &[f64], solimp: &[f64]) -> (f64, f64) {
    let dmax = solimp[1].clamp(MINIMP, MAXIMP);
    if solref[0] > 0.0 {
        let mut timeconst = solref[0];
        if !m.disabled(disable::REFSAFE) {
            timeconst = timeconst.max(2.0 * m.opt.timestep);
        }
        let dampratio = solref[1];
        (1.0 / (dmax * dmax * timeconst * timeconst * dampratio * dampratio), 2.0 / (dmax * timeconst))
    } else {
        (-solref[0] / (dmax * dmax), -solref[1] / dmax)
    }
}

/// Impedance, diagonal approximation and regularizer of every row
/// (MuJoCo's `mj_makeImpedance` with `mj_diagApprox`): `efc_KBIP`,
/// `efc_diagApprox`, `efc_R` = (1 - imp) / imp * diagApprox and
/// `efc_D = 1 / R`. Frictional rows (friction loss, the tangential rows of
/// elliptic contacts) have no stiffness. Elliptic contacts take the
/// normal row's impedance for all rows, their first tangential R is the
/// normal R divided by `impratio` and the others keep `R * mu^2` equal;
/// pyramidal contacts share one R, from the first edge, scaled by
/// `2 mu^2 / impratio` (`mu` = sliding friction). `contact.mu` is the
/// friction of the regularized cone, `friction[0] / sqrt(impratio)`.
pub fn project_rows(m: &Model, d: &mut Data) {
    let efc = &mut d.efc;
    let contacts = d.contact.as_mut_slice();
    let impratio = m.opt.impratio.max(MINVAL);
    let mut i = 0;
    while i < efc.nefc {
        let kind = efc.efc_type[i];
        let id = efc.efc_id[i];
        match kind {
            ConstraintType::Equality
            | ConstraintType::FrictionDof
            | ConstraintType::LimitJoint
            | ConstraintType::FrictionTendon
            | ConstraintType::LimitTendon => {
                let (solref, solimp, diag, positional) = single_row_params(m, kind, id);
                set_row(m, efc, i, solref, solimp, diag, positional, None);
                i += 1;
            }
            ConstraintType::ContactFrictionless | ConstraintType::ContactPyramidal | ConstraintType::ContactElliptic => {
                let c = &mut contacts[id];
                let (b1, b2) = (m.geom_bodyid[c.geom[0]], m.geom_bodyid[c.geom[1]]);
                let tran = m.body_invweight0[2 * b1] + m.body_invweight0[2 * b2];
                let rot = m.body_invweight0[2 * b1 + 1] + m.body_invweight0[2 * b2 + 1];
                let dim = c.dim.max(1) as usize;
                let rows = contact_rows(c.dim, if kind == ConstraintType::ContactElliptic { Cone::Elliptic } else { Cone::Pyramidal });
                let friction_ref = if c.solreffriction[0] != 0.0 || c.solreffriction[1] != 0.0 { c.solreffriction } else { c.solref };
                match kind {
                    ConstraintType::ContactFrictionless => {
                        set_row(m, efc, i, &c.solref, &c.solimp, tran, true, None);
                        c.mu = 0.0;
                    }
                    ConstraintType::ContactPyramidal => {
                        let f = c.friction[0];
                        let diag = (tran + f * f * tran) * 2.0 * f * f / impratio;
                        for r in i..i + rows {
                            set_row(m, efc, r, &c.solref, &c.solimp, diag, true, None);
                        }
                        c.mu = f / impratio.sqrt();
                    }
                    _ => {
                        set_row(m, efc, i, &c.solref, &c.solimp, tran, true, None);
                        let normal = (efc.efc_pos[i], efc.efc_margin[i]);
                        for r in i + 1..i + rows {
                            set_row(m, efc, r, &friction_ref, &c.solimp, if r - i < 3 { tran } else { rot }, false, Some(normal));
                        }
                        let f0 = c.friction[0];
                        let r1 = (efc.efc_R[i] / impratio).max(MINVAL);
                        for k in 1..dim {
                            let r = i + k;
                            let fk = c.friction[k - 1];
                            efc.efc_R[r] = if k == 1 { r1 } else { (r1 * f0 * f0 / (fk * fk)).max(MINVAL) };
                            let imp = efc.efc_KBIP[4 * r + 2];
                            efc.efc_diagApprox[r] = efc.efc_R[r] * imp / (1.0 - imp);
                        }
                        c.mu = f0 * (efc.efc_R[i + 1] / efc.efc_R[i]).sqrt();
                    }
                }
                i += rows;
            }
        }
    }
    for r in 0..efc.nefc {
        efc.efc_D[r] = 1.0 / efc.efc_R[r];
    }
}

/// A one-row constraint's `solref`, `solimp`, diagonal approximation and
/// whether it is positional (frictional rows are not): equalities (the sum
/// of their objects' weights), dof and tendon friction loss, joint and
/// tendon limits. `kind` is not a contact.
fn single_row_params(m: &Model, kind: ConstraintType, id: usize) -> (&[f64], &[f64], f64, bool) {
    let two = 2 * id..2 * id + 2;
    let five = 5 * id..5 * id + 5;
    match kind {
        ConstraintType::Equality => {
            let weight = |o: usize| match m.eq_type[id] {
                EqualityKind::Joint => m.dof_invweight0[m.jnt_dofadr[o]],
                EqualityKind::Tendon => m.tendon_invweight0[o],
            };
            let id2 = m.eq_obj2id[id];
            let diag = weight(m.eq_obj1id[id]) + if id2 >= 0 { weight(id2 as usize) } else { 0.0 };
            (&m.eq_solref[two], &m.eq_solimp[five], diag, true)
        }
        ConstraintType::FrictionDof => (&m.dof_solref[two], &m.dof_solimp[five], m.dof_invweight0[id], false),
        ConstraintType::LimitJoint => (&m.jnt_solref[two], &m.jnt_solimp[five], m.dof_invweight0[m.jnt_dofadr[id]], true),
        ConstraintType::FrictionTendon => (&m.tendon_solref_fri[two], &m.tendon_solimp_fri[five], m.tendon_invweight0[id], false),
        ConstraintType::LimitTendon => (&m.tendon_solref_lim[two], &m.tendon_solimp_lim[five], m.tendon_invweight0[id], true),
        _ => unreachable!("contact rows have their own parameters"),
    }
}

/// One row's `KBIP`, `diagApprox` and `R`. `positional` rows get the
/// stiffness of `solref`; `impedance_at` gives the (pos, margin) the
/// impedance is taken at when it is not the row's own.
#[allow(clippy::too_many_arguments)]
fn set_row(
    m: &Model,
    efc: &mut Efc,
    i: usize,
    solref: &[f64],
    solimp: &[f64],
    diag: f64,
    positional: bool,
    impedance_at: Option<(f64, f64)>,
) {
    let (pos, margin) = impedance_at.unwrap_or((efc.efc_pos[i], efc.efc_margin[i]));
    let (imp, imp_p) = impedance(solimp, pos, margin);
    let (k, b) = stiffness_damping(m, solref, solimp);
    efc.efc_KBIP[4 * i..4 * i + 4].copy_from_slice(&[if positional { k } else { 0.0 }, b, imp, imp_p]);
    efc.efc_diagApprox[i] = diag;
    efc.efc_R[i] = ((1.0 - imp) * diag / imp).max(MINVAL);
}

/// MuJoCo's `mj_referenceConstraint` (velocity stage): `efc_vel = J qvel`
/// and `efc_aref = -B vel - K imp (pos - margin)`.
pub fn reference_constraint(_m: &Model, d: &mut Data) {
    let efc = &mut d.efc;
    for i in 0..efc.nefc {
        let vel = efc.row_dot(i, &d.qvel);
        efc.efc_vel[i] = vel;
        let kbip = &efc.efc_KBIP[4 * i..4 * i + 4];
        efc.efc_aref[i] = -kbip[1] * vel - kbip[0] * kbip[2] * (efc.efc_pos[i] - efc.efc_margin[i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mxt_scene::scene::{Body, Geom, GeomType, Joint, Scene};

    #[test]
    fn impedance_runs_from_dmin_to_dmax_continuously() {
        let solimp = [0.8, 0.95, 0.01, 0.4, 3.0];
        assert!((impedance(&solimp, 0.0, 0.0).0 - 0.8).abs() < 1e-15);
        assert_eq!(impedance(&solimp, -0.02, 0.0), (0.95, 0.0));
        // Both pieces meet at the midpoint, and the value grows with depth.
        let below = impedance(&solimp, -0.004 + 1e-12, 0.0).0;
        let above = impedance(&solimp, -0.004 - 1e-12, 0.0).0;
        assert!((below - above).abs() < 1e-9, "{below} {above}");
        let mut last = 0.0;
        for k in 0..=10 {
            let imp = impedance(&solimp, -0.001 * k as f64, 0.0).0;
            assert!(imp >= last, "not monotone at {k}");
            last = imp;
        }
        // Out-of-range parameters are clamped as MuJoCo does.
        assert_eq!(impedance(&[2.0, 2.0, 0.01, 0.5, 2.0], 0.0, 0.0).0, MAXIMP);
    }

    fn hinge_on_floor(limited: bool) -> Model {
        let mut s = Scene::new("t");
        s.bodies[0].geoms.push(Geom::new(GeomType::Plane, [5.0, 5.0, 0.1]));
        let mut b = Body::new("arm", 0);
        b.pos = [0.0, 0.0, 0.05];
        let mut j = Joint::new("hinge", JointType::Hinge);
        j.axis = [0.0, 1.0, 0.0];
        j.limited = limited;
        j.range = [-0.1, 0.1];
        j.frictionloss = 0.2;
        b.joints.push(j);
        let mut g = Geom::new(GeomType::Capsule, [0.06, 0.0, 0.0]);
        g.fromto = Some([0.0, 0.0, 0.0, 0.3, 0.0, 0.0]);
        b.geoms.push(g);
        s.push_body(b);
        Model::from_scene(&s).expect("model")
    }

    #[test]
    fn rows_come_in_mujoco_order_and_flags_remove_them() {
        let mut m = hinge_on_floor(true);
        let mut d = Data::new(&m);
        d.qpos[0] = 0.3;
        crate::forward(&m, &mut d);
        let types: Vec<ConstraintType> = d.efc.efc_type[..d.efc.nefc].to_vec();
        assert_eq!(types[0], ConstraintType::FrictionDof);
        assert_eq!(types[1], ConstraintType::LimitJoint);
        assert!(types[2..].iter().all(|t| *t == ConstraintType::ContactPyramidal), "{types:?}");
        assert_eq!((d.efc.nf, d.efc.nl), (1, 1));
        // Upper limit violated: dist = 0.1 - 0.3, J = -1.
        assert!((d.efc.efc_pos[1] + 0.2).abs() < 1e-15 && d.efc.j_at(1, 0) == -1.0);
        assert!(!d.contact.is_empty() && d.efc.efc_R[..d.efc.nefc].iter().all(|&r| r > 0.0));
        assert!(d.efc.nefc <= m.nefc_max && d.contact.len() <= m.ncon_max);

        m.opt.disableflags |= disable::LIMIT | disable::FRICTIONLOSS;
        crate::forward(&m, &mut d);
        assert!(d.efc.efc_type[..d.efc.nefc].iter().all(|t| t.is_contact()));
        m.opt.disableflags |= disable::CONTACT;
        crate::forward(&m, &mut d);
        assert_eq!((d.contact.len(), d.efc.nefc), (0, 0));
        assert_eq!(d.qacc, d.qacc_smooth);
    }

    #[test]
    fn invweights_of_a_hinge() {
        let m = hinge_on_floor(false);
        // One hinge: M = I_yy about the joint; its inverse is the dof weight.
        let mut d = Data::new(&m);
        crate::forward(&m, &mut d);
        let inv = 1.0 / d.qM[0];
        assert!((m.dof_invweight0[0] - inv).abs() < 1e-12 * inv);
        assert_eq!(&m.body_invweight0[..2], &[0.0, 0.0]);
        assert!(m.body_invweight0[2] > 0.0 && m.body_invweight0[3] > 0.0);
    }
}
