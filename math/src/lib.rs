//! Small vector, 3x3 matrix and quaternion functions on plain arrays, with
//! MuJoCo's conventions: quaternions `[w, x, y, z]`, 3x3 matrices row-major
//! `[f64; 9]`. Shared by `mxt-compiler` (compiled quantities) and `mxt-sim`
//! (the step); no dependencies. Spatial (6D motion/force) helpers are
//! physics and live in `mxt_sim::spatial`.
//!
//! Every function writes its sums in a fixed order, and callers rely on it:
//! results are bit-identical to the code they replaced (checked by
//! `cargo run --release -p mxt-sim --example step_hash`), and the step
//! matches MuJoCo to the last bit in degenerate contact configurations where
//! the sign of a rounding residue decides a branch.
//!
//! Two families of rotation helpers compute the same thing with different
//! rounding or signed zeros, and each caller keeps its own:
//!
//! | engine (MuJoCo's `mju_*`, used by the step) | plain formula (used by the compiler) | difference |
//! | --- | --- | --- |
//! | [`quat2mat`] (`mju_quat2Mat`) | [`quat_to_mat`] | the engine returns the identity for `q == [1, 0, 0, 0]` (so `+0.0` off-diagonals where the formula can give `-0.0`) |
//! | [`rot_vec_quat`] (`mju_rotVecQuat`) | [`quat_rotate`] | different formula (cross products vs. the rotation matrix): different rounding |
//! | [`axis_angle2quat`] (`mju_axisAngle2Quat`) | [`axis_angle`] | the engine returns the identity for `angle == 0` (`+0.0` where the formula gives `-0.0`) |
//! | [`normalize4`] (`mju_normalize4`) | [`quat_normalize`] | the engine multiplies by `1/n` and leaves `|n - 1| <= MINVAL` alone; the compiler divides by `n` (as `mjuu_normvec`) |
//! | [`normalize3`], [`normalize`] (`mju_normalize3`) | [`normalize_or_keep`] | a vector shorter than [`MINVAL`] becomes the x axis, or is returned unchanged |
//!
//! The English-named ones are the plain formulas; the MuJoCo-named ones are
//! MuJoCo's engine utilities with their shortcuts. Functions with one
//! arithmetic ([`dot`], [`cross`], [`mul_quat`], [`mat_vec`], ...) exist once.
//!
//! Measured against `glam`/`nalgebra` and the former slice-based helpers:
//! see docs/sim.md, "Vector math".

/// A 3-vector (MuJoCo's `mjtNum[3]`).
pub type Vec3 = [f64; 3];
/// A quaternion, MuJoCo order: w, x, y, z.
pub type Quat = [f64; 4];
/// A row-major 3x3 matrix (as `xmat`, `geom_xmat`).
pub type Mat3 = [f64; 9];

/// The identity rotation.
pub const QUAT_IDENTITY: Quat = [1.0, 0.0, 0.0, 0.0];
/// The 3x3 identity.
pub const MAT3_IDENTITY: Mat3 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
/// MuJoCo's `mjMINVAL`: the smallest value treated as non-zero.
pub const MINVAL: f64 = 1e-15;

// ---- views of flat arrays -------------------------------------------------

/// The first 3 numbers of `s` (a 3-vector inside a flat array such as `xpos`).
#[inline(always)]
pub fn v3(s: &[f64]) -> Vec3 {
    [s[0], s[1], s[2]]
}

/// The first 4 numbers of `s` (a quaternion inside `qpos` or `xquat`).
#[inline(always)]
pub fn q4(s: &[f64]) -> Quat {
    [s[0], s[1], s[2], s[3]]
}

/// The first 9 numbers of `s` (a matrix inside `xmat`).
#[inline(always)]
pub fn m9(s: &[f64]) -> Mat3 {
    [s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]]
}

// ---- 3-vectors ------------------------------------------------------------

