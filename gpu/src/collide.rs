//! Collision on the device: geom frames and the narrow phase of every
//! candidate pair into a world's fixed contact slots (`layout::CON_*`).
//!
//! The model's collision block (`layout::H_COL` points at it in `mi`) holds
//! what the kernels need, at offsets `C_*` relative to the block: the
//! candidate pairs of `m.collision` in the CPU's order with a pair-type code
//! and condim, their mixed parameters (`override` applied), and the geoms'
//! bodies, types, sizes, bounding radii and local frames. Everything fixed
//! when the model compiles is computed here on the host; the device only
//! runs the per-step geometry.
//!
//! Stage for stage with `mxt-sim` (`kinematics`' geom part,
//! `collision.rs::collide_candidate`, `narrow.rs`, `capsule_box.rs`,
//! `boxbox.rs`): same tests, same order of operations, in f32. One thread
//! walks its world's candidates in order and appends their contacts, so the
//! contacts land in the slots the CPU's list gives them, without atomics.
//!
//! A collider writes its contacts (at most [`PRE_MAX`]) to a small local
//! list, which one loop then turns into contact records; the sphere-sphere
//! and sphere-box colliders, which capsules reuse, are each inlined once and
//! fed a list of queries. Keeping every collider a single copy keeps the
//! kernel (compiled at its first launch) small.

// A cube variable must be initialised where it is declared, so variables that
// every branch sets start at placeholder values. Negated comparisons (`!(dist
// > margin)`) are the CPU's early returns turned around: they keep its NaN
// behaviour.
#![allow(
    unused_assignments,
    clippy::too_many_arguments,
    clippy::manual_range_contains,
    clippy::collapsible_else_if,
    clippy::neg_cmp_op_on_partial_ord
)]

use cubecl::prelude::*;
use mxt_scene::scene::GeomType;
use mxt_sim::collision::{CollisionMode, CollisionTable};
use mxt_sim::constraint::collision_options;
use mxt_sim::Model;

use crate::kernel::{add3, cross3, dadr, hv, kinematics, ld3, ld4, mat_vec, mul_quat, norm3, quat2mat, scale3, st3, sub3, v3, V3};
use crate::layout::*;

// ---- the collision block: integers at `mi[H_COL + C_*]` ----
/// Number of candidates tested each step (0 when contacts are disabled).
pub const C_NCAND: usize = 0;
/// Offset in `mi` of the candidates: [`CAND_STRIDE`] integers each
/// (`CAND_GEOM1`, `CAND_GEOM2`, `CAND_TYPE`, `CAND_CONDIM`).
pub const C_CAND: usize = 1;
/// Offset in `mf` of the candidates' parameters: [`PRM_STRIDE`] reals each (`P_*`).
pub const C_PRM: usize = 2;
/// Offset in `mi` of `geom_type` (MuJoCo's `mjtGeom` codes, `GEOM_*`).
pub const C_GEOM_TYPE: usize = 3;
/// Offset in `mi` of `geom_bodyid`.
pub const C_GEOM_BODY: usize = 4;
/// Offsets in `mf` of `geom_size` (3 per geom), `geom_rbound`, `geom_pos` (3), `geom_quat` (4).
pub const C_GEOM_SIZE: usize = 5;
pub const C_GEOM_RBOUND: usize = 6;
pub const C_GEOM_POS: usize = 7;
pub const C_GEOM_QUAT: usize = 8;
/// Integers in the block itself.
pub const C_LEN: usize = 9;

// ---- one candidate's integers ----
/// Geoms in collider order (lower type rank first), as the CPU's `Candidate::geom`.
pub const CAND_GEOM1: usize = 0;
pub const CAND_GEOM2: usize = 1;
/// The pair-type code (`PT_*`).
pub const CAND_TYPE: usize = 2;
pub const CAND_CONDIM: usize = 3;
pub const CAND_STRIDE: usize = 4;

// ---- one candidate's reals ----
pub const P_FRICTION: usize = 0;
pub const P_SOLREF: usize = 5;
pub const P_SOLREFFRICTION: usize = 7;
pub const P_SOLIMP: usize = 9;
/// `includemargin` (the pair's margin, or `o_margin` under `override`).
pub const P_MARGIN: usize = 14;
pub const P_GAP: usize = 15;
pub const PRM_STRIDE: usize = 16;

// ---- pair types (collider order) ----
pub const PT_PLANE_SPHERE: i32 = 0;
pub const PT_PLANE_CAPSULE: i32 = 1;
pub const PT_PLANE_BOX: i32 = 2;
pub const PT_SPHERE_SPHERE: i32 = 3;
pub const PT_SPHERE_CAPSULE: i32 = 4;
pub const PT_CAPSULE_CAPSULE: i32 = 5;
pub const PT_SPHERE_BOX: i32 = 6;
pub const PT_CAPSULE_BOX: i32 = 7;
pub const PT_BOX_BOX: i32 = 8;

// ---- geom types (`mjtGeom`) ----
pub const GEOM_PLANE: i32 = 0;
pub const GEOM_SPHERE: i32 = 2;
pub const GEOM_CAPSULE: i32 = 3;
pub const GEOM_ELLIPSOID: i32 = 4;
pub const GEOM_CYLINDER: i32 = 5;
pub const GEOM_BOX: i32 = 6;

/// Most contacts of one pair (box-box), as `narrow::MAX_PAIR_CONTACTS`.
pub const PRE_MAX: u32 = 8;
/// One pre-contact in the local list: dist, pos (3), normal (3), tangent
/// (3), whether the tangent is set (1 or 0).
const PRE_STRIDE: usize = 11;
/// Numbers of one sphere query (centre and radius of two spheres).
const Q_STRIDE: usize = 8;

const MINVAL: f32 = MINVAL_F32;
/// `boxbox::FACE_PREFERENCE`.
const FACE_PREFERENCE: f32 = 0.05;

// Degeneracy tests in f32. The CPU's thresholds (`MINVAL`, 1e-8) sit far
// above f64 rounding and far below f32 rounding: frames computed in f32
// carry errors of a few 1e-7, so exactly parallel axes come out at angles
// of about 1e-7 and pass the CPU's tests as not parallel (a box resting
// flat on a box then got an edge-edge contact along the normalised rounding
// noise of a parallel edge pair; a capsule standing upright on a plane
// would take its frame's tangent from rounding noise, not orthogonal to a
// tilted plane's normal). These sit about ten times above
// f32 rounding; they decide differently from the CPU's only within about
// 1e-5 rad of the degenerate case (1e-3 rad for the two capsule tests).
/// `|a x b|` of unit axes below it: parallel (box-box edge axes; `MINVAL` on the CPU).
const PARALLEL: f32 = 1e-5;
/// `1 - (a1.a2)^2` below it: parallel capsules (1e-8 on the CPU).
const PARALLEL_CAPSULES: f32 = 1e-6;
/// Capsule-box: the edge system's determinant below this fraction of its
/// scale (`ma mc`): capsule and edge parallel (`|det| < MINVAL` on the CPU).
const PARALLEL_EDGE: f32 = 2e-6;
/// A projection of a unit axis shorter than this has no direction (the
/// capsule's axis on the plane: `mju_normalize3`'s `MINVAL` on the CPU).
const NO_DIRECTION: f32 = 1e-5;
/// Box-box prefers faces to edges by 5% of the overlap; boxes just touching
/// have overlaps near 0, where the 5% is below f32 rounding (about `1e-7 L`
/// for coordinates of magnitude `L`): an edge must also win by `NOISE L`.
const NOISE: f32 = 1e-6;

