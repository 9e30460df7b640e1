//! Constraint rows and the primal constraint solvers on the device, stage
//! for stage with `mxt-sim`'s `constraint.rs` and `solver/newton.rs`, in
//! f32, one thread per world:
//!
//! - [`make_constraint`]: friction loss of dofs, joint limits (hinge,
//!   slide, ball), then the contacts not in the gap (frictionless, pyramidal or
//!   elliptic), in MuJoCo's order, with [`project_rows`] (impedance, `diagApprox`, `R`,
//!   `D`);
//! - [`reference_constraint`]: `efc_vel`, `efc_aref`;
//! - [`solver_init`], [`solver_iterate`], [`solver_finish`]: Newton (dense
//!   Hessian `M + J' D J` plus the cones' blocks, Cholesky) or CG from the better of the warm start
//!   and `qacc_smooth`, with the CPU's exact line search. The iterations can
//!   be split over launches (the state of the solve lives in the slab), so a
//!   device that bounds a launch's loops (lavapipe) still finishes.
//!
//! The rows are dense (`nefc_max x nv`): a world's rows are few and its
//! `nv` small in the environments this backend serves, and dense rows need
//! no column lists. The model's constraint block (`layout::H_CON` points at
//! it in `mi`) holds the constants, at offsets `K_*` relative to it.

use cubecl::prelude::*;
use mxt_scene::scene::{Cone, Solver};
use mxt_sim::model::disable;
use mxt_sim::Model;

use crate::kernel::{assign_fields, dadr, disabled, hv, identity_q, ld4, norm3, normalized3, solve_ld, sub_quat};
use crate::layout::*;

// ---- the model's constraint block ------------------------------------------

/// 0 Newton, 1 CG.
pub const K_SOLVER: usize = 0;
pub const K_ITERATIONS: usize = 1;
pub const K_LS_ITERATIONS: usize = 2;
/// Per joint, 1 when limited (offset in `mi`).
pub const K_JNT_LIMITED: usize = 3;
/// Per body, its last dof on the way to the root, or -1 (offset in `mi`).
pub const K_BODY_LASTDOF: usize = 4;
/// Per geom, its body (offset in `mi`).
pub const K_GEOM_BODYID: usize = 5;
// Offsets in `mf`:
pub const K_JNT_RANGE: usize = 6;
pub const K_JNT_MARGIN: usize = 7;
pub const K_JNT_SOLREF: usize = 8;
pub const K_JNT_SOLIMP: usize = 9;
pub const K_DOF_FRICTIONLOSS: usize = 10;
pub const K_DOF_SOLREF: usize = 11;
pub const K_DOF_SOLIMP: usize = 12;
pub const K_DOF_INVWEIGHT0: usize = 13;
pub const K_BODY_INVWEIGHT0: usize = 14;
/// `[impratio, tolerance, ls_tolerance, cost scale 1 / (meaninertia max(1, nv))]`.
pub const K_OPT: usize = 15;
/// 0 pyramidal, 1 elliptic.
pub const K_CONE: usize = 16;
pub const K_LEN: usize = 17;

/// Row types and states: MuJoCo's `mjtConstraint` / `mjtConstraintState` codes.
pub const CNSTR_FRICTION_DOF: f32 = 1.0;
pub const CNSTR_LIMIT_JOINT: f32 = 3.0;
pub const CNSTR_CONTACT_FRICTIONLESS: f32 = 5.0;
pub const CNSTR_CONTACT_PYRAMIDAL: f32 = 6.0;
pub const CNSTR_CONTACT_ELLIPTIC: f32 = 7.0;
pub const STATE_SATISFIED: f32 = 0.0;
pub const STATE_QUADRATIC: f32 = 1.0;
pub const STATE_LINEAR_NEG: f32 = 2.0;
pub const STATE_LINEAR_POS: f32 = 3.0;
pub const STATE_CONE: f32 = 4.0;

/// MuJoCo's `mjMINVAL` (host side).
const MINVAL_F64: f64 = 1e-15;
/// MuJoCo's `mjMINIMP`, `mjMAXIMP`.
const MINIMP: f32 = 0.0001;
const MAXIMP: f32 = 0.9999;

/// What of the constraint stage `m` needs that the device does not have
/// (the first found), if anything.
pub fn unsupported(m: &Model) -> Option<String> {
    if m.disabled(disable::CONSTRAINT) {
        return None;
    }
    if m.has_constraints() && m.opt.solver == Solver::PGS {
        return Some("the PGS solver (Newton and CG are on the GPU)".into());
    }
    None
}

/// Appends the constraint block of `m` to the store and returns its offset
/// in `mi`.
pub fn push_block(store: &mut Store, m: &Model) -> i32 {
    let mut k = [0i32; K_LEN];
    k[K_SOLVER] = (m.opt.solver == Solver::CG) as i32;
    k[K_ITERATIONS] = m.opt.iterations as i32;
    k[K_LS_ITERATIONS] = m.opt.ls_iterations as i32;
    k[K_CONE] = (m.opt.cone == Cone::Elliptic) as i32;
    k[K_JNT_LIMITED] = store.ints(m.jnt_limited.iter().map(|&l| l as i32));
    k[K_BODY_LASTDOF] = store.ints((0..m.nbody).map(|b| m.last_dof_of_body(b)));
    k[K_GEOM_BODYID] = store.ints(m.geom_bodyid.iter().map(|&b| b as i32));
    k[K_JNT_RANGE] = store.reals(m.jnt_range.iter().copied());
    k[K_JNT_MARGIN] = store.reals(m.jnt_margin.iter().copied());
    k[K_JNT_SOLREF] = store.reals(m.jnt_solref.iter().copied());
    k[K_JNT_SOLIMP] = store.reals(m.jnt_solimp.iter().copied());
    k[K_DOF_FRICTIONLOSS] = store.reals(m.dof_frictionloss.iter().copied());
    k[K_DOF_SOLREF] = store.reals(m.dof_solref.iter().copied());
    k[K_DOF_SOLIMP] = store.reals(m.dof_solimp.iter().copied());
    k[K_DOF_INVWEIGHT0] = store.reals(m.dof_invweight0.iter().copied());
    k[K_BODY_INVWEIGHT0] = store.reals(m.body_invweight0.iter().copied());
    let scale = 1.0 / (m.stat_meaninertia.max(MINVAL_F64) * (m.nv.max(1) as f64));
    k[K_OPT] = store.reals([m.opt.impratio.max(MINVAL_F64), m.opt.tolerance, m.opt.ls_tolerance, scale]);
    store.ints(k)
}

#[cube]
fn kv(mi: &Array<i32>, blk: usize, k: usize) -> usize {
    mi[blk + k] as usize
}

#[cube]
fn fmax(a: f32, b: f32) -> f32 {
    let mut r = a;
    if b > a {
        r = b;
    }
    r
}

#[cube]
fn fclamp(x: f32, lo: f32, hi: f32) -> f32 {
    let mut r = x;
    if r < lo {
        r = lo;
    }
    if r > hi {
        r = hi;
    }
    r
}

// ---- rows ------------------------------------------------------------------