#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a * s`.
#[inline]
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `a + b * s` (`mju_addToScl3`).
#[inline]
pub fn add_scaled(a: Vec3, b: Vec3, s: f64) -> Vec3 {
    [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s]
}

/// `a . b`, summed left to right (`mju_dot3`).
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a x b` (`mju_cross`).
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// `|a|` (`mju_norm3`).
#[inline]
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// Normalizes `v` in place and returns its former norm; a vector shorter
/// than [`MINVAL`] becomes the x axis (`mju_normalize3`).
#[inline]
pub fn normalize3(v: &mut Vec3) -> f64 {
    let n = norm(*v);
    if n < MINVAL {
        *v = [1.0, 0.0, 0.0];
    } else {
        let inv = 1.0 / n;
        v[0] *= inv;
        v[1] *= inv;
        v[2] *= inv;
    }
    n
}

/// [`normalize3`] by value: `a / |a|`, or the x axis when `|a| < MINVAL`
/// (plane-capsule relies on it for its tangent).
#[inline]
pub fn normalize(a: Vec3) -> Vec3 {
    let mut v = a;
    normalize3(&mut v);
    v
}

/// `a / |a|`, or `a` unchanged when its norm is below [`MINVAL`] (the
/// compiler's: it leaves degenerate vectors to the caller's checks).
#[inline]
pub fn normalize_or_keep(a: Vec3) -> Vec3 {
    let n = norm(a);
    if n < MINVAL {
        a
    } else {
        scale(a, 1.0 / n)
    }
}

// ---- 3x3 matrices (row-major) ---------------------------------------------

/// `m * v` (`mju_mulMatVec3`).
#[inline]
pub fn mat_vec(m: Mat3, v: Vec3) -> Vec3 {
    [m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2], m[6] * v[0] + m[7] * v[1] + m[8] * v[2]]
}

/// `m' * v` (`mju_mulMatTVec3`).
#[inline]
pub fn mat_t_vec(m: Mat3, v: Vec3) -> Vec3 {
    [m[0] * v[0] + m[3] * v[1] + m[6] * v[2], m[1] * v[0] + m[4] * v[1] + m[7] * v[2], m[2] * v[0] + m[5] * v[1] + m[8] * v[2]]
}

/// `a' * b`.
#[inline]
pub fn mat_t_mat(a: Mat3, b: Mat3) -> Mat3 {
    let mut r = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            r[3 * i + j] = a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j];
        }
    }
    r
}

/// The transpose.
#[inline]
pub fn transpose(a: Mat3) -> Mat3 {
    [a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8]]
}

/// Element-wise absolute value.
#[inline]
pub fn abs_mat(a: Mat3) -> Mat3 {
    a.map(f64::abs)
}

/// Column `k` (the k-th axis of a frame).
#[inline]
pub fn col(m: Mat3, k: usize) -> Vec3 {
    [m[k], m[3 + k], m[6 + k]]
}

// ---- quaternions: MuJoCo's engine utilities -------------------------------