/// The length scale of two geoms for [`NOISE`]: their sizes and how far
/// from the origin they are.
#[cube]
fn noise_scale(p1: V3, s1: V3, p2: V3, s2: V3) -> f32 {
    let far = f32::max(f32::max(f32::abs(p1.x), f32::abs(p1.y)), f32::abs(p1.z))
        + f32::max(f32::max(f32::abs(p2.x), f32::abs(p2.y)), f32::abs(p2.z));
    NOISE * (s1.x + s1.y + s1.z + s2.x + s2.y + s2.z + far)
}

/// The pair-type code of two geom types in collider order, if the device
/// has its collider.
pub fn pair_type(a: GeomType, b: GeomType) -> Option<i32> {
    use GeomType::*;
    Some(match (a, b) {
        (Plane, Sphere) => PT_PLANE_SPHERE,
        (Plane, Capsule) => PT_PLANE_CAPSULE,
        (Plane, Box) => PT_PLANE_BOX,
        (Sphere, Sphere) => PT_SPHERE_SPHERE,
        (Sphere, Capsule) => PT_SPHERE_CAPSULE,
        (Capsule, Capsule) => PT_CAPSULE_CAPSULE,
        (Sphere, Box) => PT_SPHERE_BOX,
        (Capsule, Box) => PT_CAPSULE_BOX,
        (Box, Box) => PT_BOX_BOX,
        _ => return None,
    })
}

fn geom_code(t: GeomType) -> i32 {
    match t {
        GeomType::Plane => GEOM_PLANE,
        GeomType::Sphere => GEOM_SPHERE,
        GeomType::Capsule => GEOM_CAPSULE,
        GeomType::Ellipsoid => GEOM_ELLIPSOID,
        GeomType::Cylinder => GEOM_CYLINDER,
        GeomType::Box => GEOM_BOX,
    }
}

/// Whether `fwd_collision` looks for contacts at all in `m`.
pub fn contacts_enabled(m: &Model) -> bool {
    collision_options(m).contact
}

/// Why the device cannot collide `m`'s candidates, if it cannot: a model in
/// broadphase mode, or a candidate pair whose type has no device collider
/// (naming the first such pair). Only meaningful when contacts are enabled.
pub fn unsupported_pairs(m: &Model) -> Option<String> {
    if m.collision.mode() == CollisionMode::Broadphase {
        return Some(format!("broadphase-mode collision ({} candidate pairs; the GPU takes list mode only)", m.collision.ncandidates()));
    }
    for c in m.collision.candidates() {
        let [a, b] = c.geom;
        let (ta, tb) = (m.geom_type[a], m.geom_type[b]);
        if pair_type(ta, tb).is_none() {
            let name = |g: usize| if m.names_geom[g].is_empty() { format!("#{g}") } else { format!("'{}'", m.names_geom[g]) };
            return Some(format!(
                "{}-{} contacts (geoms {} and {}; the GPU has no collider for them yet)",
                ta.keyword(),
                tb.keyword(),
                name(a),
                name(b)
            ));
        }
    }
    None
}

/// Appends the collision block of `m` to the store and returns its offset
/// in `mi`. The candidates are those of `m.collision` in its order (none
/// when contacts are disabled); `from_models` has checked that each has a
/// device collider.
pub fn push_block(store: &mut Store, m: &Model) -> i32 {
    let opt = collision_options(m);
    let cands = if opt.contact { m.collision.candidates() } else { &[] };
    let mut ci = Vec::with_capacity(CAND_STRIDE * cands.len());
    let mut cf = Vec::with_capacity(PRM_STRIDE * cands.len());
    for c in cands {
        let [a, b] = c.geom;
        let mut p = CollisionTable::params(m, c);
        // `collide_candidate`'s override of the mixed parameters.
        if let Some(o) = &opt.override_ {
            p.margin = o.margin;
            p.friction = o.friction;
            p.solref = o.solref;
            p.solreffriction = o.solref;
            p.solimp = o.solimp;
        }
        let code = pair_type(m.geom_type[a], m.geom_type[b]).unwrap_or(-1);
        ci.extend([a as i32, b as i32, code, p.condim as i32]);
        cf.extend(p.friction);
        cf.extend(p.solref);
        cf.extend(p.solreffriction);
        cf.extend(p.solimp);
        cf.extend([p.margin, p.gap]);
    }
    let mut blk = [0i32; C_LEN];
    blk[C_NCAND] = cands.len() as i32;
    blk[C_CAND] = store.ints(ci);
    blk[C_PRM] = store.reals(cf);
    blk[C_GEOM_TYPE] = store.ints(m.geom_type.iter().map(|&t| geom_code(t)));
    blk[C_GEOM_BODY] = store.ints(m.geom_bodyid.iter().map(|&b| b as i32));
    blk[C_GEOM_SIZE] = store.reals(m.geom_size.iter().copied());
    blk[C_GEOM_RBOUND] = store.reals(m.geom_rbound.iter().copied());
    blk[C_GEOM_POS] = store.reals(m.geom_pos.iter().copied());
    blk[C_GEOM_QUAT] = store.reals(m.geom_quat.iter().copied());
    store.ints(blk)
}

// ---- small helpers ---------------------------------------------------------

#[cube]
pub fn dot3(a: V3, b: V3) -> f32 {
    a.x * b.x + a.y * b.y + a.z * b.z
}

/// `a + b * s` (`add_scaled`).
#[cube]
fn add_scaled(a: V3, b: V3, s: f32) -> V3 {
    V3 { x: a.x + b.x * s, y: a.y + b.y * s, z: a.z + b.z * s }
}

/// `mju_normalize3`: the x axis below `MINVAL`.
#[cube]
fn normalize(v: V3) -> V3 {
    let n = norm3(v);
    let mut r = v3(1.0, 0.0, 0.0);
    if !(n < MINVAL) {
        let inv = 1.0 / n;
        r = scale3(v, inv);
    }
    r
}

/// `m' * v` for the row-major 3x3 matrix at `a[i..i + 9]` (`mju_mulMatTVec3`).
#[cube]
fn mat_t_vec(a: &Array<f32>, i: usize, v: V3) -> V3 {
    V3 {
        x: a[i] * v.x + a[i + 3] * v.y + a[i + 6] * v.z,
        y: a[i + 1] * v.x + a[i + 4] * v.y + a[i + 7] * v.z,
        z: a[i + 2] * v.x + a[i + 5] * v.y + a[i + 8] * v.z,
    }
}