/// Starts row `r` (which the caller checked fits): its type, id, distance,
/// margin, friction loss; zero Jacobian row.
#[cube]
#[allow(clippy::too_many_arguments)]
fn start_row(
    d: &mut Array<f32>,
    o_j: usize,
    o_e: usize,
    nv: usize,
    r: usize,
    kind: f32,
    id: usize,
    pos: f32,
    margin: f32,
    frictionloss: f32,
) {
    let e = o_e + r * EFC_STRIDE;
    d[e + E_TYPE] = kind;
    d[e + E_ID] = id as f32;
    d[e + E_POS] = pos;
    d[e + E_MARGIN] = margin;
    d[e + E_FRICTIONLOSS] = frictionloss;
    for c in 0..nv {
        d[o_j + r * nv + c] = 0.0;
    }
}

/// Component `k` (0..3 translation along the frame's normal and tangents,
/// 3..6 rotation about them) of the contact Jacobian at column `c`.
#[cube]
fn contact_jac(d: &Array<f32>, o_jac: usize, nv: usize, o_frame: usize, k: usize, c: usize) -> f32 {
    // `k % 3` rather than `k - 3` under a test: the launch folds constant
    // arguments, and `0 - 3` would overflow there even in a branch not taken.
    let r = k % 3;
    let part = k - r;
    d[o_frame + 3 * r] * d[o_jac + part * nv + c]
        + d[o_frame + 3 * r + 1] * d[o_jac + (part + 1) * nv + c]
        + d[o_frame + 3 * r + 2] * d[o_jac + (part + 2) * nv + c]
}

/// The point Jacobian difference of a contact at the point `d[o_pt..]`
/// between bodies `b1` and `b2` (MuJoCo's `mj_jacDifPair`), 6 rows of `nv`
/// at `d[o_jac..]`: only the dofs that move exactly one body (the common
/// ancestors' columns cancel and stay zero), with `-` for `b1`'s.
#[cube]
#[allow(clippy::too_many_arguments)]
fn contact_point_jac(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize, blk: usize, b1: usize, b2: usize, o_pt: usize, o_jac: usize) {
    let nv = hv(mi, h, H_NV);
    let a_root = hv(mi, h, H_BODY_ROOTID);
    let a_dparent = hv(mi, h, H_DOF_PARENTID);
    let a_last = kv(mi, blk, K_BODY_LASTDOF);
    let o_com = dadr(mi, h, b, D_SUBTREE_COM);
    let o_cdof = dadr(mi, h, b, D_CDOF);
    for k in 0..6 * nv {
        d[o_jac + k] = 0.0;
    }
    let r1 = mi[a_root + b1] as usize;
    let r2 = mi[a_root + b2] as usize;
    let mut d1 = mi[a_last + b1];
    let mut d2 = mi[a_last + b2];
    // Dofs are numbered parents first: walking both chains from the larger
    // dof down meets the first common ancestor in both at once.
    while d1 != d2 {
        let mut j = d2 as usize;
        let mut s = 1.0f32;
        let mut r = r2;
        if d1 > d2 {
            j = d1 as usize;
            s = -1.0;
            r = r1;
        }
        if d1 > d2 {
            d1 = mi[a_dparent + j];
        } else {
            d2 = mi[a_dparent + j];
        }
        let ox = d[o_pt] - d[o_com + 3 * r];
        let oy = d[o_pt + 1] - d[o_com + 3 * r + 1];
        let oz = d[o_pt + 2] - d[o_com + 3 * r + 2];
        let c = o_cdof + 6 * j;
        let lx = d[c + 3] + d[c + 1] * oz - d[c + 2] * oy;
        let ly = d[c + 4] + d[c + 2] * ox - d[c] * oz;
        let lz = d[c + 5] + d[c] * oy - d[c + 1] * ox;
        d[o_jac + j] = s * lx;
        d[o_jac + nv + j] = s * ly;
        d[o_jac + 2 * nv + j] = s * lz;
        d[o_jac + 3 * nv + j] = s * d[c];
        d[o_jac + 4 * nv + j] = s * d[c + 1];
        d[o_jac + 5 * nv + j] = s * d[c + 2];
    }
}

/// Rows a contact of dimension `dim` takes under the cone.
#[cube]
fn contact_rows(dim: usize, elliptic: bool) -> usize {
    let mut n = 1usize;
    if dim > 1 {
        n = 2 * (dim - 1);
        if elliptic {
            n = dim;
        }
    }
    n
}

