//! The device code: every stage of the smooth step for one world, written
//! as CubeCL `#[cube]` functions, and the kernels that run them (one GPU
//! thread per world).
//!
//! Each stage mirrors the CPU stage of the same name in `mxt-sim`
//! (`sim/src/{kinematics,inertia,velocity,forces,forward,integrate}.rs`):
//! same loops, same order of operations, in f32. A stage reads the model
//! through its header in the integer store `mi` (sizes, flags, where each
//! model array starts in `mi` or in the float store `mf`, and where each
//! `Data` array starts inside a world's slab of `d`); see `crate::layout`.

#![allow(clippy::too_many_arguments, clippy::manual_range_contains)]

use cubecl::prelude::*;

use crate::integrate::{integrate, rk_stage_end};
use crate::layout::*;

// ---- small value types -----------------------------------------------------

/// A 3-vector.
#[derive(CubeType, Clone, Copy)]
pub struct V3 {
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

/// A quaternion (w, x, y, z).
#[derive(CubeType, Clone, Copy)]
pub struct Q4 {
    pub w: f32,
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

/// A spatial vector, rotation first (`[ang, lin]`), as MuJoCo stores them.
#[derive(CubeType, Clone, Copy)]
pub struct V6 {
    pub a0: f32,
    pub a1: f32,
    pub a2: f32,
    pub l0: f32,
    pub l1: f32,
    pub l2: f32,
}

/// Assignment of the expanded value types (the derive gives none): field by field.
macro_rules! assign_fields {
    ($t:ident, $($f:ident),*) => {
        impl Assign for $t {
            fn expand_assign(&mut self, scope: &mut Scope, value: Self) {
                $(self.$f.expand_assign(scope, value.$f);)*
            }
            fn init_mut(&self, scope: &mut Scope) -> Self {
                $t { $($f: self.$f.init_mut(scope)),* }
            }
        }
    };
}
pub(crate) use assign_fields;
assign_fields!(V3Expand, x, y, z);
assign_fields!(Q4Expand, w, x, y, z);
assign_fields!(V6Expand, a0, a1, a2, l0, l1, l2);

#[cube]
pub fn v3(x: f32, y: f32, z: f32) -> V3 {
    V3 { x, y, z }
}

#[cube]
pub fn ld3(a: &Array<f32>, i: usize) -> V3 {
    V3 { x: a[i], y: a[i + 1], z: a[i + 2] }
}

#[cube]
pub(crate) fn st3(a: &mut Array<f32>, i: usize, v: V3) {
    a[i] = v.x;
    a[i + 1] = v.y;
    a[i + 2] = v.z;
}

#[cube]
pub fn ld4(a: &Array<f32>, i: usize) -> Q4 {
    Q4 { w: a[i], x: a[i + 1], y: a[i + 2], z: a[i + 3] }
}

#[cube]
fn st4(a: &mut Array<f32>, i: usize, q: Q4) {
    a[i] = q.w;
    a[i + 1] = q.x;
    a[i + 2] = q.y;
    a[i + 3] = q.z;
}

#[cube]
pub(crate) fn ld6(a: &Array<f32>, i: usize) -> V6 {
    V6 { a0: a[i], a1: a[i + 1], a2: a[i + 2], l0: a[i + 3], l1: a[i + 4], l2: a[i + 5] }
}

#[cube]
fn st6(a: &mut Array<f32>, i: usize, v: V6) {
    a[i] = v.a0;
    a[i + 1] = v.a1;
    a[i + 2] = v.a2;
    a[i + 3] = v.l0;
    a[i + 4] = v.l1;
    a[i + 5] = v.l2;
}

#[cube]
fn zero6() -> V6 {
    V6 { a0: 0.0, a1: 0.0, a2: 0.0, l0: 0.0, l1: 0.0, l2: 0.0 }
}

#[cube]
pub fn add3(a: V3, b: V3) -> V3 {
    V3 { x: a.x + b.x, y: a.y + b.y, z: a.z + b.z }
}

#[cube]
pub fn sub3(a: V3, b: V3) -> V3 {
    V3 { x: a.x - b.x, y: a.y - b.y, z: a.z - b.z }
}

#[cube]
pub fn scale3(a: V3, s: f32) -> V3 {
    V3 { x: a.x * s, y: a.y * s, z: a.z * s }
}

#[cube]
pub fn cross3(a: V3, b: V3) -> V3 {
    V3 { x: a.y * b.z - a.z * b.y, y: a.z * b.x - a.x * b.z, z: a.x * b.y - a.y * b.x }
}

#[cube]
pub(crate) fn add6(a: V6, b: V6) -> V6 {
    V6 { a0: a.a0 + b.a0, a1: a.a1 + b.a1, a2: a.a2 + b.a2, l0: a.l0 + b.l0, l1: a.l1 + b.l1, l2: a.l2 + b.l2 }
}

#[cube]
fn axpy6(acc: V6, c: V6, v: f32) -> V6 {
    V6 {
        a0: acc.a0 + c.a0 * v,
        a1: acc.a1 + c.a1 * v,
        a2: acc.a2 + c.a2 * v,
        l0: acc.l0 + c.l0 * v,
        l1: acc.l1 + c.l1 * v,
        l2: acc.l2 + c.l2 * v,
    }
}

#[cube]
pub(crate) fn dot6(a: V6, b: V6) -> f32 {
    a.a0 * b.a0 + a.a1 * b.a1 + a.a2 * b.a2 + a.l0 * b.l0 + a.l1 * b.l1 + a.l2 * b.l2
}

/// `mat * v` for the row-major 3x3 matrix at `a[i..i + 9]` (`mju_mulMatVec3`).
#[cube]
pub(crate) fn mat_vec(a: &Array<f32>, i: usize, v: V3) -> V3 {
    V3 {
        x: a[i] * v.x + a[i + 1] * v.y + a[i + 2] * v.z,
        y: a[i + 3] * v.x + a[i + 4] * v.y + a[i + 5] * v.z,
        z: a[i + 6] * v.x + a[i + 7] * v.y + a[i + 8] * v.z,
    }
}

#[cube]
pub(crate) fn identity_q() -> Q4 {
    Q4 { w: 1.0, x: 0.0, y: 0.0, z: 0.0 }
}

#[cube]
fn is_identity(q: Q4) -> bool {
    q.w == 1.0 && q.x == 0.0 && q.y == 0.0 && q.z == 0.0
}

/// `mju_mulQuat`.
#[cube]
pub fn mul_quat(a: Q4, b: Q4) -> Q4 {
    Q4 {
        w: a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
        x: a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
        y: a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
        z: a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
    }
}

/// `mju_normalize4` (identity below `MINVAL`, untouched within `MINVAL` of unit length).
#[cube]
fn normalize4(q: Q4) -> Q4 {
    let n = f32::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
    let mut r = q;
    if n < MINVAL_F32 {
        r = identity_q();
    } else if f32::abs(n - 1.0) > MINVAL_F32 {
        let inv = 1.0 / n;
        r = Q4 { w: q.w * inv, x: q.x * inv, y: q.y * inv, z: q.z * inv };
    }
    r
}

/// `mju_rotVecQuat` (the identity returns `v`).
#[cube]
fn rot_vec_quat(v: V3, q: Q4) -> V3 {
    let mut r = v;
    if !is_identity(q) {
        let t0 = q.w * v.x + q.y * v.z - q.z * v.y;
        let t1 = q.w * v.y + q.z * v.x - q.x * v.z;
        let t2 = q.w * v.z + q.x * v.y - q.y * v.x;
        r = V3 { x: v.x + 2.0 * (q.y * t2 - q.z * t1), y: v.y + 2.0 * (q.z * t0 - q.x * t2), z: v.z + 2.0 * (q.x * t1 - q.y * t0) };
    }
    r
}

/// `mju_quat2Mat` into `a[i..i + 9]` (with its identity shortcut).
#[cube]
pub(crate) fn quat2mat(a: &mut Array<f32>, i: usize, q: Q4) {
    if is_identity(q) {
        a[i] = 1.0;
        a[i + 1] = 0.0;
        a[i + 2] = 0.0;
        a[i + 3] = 0.0;
        a[i + 4] = 1.0;
        a[i + 5] = 0.0;
        a[i + 6] = 0.0;
        a[i + 7] = 0.0;
        a[i + 8] = 1.0;
    } else {
        let q00 = q.w * q.w;
        let q01 = q.w * q.x;
        let q02 = q.w * q.y;
        let q03 = q.w * q.z;
        let q11 = q.x * q.x;
        let q12 = q.x * q.y;
        let q13 = q.x * q.z;
        let q22 = q.y * q.y;
        let q23 = q.y * q.z;
        let q33 = q.z * q.z;
        a[i] = q00 + q11 - q22 - q33;
        a[i + 1] = 2.0 * (q12 - q03);
        a[i + 2] = 2.0 * (q13 + q02);
        a[i + 3] = 2.0 * (q12 + q03);
        a[i + 4] = q00 - q11 + q22 - q33;
        a[i + 5] = 2.0 * (q23 - q01);
        a[i + 6] = 2.0 * (q13 - q02);
        a[i + 7] = 2.0 * (q23 + q01);
        a[i + 8] = q00 - q11 - q22 + q33;
    }
}

/// `mju_axisAngle2Quat` (the identity for a zero angle).
#[cube]
fn axis_angle2quat(axis: V3, angle: f32) -> Q4 {
    let mut r = identity_q();
    if angle != 0.0 {
        let s = f32::sin(0.5 * angle);
        let c = f32::cos(0.5 * angle);
        r = Q4 { w: c, x: axis.x * s, y: axis.y * s, z: axis.z * s };
    }
    r
}

#[cube]
pub fn norm3(v: V3) -> f32 {
    f32::sqrt(v.x * v.x + v.y * v.y + v.z * v.z)
}

/// `mju_normalize3` given the norm `n` of `v`: the x axis below `MINVAL`.
#[cube]
pub(crate) fn normalized3(v: V3, n: f32) -> V3 {
    let mut r = v3(1.0, 0.0, 0.0);
    if n >= MINVAL_F32 {
        let inv = 1.0 / n;
        r = scale3(v, inv);
    }
    r
}

/// `mju_subQuat(qa, qb)` = `mju_quat2Vel(qb^-1 qa, 1)`.
#[cube]
pub(crate) fn sub_quat(qa: Q4, qb: Q4) -> V3 {
    let q = mul_quat(Q4 { w: qb.w, x: -qb.x, y: -qb.y, z: -qb.z }, qa);
    let axis = v3(q.x, q.y, q.z);
    let sin_a_2 = norm3(axis);
    let axis = normalized3(axis, sin_a_2);
    let mut speed = 2.0 * f32::atan2(sin_a_2, q.w);
    if speed > PI_F32 {
        speed -= 2.0 * PI_F32;
    }
    scale3(axis, speed)
}

/// `mju_quatIntegrate` on the quaternion at `a[i..i + 4]`.
#[cube]
pub(crate) fn quat_integrate(a: &mut Array<f32>, i: usize, vel: V3, scale: f32) {
    let n = norm3(vel);
    let axis = normalized3(vel, n);
    let angle = scale * n;
    let rot = axis_angle2quat(axis, angle);
    let q = normalize4(ld4(a, i));
    let r = normalize4(mul_quat(q, rot));
    st4(a, i, r);
}

/// Spatial inertia (10 numbers at `a[i..]`) times motion vector.
#[cube]
pub(crate) fn mul_inert_vec(a: &Array<f32>, i: usize, v: V6) -> V6 {
    V6 {
        a0: a[i] * v.a0 + a[i + 3] * v.a1 + a[i + 4] * v.a2 - a[i + 8] * v.l1 + a[i + 7] * v.l2,
        a1: a[i + 3] * v.a0 + a[i + 1] * v.a1 + a[i + 5] * v.a2 + a[i + 8] * v.l0 - a[i + 6] * v.l2,
        a2: a[i + 4] * v.a0 + a[i + 5] * v.a1 + a[i + 2] * v.a2 - a[i + 7] * v.l0 + a[i + 6] * v.l1,
        l0: a[i + 8] * v.a1 - a[i + 7] * v.a2 + a[i + 9] * v.l0,
        l1: a[i + 6] * v.a2 - a[i + 8] * v.a0 + a[i + 9] * v.l1,
        l2: a[i + 7] * v.a0 - a[i + 6] * v.a1 + a[i + 9] * v.l2,
    }
}

/// Motion cross product `v x u`.
#[cube]
fn cross_motion(v: V6, u: V6) -> V6 {
    V6 {
        a0: -v.a2 * u.a1 + v.a1 * u.a2,
        a1: v.a2 * u.a0 - v.a0 * u.a2,
        a2: -v.a1 * u.a0 + v.a0 * u.a1,
        l0: -v.a2 * u.l1 + v.a1 * u.l2 - v.l2 * u.a1 + v.l1 * u.a2,
        l1: v.a2 * u.l0 - v.a0 * u.l2 + v.l2 * u.a0 - v.l0 * u.a2,
        l2: -v.a1 * u.l0 + v.a0 * u.l1 - v.l1 * u.a0 + v.l0 * u.a1,
    }
}

/// Force cross product `v x* f`.
#[cube]
pub(crate) fn cross_force(v: V6, f: V6) -> V6 {
    V6 {
        a0: -v.a2 * f.a1 + v.a1 * f.a2 - v.l2 * f.l1 + v.l1 * f.l2,
        a1: v.a2 * f.a0 - v.a0 * f.a2 + v.l2 * f.l0 - v.l0 * f.l2,
        a2: -v.a1 * f.a0 + v.a0 * f.a1 - v.l1 * f.l0 + v.l0 * f.l1,
        l0: -v.a2 * f.l1 + v.a1 * f.l2,
        l1: v.a2 * f.l0 - v.a0 * f.l2,
        l2: -v.a1 * f.l0 + v.a0 * f.l1,
    }
}

// ---- header access ---------------------------------------------------------

/// Header entry `k` of the model whose header starts at `h`.
#[cube]
pub(crate) fn hv(mi: &Array<i32>, h: usize, k: usize) -> usize {
    mi[h + k] as usize
}

/// Where `Data` array `k` of the world whose slab starts at `b` begins in `d`.
#[cube]
pub(crate) fn dadr(mi: &Array<i32>, h: usize, b: usize, k: usize) -> usize {
    b + mi[h + k] as usize
}

#[cube]
pub(crate) fn disabled(mi: &Array<i32>, h: usize, bit: i32) -> bool {
    (mi[h + H_DISABLE] & bit) != 0
}

// ---- position stages -------------------------------------------------------

/// `kinematics`: body frames (`xpos`, `xquat`, `xmat`), joint anchors and
/// axes, inertial frames (`xipos`, `ximat`). Geom and site frames are not
/// computed (nothing the milestone reads needs them).
// The pose variables start at values every branch overwrites: a cube
// variable must be initialised where it is declared. The nested `if` keeps
// a body without joints (jntadr -1) from indexing jnt_type: cube `&&`
// need not short-circuit.
#[allow(unused_assignments, clippy::collapsible_if)]
#[cube]
pub fn kinematics(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nbody = hv(mi, h, H_NBODY);
    let o_qpos = dadr(mi, h, b, D_QPOS);
    let o_xpos = dadr(mi, h, b, D_XPOS);
    let o_xquat = dadr(mi, h, b, D_XQUAT);
    let o_xmat = dadr(mi, h, b, D_XMAT);
    let o_xipos = dadr(mi, h, b, D_XIPOS);
    let o_ximat = dadr(mi, h, b, D_XIMAT);
    let o_xanchor = dadr(mi, h, b, D_XANCHOR);
    let o_xaxis = dadr(mi, h, b, D_XAXIS);
    let o_mpos = dadr(mi, h, b, D_MOCAP_POS);
    let o_mquat = dadr(mi, h, b, D_MOCAP_QUAT);
    let a_parent = hv(mi, h, H_BODY_PARENTID);
    let a_mocap = hv(mi, h, H_BODY_MOCAPID);
    let a_jntnum = hv(mi, h, H_BODY_JNTNUM);
    let a_jntadr = hv(mi, h, H_BODY_JNTADR);
    let a_jtype = hv(mi, h, H_JNT_TYPE);
    let a_jqadr = hv(mi, h, H_JNT_QPOSADR);
    let f_bpos = hv(mi, h, H_BODY_POS);
    let f_bquat = hv(mi, h, H_BODY_QUAT);
    let f_ipos = hv(mi, h, H_BODY_IPOS);
    let f_iquat = hv(mi, h, H_BODY_IQUAT);
    let f_jpos = hv(mi, h, H_JNT_POS);
    let f_jaxis = hv(mi, h, H_JNT_AXIS);
    let f_qpos0 = hv(mi, h, H_QPOS0);

    st3(d, o_xpos, v3(0.0, 0.0, 0.0));
    st4(d, o_xquat, identity_q());
    quat2mat(d, o_xmat, identity_q());
    st3(d, o_xipos, v3(0.0, 0.0, 0.0));
    quat2mat(d, o_ximat, identity_q());

    for i in 1..nbody {
        let jntadr = mi[a_jntadr + i];
        let jntnum = mi[a_jntnum + i];
        let mut xpos = v3(0.0, 0.0, 0.0);
        let mut xquat = identity_q();
        let mut free = false;
        if jntnum == 1 {
            if mi[a_jtype + jntadr as usize] == JNT_FREE {
                free = true;
            }
        }
        if free {
            // A free joint sets the pose directly.
            let jid = jntadr as usize;
            let qa = o_qpos + mi[a_jqadr + jid] as usize;
            xpos = ld3(d, qa);
            xquat = normalize4(ld4(d, qa + 3));
            st3(d, o_xanchor + 3 * jid, xpos);
            st3(d, o_xaxis + 3 * jid, ld3(mf, f_jaxis + 3 * jid));
        } else {
            let pid = mi[a_parent + i] as usize;
            let mocap = mi[a_mocap + i];
            let mut bpos = ld3(mf, f_bpos + 3 * i);
            let mut bquat = ld4(mf, f_bquat + 4 * i);
            if mocap >= 0 {
                let k = mocap as usize;
                bpos = ld3(d, o_mpos + 3 * k);
                bquat = ld4(d, o_mquat + 4 * k);
            }
            if pid > 0 {
                xpos = add3(mat_vec(d, o_xmat + 9 * pid, bpos), ld3(d, o_xpos + 3 * pid));
                xquat = mul_quat(ld4(d, o_xquat + 4 * pid), bquat);
            } else {
                xpos = bpos;
                xquat = bquat;
            }
            if jntnum > 0 {
                let j0 = jntadr as usize;
                let j1 = j0 + jntnum as usize;
                for jid in j0..j1 {
                    let qadr = mi[a_jqadr + jid] as usize;
                    let jpos = ld3(mf, f_jpos + 3 * jid);
                    let jaxis = ld3(mf, f_jaxis + 3 * jid);
                    let xaxis = rot_vec_quat(jaxis, xquat);
                    let xanchor = add3(rot_vec_quat(jpos, xquat), xpos);
                    let t = mi[a_jtype + jid];
                    if t == JNT_SLIDE {
                        let s = d[o_qpos + qadr] - mf[f_qpos0 + qadr];
                        xpos = add3(xpos, scale3(xaxis, s));
                    } else {
                        let mut qloc = identity_q();
                        if t == JNT_BALL {
                            qloc = normalize4(ld4(d, o_qpos + qadr));
                        } else {
                            qloc = axis_angle2quat(jaxis, d[o_qpos + qadr] - mf[f_qpos0 + qadr]);
                        }
                        xquat = mul_quat(xquat, qloc);
                        // Rotation about the anchor, not the body origin.
                        xpos = sub3(xanchor, rot_vec_quat(jpos, xquat));
                    }
                    st3(d, o_xanchor + 3 * jid, xanchor);
                    st3(d, o_xaxis + 3 * jid, xaxis);
                }
            }
        }
        xquat = normalize4(xquat);
        st3(d, o_xpos + 3 * i, xpos);
        st4(d, o_xquat + 4 * i, xquat);
        quat2mat(d, o_xmat + 9 * i, xquat);
        let xipos = add3(mat_vec(d, o_xmat + 9 * i, ld3(mf, f_ipos + 3 * i)), xpos);
        st3(d, o_xipos + 3 * i, xipos);
        let iq = mul_quat(xquat, ld4(mf, f_iquat + 4 * i));
        quat2mat(d, o_ximat + 9 * i, iq);
    }
}

/// The com-based inertia of body `i` into `cinert` (`inert_com`).
#[cube]
fn inert_com(mf: &Array<f32>, d: &mut Array<f32>, f_inertia: usize, o_ximat: usize, dif: V3, mass: f32, o_res: usize) {
    let a = mf[f_inertia];
    let bb = mf[f_inertia + 1];
    let c = mf[f_inertia + 2];
    let r = o_ximat;
    let mut res0 = d[r] * d[r] * a + d[r + 1] * d[r + 1] * bb + d[r + 2] * d[r + 2] * c;
    let mut res1 = d[r + 3] * d[r + 3] * a + d[r + 4] * d[r + 4] * bb + d[r + 5] * d[r + 5] * c;
    let mut res2 = d[r + 6] * d[r + 6] * a + d[r + 7] * d[r + 7] * bb + d[r + 8] * d[r + 8] * c;
    let mut res3 = d[r] * d[r + 3] * a + d[r + 1] * d[r + 4] * bb + d[r + 2] * d[r + 5] * c;
    let mut res4 = d[r] * d[r + 6] * a + d[r + 1] * d[r + 7] * bb + d[r + 2] * d[r + 8] * c;
    let mut res5 = d[r + 3] * d[r + 6] * a + d[r + 4] * d[r + 7] * bb + d[r + 5] * d[r + 8] * c;
    let x = dif.x;
    let y = dif.y;
    let z = dif.z;
    res0 += mass * (y * y + z * z);
    res1 += mass * (x * x + z * z);
    res2 += mass * (x * x + y * y);
    res3 -= mass * x * y;
    res4 -= mass * x * z;
    res5 -= mass * y * z;
    d[o_res] = res0;
    d[o_res + 1] = res1;
    d[o_res + 2] = res2;
    d[o_res + 3] = res3;
    d[o_res + 4] = res4;
    d[o_res + 5] = res5;
    d[o_res + 6] = mass * x;
    d[o_res + 7] = mass * y;
    d[o_res + 8] = mass * z;
    d[o_res + 9] = mass;
}

/// The three rotational dofs of a ball or free joint from the body frame's
/// axes (the columns of `xmat`), starting at dof `first`.
#[cube]
fn rot_dofs(d: &mut Array<f32>, o_xmat: usize, o_cdof: usize, first: usize, offset: V3) {
    for k in 0..3usize {
        let axis = v3(d[o_xmat + k], d[o_xmat + 3 + k], d[o_xmat + 6 + k]);
        let lin = cross3(axis, offset);
        let at = o_cdof + 6 * (first + k);
        st3(d, at, axis);
        st3(d, at + 3, lin);
    }
}

/// `com_pos`: `subtree_com`, `cinert`, `cdof`.
#[cube]
pub fn com_pos(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nbody = hv(mi, h, H_NBODY);
    let o_xipos = dadr(mi, h, b, D_XIPOS);
    let o_ximat = dadr(mi, h, b, D_XIMAT);
    let o_xmat = dadr(mi, h, b, D_XMAT);
    let o_xanchor = dadr(mi, h, b, D_XANCHOR);
    let o_xaxis = dadr(mi, h, b, D_XAXIS);
    let o_sub = dadr(mi, h, b, D_SUBTREE_COM);
    let o_cinert = dadr(mi, h, b, D_CINERT);
    let o_cdof = dadr(mi, h, b, D_CDOF);
    let a_parent = hv(mi, h, H_BODY_PARENTID);
    let a_root = hv(mi, h, H_BODY_ROOTID);
    let a_jntnum = hv(mi, h, H_BODY_JNTNUM);
    let a_jntadr = hv(mi, h, H_BODY_JNTADR);
    let a_jtype = hv(mi, h, H_JNT_TYPE);
    let a_jdofadr = hv(mi, h, H_JNT_DOFADR);
    let f_mass = hv(mi, h, H_BODY_MASS);
    let f_stm = hv(mi, h, H_BODY_SUBTREEMASS);
    let f_inertia = hv(mi, h, H_BODY_INERTIA);

    // Mass-weighted positions, accumulated from the leaves.
    for i in 0..nbody {
        let m = mf[f_mass + i];
        for k in 0..3usize {
            d[o_sub + 3 * i + k] = d[o_xipos + 3 * i + k] * m;
        }
    }
    let mut i = nbody - 1;
    while i >= 1 {
        let p = mi[a_parent + i] as usize;
        for k in 0..3usize {
            d[o_sub + 3 * p + k] += d[o_sub + 3 * i + k];
        }
        i -= 1;
    }
    for i in 0..nbody {
        let stm = mf[f_stm + i];
        if stm < MINVAL_F32 {
            for k in 0..3usize {
                d[o_sub + 3 * i + k] = d[o_xipos + 3 * i + k];
            }
        } else {
            let inv = 1.0 / stm;
            for k in 0..3usize {
                d[o_sub + 3 * i + k] *= inv;
            }
        }
    }

    for k in 0..10usize {
        d[o_cinert + k] = 0.0;
    }
    for i in 1..nbody {
        let r = mi[a_root + i] as usize;
        let dif = sub3(ld3(d, o_xipos + 3 * i), ld3(d, o_sub + 3 * r));
        inert_com(mf, d, f_inertia + 3 * i, o_ximat + 9 * i, dif, mf[f_mass + i], o_cinert + 10 * i);
    }

    for i in 1..nbody {
        let jntnum = mi[a_jntnum + i];
        if jntnum > 0 {
            let r = mi[a_root + i] as usize;
            let com = ld3(d, o_sub + 3 * r);
            let j0 = mi[a_jntadr + i] as usize;
            let j1 = j0 + jntnum as usize;
            for jid in j0..j1 {
                let da = mi[a_jdofadr + jid] as usize;
                let offset = sub3(com, ld3(d, o_xanchor + 3 * jid));
                let t = mi[a_jtype + jid];
                if t == JNT_FREE {
                    for k in 0..18usize {
                        d[o_cdof + 6 * da + k] = 0.0;
                    }
                    for k in 0..3usize {
                        d[o_cdof + 6 * (da + k) + 3 + k] = 1.0;
                    }
                    rot_dofs(d, o_xmat + 9 * i, o_cdof, da + 3, offset);
                } else if t == JNT_BALL {
                    rot_dofs(d, o_xmat + 9 * i, o_cdof, da, offset);
                } else if t == JNT_SLIDE {
                    let ax = ld3(d, o_xaxis + 3 * jid);
                    st3(d, o_cdof + 6 * da, v3(0.0, 0.0, 0.0));
                    st3(d, o_cdof + 6 * da + 3, ax);
                } else {
                    let ax = ld3(d, o_xaxis + 3 * jid);
                    let lin = cross3(ax, offset);
                    st3(d, o_cdof + 6 * da, ax);
                    st3(d, o_cdof + 6 * da + 3, lin);
                }
            }
        }
    }
}

/// `crb`: composite inertias and `qM` (tree-sparse, armature included).
#[cube]
pub fn crb(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nbody = hv(mi, h, H_NBODY);
    let nv = hv(mi, h, H_NV);
    let o_cinert = dadr(mi, h, b, D_CINERT);
    let o_crb = dadr(mi, h, b, D_CRB);
    let o_cdof = dadr(mi, h, b, D_CDOF);
    let o_qm = dadr(mi, h, b, D_QM);
    let a_parent = hv(mi, h, H_BODY_PARENTID);
    let a_dbody = hv(mi, h, H_DOF_BODYID);
    let a_dparent = hv(mi, h, H_DOF_PARENTID);
    let a_madr = hv(mi, h, H_DOF_MADR);
    let f_arm = hv(mi, h, H_DOF_ARMATURE);

    for k in 0..10 * nbody {
        d[o_crb + k] = d[o_cinert + k];
    }
    let mut i = nbody - 1;
    while i >= 1 {
        let p = mi[a_parent + i] as usize;
        // Trees do not share an origin, so nothing accumulates into the world.
        if p > 0 {
            for k in 0..10usize {
                d[o_crb + 10 * p + k] += d[o_crb + 10 * i + k];
            }
        }
        i -= 1;
    }
    for i in 0..nv {
        let bd = mi[a_dbody + i] as usize;
        let cdof_i = ld6(d, o_cdof + 6 * i);
        let buf = mul_inert_vec(d, o_crb + 10 * bd, cdof_i);
        let mut adr = mi[a_madr + i] as usize;
        d[o_qm + adr] = dot6(cdof_i, buf) + mf[f_arm + i];
        let mut j = mi[a_dparent + i];
        while j >= 0 {
            adr += 1;
            let ju = j as usize;
            d[o_qm + adr] = dot6(ld6(d, o_cdof + 6 * ju), buf);
            j = mi[a_dparent + ju];
        }
    }
}

/// Number of stored entries of row `i` of the tree-sparse layout.
#[cube]
fn row_len(mi: &Array<i32>, a_madr: usize, nv: usize, nm: usize, i: usize) -> usize {
    let mut end = nm;
    if i + 1 < nv {
        end = mi[a_madr + i + 1] as usize;
    }
    end - mi[a_madr + i] as usize
}

/// In-place L'DL factorization of the tree-sparse matrix at `d[o_ld..]`
/// (`factor_ld`), pivots clamped to `MINVAL`, inverse diagonal to `d[o_dinv..]`.
#[cube]
pub(crate) fn factor_ld(mi: &Array<i32>, d: &mut Array<f32>, h: usize, o_ld: usize, o_dinv: usize) {
    let nv = hv(mi, h, H_NV);
    let nm = hv(mi, h, H_NM);
    let a_dparent = hv(mi, h, H_DOF_PARENTID);
    let a_madr = hv(mi, h, H_DOF_MADR);
    let mut k = nv;
    while k > 0 {
        k -= 1;
        let kk = o_ld + mi[a_madr + k] as usize;
        if d[kk] < MINVAL_F32 {
            d[kk] = MINVAL_F32;
        }
        let dkk = d[kk];
        let mut off = 1usize;
        let mut i = mi[a_dparent + k];
        while i >= 0 {
            let iu = i as usize;
            let tmp = d[kk + off] / dkk;
            let cnt = row_len(mi, a_madr, nv, nm, iu);
            let ia = o_ld + mi[a_madr + iu] as usize;
            for t in 0..cnt {
                d[ia + t] -= tmp * d[kk + off + t];
            }
            d[kk + off] = tmp;
            i = mi[a_dparent + iu];
            off += 1;
        }
    }
    for i in 0..nv {
        d[o_dinv + i] = 1.0 / d[o_ld + mi[a_madr + i] as usize];
    }
}

/// `x = (L'DL)^-1 x` in place at `d[o_x..]` (`solve_ld`).
#[cube]
pub(crate) fn solve_ld(mi: &Array<i32>, d: &mut Array<f32>, h: usize, o_ld: usize, o_dinv: usize, o_x: usize) {
    let nv = hv(mi, h, H_NV);
    let a_dparent = hv(mi, h, H_DOF_PARENTID);
    let a_madr = hv(mi, h, H_DOF_MADR);
    let mut i = nv;
    while i > 0 {
        i -= 1;
        let xi = d[o_x + i];
        if xi != 0.0 {
            let mut adr = o_ld + mi[a_madr + i] as usize + 1;
            let mut j = mi[a_dparent + i];
            while j >= 0 {
                let ju = j as usize;
                d[o_x + ju] -= d[adr] * xi;
                adr += 1;
                j = mi[a_dparent + ju];
            }
        }
    }
    for i in 0..nv {
        d[o_x + i] *= d[o_dinv + i];
    }
    for i in 0..nv {
        let mut adr = o_ld + mi[a_madr + i] as usize + 1;
        let mut j = mi[a_dparent + i];
        let mut s = 0.0f32;
        while j >= 0 {
            let ju = j as usize;
            s += d[adr] * d[o_x + ju];
            adr += 1;
            j = mi[a_dparent + ju];
        }
        d[o_x + i] -= s;
    }
}

/// `factor_m`: `qLD`, `qLDiagInv`.
#[cube]
pub fn factor_m(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nm = hv(mi, h, H_NM);
    let o_qm = dadr(mi, h, b, D_QM);
    let o_ld = dadr(mi, h, b, D_QLD);
    for k in 0..nm {
        d[o_ld + k] = d[o_qm + k];
    }
    factor_ld(mi, d, h, o_ld, dadr(mi, h, b, D_QLDIAGINV));
}

/// `transmission`: actuator lengths of joint transmissions (the moment arm
/// is the gear, at the joint's dof; it is read from the model where needed).
#[cube]
pub fn transmission(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nu = hv(mi, h, H_NU);
    let o_qpos = dadr(mi, h, b, D_QPOS);
    let o_len = dadr(mi, h, b, D_ACT_LENGTH);
    let a_trn = hv(mi, h, H_ACT_TRNID);
    let a_jqadr = hv(mi, h, H_JNT_QPOSADR);
    let f_gear = hv(mi, h, H_ACT_GEAR);
    for i in 0..nu {
        let jid = mi[a_trn + i] as usize;
        d[o_len + i] = d[o_qpos + mi[a_jqadr + jid] as usize] * mf[f_gear + i];
    }
}

/// `fwd_position` without collision and constraint rows (refused models only).
#[cube]
pub fn fwd_position(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    kinematics(mi, mf, d, h, b);
    com_pos(mi, mf, d, h, b);
    crb(mi, mf, d, h, b);
    factor_m(mi, d, h, b);
    crate::collide::collision(mi, mf, d, h, b);
    crate::constraint::make_constraint(mi, mf, d, h, b);
    transmission(mi, mf, d, h, b);
}

// ---- velocity stages -------------------------------------------------------

/// `actuator_velocity`: moment arms times `qvel` (zero when actuation is off).
#[cube]
pub fn actuator_velocity(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nu = hv(mi, h, H_NU);
    let o_qvel = dadr(mi, h, b, D_QVEL);
    let o_vel = dadr(mi, h, b, D_ACT_VELOCITY);
    let a_trn = hv(mi, h, H_ACT_TRNID);
    let a_jdofadr = hv(mi, h, H_JNT_DOFADR);
    let f_gear = hv(mi, h, H_ACT_GEAR);
    let off = disabled(mi, h, DISABLE_ACTUATION);
    for i in 0..nu {
        if off {
            d[o_vel + i] = 0.0;
        } else {
            let jid = mi[a_trn + i] as usize;
            let v = 0.0f32;
            d[o_vel + i] = v + mf[f_gear + i] * d[o_qvel + mi[a_jdofadr + jid] as usize];
        }
    }
}

/// `sum_k cdof[first + k] * qvel[first + k]` for `k < n`, added to `cvel` afterwards.
#[cube]
fn add_dof_vel(d: &Array<f32>, o_cdof: usize, o_qvel: usize, first: usize, n: usize, cvel: V6) -> V6 {
    let mut tmp = zero6();
    for k in 0..n {
        tmp = axpy6(tmp, ld6(d, o_cdof + 6 * (first + k)), d[o_qvel + first + k]);
    }
    add6(cvel, tmp)
}

/// `com_vel`: `cvel`, `cdof_dot`.
#[cube]
pub fn com_vel(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nbody = hv(mi, h, H_NBODY);
    let o_qvel = dadr(mi, h, b, D_QVEL);
    let o_cvel = dadr(mi, h, b, D_CVEL);
    let o_cdof = dadr(mi, h, b, D_CDOF);
    let o_cdd = dadr(mi, h, b, D_CDOF_DOT);
    let a_parent = hv(mi, h, H_BODY_PARENTID);
    let a_dofnum = hv(mi, h, H_BODY_DOFNUM);
    let a_dofadr = hv(mi, h, H_BODY_DOFADR);
    let a_djnt = hv(mi, h, H_DOF_JNTID);
    let a_jtype = hv(mi, h, H_JNT_TYPE);

    st6(d, o_cvel, zero6());
    for i in 1..nbody {
        let p = mi[a_parent + i] as usize;
        let mut cvel = ld6(d, o_cvel + 6 * p);
        let bda = mi[a_dofadr + i];
        if bda >= 0 {
            let bda = bda as usize;
            let n = mi[a_dofnum + i] as usize;
            let mut j = 0usize;
            while j < n {
                let dof = bda + j;
                let t = mi[a_jtype + mi[a_djnt + dof] as usize];
                if t == JNT_FREE {
                    // Translations move the axes of nothing; rotations follow below.
                    for k in 0..18usize {
                        d[o_cdd + 6 * dof + k] = 0.0;
                    }
                    cvel = add_dof_vel(d, o_cdof, o_qvel, dof, 3, cvel);
                    let r = dof + 3;
                    for k in 0..3usize {
                        let cd = cross_motion(cvel, ld6(d, o_cdof + 6 * (r + k)));
                        st6(d, o_cdd + 6 * (r + k), cd);
                    }
                    cvel = add_dof_vel(d, o_cdof, o_qvel, r, 3, cvel);
                    j += 6;
                } else if t == JNT_BALL {
                    // All three axes move with the velocity before this joint.
                    for k in 0..3usize {
                        let cd = cross_motion(cvel, ld6(d, o_cdof + 6 * (dof + k)));
                        st6(d, o_cdd + 6 * (dof + k), cd);
                    }
                    cvel = add_dof_vel(d, o_cdof, o_qvel, dof, 3, cvel);
                    j += 3;
                } else {
                    let cd = cross_motion(cvel, ld6(d, o_cdof + 6 * dof));
                    st6(d, o_cdd + 6 * dof, cd);
                    cvel = add_dof_vel(d, o_cdof, o_qvel, dof, 1, cvel);
                    j += 1;
                }
            }
        }
        st6(d, o_cvel + 6 * i, cvel);
    }
}

/// A ball joint's spring: `-k subQuat(q, qpos_spring)` on its 3 dofs.
#[cube]
fn ball_spring(mf: &Array<f32>, d: &mut Array<f32>, o_qpos: usize, f_qs: usize, o_out: usize, qa: usize, da: usize, k: f32) {
    let q = normalize4(ld4(d, o_qpos + qa));
    let dif = sub_quat(q, ld4(mf, f_qs + qa));
    d[o_out + da] = -k * dif.x;
    d[o_out + da + 1] = -k * dif.y;
    d[o_out + da + 2] = -k * dif.z;
}

/// `passive`: joint springs and dof dampers into `qfrc_passive`.
#[cube]
pub fn passive(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nv = hv(mi, h, H_NV);
    let njnt = hv(mi, h, H_NJNT);
    let o_qpos = dadr(mi, h, b, D_QPOS);
    let o_qvel = dadr(mi, h, b, D_QVEL);
    let o_out = dadr(mi, h, b, D_QFRC_PASSIVE);
    let a_jtype = hv(mi, h, H_JNT_TYPE);
    let a_jqadr = hv(mi, h, H_JNT_QPOSADR);
    let a_jdofadr = hv(mi, h, H_JNT_DOFADR);
    let f_stiff = hv(mi, h, H_JNT_STIFFNESS);
    let f_damp = hv(mi, h, H_DOF_DAMPING);
    let f_qs = hv(mi, h, H_QPOS_SPRING);
    for i in 0..nv {
        d[o_out + i] = 0.0;
    }
    if !disabled(mi, h, DISABLE_SPRING) {
        for j in 0..njnt {
            let k = mf[f_stiff + j];
            if k != 0.0 {
                let qa = mi[a_jqadr + j] as usize;
                let da = mi[a_jdofadr + j] as usize;
                let t = mi[a_jtype + j];
                if t == JNT_FREE {
                    for s in 0..3usize {
                        d[o_out + da + s] = -k * (d[o_qpos + qa + s] - mf[f_qs + qa + s]);
                    }
                    ball_spring(mf, d, o_qpos, f_qs, o_out, qa + 3, da + 3, k);
                } else if t == JNT_BALL {
                    ball_spring(mf, d, o_qpos, f_qs, o_out, qa, da, k);
                } else {
                    d[o_out + da] = -k * (d[o_qpos + qa] - mf[f_qs + qa]);
                }
            }
        }
    }
    if !disabled(mi, h, DISABLE_DAMPER) {
        for i in 0..nv {
            let bd = mf[f_damp + i];
            if bd != 0.0 {
                d[o_out + i] += -bd * d[o_qvel + i];
            }
        }
    }
}

/// `rne` without acceleration: `qfrc_bias` (Coriolis, centrifugal, gravity).
#[cube]
pub fn rne(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nbody = hv(mi, h, H_NBODY);
    let nv = hv(mi, h, H_NV);
    let o_qvel = dadr(mi, h, b, D_QVEL);
    let o_cvel = dadr(mi, h, b, D_CVEL);
    let o_cdof = dadr(mi, h, b, D_CDOF);
    let o_cdd = dadr(mi, h, b, D_CDOF_DOT);
    let o_cacc = dadr(mi, h, b, D_CACC);
    let o_cfrc = dadr(mi, h, b, D_CFRC_BODY);
    let o_cinert = dadr(mi, h, b, D_CINERT);
    let o_bias = dadr(mi, h, b, D_QFRC_BIAS);
    let a_parent = hv(mi, h, H_BODY_PARENTID);
    let a_dofnum = hv(mi, h, H_BODY_DOFNUM);
    let a_dofadr = hv(mi, h, H_BODY_DOFADR);
    let a_dbody = hv(mi, h, H_DOF_BODYID);
    let f_opt = hv(mi, h, H_OPT);

    st6(d, o_cacc, zero6());
    if !disabled(mi, h, DISABLE_GRAVITY) {
        for k in 0..3usize {
            d[o_cacc + 3 + k] = -mf[f_opt + 1 + k];
        }
    }
    for i in 1..nbody {
        let p = mi[a_parent + i] as usize;
        let mut acc = ld6(d, o_cacc + 6 * p);
        let bda = mi[a_dofadr + i];
        if bda >= 0 {
            let bda = bda as usize;
            acc = add_dof_vel(d, o_cdd, o_qvel, bda, mi[a_dofnum + i] as usize, acc);
        }
        st6(d, o_cacc + 6 * i, acc);
        let cvel = ld6(d, o_cvel + 6 * i);
        let f1 = mul_inert_vec(d, o_cinert + 10 * i, acc);
        let iv = mul_inert_vec(d, o_cinert + 10 * i, cvel);
        let f2 = cross_force(cvel, iv);
        st6(d, o_cfrc + 6 * i, add6(f1, f2));
    }
    st6(d, o_cfrc, zero6());
    let mut i = nbody - 1;
    while i >= 1 {
        let p = mi[a_parent + i] as usize;
        if p > 0 {
            for t in 0..6usize {
                d[o_cfrc + 6 * p + t] += d[o_cfrc + 6 * i + t];
            }
        }
        i -= 1;
    }
    for j in 0..nv {
        let bd = mi[a_dbody + j] as usize;
        d[o_bias + j] = dot6(ld6(d, o_cdof + 6 * j), ld6(d, o_cfrc + 6 * bd));
    }
}

/// `fwd_velocity`.
#[cube]
pub fn fwd_velocity(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    actuator_velocity(mi, mf, d, h, b);
    com_vel(mi, d, h, b);
    passive(mi, mf, d, h, b);
    rne(mi, mf, d, h, b);
    crate::constraint::reference_constraint(mi, d, h, b);
}

// ---- actuation, acceleration, integration ----------------------------------

/// `actuation`: `gain * ctrl + bias` (fixed/affine gain, none/affine bias),
/// ctrl clamped when ctrllimited and clampctrl on, force limits, `qfrc_actuator`.
#[cube]
pub fn actuation(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nu = hv(mi, h, H_NU);
    let nv = hv(mi, h, H_NV);
    let o_ctrl = dadr(mi, h, b, D_CTRL);
    let o_len = dadr(mi, h, b, D_ACT_LENGTH);
    let o_vel = dadr(mi, h, b, D_ACT_VELOCITY);
    let o_force = dadr(mi, h, b, D_ACT_FORCE);
    let o_qa = dadr(mi, h, b, D_QFRC_ACTUATOR);
    let a_trn = hv(mi, h, H_ACT_TRNID);
    let a_jdofadr = hv(mi, h, H_JNT_DOFADR);
    let a_gt = hv(mi, h, H_ACT_GAINTYPE);
    let a_bt = hv(mi, h, H_ACT_BIASTYPE);
    let a_cl = hv(mi, h, H_ACT_CTRLLIMITED);
    let a_fl = hv(mi, h, H_ACT_FORCELIMITED);
    let f_gear = hv(mi, h, H_ACT_GEAR);
    let f_gp = hv(mi, h, H_ACT_GAINPRM);
    let f_bp = hv(mi, h, H_ACT_BIASPRM);
    let f_cr = hv(mi, h, H_ACT_CTRLRANGE);
    let f_fr = hv(mi, h, H_ACT_FORCERANGE);
    for i in 0..nv {
        d[o_qa + i] = 0.0;
    }
    if nu == 0 || disabled(mi, h, DISABLE_ACTUATION) {
        for i in 0..nu {
            d[o_force + i] = 0.0;
        }
    } else {
        let clamp = !disabled(mi, h, DISABLE_CLAMPCTRL);
        for i in 0..nu {
            let mut c = d[o_ctrl + i];
            if clamp && mi[a_cl + i] != 0 {
                let lo = mf[f_cr + 2 * i];
                let hi = mf[f_cr + 2 * i + 1];
                if c < lo {
                    c = lo;
                }
                if c > hi {
                    c = hi;
                }
            }
            let len = d[o_len + i];
            let vel = d[o_vel + i];
            let mut gain = mf[f_gp + 3 * i];
            if mi[a_gt + i] == GAIN_AFFINE {
                gain = mf[f_gp + 3 * i] + mf[f_gp + 3 * i + 1] * len + mf[f_gp + 3 * i + 2] * vel;
            }
            let mut bias = 0.0f32;
            if mi[a_bt + i] == BIAS_AFFINE {
                bias = mf[f_bp + 3 * i] + mf[f_bp + 3 * i + 1] * len + mf[f_bp + 3 * i + 2] * vel;
            }
            let mut force = gain * c + bias;
            if mi[a_fl + i] != 0 {
                let lo = mf[f_fr + 2 * i];
                let hi = mf[f_fr + 2 * i + 1];
                if force < lo {
                    force = lo;
                }
                if force > hi {
                    force = hi;
                }
            }
            d[o_force + i] = force;
        }
        for i in 0..nu {
            let jid = mi[a_trn + i] as usize;
            let dof = mi[a_jdofadr + jid] as usize;
            d[o_qa + dof] += mf[f_gear + i] * d[o_force + i];
        }
    }
}

/// `fwd_acceleration`: `qfrc_smooth = passive - bias + applied + actuator`
/// (no body wrenches: `xfrc_applied` is not part of the device state),
/// `qacc_smooth = M^-1 qfrc_smooth`.
#[cube]
pub fn fwd_acceleration(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nv = hv(mi, h, H_NV);
    let o_pas = dadr(mi, h, b, D_QFRC_PASSIVE);
    let o_bias = dadr(mi, h, b, D_QFRC_BIAS);
    let o_app = dadr(mi, h, b, D_QFRC_APPLIED);
    let o_act = dadr(mi, h, b, D_QFRC_ACTUATOR);
    let o_sm = dadr(mi, h, b, D_QFRC_SMOOTH);
    let o_as = dadr(mi, h, b, D_QACC_SMOOTH);
    for i in 0..nv {
        let f = d[o_pas + i] - d[o_bias + i] + d[o_app + i] + d[o_act + i];
        d[o_sm + i] = f;
        d[o_as + i] = f;
    }
    solve_ld(mi, d, h, dadr(mi, h, b, D_QLD), dadr(mi, h, b, D_QLDIAGINV), o_as);
}

/// `forward` up to the constraint solver: every stage, then the start of
/// the solve (`solver_init`); `solver_iterate` and `solver_finish` end it.
#[cube]
pub fn forward_pre(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    fwd_position(mi, mf, d, h, b);
    fwd_velocity(mi, mf, d, h, b);
    actuation(mi, mf, d, h, b);
    fwd_acceleration(mi, d, h, b);
    crate::constraint::solver_init(mi, d, h, b);
}

/// `reset_data`: `qpos0`, zero velocity, controls, applied forces, `qacc`,
/// the warm start and time; mocap bodies at their model pose.
#[cube]
pub fn reset_world(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nq = hv(mi, h, H_NQ);
    let nv = hv(mi, h, H_NV);
    let nu = hv(mi, h, H_NU);
    let nbody = hv(mi, h, H_NBODY);
    let o_qpos = dadr(mi, h, b, D_QPOS);
    let o_qvel = dadr(mi, h, b, D_QVEL);
    let o_qacc = dadr(mi, h, b, D_QACC);
    let o_app = dadr(mi, h, b, D_QFRC_APPLIED);
    let o_ctrl = dadr(mi, h, b, D_CTRL);
    let o_mpos = dadr(mi, h, b, D_MOCAP_POS);
    let o_mquat = dadr(mi, h, b, D_MOCAP_QUAT);
    let f_qpos0 = hv(mi, h, H_QPOS0);
    let a_mocap = hv(mi, h, H_BODY_MOCAPID);
    let f_bpos = hv(mi, h, H_BODY_POS);
    let f_bquat = hv(mi, h, H_BODY_QUAT);
    d[dadr(mi, h, b, D_TIME)] = 0.0;
    for i in 0..nq {
        d[o_qpos + i] = mf[f_qpos0 + i];
    }
    let o_ws = dadr(mi, h, b, D_QACC_WARMSTART);
    for i in 0..nv {
        d[o_qvel + i] = 0.0;
        d[o_qacc + i] = 0.0;
        d[o_app + i] = 0.0;
        d[o_ws + i] = 0.0;
    }
    for i in 0..nu {
        d[o_ctrl + i] = 0.0;
    }
    for i in 0..nbody {
        let id = mi[a_mocap + i];
        if id >= 0 {
            let k = id as usize;
            st3(d, o_mpos + 3 * k, ld3(mf, f_bpos + 3 * i));
            st4(d, o_mquat + 4 * k, ld4(mf, f_bquat + 4 * i));
        }
    }
}

// ---- checks ----------------------------------------------------------------

/// MuJoCo's `mju_isBad` in f32: NaN, or beyond `MAX_VAL` (infinities too).
#[cube]
pub(crate) fn is_bad(x: f32) -> bool {
    f32::is_nan(x) || x > MAX_VAL_F32 || x < -MAX_VAL_F32
}

/// Index of the first bad entry of `d[o..o + n]`, or `n` when none.
#[cube]
fn first_bad(d: &Array<f32>, o: usize, n: usize) -> usize {
    let mut found = n;
    let mut i = 0usize;
    while i < n {
        if is_bad(d[o + i]) {
            found = i;
            i = n;
        } else {
            i += 1;
        }
    }
    found
}

/// Checks one state field (`field`: a `FIELD_*` code) as `mj_checkPos`,
/// `mj_checkVel`, `mj_checkAcc` do: on the first bad value, records it
/// (field, index, value, time) in world `w`'s record list and resets the
/// world unless autoreset is disabled. Returns whether it was bad.
#[cube]
pub(crate) fn check(
    mi: &Array<i32>,
    mf: &Array<f32>,
    d: &mut Array<f32>,
    rec: &mut Array<f32>,
    cnt: &mut Array<u32>,
    h: usize,
    b: usize,
    w: usize,
    cap: usize,
    field: u32,
) -> bool {
    let mut o = dadr(mi, h, b, D_QPOS);
    let mut n = hv(mi, h, H_NQ);
    if field == FIELD_QVEL {
        o = dadr(mi, h, b, D_QVEL);
        n = hv(mi, h, H_NV);
    } else if field == FIELD_QACC {
        o = dadr(mi, h, b, D_QACC);
        n = hv(mi, h, H_NV);
    }
    let i = first_bad(d, o, n);
    let bad = i < n;
    if bad {
        let c = cnt[CNT * w + CNT_FOUND] as usize;
        if c < cap {
            let r = 4 * (w * cap + c);
            rec[r] = field as f32;
            rec[r + 1] = i as f32;
            rec[r + 2] = d[o + i];
            rec[r + 3] = d[dadr(mi, h, b, D_TIME)];
        }
        cnt[CNT * w + CNT_FOUND] = cnt[CNT * w + CNT_FOUND] + 1;
        if mi[h + H_AUTORESET] != 0 {
            reset_world(mi, mf, d, h, b);
        }
    }
    bad
}

/// `mj_checkPos` then `mj_checkVel`.
#[cube]
pub(crate) fn check_state(
    mi: &Array<i32>,
    mf: &Array<f32>,
    d: &mut Array<f32>,
    rec: &mut Array<f32>,
    cnt: &mut Array<u32>,
    h: usize,
    b: usize,
    w: usize,
    cap: usize,
) {
    check(mi, mf, d, rec, cnt, h, b, w, cap, FIELD_QPOS);
    check(mi, mf, d, rec, cnt, h, b, w, cap, FIELD_QVEL);
}

// ---- kernels ---------------------------------------------------------------

/// Per-world counters in `cnt` (`CNT` u32 per world): instabilities found
/// in the call, steps completed, whether the world redoes its step's
/// `forward` (a bad `qacc` reset it), whether its solve is still running.
pub const CNT: usize = 4;
pub const CNT_FOUND: usize = 0;
pub const CNT_STEPS: usize = 1;
pub const CNT_REDO: usize = 2;
pub const CNT_PENDING: usize = 3;

/// Kernel modes: a step's first pass (controls, checks), its redo pass
/// (worlds whose `qacc` was bad run `forward` again), a plain `forward`,
/// and the `forward` of RK4's stages 1, 2, 3 (RK4 worlds only; the others
/// return at once).
pub const MODE_STEP: u32 = 0;
pub const MODE_REDO: u32 = 1;
pub const MODE_FORWARD: u32 = 2;
pub const MODE_RK1: u32 = 3;
pub const MODE_RK2: u32 = 4;
pub const MODE_RK3: u32 = 5;

/// Whether world `w` (of the model whose header starts at `h`) takes part
/// in a launch of `mode`.
#[cube]
fn runs(mi: &Array<i32>, cnt: &Array<u32>, h: usize, w: usize, mode: u32) -> bool {
    let mut r = true;
    if mode == MODE_REDO {
        r = cnt[CNT * w + CNT_REDO] != 0;
    } else if mode >= MODE_RK1 {
        r = mi[h + H_INTEGRATOR] == INT_RK4;
    }
    r
}

/// The first part of a step of every world (one thread per world): in
/// `MODE_STEP`, the controls of step `k` of a control sequence when
/// `use_seq` is 1 (per-step length `seq_len`), `mj_checkPos` /
/// `mj_checkVel`; then `forward` up to the start of the solve (in the
/// `MODE_RK*` passes, that alone, at the stage's state). `first`
/// zeroes the call's counters. Instabilities go to `rec` (`cap` records of
/// 4 numbers per world for the whole call).
///
/// World table `wt`: per world, its model's header offset in `mi`, its
/// slab's offset in `d` and its control offset in flat control arrays.
#[cube(launch)]
pub fn pre_kernel(
    mi: &Array<i32>,
    mf: &Array<f32>,
    wt: &Array<u32>,
    d: &mut Array<f32>,
    seq: &Array<f32>,
    rec: &mut Array<f32>,
    cnt: &mut Array<u32>,
    nworld: u32,
    k: u32,
    seq_len: u32,
    use_seq: u32,
    mode: u32,
    first: u32,
    cap: u32,
) {
    let w = ABSOLUTE_POS;
    if w < nworld as usize {
        let h = wt[3 * w] as usize;
        let b = wt[3 * w + 1] as usize;
        let co = wt[3 * w + 2] as usize;
        if first != 0 {
            cnt[CNT * w + CNT_FOUND] = 0;
            cnt[CNT * w + CNT_STEPS] = 0;
            cnt[CNT * w + CNT_REDO] = 0;
        }
        if runs(mi, cnt, h, w, mode) {
            if mode == MODE_STEP {
                if use_seq != 0 {
                    let nu = hv(mi, h, H_NU);
                    let o_ctrl = dadr(mi, h, b, D_CTRL);
                    let at = (k * seq_len) as usize + co;
                    for i in 0..nu {
                        d[o_ctrl + i] = seq[at + i];
                    }
                }
                check_state(mi, mf, d, rec, cnt, h, b, w, cap as usize);
            }
            forward_pre(mi, mf, d, h, b);
        }
    }
}

/// Up to `n` iterations of every taking-part world's constraint solve;
/// `cnt[CNT_PENDING]` says whether it is still running.
#[cube(launch)]
pub fn solve_kernel(
    mi: &Array<i32>,
    mf: &Array<f32>,
    wt: &Array<u32>,
    d: &mut Array<f32>,
    cnt: &mut Array<u32>,
    nworld: u32,
    n: u32,
    mode: u32,
) {
    let w = ABSOLUTE_POS;
    if w < nworld as usize {
        let h = wt[3 * w] as usize;
        let b = wt[3 * w + 1] as usize;
        let mut pending: u32 = 0;
        if runs(mi, cnt, h, w, mode) {
            crate::constraint::solver_iterate(mi, mf, d, h, b, n);
            if d[dadr(mi, h, b, D_NEFC) + N_DONE] == 0.0 {
                pending = 1;
            }
        }
        cnt[CNT * w + CNT_PENDING] = pending;
    }
}

/// The end of a step: `qfrc_constraint`; in `MODE_STEP` `mj_checkAcc`
/// (a bad `qacc` resets the world, unless autoreset is off, and marks it to
/// redo `forward` in the `MODE_REDO` pass, which then integrates); the warm
/// start of the next solve; the integrator (for RK4, its start: the
/// `MODE_RK*` passes run its stages, and `MODE_RK3`'s post ends the step).
/// With `final_check` (on the call's last pass) the state left is checked
/// as the next step would check it. In `MODE_FORWARD`, `qfrc_constraint`
/// only.
#[cube(launch)]
pub fn post_kernel(
    mi: &Array<i32>,
    mf: &Array<f32>,
    wt: &Array<u32>,
    d: &mut Array<f32>,
    rec: &mut Array<f32>,
    cnt: &mut Array<u32>,
    nworld: u32,
    mode: u32,
    final_check: u32,
    cap: u32,
) {
    let w = ABSOLUTE_POS;
    if w < nworld as usize {
        let h = wt[3 * w] as usize;
        let b = wt[3 * w + 1] as usize;
        let cap = cap as usize;
        if runs(mi, cnt, h, w, mode) {
            crate::constraint::solver_finish(mi, d, h, b);
            let rk = mi[h + H_INTEGRATOR] == INT_RK4;
            if mode >= MODE_RK1 {
                rk_stage_end(mi, mf, d, h, b, (mode - MODE_RK1 + 1) as usize);
                if mode == MODE_RK3 {
                    cnt[CNT * w + CNT_STEPS] = cnt[CNT * w + CNT_STEPS] + 1;
                }
            } else {
                let mut advance = mode != MODE_FORWARD;
                if mode == MODE_STEP {
                    if check(mi, mf, d, rec, cnt, h, b, w, cap, FIELD_QACC) {
                        cnt[CNT * w + CNT_REDO] = 1;
                        advance = false;
                    }
                } else {
                    cnt[CNT * w + CNT_REDO] = 0;
                }
                if advance {
                    let nv = hv(mi, h, H_NV);
                    let o_qacc = dadr(mi, h, b, D_QACC);
                    let o_ws = dadr(mi, h, b, D_QACC_WARMSTART);
                    for i in 0..nv {
                        d[o_ws + i] = d[o_qacc + i];
                    }
                    integrate(mi, mf, d, h, b);
                    // An RK4 step is complete after its third stage.
                    if !rk {
                        cnt[CNT * w + CNT_STEPS] = cnt[CNT * w + CNT_STEPS] + 1;
                    }
                }
            }
        }
        if final_check != 0 {
            check_state(mi, mf, d, rec, cnt, h, b, w, cap);
        }
    }
}

/// `kinematics`, `com_pos`, `com_vel` of every world's current state.
#[cube(launch)]
pub fn kinematics_kernel(mi: &Array<i32>, mf: &Array<f32>, wt: &Array<u32>, d: &mut Array<f32>, nworld: u32) {
    let w = ABSOLUTE_POS;
    if w < nworld as usize {
        let h = wt[3 * w] as usize;
        let b = wt[3 * w + 1] as usize;
        kinematics(mi, mf, d, h, b);
        com_pos(mi, mf, d, h, b);
        com_vel(mi, d, h, b);
    }
}

/// Resets the `n` worlds listed in `worlds`.
#[cube(launch)]
pub fn reset_kernel(mi: &Array<i32>, mf: &Array<f32>, wt: &Array<u32>, d: &mut Array<f32>, worlds: &Array<u32>, n: u32) {
    let k = ABSOLUTE_POS;
    if k < n as usize {
        let w = worlds[k] as usize;
        reset_world(mi, mf, d, wt[3 * w] as usize, wt[3 * w + 1] as usize);
    }
}

/// `d[idx[k]] = vals[k]` for `k < n` (writes of chosen worlds' fields).
#[cube(launch)]
pub fn scatter_kernel(d: &mut Array<f32>, idx: &Array<u32>, vals: &Array<f32>, n: u32) {
    let k = ABSOLUTE_POS;
    if k < n as usize {
        let at = idx[k] as usize;
        d[at] = vals[k];
    }
}

/// Copies one field of every world into `out` in the batch layout: per
/// world, `tab[3 w..3 w + 3]` = (source in `d`, destination in `out`, count).
#[cube(launch)]
pub fn gather_kernel(d: &Array<f32>, tab: &Array<u32>, out: &mut Array<f32>, nworld: u32) {
    let w = ABSOLUTE_POS;
    if w < nworld as usize {
        let src = tab[3 * w] as usize;
        let dst = tab[3 * w + 1] as usize;
        let n = tab[3 * w + 2] as usize;
        for k in 0..n {
            out[dst + k] = d[src + k];
        }
    }
}