/// Column `k` of the matrix at `a[i..i + 9]` (a frame's k-th axis).
#[cube]
fn colm(a: &Array<f32>, i: usize, k: usize) -> V3 {
    V3 { x: a[i + k], y: a[i + 3 + k], z: a[i + 6 + k] }
}

/// Component `k` of `v`.
#[cube]
fn comp(v: V3, k: usize) -> f32 {
    let mut r = v.z;
    if k == 0 {
        r = v.x;
    } else if k == 1 {
        r = v.y;
    }
    r
}

/// `v` with component `k` set to `x`.
#[cube]
fn with_comp(v: V3, k: usize, x: f32) -> V3 {
    let mut r = v;
    if k == 0 {
        r.x = x;
    } else if k == 1 {
        r.y = x;
    } else {
        r.z = x;
    }
    r
}

/// Rust's `f64::clamp` on numbers (NaN stays NaN).
#[cube]
fn clampf(x: f32, lo: f32, hi: f32) -> f32 {
    let mut r = x;
    if x < lo {
        r = lo;
    } else if x > hi {
        r = hi;
    }
    r
}

/// `num / den` for `den >= 0`, 1e30 (larger than anything it is compared
/// with) for `den == 0`: the CPU divides by
/// zero on purpose (axes the capsule does not move along) and relies on
/// IEEE infinities, which shader compilers need not keep.
#[cube]
fn over(num: f32, den: f32) -> f32 {
    // (A literal: a host constant would make `r` a compile-time value.)
    let mut r = 1e30f32;
    if den > 0.0 {
        r = num / den;
    }
    r
}

/// Rust's `f64::min` on numbers.
#[cube]
fn minf(a: f32, b: f32) -> f32 {
    let mut r = a;
    if b < a {
        r = b;
    }
    r
}

/// `ld3` of a local array.
#[cube]
fn get3(a: &Array<f32>, i: usize) -> V3 {
    V3 { x: a[i], y: a[i + 1], z: a[i + 2] }
}

#[cube]
fn set3(a: &mut Array<f32>, i: usize, v: V3) {
    a[i] = v.x;
    a[i + 1] = v.y;
    a[i + 2] = v.z;
}

/// Appends a pre-contact to the local list (`PreContacts::push`: never
/// beyond [`PRE_MAX`]); returns the new length.
#[cube]
fn push_pre(pre: &mut Array<f32>, n: u32, dist: f32, pos: V3, normal: V3, has_t: f32, t: V3) -> u32 {
    let mut r = n;
    if n < PRE_MAX {
        let p = PRE_STRIDE * n as usize;
        pre[p] = dist;
        set3(pre, p + 1, pos);
        set3(pre, p + 4, normal);
        set3(pre, p + 7, t);
        pre[p + 10] = has_t;
        r = n + 1;
    }
    r
}

#[cube]
fn push_pre_n(pre: &mut Array<f32>, n: u32, dist: f32, pos: V3, normal: V3) -> u32 {
    push_pre(pre, n, dist, pos, normal, 0.0, v3(0.0, 0.0, 0.0))
}

// ---- geom frames -----------------------------------------------------------

/// The geom part of `kinematics`: `geom_xpos = xmat p + xpos`, `geom_xmat =
/// quat2mat(xquat * geom_quat)` of each geom's body (after [`kinematics`]).
#[cube]
pub fn geom_frames(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let ngeom = hv(mi, h, H_NGEOM);
    let col = hv(mi, h, H_COL);
    let a_body = mi[col + C_GEOM_BODY] as usize;
    let f_pos = mi[col + C_GEOM_POS] as usize;
    let f_quat = mi[col + C_GEOM_QUAT] as usize;
    let o_xpos = dadr(mi, h, b, D_XPOS);
    let o_xquat = dadr(mi, h, b, D_XQUAT);
    let o_xmat = dadr(mi, h, b, D_XMAT);
    let o_gpos = dadr(mi, h, b, D_GEOM_XPOS);
    let o_gmat = dadr(mi, h, b, D_GEOM_XMAT);
    for g in 0..ngeom {
        let bd = mi[a_body + g] as usize;
        let xp = add3(mat_vec(d, o_xmat + 9 * bd, ld3(mf, f_pos + 3 * g)), ld3(d, o_xpos + 3 * bd));
        st3(d, o_gpos + 3 * g, xp);
        let q = mul_quat(ld4(d, o_xquat + 4 * bd), ld4(mf, f_quat + 4 * g));
        quat2mat(d, o_gmat + 9 * g, q);
    }
}

// ---- colliders -------------------------------------------------------------
// Geom poses are read in place: position `p*`, rotation matrix at `d[m*..]`.

/// `sphere_sphere`: normal along the centre line, x when the centres coincide.
#[cube]
fn sphere_sphere(c1: V3, r1: f32, c2: V3, r2: f32, margin: f32, pre: &mut Array<f32>, n: u32) -> u32 {
    let dv = sub3(c2, c1);
    let len = norm3(dv);
    let dist = len - r1 - r2;
    let mut r = n;
    if !(dist > margin) {
        let mut nrm = v3(1.0, 0.0, 0.0);
        if !(len < MINVAL) {
            nrm = scale3(dv, 1.0 / len);
        }
        r = push_pre_n(pre, n, dist, add_scaled(c1, nrm, r1 + dist / 2.0), nrm);
    }
    r
}

/// `plane_sphere`: the plane's normal is its z axis.
#[cube]
fn plane_sphere(d: &Array<f32>, p1: V3, m1: usize, p2: V3, r: f32, margin: f32, pre: &mut Array<f32>) -> u32 {
    let nrm = colm(d, m1, 2);
    let dist = dot3(nrm, sub3(p2, p1)) - r;
    let mut k: u32 = 0;
    if !(dist > margin) {
        k = push_pre_n(pre, 0, dist, add_scaled(p2, nrm, -(r + dist / 2.0)), nrm);
    }
    k
}

/// `plane_capsule`: one contact per end sphere, the +axis end first, with
/// the capsule axis projected on the plane as the first tangent.
#[cube]
fn plane_capsule(d: &Array<f32>, p1: V3, m1: usize, p2: V3, m2: usize, size: V3, margin: f32, pre: &mut Array<f32>) -> u32 {
    let nrm = colm(d, m1, 2);
    let axis = colm(d, m2, 2);
    let proj = add_scaled(axis, nrm, -dot3(nrm, axis));
    let mut tangent = v3(1.0, 0.0, 0.0);
    if !(norm3(proj) < NO_DIRECTION) {
        tangent = normalize(proj);
    }
    let r = size.x;
    let half = size.y;
    let mut k: u32 = 0;
    for e in 0..2u32 {
        let mut sign = 1.0f32;
        if e == 1 {
            sign = -1.0;
        }
        let end = add_scaled(p2, axis, sign * half);
        let dist = dot3(nrm, sub3(end, p1)) - r;
        if dist <= margin {
            k = push_pre(pre, k, dist, add_scaled(end, nrm, -(r + dist / 2.0)), nrm, 1.0, tangent);
        }
    }
    k
}