/// `mj_makeConstraint`: the rows into `efc_J` / `efc`, then [`project_rows`].
#[cube]
pub fn make_constraint(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nv = hv(mi, h, H_NV);
    let njnt = hv(mi, h, H_NJNT);
    let cap = hv(mi, h, H_NEFCMAX);
    let blk = hv(mi, h, H_CON);
    let o_j = dadr(mi, h, b, D_EFC_J);
    let o_e = dadr(mi, h, b, D_EFC);
    let o_n = dadr(mi, h, b, D_NEFC);
    let mut nefc = 0usize;
    let mut overflow = 0usize;
    if !disabled(mi, h, DISABLE_CONSTRAINT) {
        if !disabled(mi, h, DISABLE_FRICTIONLOSS) {
            let f_fl = kv(mi, blk, K_DOF_FRICTIONLOSS);
            for i in 0..nv {
                let f = mf[f_fl + i];
                if f > 0.0 {
                    if nefc < cap {
                        start_row(d, o_j, o_e, nv, nefc, CNSTR_FRICTION_DOF, i, 0.0, 0.0, f);
                        d[o_j + nefc * nv + i] = 1.0;
                        nefc += 1;
                    } else {
                        overflow += 1;
                    }
                }
            }
        }
        if !disabled(mi, h, DISABLE_LIMIT) {
            let a_lim = kv(mi, blk, K_JNT_LIMITED);
            let a_type = hv(mi, h, H_JNT_TYPE);
            let a_qadr = hv(mi, h, H_JNT_QPOSADR);
            let a_dadr = hv(mi, h, H_JNT_DOFADR);
            let f_range = kv(mi, blk, K_JNT_RANGE);
            let f_margin = kv(mi, blk, K_JNT_MARGIN);
            let o_qpos = dadr(mi, h, b, D_QPOS);
            for j in 0..njnt {
                let t = mi[a_type + j];
                if mi[a_lim + j] != 0 && (t == JNT_HINGE || t == JNT_SLIDE) {
                    let value = d[o_qpos + mi[a_qadr + j] as usize];
                    let da = mi[a_dadr + j] as usize;
                    let margin = mf[f_margin + j];
                    // Lower limit (side -1) first, then upper (side +1).
                    for k in 0..2usize {
                        let side = 2.0 * (k as f32) - 1.0;
                        let dist = side * (mf[f_range + 2 * j + k] - value);
                        if dist < margin {
                            if nefc < cap {
                                start_row(d, o_j, o_e, nv, nefc, CNSTR_LIMIT_JOINT, j, dist, margin, 0.0);
                                d[o_j + nefc * nv + da] = -side;
                                nefc += 1;
                            } else {
                                overflow += 1;
                            }
                        }
                    }
                }
                if mi[a_lim + j] != 0 && t == JNT_BALL {
                    // The rotation angle against the larger range bound, along the rotation axis.
                    let rv = sub_quat(ld4(d, o_qpos + mi[a_qadr + j] as usize), identity_q());
                    let angle = norm3(rv);
                    let axis = normalized3(rv, angle);
                    let margin = mf[f_margin + j];
                    let dist = fmax(mf[f_range + 2 * j], mf[f_range + 2 * j + 1]) - angle;
                    if dist < margin {
                        if nefc < cap {
                            let da = mi[a_dadr + j] as usize;
                            start_row(d, o_j, o_e, nv, nefc, CNSTR_LIMIT_JOINT, j, dist, margin, 0.0);
                            d[o_j + nefc * nv + da] = -axis.x;
                            d[o_j + nefc * nv + da + 1] = -axis.y;
                            d[o_j + nefc * nv + da + 2] = -axis.z;
                            nefc += 1;
                        } else {
                            overflow += 1;
                        }
                    }
                }
            }
        }
        if !disabled(mi, h, DISABLE_CONTACT) {
            let o_ncon = dadr(mi, h, b, D_NCON);
            let o_con = dadr(mi, h, b, D_CONTACT);
            let o_jac = dadr(mi, h, b, D_CONS_JAC);
            let a_gbody = kv(mi, blk, K_GEOM_BODYID);
            let elliptic = mi[blk + K_CONE] != 0;
            let ncon = d[o_ncon] as usize;
            for ci in 0..ncon {
                let c = o_con + ci * CON_STRIDE;
                if d[c + CON_EXCLUDE] == 0.0 {
                    let mut dim = d[c + CON_DIM] as usize;
                    if dim < 1 {
                        dim = 1;
                    }
                    let rows = contact_rows(dim, elliptic);
                    if nefc + rows > cap {
                        overflow += rows;
                    } else {
                        let b1 = mi[a_gbody + d[c + CON_GEOM1] as usize] as usize;
                        let b2 = mi[a_gbody + d[c + CON_GEOM2] as usize] as usize;
                        contact_point_jac(mi, d, h, b, blk, b1, b2, c + CON_POS, o_jac);
                        let pos = d[c + CON_DIST];
                        let margin = d[c + CON_INCLUDEMARGIN];
                        let o_frame = c + CON_FRAME;
                        if dim == 1 {
                            start_row(d, o_j, o_e, nv, nefc, CNSTR_CONTACT_FRICTIONLESS, ci, pos, margin, 0.0);
                            for col in 0..nv {
                                d[o_j + nefc * nv + col] = contact_jac(d, o_jac, nv, o_frame, 0, col);
                            }
                            nefc += 1;
                        } else if elliptic {
                            // The normal row (with the distance), then one per frictional direction.
                            for k in 0..dim {
                                let mut pk = 0.0f32;
                                let mut mk = 0.0f32;
                                if k == 0 {
                                    pk = pos;
                                    mk = margin;
                                }
                                start_row(d, o_j, o_e, nv, nefc, CNSTR_CONTACT_ELLIPTIC, ci, pk, mk, 0.0);
                                for col in 0..nv {
                                    d[o_j + nefc * nv + col] = contact_jac(d, o_jac, nv, o_frame, k, col);
                                }
                                nefc += 1;
                            }
                        } else {
                            // Pyramid edges: normal +- friction times each tangential direction.
                            for k in 1..dim {
                                let f = d[c + CON_FRICTION + k - 1];
                                for s in 0..2usize {
                                    let sign = 1.0 - 2.0 * (s as f32);
                                    start_row(d, o_j, o_e, nv, nefc, CNSTR_CONTACT_PYRAMIDAL, ci, pos, margin, 0.0);
                                    for col in 0..nv {
                                        let v = contact_jac(d, o_jac, nv, o_frame, 0, col)
                                            + sign * f * contact_jac(d, o_jac, nv, o_frame, k, col);
                                        d[o_j + nefc * nv + col] = v;
                                    }
                                    nefc += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    d[o_n + N_NEFC] = nefc as f32;
    d[o_n + N_OVERFLOW] = overflow as f32;
    project_rows(mi, mf, d, h, b);
}

/// Impedance at distance `pos` with margin `margin` under the `solimp` at
/// `a[o..o + 5]`, and its derivative: `(imp, imp')`.
#[cube]
fn impedance(a: &Array<f32>, o: usize, pos: f32, margin: f32) -> (f32, f32) {
    let dmin = fclamp(a[o], MINIMP, MAXIMP);
    let dmax = fclamp(a[o + 1], MINIMP, MAXIMP);
    let width = fmax(a[o + 2], MINVAL_F32);
    let mid = fclamp(a[o + 3], MINIMP, MAXIMP);
    let power = fmax(a[o + 4], 1.0);
    let x = (pos - margin) / width;
    let xa = f32::abs(x);
    let mut imp = dmax;
    let mut impp = 0.0f32;
    if xa < 1.0 {
        let mut y = xa;
        let mut yp = 1.0f32;
        if power != 1.0 {
            if xa <= mid {
                let ca = 1.0 / f32::powf(mid, power - 1.0);
                y = ca * f32::powf(xa, power);
                yp = power * ca * f32::powf(xa, power - 1.0);
            } else {
                let cb = 1.0 / f32::powf(1.0 - mid, power - 1.0);
                y = 1.0 - cb * f32::powf(1.0 - xa, power);
                yp = power * cb * f32::powf(1.0 - xa, power - 1.0);
            }
        }
        let mut sign = 1.0f32;
        if x < 0.0 {
            sign = -1.0;
        }
        imp = dmin + y * (dmax - dmin);
        impp = yp * sign * (dmax - dmin) / width;
    }
    (imp, impp)
}

/// Stiffness and damping of the `solref` at `a[o..o + 2]` (both formats),
/// scaled by the `dmax` of the `solimp` at `s[os + 1]`.
#[cube]
#[allow(clippy::too_many_arguments)]
fn stiffness_damping(mi: &Array<i32>, h: usize, dt: f32, a: &Array<f32>, o: usize, s: &Array<f32>, os: usize) -> (f32, f32) {
    let dmax = fclamp(s[os + 1], MINIMP, MAXIMP);
    let mut k = -a[o] / (dmax * dmax);
    let mut bd = -a[o + 1] / dmax;
    if a[o] > 0.0 {
        let mut tc = a[o];
        if !disabled(mi, h, DISABLE_REFSAFE) {
            tc = fmax(tc, 2.0 * dt);
        }
        let dr = a[o + 1];
        k = 1.0 / (dmax * dmax * tc * tc * dr * dr);
        bd = 2.0 / (dmax * tc);
    }
    (k, bd)
}

/// One row's `KBIP`, `diagApprox` and `R` from a solref/solimp pair held in
/// the model (`mf`) or in a contact record (`d`).
#[cube]
#[allow(clippy::too_many_arguments)]
fn set_row(d: &mut Array<f32>, e: usize, k: f32, bd: f32, imp: f32, impp: f32, diag: f32, positional: bool) {
    let mut kk = 0.0f32;
    if positional {
        kk = k;
    }
    d[e + E_K] = kk;
    d[e + E_B] = bd;
    d[e + E_IMP] = imp;
    d[e + E_IMPP] = impp;
    d[e + E_DIAGAPPROX] = diag;
    d[e + E_R] = fmax((1.0 - imp) * diag / imp, MINVAL_F32);
}

/// `mj_makeImpedance` with `mj_diagApprox`: per row `KBIP`, `diagApprox`,
/// `R`, `D = 1 / R`. Pyramidal contacts share one `R`, from the first edge,
/// scaled by `2 mu^2 / impratio`. Elliptic contacts take the normal row's
/// impedance for every row; the first frictional `R` is the normal's over
/// `impratio`, the others keep `R mu^2` equal; `E_MU` is the regularized
/// cone's friction.
#[cube]
pub fn project_rows(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let blk = hv(mi, h, H_CON);
    let o_e = dadr(mi, h, b, D_EFC);
    let o_n = dadr(mi, h, b, D_NEFC);
    let o_con = dadr(mi, h, b, D_CONTACT);
    let nefc = d[o_n + N_NEFC] as usize;
    let dt = mf[hv(mi, h, H_OPT)];
    let impratio = mf[kv(mi, blk, K_OPT)];
    let a_gbody = kv(mi, blk, K_GEOM_BODYID);
    let a_jdofadr = hv(mi, h, H_JNT_DOFADR);
    let f_inv_dof = kv(mi, blk, K_DOF_INVWEIGHT0);
    let f_inv_body = kv(mi, blk, K_BODY_INVWEIGHT0);
    let mut i = 0usize;
    while i < nefc {
        let e = o_e + i * EFC_STRIDE;
        let kind = d[e + E_TYPE];
        let id = d[e + E_ID] as usize;
        let pos = d[e + E_POS];
        let margin = d[e + E_MARGIN];
        let mut rows = 1usize;
        if kind == CNSTR_FRICTION_DOF {
            let o_ref = kv(mi, blk, K_DOF_SOLREF) + 2 * id;
            let o_imp = kv(mi, blk, K_DOF_SOLIMP) + 5 * id;
            let (imp, impp) = impedance(mf, o_imp, pos, margin);
            let (k, bd) = stiffness_damping(mi, h, dt, mf, o_ref, mf, o_imp);
            set_row(d, e, k, bd, imp, impp, mf[f_inv_dof + id], false);
        } else if kind == CNSTR_LIMIT_JOINT {
            let o_ref = kv(mi, blk, K_JNT_SOLREF) + 2 * id;
            let o_imp = kv(mi, blk, K_JNT_SOLIMP) + 5 * id;
            let (imp, impp) = impedance(mf, o_imp, pos, margin);
            let (k, bd) = stiffness_damping(mi, h, dt, mf, o_ref, mf, o_imp);
            let dof = mi[a_jdofadr + id] as usize;
            set_row(d, e, k, bd, imp, impp, mf[f_inv_dof + dof], true);
        } else {
            let c = o_con + id * CON_STRIDE;
            let b1 = mi[a_gbody + d[c + CON_GEOM1] as usize] as usize;
            let b2 = mi[a_gbody + d[c + CON_GEOM2] as usize] as usize;
            let tran = mf[f_inv_body + 2 * b1] + mf[f_inv_body + 2 * b2];
            let (imp, impp) = impedance(d, c + CON_SOLIMP, pos, margin);
            let (k, bd) = stiffness_damping(mi, h, dt, d, c + CON_SOLREF, d, c + CON_SOLIMP);
            if kind == CNSTR_CONTACT_ELLIPTIC {
                let mut dim = d[c + CON_DIM] as usize;
                if dim < 1 {
                    dim = 1;
                }
                rows = dim;
                set_row(d, e, k, bd, imp, impp, tran, true);
                let rot = mf[f_inv_body + 2 * b1 + 1] + mf[f_inv_body + 2 * b2 + 1];
                // Frictional rows: no stiffness, the friction solref when it is set.
                let mut o_fr = c + CON_SOLREFFRICTION;
                if d[c + CON_SOLREFFRICTION] == 0.0 && d[c + CON_SOLREFFRICTION + 1] == 0.0 {
                    o_fr = c + CON_SOLREF;
                }
                let (kf, bf) = stiffness_damping(mi, h, dt, d, o_fr, d, c + CON_SOLIMP);
                let f0 = d[c + CON_FRICTION];
                let r1 = fmax(d[e + E_R] / impratio, MINVAL_F32);
                for j in 1..dim {
                    let er = e + j * EFC_STRIDE;
                    let mut diag = tran;
                    if j >= 3 {
                        diag = rot;
                    }
                    set_row(d, er, kf, bf, imp, impp, diag, false);
                    let fk = d[c + CON_FRICTION + j - 1];
                    let mut rj = r1;
                    if j > 1 {
                        rj = fmax(r1 * f0 * f0 / (fk * fk), MINVAL_F32);
                    }
                    d[er + E_R] = rj;
                    d[er + E_DIAGAPPROX] = rj * imp / (1.0 - imp);
                }
                let mut mu = f0;
                if dim > 1 {
                    mu = f0 * f32::sqrt(d[e + EFC_STRIDE + E_R] / d[e + E_R]);
                }
                for j in 0..dim {
                    d[e + j * EFC_STRIDE + E_MU] = mu;
                }
            } else {
                let mut diag = tran;
                if kind == CNSTR_CONTACT_PYRAMIDAL {
                    let f = d[c + CON_FRICTION];
                    diag = (tran + f * f * tran) * 2.0 * f * f / impratio;
                }
                set_row(d, e, k, bd, imp, impp, diag, true);
            }
        }
        for j in 0..rows {
            let er = e + j * EFC_STRIDE;
            d[er + E_D] = 1.0 / d[er + E_R];
        }
        i += rows;
    }
}

/// `J x` of row `r` (x at `d[o_x..]`).
#[cube]
fn row_dot(d: &Array<f32>, o_j: usize, nv: usize, r: usize, o_x: usize) -> f32 {
    let mut s = 0.0f32;
    for c in 0..nv {
        s += d[o_j + r * nv + c] * d[o_x + c];
    }
    s
}

/// `mj_referenceConstraint`: `efc_vel = J qvel`, `efc_aref = -B vel - K imp (pos - margin)`.
#[cube]
pub fn reference_constraint(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nv = hv(mi, h, H_NV);
    let o_j = dadr(mi, h, b, D_EFC_J);
    let o_e = dadr(mi, h, b, D_EFC);
    let o_qvel = dadr(mi, h, b, D_QVEL);
    let nefc = d[dadr(mi, h, b, D_NEFC) + N_NEFC] as usize;
    for i in 0..nefc {
        let e = o_e + i * EFC_STRIDE;
        let vel = row_dot(d, o_j, nv, i, o_qvel);
        d[e + E_VEL] = vel;
        d[e + E_AREF] = -d[e + E_B] * vel - d[e + E_K] * d[e + E_IMP] * (d[e + E_POS] - d[e + E_MARGIN]);
    }
}

// ---- solver ----------------------------------------------------------------

/// `out = M x` with `M` in the tree-sparse `qM` layout (`mul_m`).
#[cube]
fn mul_m(mi: &Array<i32>, d: &mut Array<f32>, h: usize, o_qm: usize, o_x: usize, o_out: usize) {
    let nv = hv(mi, h, H_NV);
    let a_madr = hv(mi, h, H_DOF_MADR);
    let a_dparent = hv(mi, h, H_DOF_PARENTID);
    for i in 0..nv {
        d[o_out + i] = d[o_qm + mi[a_madr + i] as usize] * d[o_x + i];
    }
    for i in 0..nv {
        let mut adr = o_qm + mi[a_madr + i] as usize;
        let mut j = mi[a_dparent + i];
        while j >= 0 {
            adr += 1;
            let ju = j as usize;
            let v = d[adr];
            d[o_out + i] += v * d[o_x + ju];
            d[o_out + ju] += v * d[o_x + i];
            j = mi[a_dparent + ju];
        }
    }
}

/// The cone's `U = (mu x0, friction_j x_j)` of the `dim` values at
/// `d[o_x..]` into `d[o_u..]`; returns its normal part `N` and tangent norm `T`.
#[cube]
#[allow(clippy::too_many_arguments)]
fn cone_u(d: &mut Array<f32>, o_x: usize, o_u: usize, dim: usize, mu: f32, c: usize) -> (f32, f32) {
    d[o_u] = d[o_x] * mu;
    let mut t2 = 0.0f32;
    for j in 1..dim {
        let u = d[o_x + j] * d[c + CON_FRICTION + j - 1];
        d[o_u + j] = u;
        t2 += u * u;
    }
    (d[o_u], f32::sqrt(t2))
}

/// Which part of the elliptic cone `(N, T)` lies in: 0 top (no force),
/// 1 bottom (every row quadratic), 2 middle (the cone's own cost).
#[cube]
fn cone_zone(mu: f32, n: f32, t: f32) -> u32 {
    let mut z: u32 = 2;
    if n >= mu * t || (t <= 0.0 && n >= 0.0) {
        z = 0;
    } else if mu * n + t <= 0.0 || (t <= 0.0 && n < 0.0) {
        z = 1;
    }
    z
}

/// Forces, states and the constraint cost of the rows at their `E_JAR`
/// (MuJoCo's constraint update; an elliptic contact's rows together).
#[cube]
fn update_rows(d: &mut Array<f32>, s: Solve) -> f32 {
    let mut cost = 0.0f32;
    let mut i = 0usize;
    while i < s.nefc {
        let e = s.o_e + i * EFC_STRIDE;
        let dd = d[e + E_D];
        let r = d[e + E_R];
        let x = d[e + E_JAR];
        let kind = d[e + E_TYPE];
        let mut rows = 1usize;
        if kind == CNSTR_CONTACT_ELLIPTIC {
            let c = s.o_con + (d[e + E_ID] as usize) * CON_STRIDE;
            let dim = d[c + CON_DIM] as usize;
            rows = dim;
            let mu = d[e + E_MU];
            for j in 0..dim {
                d[s.o_cs + 6 + j] = d[e + j * EFC_STRIDE + E_JAR];
            }
            let (n, t) = cone_u(d, s.o_cs + 6, s.o_cs, dim, mu, c);
            let zone = cone_zone(mu, n, t);
            if zone == 0 {
                for j in 0..dim {
                    d[e + j * EFC_STRIDE + E_FORCE] = 0.0;
                    d[e + j * EFC_STRIDE + E_STATE] = STATE_SATISFIED;
                }
            } else if zone == 1 {
                for j in 0..dim {
                    let ej = e + j * EFC_STRIDE;
                    let xj = d[ej + E_JAR];
                    d[ej + E_FORCE] = -d[ej + E_D] * xj;
                    d[ej + E_STATE] = STATE_QUADRATIC;
                    cost += 0.5 * d[ej + E_D] * xj * xj;
                }
            } else {
                let dm = dd / (mu * mu * (1.0 + mu * mu));
                let nmt = n - mu * t;
                d[e + E_FORCE] = -dm * nmt * mu;
                for j in 1..dim {
                    d[e + j * EFC_STRIDE + E_FORCE] = dm * nmt * mu * d[s.o_cs + j] / t * d[c + CON_FRICTION + j - 1];
                }
                for j in 0..dim {
                    d[e + j * EFC_STRIDE + E_STATE] = STATE_CONE;
                }
                cost += 0.5 * dm * nmt * nmt;
            }
        } else if kind == CNSTR_FRICTION_DOF {
            let f = d[e + E_FRICTIONLOSS];
            if x <= -r * f {
                d[e + E_FORCE] = f;
                d[e + E_STATE] = STATE_LINEAR_NEG;
                cost += -f * x - 0.5 * r * f * f;
            } else if x >= r * f {
                d[e + E_FORCE] = -f;
                d[e + E_STATE] = STATE_LINEAR_POS;
                cost += f * x - 0.5 * r * f * f;
            } else {
                d[e + E_FORCE] = -dd * x;
                d[e + E_STATE] = STATE_QUADRATIC;
                cost += 0.5 * dd * x * x;
            }
        } else if x < 0.0 {
            d[e + E_FORCE] = -dd * x;
            d[e + E_STATE] = STATE_QUADRATIC;
            cost += 0.5 * dd * x * x;
        } else {
            d[e + E_FORCE] = 0.0;
            d[e + E_STATE] = STATE_SATISFIED;
        }
        i += rows;
    }
    cost
}

/// The Gauss term `0.5 (qacc - qacc_smooth)' (M qacc - qfrc_smooth)`.
#[cube]
fn gauss(d: &Array<f32>, nv: usize, o_qacc: usize, o_ma: usize, o_sm: usize, o_as: usize) -> f32 {
    let mut g = 0.0f32;
    for k in 0..nv {
        g += (d[o_ma + k] - d[o_sm + k]) * (d[o_qacc + k] - d[o_as + k]);
    }
    0.5 * g
}

/// Offsets a solve uses, found once per call.
#[derive(CubeType, Clone, Copy)]
pub struct Solve {
    nv: usize,
    nefc: usize,
    o_j: usize,
    o_e: usize,
    o_n: usize,
    o_qm: usize,
    o_qacc: usize,
    o_sm: usize,
    o_as: usize,
    o_s: usize,
    /// The contacts, the cone scratch, a 6 x nv scratch.
    o_con: usize,
    o_cs: usize,
    o_w: usize,
}

#[cube]
fn solve_offsets(mi: &Array<i32>, d: &Array<f32>, h: usize, b: usize) -> Solve {
    let o_n = dadr(mi, h, b, D_NEFC);
    Solve {
        nv: hv(mi, h, H_NV),
        nefc: d[o_n + N_NEFC] as usize,
        o_j: dadr(mi, h, b, D_EFC_J),
        o_e: dadr(mi, h, b, D_EFC),
        o_n,
        o_qm: dadr(mi, h, b, D_QM),
        o_qacc: dadr(mi, h, b, D_QACC),
        o_sm: dadr(mi, h, b, D_QFRC_SMOOTH),
        o_as: dadr(mi, h, b, D_QACC_SMOOTH),
        o_s: dadr(mi, h, b, D_SOLVER),
        o_con: dadr(mi, h, b, D_CONTACT),
        o_cs: dadr(mi, h, b, D_SOLVER) + (S_H + hv(mi, h, H_NV)) * hv(mi, h, H_NV),
        o_w: dadr(mi, h, b, D_CONS_JAC),
    }
}

/// `ma`, `jar`, forces and states at the current `qacc`; the primal cost.
#[cube]
fn point(mi: &Array<i32>, d: &mut Array<f32>, h: usize, s: Solve) -> f32 {
    let o_ma = s.o_s + S_MA * s.nv;
    mul_m(mi, d, h, s.o_qm, s.o_qacc, o_ma);
    for i in 0..s.nefc {
        let e = s.o_e + i * EFC_STRIDE;
        d[e + E_JAR] = row_dot(d, s.o_j, s.nv, i, s.o_qacc) - d[e + E_AREF];
    }
    gauss(d, s.nv, s.o_qacc, o_ma, s.o_sm, s.o_as) + update_rows(d, s)
}

/// `qfrc = J' force`, `grad = M qacc - qfrc_smooth - qfrc`.
#[cube]
fn gradient(d: &mut Array<f32>, s: Solve) {
    let nv = s.nv;
    let o_qfrc = s.o_s + S_QFRC * nv;
    for k in 0..nv {
        d[o_qfrc + k] = 0.0;
    }
    for i in 0..s.nefc {
        let f = d[s.o_e + i * EFC_STRIDE + E_FORCE];
        if f != 0.0 {
            for c in 0..nv {
                d[o_qfrc + c] += f * d[s.o_j + i * nv + c];
            }
        }
    }
    for k in 0..nv {
        d[s.o_s + S_GRAD * nv + k] = d[s.o_s + S_MA * nv + k] - d[s.o_sm + k] - d[o_qfrc + k];
    }
}

/// The `dim x dim` Hessian (stride 6, at the cone scratch + 12) of a
/// middle-zone cone's cost in its rows' `jar`, the contact at `d[c..]`.
#[cube]
fn cone_hessian(d: &mut Array<f32>, s: Solve, i: usize, dim: usize, c: usize) {
    let e = s.o_e + i * EFC_STRIDE;
    let mu = d[e + E_MU];
    for j in 0..dim {
        d[s.o_cs + 6 + j] = d[e + j * EFC_STRIDE + E_JAR];
    }
    let (n, t) = cone_u(d, s.o_cs + 6, s.o_cs, dim, mu, c);
    let dm = d[e + E_D] / (mu * mu * (1.0 + mu * mu));
    let o_hc = s.o_cs + 12;
    d[o_hc] = dm;
    for j in 1..dim {
        let v = -dm * mu * d[s.o_cs + j] / t;
        d[o_hc + j] = v;
        d[o_hc + 6 * j] = v;
    }
    for a in 1..dim {
        for bb in 1..dim {
            let ua = d[s.o_cs + a] / t;
            let ub = d[s.o_cs + bb] / t;
            let mut ident = 0.0f32;
            if a == bb {
                ident = 1.0;
            }
            d[o_hc + 6 * a + bb] = dm * (mu * mu * ident - mu * n / t * (ident - ua * ub));
        }
    }
    for a in 0..dim {
        let mut sa = mu;
        if a > 0 {
            sa = d[c + CON_FRICTION + a - 1];
        }
        for bb in 0..dim {
            let mut sb = mu;
            if bb > 0 {
                sb = d[c + CON_FRICTION + bb - 1];
            }
            d[o_hc + 6 * a + bb] *= sa * sb;
        }
    }
}

/// The dense Hessian `M + J' D J` over the quadratic rows (lower triangle,
/// row-major) and its Cholesky factor, in place.
#[cube]
fn hessian(mi: &Array<i32>, d: &mut Array<f32>, h: usize, s: Solve) {
    let nv = s.nv;
    let o_h = s.o_s + S_H * nv;
    let a_madr = hv(mi, h, H_DOF_MADR);
    let a_dparent = hv(mi, h, H_DOF_PARENTID);
    for k in 0..nv * nv {
        d[o_h + k] = 0.0;
    }
    for i in 0..nv {
        let mut adr = s.o_qm + mi[a_madr + i] as usize;
        d[o_h + i * nv + i] = d[adr];
        let mut j = mi[a_dparent + i];
        while j >= 0 {
            adr += 1;
            let ju = j as usize;
            d[o_h + i * nv + ju] = d[adr];
            j = mi[a_dparent + ju];
        }
    }
    for r in 0..s.nefc {
        let e = s.o_e + r * EFC_STRIDE;
        if d[e + E_STATE] == STATE_QUADRATIC {
            let dr = d[e + E_D];
            let o_row = s.o_j + r * nv;
            for a in 0..nv {
                let va = d[o_row + a];
                if va != 0.0 {
                    let sa = dr * va;
                    for c in 0..a + 1 {
                        d[o_h + a * nv + c] += sa * d[o_row + c];
                    }
                }
            }
        }
    }
    // Elliptic cones in their middle zone: J_c' H_c J_c (lower triangle).
    let mut i = 0usize;
    while i < s.nefc {
        let e = s.o_e + i * EFC_STRIDE;
        let mut rows = 1usize;
        if d[e + E_TYPE] == CNSTR_CONTACT_ELLIPTIC {
            let c = s.o_con + (d[e + E_ID] as usize) * CON_STRIDE;
            let dim = d[c + CON_DIM] as usize;
            rows = dim;
            if d[e + E_STATE] == STATE_CONE {
                cone_hessian(d, s, i, dim, c);
                let o_hc = s.o_cs + 12;
                // W = H_c J_c (dim x nv), then H += J_c' W.
                for a in 0..dim {
                    for q in 0..nv {
                        let mut w = 0.0f32;
                        for bb in 0..dim {
                            w += d[o_hc + 6 * a + bb] * d[s.o_j + (i + bb) * nv + q];
                        }
                        d[s.o_w + a * nv + q] = w;
                    }
                }
                for a in 0..dim {
                    let o_row = s.o_j + (i + a) * nv;
                    for p in 0..nv {
                        let va = d[o_row + p];
                        if va != 0.0 {
                            for q in 0..p + 1 {
                                d[o_h + p * nv + q] += va * d[s.o_w + a * nv + q];
                            }
                        }
                    }
                }
            }
        }
        i += rows;
    }
    // Lower Cholesky, pivots clamped to MINVAL (round-off only: H is positive definite).
    for j in 0..nv {
        let mut p = d[o_h + j * nv + j];
        for k in 0..j {
            p -= d[o_h + j * nv + k] * d[o_h + j * nv + k];
        }
        let pivot = f32::sqrt(fmax(p, MINVAL_F32));
        d[o_h + j * nv + j] = pivot;
        for i in j + 1..nv {
            let mut v = d[o_h + i * nv + j];
            for k in 0..j {
                v -= d[o_h + i * nv + k] * d[o_h + j * nv + k];
            }
            d[o_h + i * nv + j] = v / pivot;
        }
    }
}

/// `mgrad = H^-1 grad` (Newton) or `M^-1 grad` (CG).
#[cube]
fn precondition(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize, s: Solve, newton: bool) {
    let nv = s.nv;
    let o_g = s.o_s + S_GRAD * nv;
    let o_x = s.o_s + S_MGRAD * nv;
    for k in 0..nv {
        d[o_x + k] = d[o_g + k];
    }
    if newton {
        let o_h = s.o_s + S_H * nv;
        for i in 0..nv {
            let mut v = d[o_x + i];
            for k in 0..i {
                v -= d[o_h + i * nv + k] * d[o_x + k];
            }
            d[o_x + i] = v / d[o_h + i * nv + i];
        }
        let mut i = nv;
        while i > 0 {
            i -= 1;
            let xi = d[o_x + i] / d[o_h + i * nv + i];
            d[o_x + i] = xi;
            for k in 0..i {
                d[o_x + k] -= d[o_h + i * nv + k] * xi;
            }
        }
    } else {
        solve_ld(mi, d, h, dadr(mi, h, b, D_QLD), dadr(mi, h, b, D_QLDIAGINV), o_x);
    }
}

/// Constraint cost and its first two derivatives along `jar + alpha jv`.
#[cube]
fn ls_rows(d: &mut Array<f32>, s: Solve, alpha: f32) -> (f32, f32, f32) {
    let mut c = 0.0f32;
    let mut g1 = 0.0f32;
    let mut g2 = 0.0f32;
    let mut i = 0usize;
    while i < s.nefc {
        let e = s.o_e + i * EFC_STRIDE;
        let dd = d[e + E_D];
        let v = d[e + E_JV];
        let x = d[e + E_JAR] + alpha * v;
        let kind = d[e + E_TYPE];
        let mut rows = 1usize;
        if kind == CNSTR_CONTACT_ELLIPTIC {
            let con = s.o_con + (d[e + E_ID] as usize) * CON_STRIDE;
            let dim = d[con + CON_DIM] as usize;
            rows = dim;
            let mu = d[e + E_MU];
            for j in 0..dim {
                let ej = e + j * EFC_STRIDE;
                d[s.o_cs + 6 + j] = d[ej + E_JAR] + alpha * d[ej + E_JV];
            }
            let (n, t) = cone_u(d, s.o_cs + 6, s.o_cs, dim, mu, con);
            let zone = cone_zone(mu, n, t);
            if zone == 1 {
                for j in 0..dim {
                    let ej = e + j * EFC_STRIDE;
                    let xj = d[s.o_cs + 6 + j];
                    let vj = d[ej + E_JV];
                    c += 0.5 * d[ej + E_D] * xj * xj;
                    g1 += d[ej + E_D] * xj * vj;
                    g2 += d[ej + E_D] * vj * vj;
                }
            } else if zone == 2 {
                let dm = dd / (mu * mu * (1.0 + mu * mu));
                let nv = mu * v;
                let mut uv = 0.0f32;
                let mut vv = 0.0f32;
                for j in 1..dim {
                    let vt = d[con + CON_FRICTION + j - 1] * d[e + j * EFC_STRIDE + E_JV];
                    uv += d[s.o_cs + j] * vt;
                    vv += vt * vt;
                }
                let t1 = uv / t;
                let t2 = fmax(vv - t1 * t1, 0.0) / t;
                let nmt = n - mu * t;
                let sl = nv - mu * t1;
                c += 0.5 * dm * nmt * nmt;
                g1 += dm * nmt * sl;
                g2 += dm * (sl * sl - nmt * mu * t2);
            }
        } else if kind == CNSTR_FRICTION_DOF {
            let f = d[e + E_FRICTIONLOSS];
            let r = d[e + E_R];
            if x <= -r * f {
                c += -f * x - 0.5 * r * f * f;
                g1 += -f * v;
            } else if x >= r * f {
                c += f * x - 0.5 * r * f * f;
                g1 += f * v;
            } else {
                c += 0.5 * dd * x * x;
                g1 += dd * x * v;
                g2 += dd * v * v;
            }
        } else if x < 0.0 {
            c += 0.5 * dd * x * x;
            g1 += dd * x * v;
            g2 += dd * v * v;
        }
        i += rows;
    }
    (c, g1, g2)
}

/// A point of the line search.
#[derive(CubeType, Clone, Copy)]
pub struct LsPoint {
    alpha: f32,
    cost: f32,
    d1: f32,
    d2: f32,
}

assign_fields!(LsPointExpand, alpha, cost, d1, d2);

#[cube]
fn ls_eval(d: &mut Array<f32>, s: Solve, c1: f32, c2: f32, alpha: f32) -> LsPoint {
    let (c, g1, g2) = ls_rows(d, s, alpha);
    LsPoint { alpha, cost: alpha * c1 + 0.5 * alpha * alpha * c2 + c, d1: c1 + alpha * c2 + g1, d2: c2 + g2 }
}

#[cube]
fn newton_step(p: LsPoint) -> f32 {
    p.alpha - p.d1 / fmax(p.d2, MINVAL_F32)
}

/// The CPU's exact line search along `search` (1-D Newton, safeguarded by
/// bracketing); sets `mv = M search` and the rows' `jv`; returns the step
/// (0: no descent).
#[cube]
fn linesearch(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, s: Solve) -> f32 {
    let nv = s.nv;
    let blk = hv(mi, h, H_CON);
    let f_opt = kv(mi, blk, K_OPT);
    let o_search = s.o_s + S_SEARCH * nv;
    let o_mv = s.o_s + S_MV * nv;
    let o_ma = s.o_s + S_MA * nv;
    let mut sn = 0.0f32;
    for k in 0..nv {
        sn += d[o_search + k] * d[o_search + k];
    }
    let snorm = f32::sqrt(sn);
    let mut result = 0.0f32;
    if snorm >= MINVAL_F32 {
        mul_m(mi, d, h, s.o_qm, o_search, o_mv);
        for i in 0..s.nefc {
            let v = row_dot(d, s.o_j, nv, i, o_search);
            d[s.o_e + i * EFC_STRIDE + E_JV] = v;
        }
        let mut c1 = 0.0f32;
        let mut c2 = 0.0f32;
        for k in 0..nv {
            c1 += d[o_search + k] * (d[o_ma + k] - d[s.o_sm + k]);
            c2 += d[o_search + k] * d[o_mv + k];
        }
        let gtol = mf[f_opt + 1] * mf[f_opt + 2] * snorm / mf[f_opt + 3];
        let p0 = ls_eval(d, s, c1, c2, 0.0);
        if p0.d1 < -gtol {
            let mut lo = p0;
            let mut hi = p0;
            let mut have_hi = false;
            let mut best = p0;
            let mut alpha = newton_step(p0);
            let mut maxeval = kv(mi, blk, K_LS_ITERATIONS);
            if maxeval < 1 {
                maxeval = 1;
            }
            let mut neval = 1usize;
            let mut found = false;
            let mut go = true;
            while go && neval <= maxeval {
                let p = ls_eval(d, s, c1, c2, alpha);
                neval += 1;
                if p.cost < best.cost {
                    best = p;
                }
                if f32::abs(p.d1) < gtol {
                    result = p.alpha;
                    found = true;
                    go = false;
                } else {
                    if p.d1 < 0.0 {
                        lo = p;
                    } else {
                        hi = p;
                        have_hi = true;
                    }
                    if !have_hi {
                        alpha = newton_step(lo);
                    } else {
                        // Newton from the side nearer the minimum if it stays
                        // inside the bracket, else the secant of the derivative.
                        let a_lo = newton_step(lo);
                        let a_hi = newton_step(hi);
                        let in_lo = a_lo > lo.alpha && a_lo < hi.alpha;
                        let in_hi = a_hi > lo.alpha && a_hi < hi.alpha;
                        let mut cand = lo.alpha - lo.d1 * (hi.alpha - lo.alpha) / (hi.d1 - lo.d1);
                        if in_lo && in_hi {
                            cand = a_hi;
                            if f32::abs(lo.d1) < f32::abs(hi.d1) {
                                cand = a_lo;
                            }
                        } else if in_lo {
                            cand = a_lo;
                        } else if in_hi {
                            cand = a_hi;
                        }
                        alpha = 0.5 * (lo.alpha + hi.alpha);
                        if cand > lo.alpha && cand < hi.alpha {
                            alpha = cand;
                        }
                        if hi.alpha - lo.alpha <= MINVAL_F32 * (1.0 + f32::abs(lo.alpha)) {
                            go = false;
                        }
                    }
                }
            }
            if !found {
                result = fmax(best.alpha, 0.0);
            }
        }
    }
    result
}

/// Starts the solve of this step: `qacc` from the better of the warm
/// start (when enabled) and `qacc_smooth`, the gradient, the Hessian
/// (Newton) and the first search direction. Without rows: `qacc =
/// qacc_smooth`, and the solve is done.
#[cube]
pub fn solver_init(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize) {
    let s = solve_offsets(mi, d, h, b);
    let nv = s.nv;
    let blk = hv(mi, h, H_CON);
    let newton = mi[blk + K_SOLVER] == 0;
    d[s.o_n + N_NITER] = 0.0;
    d[s.o_n + N_WARMSTARTED] = 0.0;
    for k in 0..nv {
        d[s.o_qacc + k] = d[s.o_as + k];
    }
    if s.nefc == 0 || nv == 0 {
        d[s.o_n + N_DONE] = 1.0;
        d[s.o_n + N_COST] = 0.0;
        d[s.o_n + N_START_COST] = 0.0;
    } else {
        let cost_smooth = point(mi, d, h, s);
        let mut cost = cost_smooth;
        if !disabled(mi, h, DISABLE_WARMSTART) {
            let o_ws = dadr(mi, h, b, D_QACC_WARMSTART);
            for k in 0..nv {
                d[s.o_qacc + k] = d[o_ws + k];
            }
            let cost_warm = point(mi, d, h, s);
            if cost_warm > cost_smooth {
                for k in 0..nv {
                    d[s.o_qacc + k] = d[s.o_as + k];
                }
                cost = point(mi, d, h, s);
            } else {
                cost = cost_warm;
                d[s.o_n + N_WARMSTARTED] = 1.0;
            }
        }
        d[s.o_n + N_COST] = cost;
        d[s.o_n + N_START_COST] = cost;
        gradient(d, s);
        if newton {
            hessian(mi, d, h, s);
        }
        precondition(mi, d, h, b, s, newton);
        for k in 0..nv {
            d[s.o_s + S_SEARCH * nv + k] = -d[s.o_s + S_MGRAD * nv + k];
        }
        d[s.o_n + N_DONE] = 0.0;
    }
}

/// Up to `n` more iterations of the solve started by [`solver_init`]
/// (none once it is done): line search, update, convergence test on the
/// scaled improvement and gradient, new direction.
#[cube]
pub fn solver_iterate(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize, n: u32) {
    let s = solve_offsets(mi, d, h, b);
    let nv = s.nv;
    let blk = hv(mi, h, H_CON);
    let newton = mi[blk + K_SOLVER] == 0;
    let f_opt = kv(mi, blk, K_OPT);
    let tol = mf[f_opt + 1];
    let scale = mf[f_opt + 3];
    let iterations = kv(mi, blk, K_ITERATIONS);
    let o_ma = s.o_s + S_MA * nv;
    let o_mv = s.o_s + S_MV * nv;
    let o_g = s.o_s + S_GRAD * nv;
    let o_mg = s.o_s + S_MGRAD * nv;
    let o_sr = s.o_s + S_SEARCH * nv;
    let o_gp = s.o_s + S_GRAD_PREV * nv;
    let o_mgp = s.o_s + S_MGRAD_PREV * nv;
    let mut k: u32 = 0;
    while k < n && d[s.o_n + N_DONE] == 0.0 {
        k += 1;
        let mut iter = d[s.o_n + N_NITER] as usize;
        if iter >= iterations {
            d[s.o_n + N_DONE] = 1.0;
        } else {
            let alpha = linesearch(mi, mf, d, h, s);
            if alpha == 0.0 {
                d[s.o_n + N_DONE] = 1.0;
            } else {
                for c in 0..nv {
                    d[s.o_qacc + c] += alpha * d[o_sr + c];
                    d[o_ma + c] += alpha * d[o_mv + c];
                }
                for i in 0..s.nefc {
                    let e = s.o_e + i * EFC_STRIDE;
                    d[e + E_JAR] += alpha * d[e + E_JV];
                    d[e + E_STATE_PREV] = d[e + E_STATE];
                }
                let old = d[s.o_n + N_COST];
                let cost = gauss(d, nv, s.o_qacc, o_ma, s.o_sm, s.o_as) + update_rows(d, s);
                d[s.o_n + N_COST] = cost;
                if !newton {
                    for c in 0..nv {
                        d[o_gp + c] = d[o_g + c];
                        d[o_mgp + c] = d[o_mg + c];
                    }
                }
                gradient(d, s);
                iter += 1;
                d[s.o_n + N_NITER] = iter as f32;
                let mut nchange: u32 = 0;
                let mut cones = false;
                for i in 0..s.nefc {
                    let e = s.o_e + i * EFC_STRIDE;
                    if d[e + E_STATE] != d[e + E_STATE_PREV] {
                        nchange += 1;
                    }
                    if d[e + E_STATE] == STATE_CONE {
                        cones = true;
                    }
                }
                let improvement = scale * (old - cost);
                let mut gg = 0.0f32;
                for c in 0..nv {
                    gg += d[o_g + c] * d[o_g + c];
                }
                let gradnorm = scale * f32::sqrt(gg);
                if improvement < tol || gradnorm < tol || iter >= iterations {
                    d[s.o_n + N_DONE] = 1.0;
                } else if newton {
                    // The Hessian depends on the rows' states, and on the iterate for cones.
                    if nchange > 0 || cones {
                        hessian(mi, d, h, s);
                    }
                    precondition(mi, d, h, b, s, true);
                    for c in 0..nv {
                        d[o_sr + c] = -d[o_mg + c];
                    }
                } else {
                    precondition(mi, d, h, b, s, false);
                    let mut num = 0.0f32;
                    let mut den = 0.0f32;
                    for c in 0..nv {
                        num += d[o_g + c] * (d[o_mg + c] - d[o_mgp + c]);
                        den += d[o_gp + c] * d[o_mgp + c];
                    }
                    let mut beta = 0.0f32;
                    if f32::abs(den) >= MINVAL_F32 {
                        beta = fmax(num / den, 0.0);
                    }
                    for c in 0..nv {
                        d[o_sr + c] = -d[o_mg + c] + beta * d[o_sr + c];
                    }
                }
            }
        }
    }
}

/// The end of the solve: `qfrc_constraint = J' force` (zero without rows).
#[cube]
pub fn solver_finish(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize) {
    let s = solve_offsets(mi, d, h, b);
    let nv = s.nv;
    let o_qc = dadr(mi, h, b, D_QFRC_CONSTRAINT);
    for c in 0..nv {
        d[o_qc + c] = 0.0;
    }
    for i in 0..s.nefc {
        let f = d[s.o_e + i * EFC_STRIDE + E_FORCE];
        if f != 0.0 {
            for c in 0..nv {
                d[o_qc + c] += f * d[s.o_j + i * nv + c];
            }
        }
    }
}