/// Hamilton product `a * b`: apply `b` first, then `a` (`mju_mulQuat`).
#[inline]
pub fn mul_quat(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// The conjugate (the inverse of a unit quaternion, `mju_negQuat`).
#[inline]
pub fn quat_conj(q: Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// Normalizes a quaternion in place (`mju_normalize4`): a near-zero one
/// becomes the identity, one within [`MINVAL`] of unit length is left as it
/// is, others are multiplied by `1/n`. The first 4 numbers of `q` are used
/// (a quaternion inside `qpos`).
#[inline]
pub fn normalize4(q: &mut [f64]) {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n < MINVAL {
        q[0] = 1.0;
        q[1] = 0.0;
        q[2] = 0.0;
        q[3] = 0.0;
    } else if (n - 1.0).abs() > MINVAL {
        let inv = 1.0 / n;
        q[0] *= inv;
        q[1] *= inv;
        q[2] *= inv;
        q[3] *= inv;
    }
}

/// Rotates `v` by the unit quaternion `q` (`mju_rotVecQuat`; the identity
/// returns `v` itself). Rounds differently from [`quat_rotate`].
#[inline]
pub fn rot_vec_quat(v: Vec3, q: Quat) -> Vec3 {
    if q[0] == 1.0 && q[1] == 0.0 && q[2] == 0.0 && q[3] == 0.0 {
        return v;
    }
    // t = w v + q_xyz x v;  res = v + 2 q_xyz x t
    let t = [q[0] * v[0] + q[2] * v[2] - q[3] * v[1], q[0] * v[1] + q[3] * v[0] - q[1] * v[2], q[0] * v[2] + q[1] * v[1] - q[2] * v[0]];
    [v[0] + 2.0 * (q[2] * t[2] - q[3] * t[1]), v[1] + 2.0 * (q[3] * t[0] - q[1] * t[2]), v[2] + 2.0 * (q[1] * t[1] - q[2] * t[0])]
}

/// Rotation matrix of a unit quaternion (`mju_quat2Mat`, with its identity
/// shortcut); [`quat_to_mat`] is the same formula without it.
#[inline]
pub fn quat2mat(q: Quat) -> Mat3 {
    if q[0] == 1.0 && q[1] == 0.0 && q[2] == 0.0 && q[3] == 0.0 {
        return MAT3_IDENTITY;
    }
    quat_to_mat(q)
}

/// Rotation of `angle` radians about the unit `axis` (`mju_axisAngle2Quat`:
/// the identity for `angle == 0`); [`axis_angle`] is the formula without it.
#[inline]
pub fn axis_angle2quat(axis: Vec3, angle: f64) -> Quat {
    if angle == 0.0 {
        return QUAT_IDENTITY;
    }
    axis_angle(axis, angle)
}

/// The rotation vector (axis times angle, angle in (-pi, pi]) of `q`, divided
/// by `dt` (`mju_quat2Vel`).
#[inline]
pub fn quat2vel(q: Quat, dt: f64) -> Vec3 {
    let mut axis = [q[1], q[2], q[3]];
    let sin_a_2 = normalize3(&mut axis);
    let mut speed = 2.0 * sin_a_2.atan2(q[0]);
    if speed > std::f64::consts::PI {
        speed -= 2.0 * std::f64::consts::PI;
    }
    speed /= dt;
    scale(axis, speed)
}

/// The rotation vector taking `qb` to `qa` in `qb`'s frame, `qb^-1 * qa`
/// (`mju_subQuat`).
#[inline]
pub fn sub_quat(qa: Quat, qb: Quat) -> Vec3 {
    quat2vel(mul_quat(quat_conj(qb), qa), 1.0)
}

/// Integrates the unit quaternion `q` (the first 4 numbers of the slice) by
/// the body-frame angular velocity `vel` over `scale` time units
/// (`mju_quatIntegrate`, normalizing before and after).
#[inline]
pub fn quat_integrate(q: &mut [f64], vel: Vec3, scale: f64) {
    let mut axis = vel;
    let angle = scale * normalize3(&mut axis);
    let rot = axis_angle2quat(axis, angle);
    normalize4(q);
    let r = mul_quat(q4(q), rot);
    q[..4].copy_from_slice(&r);
    normalize4(q);
}

// ---- quaternions: plain formulas (the compiler's) -------------------------

/// `q / |q|`, dividing (as MuJoCo's compiler `mjuu_normvec`); the identity for
/// a near-zero quaternion. The engine's [`normalize4`] multiplies by `1/n`.
#[inline]
pub fn quat_normalize(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n < MINVAL {
        QUAT_IDENTITY
    } else {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    }
}

/// Rotation matrix of a unit quaternion (the formula of `mju_quat2Mat`,
/// without [`quat2mat`]'s identity shortcut).
#[inline]
pub fn quat_to_mat(q: Quat) -> Mat3 {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    let (q00, q01, q02, q03) = (w * w, w * x, w * y, w * z);
    let (q11, q12, q13) = (x * x, x * y, x * z);
    let (q22, q23, q33) = (y * y, y * z, z * z);
    [
        q00 + q11 - q22 - q33,
        2.0 * (q12 - q03),
        2.0 * (q13 + q02),
        2.0 * (q12 + q03),
        q00 - q11 + q22 - q33,
        2.0 * (q23 - q01),
        2.0 * (q13 - q02),
        2.0 * (q23 + q01),
        q00 - q11 - q22 + q33,
    ]
}

/// Rotates `v` by `q` through its rotation matrix, `quat_to_mat(q) * v`
/// (rounds differently from the engine's [`rot_vec_quat`]).
#[inline]
pub fn quat_rotate(q: Quat, v: Vec3) -> Vec3 {
    mat_vec(quat_to_mat(q), v)
}

/// Rotation of `angle` radians about unit `axis`, always by the formula
/// (`[cos(a/2), axis sin(a/2)]`; see [`axis_angle2quat`]).
#[inline]
pub fn axis_angle(axis: Vec3, angle: f64) -> Quat {
    let (s, c) = (0.5 * angle).sin_cos();
    [c, axis[0] * s, axis[1] * s, axis[2] * s]
}

/// Unit quaternion of a rotation matrix (`mju_mat2Quat`), normalized by
/// [`quat_normalize`].
pub fn mat_to_quat(m: Mat3) -> Quat {
    let q = if m[0] + m[4] + m[8] > 0.0 {
        let w = 0.5 * (1.0 + m[0] + m[4] + m[8]).sqrt();
        [w, 0.25 * (m[7] - m[5]) / w, 0.25 * (m[2] - m[6]) / w, 0.25 * (m[3] - m[1]) / w]
    } else if m[0] > m[4] && m[0] > m[8] {
        let x = 0.5 * (1.0 + m[0] - m[4] - m[8]).sqrt();
        [0.25 * (m[7] - m[5]) / x, x, 0.25 * (m[1] + m[3]) / x, 0.25 * (m[2] + m[6]) / x]
    } else if m[4] > m[8] {
        let y = 0.5 * (1.0 - m[0] + m[4] - m[8]).sqrt();
        [0.25 * (m[2] - m[6]) / y, 0.25 * (m[1] + m[3]) / y, y, 0.25 * (m[5] + m[7]) / y]
    } else {
        let z = 0.5 * (1.0 - m[0] - m[4] + m[8]).sqrt();
        [0.25 * (m[3] - m[1]) / z, 0.25 * (m[2] + m[6]) / z, 0.25 * (m[5] + m[7]) / z, z]
    };
    quat_normalize(q)
}

/// The minimal rotation taking +z to `vec` (`mju_quatZ2Vec`), used for
/// `fromto` and `zaxis`.
pub fn quat_z_to_vec(vec: Vec3) -> Quat {
    let z = [0.0, 0.0, 1.0];
    let v = normalize_or_keep(vec);
    if norm(v) < MINVAL {
        return QUAT_IDENTITY;
    }
    let mut axis = cross(z, v);
    let s = norm(axis);
    if s < 1e-10 {
        // Parallel or anti-parallel: identity, or a half turn about x.
        return if dot(v, z) < 0.0 { [0.0, 1.0, 0.0, 0.0] } else { QUAT_IDENTITY };
    }
    axis = scale(axis, 1.0 / s);
    let angle = s.atan2(dot(z, v));
    axis_angle(axis, angle)
}

/// Pose composition: the frame (`pos2`, `quat2`) given in frame (`pos1`, `quat1`),
/// through [`quat_rotate`].
pub fn frame_mul(pos1: Vec3, quat1: Quat, pos2: Vec3, quat2: Quat) -> (Vec3, Quat) {
    (add(pos1, quat_rotate(quat1, pos2)), mul_quat(quat1, quat2))
}

#[cfg(test)]
mod tests;