/// `plane_box`: the corners on the plane's side of the box centre, x fastest,
/// at most four.
#[cube]
fn plane_box(d: &Array<f32>, p1: V3, m1: usize, p2: V3, m2: usize, size: V3, margin: f32, pre: &mut Array<f32>) -> u32 {
    let nrm = colm(d, m1, 2);
    let dist = dot3(nrm, sub3(p2, p1));
    let mut found: u32 = 0;
    for i in 0..8u32 {
        // The CPU stops at the fourth corner.
        if found < 4 {
            let mut local = v3(-size.x, -size.y, -size.z);
            if (i & 1) != 0 {
                local.x = size.x;
            }
            if (i & 2) != 0 {
                local.y = size.y;
            }
            if (i & 4) != 0 {
                local.z = size.z;
            }
            let corner = mat_vec(d, m2, local);
            let ldist = dot3(nrm, corner);
            if !(dist + ldist > margin || ldist > 0.0) {
                let cdist = dist + ldist;
                found = push_pre_n(pre, found, cdist, add_scaled(add3(corner, p2), nrm, -cdist / 2.0), nrm);
            }
        }
    }
    found
}

/// Writes sphere query `k` (two spheres) to `q`.
#[cube]
fn set_query(q: &mut Array<f32>, k: usize, c1: V3, r1: f32, c2: V3, r2: f32) {
    let o = Q_STRIDE * k;
    set3(q, o, c1);
    q[o + 3] = r1;
    set3(q, o + 4, c2);
    q[o + 7] = r2;
}

/// `sphere_capsule`'s query: the sphere against the closest point of the segment.
#[cube]
fn sphere_capsule_query(d: &Array<f32>, p1: V3, r: f32, p2: V3, m2: usize, size: V3, q: &mut Array<f32>) {
    let axis = colm(d, m2, 2);
    let t = clampf(dot3(sub3(p1, p2), axis), -size.y, size.y);
    set_query(q, 0, p1, r, add_scaled(p2, axis, t), size.x);
}

/// `capsule_capsule`'s queries: the closest points of the segments, or, for
/// parallel axes, the two ends of their overlap.
#[cube]
fn capsule_capsule_query(d: &Array<f32>, p1: V3, m1: usize, s1: V3, p2: V3, m2: usize, s2: V3, q: &mut Array<f32>) -> u32 {
    let a1 = colm(d, m1, 2);
    let a2 = colm(d, m2, 2);
    let h1 = s1.y;
    let h2 = s2.y;
    let dv = sub3(p1, p2);
    let b = dot3(a1, a2);
    let e1 = dot3(a1, dv);
    let e2 = dot3(a2, dv);
    let den = 1.0 - b * b;
    let mut nq: u32 = 1;
    if den < PARALLEL_CAPSULES {
        let s = -e1;
        let reach = h2 * f32::abs(b);
        let mut sg = 1.0f32;
        if !(b >= 0.0) {
            sg = -1.0;
        }
        for kk in 0..2u32 {
            let lower = kk == 0;
            let mut proj = s + reach;
            let mut lim = h1;
            let mut send = sg * h2;
            if lower {
                proj = s - reach;
                lim = -h1;
                send = -sg * h2;
            }
            let mut inner = proj < lim;
            if lower {
                inner = proj > lim;
            }
            let mut q1 = v3(0.0, 0.0, 0.0);
            let mut q2 = v3(0.0, 0.0, 0.0);
            if inner {
                q2 = add_scaled(p2, a2, send);
                q1 = add_scaled(p1, a1, clampf(dot3(a1, sub3(q2, p1)), -h1, h1));
            } else {
                q1 = add_scaled(p1, a1, lim);
                q2 = add_scaled(p2, a2, clampf(dot3(a2, sub3(q1, p2)), -h2, h2));
            }
            set_query(q, kk as usize, q1, s1.x, q2, s2.x);
        }
        nq = 2;
    } else {
        let t = clampf((b * e2 - e1) / den, -h1, h1);
        let u = clampf(b * t + e2, -h2, h2);
        let t2 = clampf(b * u - e1, -h1, h1);
        set_query(q, 0, add_scaled(p1, a1, t2), s1.x, add_scaled(p2, a2, u), s2.x);
    }
    nq
}

/// `sphere_box`: the closest point of the box to the centre; a centre
/// inside is pushed out through the face of least penetration.
#[cube]
fn sphere_box(d: &Array<f32>, center: V3, r: f32, bp: V3, bm: usize, size: V3, margin: f32, pre: &mut Array<f32>, n: u32) -> u32 {
    let c = mat_t_vec(d, bm, sub3(center, bp));
    let cl = v3(clampf(c.x, -size.x, size.x), clampf(c.y, -size.y, size.y), clampf(c.z, -size.z, size.z));
    let diff = sub3(c, cl);
    let len = norm3(diff);
    let mut k = n;
    if len > MINVAL {
        let dist = len - r;
        if !(dist > margin) {
            let nrm = mat_vec(d, bm, scale3(diff, -1.0 / len));
            let on_box = add3(bp, mat_vec(d, bm, cl));
            let on_sphere = add_scaled(center, nrm, r);
            k = push_pre_n(pre, n, dist, scale3(add3(on_sphere, on_box), 0.5), nrm);
        }
    } else {
        let pen = v3(size.x - f32::abs(c.x), size.y - f32::abs(c.y), size.z - f32::abs(c.z));
        let mut ax: usize = 0;
        let mut best = pen.x;
        if pen.y < best {
            ax = 1;
            best = pen.y;
        }
        if pen.z < best {
            ax = 2;
            best = pen.z;
        }
        let dist = -best - r;
        if !(dist > margin) {
            let mut side = 1.0f32;
            if !(comp(c, ax) > 0.0) {
                side = -1.0;
            }
            let nl = with_comp(v3(0.0, 0.0, 0.0), ax, -side);
            let nrm = mat_vec(d, bm, nl);
            let face = with_comp(c, ax, side * comp(size, ax));
            let on_box = add3(bp, mat_vec(d, bm, face));
            let on_sphere = add_scaled(center, nrm, r);
            k = push_pre_n(pre, n, dist, scale3(add3(on_sphere, on_box), 0.5), nrm);
        }
    }
    k
}

/// Bit `k` of `x`.
#[cube]
fn bit(x: u32, k: u32) -> bool {
    (x & (1u32 << k)) != 0
}

/// The index of the single set bit of `x` (among 3), or 3 when not exactly one.
#[cube]
fn single_bit(x: u32) -> u32 {
    let mut r: u32 = 3;
    if x == 1 {
        r = 0;
    } else if x == 2 {
        r = 1;
    } else if x == 4 {
        r = 2;
    }
    r
}

/// `capsule_box`'s sphere-box queries (`capsule_box.rs`): the segment point
/// closest to the box, and the second point where the capsule can lie along
/// the box; centres to `q` (centre at `Q_STRIDE k`, radius after it).
#[cube]
fn capsule_box_query(d: &Array<f32>, cp: V3, cm: usize, csize: V3, bp: V3, bm: usize, s: V3, margin: f32, q: &mut Array<f32>) -> u32 {
    let radius = csize.x;
    let half = csize.y;
    let c = mat_t_vec(d, bm, sub3(cp, bp));
    let axis = mat_t_vec(d, bm, colm(d, cm, 2));
    let ha = scale3(axis, half);
    let mut axisdir: u32 = 0;
    if ha.x > 0.0 {
        axisdir += 1;
    }
    if ha.y > 0.0 {
        axisdir += 2;
    }
    if ha.z > 0.0 {
        axisdir += 4;
    }

    let mut best = margin + 2.0 * (radius + half + s.x + s.y + s.z);
    let mut seg = 0.0f32;
    // The closest feature: 0 none, 1 a segment end, 2 an edge.
    let mut kind: u32 = 0;
    let mut end_v = 0.0f32;
    // The clamped axis of the end's face, 3 for none (inside).
    let mut face: u32 = 3;
    let mut edge: u32 = 0;
    let mut corner_v: u32 = 0;
    let mut at_corner = false;
    let mut edge_param = 0.0f32;

    // (a) Segment ends against faces.
    for e in 0..2u32 {
        let mut end = 1.0f32;
        if e == 0 {
            end = -1.0;
        }
        let tip = add_scaled(c, ha, end);
        let mut on_box = tip;
        let mut outside: u32 = 0;
        let mut fc: u32 = 3;
        for j in 0..3u32 {
            let jj = j as usize;
            let x = comp(on_box, jj);
            let sj = comp(s, jj);
            if x < -sj {
                outside += 1;
                fc = j;
                on_box = with_comp(on_box, jj, -sj);
            } else if x > sj {
                outside += 1;
                fc = j;
                on_box = with_comp(on_box, jj, sj);
            }
        }
        if outside <= 1 {
            let dv = sub3(on_box, tip);
            let d2 = dot3(dv, dv);
            if d2 < best {
                best = d2;
                seg = end;
                kind = 1;
                end_v = end;
                face = fc;
            }
        }
    }

    // (b) The segment against each edge (along axis j from the corner with
    // bit j clear, parametrized from its midpoint by x1 in [-1, 1]).
    for corner in 0..8u32 {
        for j in 0..3u32 {
            if !bit(corner, j) {
                let jj = j as usize;
                let mut mid = v3(-s.x, -s.y, -s.z);
                if bit(corner, 0) {
                    mid.x = s.x;
                }
                if bit(corner, 1) {
                    mid.y = s.y;
                }
                if bit(corner, 2) {
                    mid.z = s.z;
                }
                mid = with_comp(mid, jj, 0.0);
                let mut dif = sub3(mid, c);
                let sj = comp(s, jj);
                let u = -sj * comp(dif, jj);
                let v = dot3(ha, dif);
                let ma = sj * sj;
                let mb = -sj * comp(ha, jj);
                let mc = half * half;
                let det = ma * mc - mb * mb;
                if !(f32::abs(det) < MINVAL || f32::abs(det) < PARALLEL_EDGE * (ma * mc)) {
                    let idet = 1.0 / det;
                    let mut x1 = (mc * u - mb * v) * idet;
                    let mut x2 = (ma * v - mb * u) * idet;
                    // 0: low end, 1: interior, 2: high end.
                    let mut edge_end: u32 = 1;
                    if x1 > 1.0 {
                        x1 = 1.0;
                        edge_end = 2;
                        x2 = (v - mb) / mc;
                    } else if x1 < -1.0 {
                        x1 = -1.0;
                        edge_end = 0;
                        x2 = (v + mb) / mc;
                    }
                    let mut clamped = false;
                    if x2 > 1.0 {
                        clamped = true;
                        x2 = 1.0;
                        x1 = (u - mb) / ma;
                    } else if x2 < -1.0 {
                        clamped = true;
                        x2 = -1.0;
                        x1 = (u + mb) / ma;
                    }
                    if clamped {
                        if x1 > 1.0 {
                            x1 = 1.0;
                            edge_end = 2;
                        } else if x1 < -1.0 {
                            x1 = -1.0;
                            edge_end = 0;
                        }
                    }
                    dif = add_scaled(dif, ha, -x2);
                    dif = with_comp(dif, jj, comp(dif, jj) + sj * x1);
                    let d2 = dot3(dif, dif);
                    if d2 < best - MINVAL {
                        best = d2;
                        seg = x2;
                        kind = 2;
                        edge = j;
                        corner_v = corner;
                        if edge_end == 2 {
                            corner_v = corner + (1u32 << j);
                        }
                        at_corner = edge_end != 1;
                        edge_param = x1;
                    }
                }
            }
        }
    }

    // The offset (in half axes) from the first point to the second.
    let mut nq: u32 = 0;
    let mut has2 = false;
    let mut off = 0.0f32;
    if kind == 2 {
        nq = 1;
        if at_corner {
            let rel = axisdir ^ corner_v;
            if rel != 0 && rel != 7 {
                let mut mul = 1.0f32;
                let mut k = single_bit(rel);
                if k == 3 {
                    mul = -1.0;
                    k = single_bit(7 - rel);
                    if k == 3 {
                        k = 0;
                    }
                }
                let kk = k as usize;
                let k1 = ((k + 1) % 3) as usize;
                let k2 = ((k + 2) % 3) as usize;
                let ak = comp(axis, kk);
                let mut o = 0.0f32;
                if ak * ak > 0.5 {
                    o = minf(1.0 - mul * seg, over(2.0 * comp(s, kk), f32::abs(comp(ha, kk))));
                } else {
                    o = -minf(
                        1.0 + mul * seg,
                        2.0 * minf(over(comp(s, k1), f32::abs(comp(ha, k1))), over(comp(s, k2), f32::abs(comp(ha, k2)))),
                    );
                }
                off = o * mul;
                has2 = true;
            }
        } else {
            let rel = (axisdir ^ corner_v) & (7 - (1u32 << edge));
            if single_bit(rel) != 3 {
                let k = edge as usize;
                let mut k1 = ((edge + 1) % 3) as usize;
                let k2a = ((edge + 2) % 3) as usize;
                if f32::abs(comp(axis, k1)) > f32::abs(comp(axis, k2a)) {
                    k1 = k2a;
                }
                let k2 = 3 - k - k1;
                let mut mul = 1.0f32;
                let mut o = 1.0 - seg;
                if !bit(rel, k2 as u32) {
                    mul = -1.0;
                    o = 1.0 + seg;
                }
                o = minf(o, over(2.0 * comp(s, k2), f32::abs(comp(ha, k2))));
                let mut room = 1.0 + edge_param;
                if bit(axisdir, edge) == bit(rel, k2 as u32) {
                    room = 1.0 - edge_param;
                }
                o = minf(o, over(comp(s, k) * room, f32::abs(comp(ha, k))));
                off = o * mul;
                has2 = true;
            }
        }
    } else if kind == 1 {
        nq = 1;
        if face != 3 {
            let mul = -end_v;
            let tip = add_scaled(c, ha, -mul);
            let mut o = 2.0f32;
            for i in 0..3u32 {
                // An axis the segment does not move along (`ha[i] = 0`) is
                // never left: the CPU's infinite `inv` fails its test.
                let ii = i as usize;
                if i != face && comp(ha, ii) != 0.0 {
                    let inv = mul / comp(ha, ii);
                    let si = comp(s, ii);
                    for kb in 0..2u32 {
                        let mut bound = si;
                        if kb == 1 {
                            bound = -si;
                        }
                        let e = (bound - comp(tip, ii)) * inv;
                        if 0.0 < e && e < o {
                            o = e;
                        }
                    }
                }
            }
            off = o * mul;
            has2 = true;
        }
    }
    let world_axis = colm(d, cm, 2);
    set_query(q, 0, add_scaled(cp, world_axis, half * seg), radius, v3(0.0, 0.0, 0.0), 0.0);
    if has2 {
        set_query(q, 1, add_scaled(cp, world_axis, half * (seg + off)), radius, v3(0.0, 0.0, 0.0), 0.0);
        nq = 2;
    }
    nq
}

/// `box_box` (`boxbox.rs`): the separating-axis test over the 15 axes, then
/// the face manifold or the edge-edge contact.
#[cube]
fn box_box(d: &Array<f32>, p1: V3, m1: usize, s1: V3, p2: V3, m2: usize, s2: V3, margin: f32, pre: &mut Array<f32>) -> u32 {
    let pos21 = mat_t_vec(d, m1, sub3(p2, p1));
    let pos12 = mat_t_vec(d, m2, sub3(p1, p2));
    // rot21 = m1' m2: box 2's axes (columns) in box 1's frame; ra = |rot21|.
    let mut rot21 = Array::<f32>::new(9usize);
    let mut ra = Array::<f32>::new(9usize);
    for i in 0..3usize {
        for j in 0..3usize {
            let x = d[m1 + i] * d[m2 + j] + d[m1 + 3 + i] * d[m2 + 3 + j] + d[m1 + 6 + i] * d[m2 + 6 + j];
            rot21[3 * i + j] = x;
            ra[3 * i + j] = f32::abs(x);
        }
    }
    // Box 2's half extent along box 1's axes (ra s2), box 1's along box 2's (ra' s1).
    let plen2 = mat_vec(&ra, 0, s2);
    let plen1 = mat_t_vec(&ra, 0, s1);

    let mut sep = margin + 3.0 * (s1.x + s1.y + s1.z + s2.x + s2.y + s2.z);
    let mut code: u32 = 12;
    let mut separated = false;
    for i in 0..3usize {
        let q21 = comp(pos21, i);
        let q12 = comp(pos12, i);
        let c1 = -f32::abs(q21) + comp(s1, i) + comp(plen2, i);
        let c2 = -f32::abs(q12) + comp(s2, i) + comp(plen1, i);
        if c1 < -margin || c2 < -margin {
            separated = true;
        }
        if c1 < sep {
            sep = c1;
            code = i as u32;
            if q21 < 0.0 {
                code += 3;
            }
        }
        if c2 < sep {
            sep = c2;
            code = 6 + i as u32;
            if q12 < 0.0 {
                code += 3;
            }
        }
    }

    // Edge axes: box 1 axis i cross box 2 axis j, in box 1's frame.
    let mut edge_sep: f32 = 3.0e38;
    let mut ei: usize = 0;
    let mut ej: usize = 0;
    let mut eax = v3(0.0, 0.0, 0.0);
    let mut edge_found = false;
    for i in 0..3usize {
        for j in 0..3usize {
            // Row j of rot12 = column j of rot21.
            let r = v3(rot21[j], rot21[3 + j], rot21[6 + j]);
            let mut ax = v3(-r.y, r.x, 0.0);
            if i == 0 {
                ax = v3(0.0, -r.z, r.y);
            } else if i == 1 {
                ax = v3(r.z, 0.0, -r.x);
            }
            let len = norm3(ax);
            if !(len < PARALLEL) {
                ax = scale3(ax, 1.0 / len);
                let along = dot3(pos21, ax);
                let mut c3 = 0.0f32;
                for k in 0..3usize {
                    if k != i {
                        c3 += comp(s1, k) * f32::abs(comp(ax, k));
                    }
                    if k != j {
                        c3 += comp(s2, k) * ra[3 * i + (3 - k - j)] / len;
                    }
                }
                c3 -= f32::abs(along);
                if c3 < -margin {
                    separated = true;
                }
                if c3 < edge_sep {
                    edge_sep = c3;
                    ei = i;
                    ej = j;
                    eax = ax;
                    if along < 0.0 {
                        eax = scale3(ax, -1.0);
                    }
                    edge_found = true;
                }
            }
        }
    }
    let mut n: u32 = 0;
    if !separated {
        // Faces are preferred by rounding too (boxes just touching put both near 0).
        if edge_found && edge_sep < sep - FACE_PREFERENCE * f32::abs(sep) - noise_scale(p1, s1, p2, s2) {
            n = edge_contact(d, p1, m1, s1, p2, m2, s2, ei, ej, mat_vec(d, m1, eax), edge_sep, pre);
        } else if code != 12 {
            n = face_contacts(d, p1, m1, s1, p2, m2, s2, code, margin, pre);
        }
    }
    n
}

/// `face_contacts`: the incident face of the other box clipped to the
/// reference face; vertices higher than `margin` over it are dropped.
#[cube]
fn face_contacts(
    d: &Array<f32>,
    p1: V3,
    m1: usize,
    s1: V3,
    p2: V3,
    m2: usize,
    s2: V3,
    code: u32,
    margin: f32,
    pre: &mut Array<f32>,
) -> u32 {
    let on_box2 = code >= 6;
    let k0 = (code % 3) as usize;
    let mut sign = 1.0f32;
    if code % 6 >= 3 {
        sign = -1.0;
    }
    let mut rp = p1;
    let mut rm = m1;
    let mut rs = s1;
    let mut ip = p2;
    let mut im = m2;
    let mut is = s2;
    if on_box2 {
        rp = p2;
        rm = m2;
        rs = s2;
        ip = p1;
        im = m1;
        is = s1;
    }
    // Outward normal of the reference face, towards the other box.
    let w = scale3(colm(d, rm, k0), sign);
    let a1 = (k0 + 1) % 3;
    let a2 = (k0 + 2) % 3;
    let u = colm(d, rm, a1);
    let v = colm(d, rm, a2);
    let hu = comp(rs, a1);
    let hv = comp(rs, a2);
    let origin = add_scaled(rp, w, comp(rs, k0));

    let dots = mat_t_vec(d, im, w);
    let mut k: usize = 0;
    if f32::abs(dots.y) > f32::abs(dots.x) {
        k = 1;
    }
    if f32::abs(dots.z) > f32::abs(comp(dots, k)) {
        k = 2;
    }
    let mut side = 1.0f32;
    if comp(dots, k) > 0.0 {
        side = -1.0;
    }
    let i1 = (k + 1) % 3;
    let i2 = (k + 2) % 3;
    let center = add_scaled(ip, colm(d, im, k), side * comp(is, k));
    // Two polygons of up to 8 points (u, v, height), clipped back and forth.
    let mut poly = Array::<f32>::new(48usize);
    let mut len: u32 = 4;
    for t in 0..4u32 {
        let mut a = 1.0f32;
        if t == 1 || t == 2 {
            a = -1.0;
        }
        let mut bb = 1.0f32;
        if t >= 2 {
            bb = -1.0;
        }
        let qv = sub3(add_scaled(add_scaled(center, colm(d, im, i1), a * comp(is, i1)), colm(d, im, i2), bb * comp(is, i2)), origin);
        set3(&mut poly, 3 * t as usize, v3(dot3(qv, u), dot3(qv, v), dot3(qv, w)));
    }
    // Clip to u <= hu, -u <= hu, v <= hv, -v <= hv, as `Poly::clip`.
    for pass in 0..4u32 {
        let src = 24 * (pass % 2) as usize;
        let dst = 24 * ((pass + 1) % 2) as usize;
        let axis = (pass / 2) as usize;
        let mut csign = 1.0f32;
        if pass % 2 == 1 {
            csign = -1.0;
        }
        let mut hb = hu;
        if axis == 1 {
            hb = hv;
        }
        let bound = csign * hb;
        let mut out: u32 = 0;
        for i in 0..len {
            let pa = get3(&poly, src + 3 * i as usize);
            let pb = get3(&poly, src + 3 * ((i + 1) % len) as usize);
            let fa = csign * (comp(pa, axis) - bound);
            let fb = csign * (comp(pb, axis) - bound);
            let ina = fa <= 0.0;
            let inb = fb <= 0.0;
            if ina && out < 8 {
                set3(&mut poly, dst + 3 * out as usize, pa);
                out += 1;
            }
            if ina != inb {
                let t = fa / (fa - fb);
                if out < 8 {
                    set3(&mut poly, dst + 3 * out as usize, add_scaled(pa, sub3(pb, pa), t));
                    out += 1;
                }
            }
        }
        len = out;
    }
    let mut normal = w;
    if on_box2 {
        normal = scale3(w, -1.0);
    }
    let mut n: u32 = 0;
    for i in 0..len {
        let p = get3(&poly, 3 * i as usize);
        if p.z <= margin {
            let pos = add_scaled(add_scaled(add_scaled(origin, u, p.x), v, p.y), w, p.z / 2.0);
            n = push_pre_n(pre, n, p.z, pos, normal);
        }
    }
    n
}

/// `edge_contact`: midway between the closest points of the two supporting
/// edges; the distance is the overlap along the edge axis.
#[cube]
fn edge_contact(
    d: &Array<f32>,
    p1: V3,
    m1: usize,
    s1: V3,
    p2: V3,
    m2: usize,
    s2: V3,
    i: usize,
    j: usize,
    normal: V3,
    sep: f32,
    pre: &mut Array<f32>,
) -> u32 {
    let d1 = mat_t_vec(d, m1, normal);
    let d2 = mat_t_vec(d, m2, normal);
    let mut l1 = v3(0.0, 0.0, 0.0);
    let mut l2 = v3(0.0, 0.0, 0.0);
    for k in 0..3usize {
        if k != i {
            let mut x = -comp(s1, k);
            if comp(d1, k) > 0.0 {
                x = comp(s1, k);
            }
            l1 = with_comp(l1, k, x);
        }
        if k != j {
            let mut y = comp(s2, k);
            if comp(d2, k) > 0.0 {
                y = -comp(s2, k);
            }
            l2 = with_comp(l2, k, y);
        }
    }
    let e1 = add3(p1, mat_vec(d, m1, l1));
    let e2 = add3(p2, mat_vec(d, m2, l2));
    let a1 = colm(d, m1, i);
    let a2 = colm(d, m2, j);
    let h1 = comp(s1, i);
    let h2 = comp(s2, j);
    let dv = sub3(e1, e2);
    let b = dot3(a1, a2);
    let c1 = dot3(a1, dv);
    let c2 = dot3(a2, dv);
    let den = 1.0 - b * b;
    let t = clampf((b * c2 - c1) / den, -h1, h1);
    let uu = clampf(b * t + c2, -h2, h2);
    let t2 = clampf(b * uu - c1, -h1, h1);
    let mid = scale3(add3(add_scaled(e1, a1, t2), add_scaled(e2, a2, uu)), 0.5);
    push_pre_n(pre, 0, -sep, mid, normal)
}

// ---- the collision pass ----------------------------------------------------

/// `make_frame`: the normal, a tangent (the collider's, or world y, or z when
/// the normal is within 60 degrees of y, made orthogonal to it) and their
/// cross product, into the contact record at `d[r + CON_FRAME..]`.
#[cube]
fn make_frame(d: &mut Array<f32>, r: usize, nrm: V3, has_t: f32, tangent: V3) {
    let mut t = tangent;
    if has_t == 0.0 {
        let mut guess = v3(0.0, 0.0, 1.0);
        if nrm.y > -0.5 && nrm.y < 0.5 {
            guess = v3(0.0, 1.0, 0.0);
        }
        t = normalize(add_scaled(guess, nrm, -dot3(nrm, guess)));
    }
    let bt = cross3(nrm, t);
    st3(d, r + CON_FRAME, nrm);
    st3(d, r + CON_FRAME + 3, t);
    st3(d, r + CON_FRAME + 6, bt);
}

/// Appends the `npre` pre-contacts of candidate `c` as contact records
/// (`collide_candidate`'s loop): the pair's parameters, `exclude` when the
/// contact lies in the gap; those beyond the capacity are counted in
/// `D_NCON[1]`.
#[cube]
fn emit(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize, col: usize, c: usize, pre: &Array<f32>, npre: u32) {
    let o_ncon = dadr(mi, h, b, D_NCON);
    let o_con = dadr(mi, h, b, D_CONTACT);
    let ncon_max = hv(mi, h, H_NCONMAX) as u32;
    let a_c = mi[col + C_CAND] as usize + CAND_STRIDE * c;
    let f_p = mi[col + C_PRM] as usize + PRM_STRIDE * c;
    let margin = mf[f_p + P_MARGIN];
    for k in 0..npre {
        let ncon = d[o_ncon] as u32;
        if ncon < ncon_max {
            let r = o_con + CON_STRIDE * ncon as usize;
            let p = PRE_STRIDE * k as usize;
            let dist = pre[p];
            d[r + CON_DIST] = dist;
            st3(d, r + CON_POS, get3(pre, p + 1));
            make_frame(d, r, get3(pre, p + 4), pre[p + 10], get3(pre, p + 7));
            d[r + CON_INCLUDEMARGIN] = margin;
            for i in 0..5usize {
                d[r + CON_FRICTION + i] = mf[f_p + P_FRICTION + i];
                d[r + CON_SOLIMP + i] = mf[f_p + P_SOLIMP + i];
            }
            for i in 0..2usize {
                d[r + CON_SOLREF + i] = mf[f_p + P_SOLREF + i];
                d[r + CON_SOLREFFRICTION + i] = mf[f_p + P_SOLREFFRICTION + i];
            }
            d[r + CON_DIM] = mi[a_c + CAND_CONDIM] as f32;
            d[r + CON_GEOM1] = mi[a_c + CAND_GEOM1] as f32;
            d[r + CON_GEOM2] = mi[a_c + CAND_GEOM2] as f32;
            let mut ex = 0.0f32;
            if dist > margin {
                ex = 1.0;
            }
            d[r + CON_EXCLUDE] = ex;
            d[o_ncon] = (ncon + 1) as f32;
        } else {
            d[o_ncon + 1] = d[o_ncon + 1] + 1.0;
        }
    }
}

/// `collide_candidate` of candidate `c`: the bounding-sphere test (a plane
/// against the other geom's sphere), the narrow phase, the contacts.
#[cube]
fn collide_candidate(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize, col: usize, c: usize) {
    let a_c = mi[col + C_CAND] as usize + CAND_STRIDE * c;
    let f_p = mi[col + C_PRM] as usize + PRM_STRIDE * c;
    let g1 = mi[a_c + CAND_GEOM1] as usize;
    let g2 = mi[a_c + CAND_GEOM2] as usize;
    let code = mi[a_c + CAND_TYPE];
    let detect = mf[f_p + P_MARGIN] + mf[f_p + P_GAP];
    let f_size = mi[col + C_GEOM_SIZE] as usize;
    let f_rb = mi[col + C_GEOM_RBOUND] as usize;
    let o_gpos = dadr(mi, h, b, D_GEOM_XPOS);
    let o_gmat = dadr(mi, h, b, D_GEOM_XMAT);
    let p1 = ld3(d, o_gpos + 3 * g1);
    let p2 = ld3(d, o_gpos + 3 * g2);
    let m1 = o_gmat + 9 * g1;
    let m2 = o_gmat + 9 * g2;
    let s1 = ld3(mf, f_size + 3 * g1);
    let s2 = ld3(mf, f_size + 3 * g2);
    let rb2 = mf[f_rb + g2];
    let mut overlap = false;
    if code <= PT_PLANE_BOX {
        overlap = dot3(colm(d, m1, 2), sub3(p2, p1)) <= rb2 + detect;
    } else {
        overlap = norm3(sub3(p2, p1)) <= mf[f_rb + g1] + rb2 + detect;
    }
    if overlap {
        let mut pre = Array::<f32>::new(88usize);
        let mut q = Array::<f32>::new(16usize);
        let mut npre: u32 = 0;
        // Queries for the shared sphere-sphere and sphere-box colliders.
        let mut nss: u32 = 0;
        let mut nsb: u32 = 0;
        if code == PT_PLANE_SPHERE {
            npre = plane_sphere(d, p1, m1, p2, s2.x, detect, &mut pre);
        } else if code == PT_PLANE_CAPSULE {
            npre = plane_capsule(d, p1, m1, p2, m2, s2, detect, &mut pre);
        } else if code == PT_PLANE_BOX {
            npre = plane_box(d, p1, m1, p2, m2, s2, detect, &mut pre);
        } else if code == PT_SPHERE_SPHERE {
            set_query(&mut q, 0, p1, s1.x, p2, s2.x);
            nss = 1;
        } else if code == PT_SPHERE_CAPSULE {
            sphere_capsule_query(d, p1, s1.x, p2, m2, s2, &mut q);
            nss = 1;
        } else if code == PT_CAPSULE_CAPSULE {
            nss = capsule_capsule_query(d, p1, m1, s1, p2, m2, s2, &mut q);
        } else if code == PT_SPHERE_BOX {
            set_query(&mut q, 0, p1, s1.x, v3(0.0, 0.0, 0.0), 0.0);
            nsb = 1;
        } else if code == PT_CAPSULE_BOX {
            nsb = capsule_box_query(d, p1, m1, s1, p2, m2, s2, detect, &mut q);
        } else if code == PT_BOX_BOX {
            npre = box_box(d, p1, m1, s1, p2, m2, s2, detect, &mut pre);
        }
        for k in 0..nss {
            let o = Q_STRIDE * k as usize;
            npre = sphere_sphere(get3(&q, o), q[o + 3], get3(&q, o + 4), q[o + 7], detect, &mut pre, npre);
        }
        for k in 0..nsb {
            let o = Q_STRIDE * k as usize;
            npre = sphere_box(d, get3(&q, o), q[o + 3], p2, m2, s2, detect, &mut pre, npre);
        }
        emit(mi, mf, d, h, b, col, c, &pre, npre);
    }
}

/// `fwd_collision` of one world (after [`geom_frames`]): every candidate in
/// order, contacts appended to the world's slots, `D_NCON` = [ncon, dropped].
#[cube]
pub fn collide(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let col = hv(mi, h, H_COL);
    let ncand = mi[col + C_NCAND] as usize;
    let o_ncon = dadr(mi, h, b, D_NCON);
    d[o_ncon] = 0.0;
    d[o_ncon + 1] = 0.0;
    for c in 0..ncand {
        collide_candidate(mi, mf, d, h, b, col, c);
    }
}

/// `kinematics`, the geom frames and `collide` of every world's current state.
#[cube(launch)]
pub fn collision_kernel(mi: &Array<i32>, mf: &Array<f32>, wt: &Array<u32>, d: &mut Array<f32>, nworld: u32) {
    let w = ABSOLUTE_POS;
    if w < nworld as usize {
        let h = wt[3 * w] as usize;
        let b = wt[3 * w + 1] as usize;
        kinematics(mi, mf, d, h, b);
        geom_frames(mi, mf, d, h, b);
        collide(mi, mf, d, h, b);
    }
}

/// The collision stage of `fwd_position` for one world (after
/// `kinematics`): the geom frames, then [`collide`].
#[cube]
pub fn collision(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    geom_frames(mi, mf, d, h, b);
    collide(mi, mf, d, h, b);
}
