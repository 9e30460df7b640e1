//! Small fixed-size kernels with MuJoCo's conventions: quaternions (w, x, y, z),
//! row-major 3x3 matrices, spatial vectors stored rotation first (`[ang, lin]`),
//! and the 10-number com-based inertia `[Ixx, Iyy, Izz, Ixy, Ixz, Iyz, m*dx, m*dy, m*dz, m]`.
//!
//! They are written for the hot loop (no allocation, `#[inline]`), so the
//! simulator does not go through the allocation-free but by-value helpers of
//! `mxt_compiler::math`.

/// MuJoCo's `mjMINVAL`: the smallest value treated as non-zero.
pub const MINVAL: f64 = 1e-15;

/// `a . b` for 3-vectors.
#[inline]
pub fn dot3(a: &[f64], b: &[f64]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a . b` for 6-vectors.
#[inline]
pub fn dot6(a: &[f64], b: &[f64]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]
}

/// `a x b`.
#[inline]
pub fn cross3(a: &[f64], b: &[f64]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Normalizes `v` in place and returns its former norm; a vector shorter than
/// [`MINVAL`] becomes the x axis (as `mju_normalize3`).
#[inline]
pub fn normalize3(v: &mut [f64; 3]) -> f64 {
    let n = dot3(v, v).sqrt();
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

/// Normalizes a quaternion in place; a near-zero quaternion becomes the identity.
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

/// Hamilton product `a * b`.
#[inline]
pub fn mul_quat(a: &[f64], b: &[f64]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Rotates `v` by the unit quaternion `q`.
#[inline]
pub fn rot_vec_quat(v: &[f64], q: &[f64]) -> [f64; 3] {
    if q[0] == 1.0 && q[1] == 0.0 && q[2] == 0.0 && q[3] == 0.0 {
        return [v[0], v[1], v[2]];
    }
    // t = w v + q_xyz x v;  res = v + 2 q_xyz x t
    let t = [q[0] * v[0] + q[2] * v[2] - q[3] * v[1], q[0] * v[1] + q[3] * v[0] - q[1] * v[2], q[0] * v[2] + q[1] * v[1] - q[2] * v[0]];
    [v[0] + 2.0 * (q[2] * t[2] - q[3] * t[1]), v[1] + 2.0 * (q[3] * t[0] - q[1] * t[2]), v[2] + 2.0 * (q[1] * t[1] - q[2] * t[0])]
}

/// Rotation matrix (row-major) of a unit quaternion.
#[inline]
pub fn quat2mat(q: &[f64], m: &mut [f64]) {
    if q[0] == 1.0 && q[1] == 0.0 && q[2] == 0.0 && q[3] == 0.0 {
        m[..9].copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        return;
    }
    let (q00, q01, q02, q03) = (q[0] * q[0], q[0] * q[1], q[0] * q[2], q[0] * q[3]);
    let (q11, q12, q13) = (q[1] * q[1], q[1] * q[2], q[1] * q[3]);
    let (q22, q23, q33) = (q[2] * q[2], q[2] * q[3], q[3] * q[3]);
    m[0] = q00 + q11 - q22 - q33;
    m[4] = q00 - q11 + q22 - q33;
    m[8] = q00 - q11 - q22 + q33;
    m[1] = 2.0 * (q12 - q03);
    m[2] = 2.0 * (q13 + q02);
    m[3] = 2.0 * (q12 + q03);
    m[5] = 2.0 * (q23 - q01);
    m[6] = 2.0 * (q13 - q02);
    m[7] = 2.0 * (q23 + q01);
}

/// `mat * v` for a row-major 3x3 matrix.
#[inline]
pub fn mat_vec3(m: &[f64], v: &[f64]) -> [f64; 3] {
    [m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2], m[6] * v[0] + m[7] * v[1] + m[8] * v[2]]
}

/// Rotation of `angle` about the unit `axis`.
#[inline]
pub fn axis_angle2quat(axis: &[f64], angle: f64) -> [f64; 4] {
    if angle == 0.0 {
        return [1.0, 0.0, 0.0, 0.0];
    }
    let (s, c) = (0.5 * angle).sin_cos();
    [c, axis[0] * s, axis[1] * s, axis[2] * s]
}

/// The rotation vector (axis times angle, angle in (-pi, pi]) of `q`, divided by `dt`.
#[inline]
pub fn quat2vel(q: &[f64], dt: f64) -> [f64; 3] {
    let mut axis = [q[1], q[2], q[3]];
    let sin_a_2 = normalize3(&mut axis);
    let mut speed = 2.0 * sin_a_2.atan2(q[0]);
    if speed > std::f64::consts::PI {
        speed -= 2.0 * std::f64::consts::PI;
    }
    speed /= dt;
    [axis[0] * speed, axis[1] * speed, axis[2] * speed]
}

/// The rotation vector taking `qb` to `qa` in `qb`'s frame (`qb^-1 * qa`).
#[inline]
pub fn sub_quat(qa: &[f64], qb: &[f64]) -> [f64; 3] {
    let dif = mul_quat(&[qb[0], -qb[1], -qb[2], -qb[3]], qa);
    quat2vel(&dif, 1.0)
}

/// Integrates the unit quaternion `q` by the body-frame angular velocity
/// `vel` over `scale` time units.
#[inline]
pub fn quat_integrate(q: &mut [f64], vel: &[f64], scale: f64) {
    let mut axis = [vel[0], vel[1], vel[2]];
    let angle = scale * normalize3(&mut axis);
    let rot = axis_angle2quat(&axis, angle);
    normalize4(q);
    let r = mul_quat(q, &rot);
    q[..4].copy_from_slice(&r);
    normalize4(q);
}

/// Spatial inertia times motion vector: the com-based inertia `inert` applied to `v`.
#[inline]
pub fn mul_inert_vec(inert: &[f64], v: &[f64]) -> [f64; 6] {
    let i = inert;
    [
        i[0] * v[0] + i[3] * v[1] + i[4] * v[2] - i[8] * v[4] + i[7] * v[5],
        i[3] * v[0] + i[1] * v[1] + i[5] * v[2] + i[8] * v[3] - i[6] * v[5],
        i[4] * v[0] + i[5] * v[1] + i[2] * v[2] - i[7] * v[3] + i[6] * v[4],
        i[8] * v[1] - i[7] * v[2] + i[9] * v[3],
        i[6] * v[2] - i[8] * v[0] + i[9] * v[4],
        i[7] * v[0] - i[6] * v[1] + i[9] * v[5],
    ]
}

/// Motion cross product `v x u` (the rate of change of `u` moving with velocity `v`).
#[inline]
pub fn cross_motion(v: &[f64], u: &[f64]) -> [f64; 6] {
    [
        -v[2] * u[1] + v[1] * u[2],
        v[2] * u[0] - v[0] * u[2],
        -v[1] * u[0] + v[0] * u[1],
        -v[2] * u[4] + v[1] * u[5] - v[5] * u[1] + v[4] * u[2],
        v[2] * u[3] - v[0] * u[5] + v[5] * u[0] - v[3] * u[2],
        -v[1] * u[3] + v[0] * u[4] - v[4] * u[0] + v[3] * u[1],
    ]
}

/// Force cross product `v x* f`.
#[inline]
pub fn cross_force(v: &[f64], f: &[f64]) -> [f64; 6] {
    [
        -v[2] * f[1] + v[1] * f[2] - v[5] * f[4] + v[4] * f[5],
        v[2] * f[0] - v[0] * f[2] + v[5] * f[3] - v[3] * f[5],
        -v[1] * f[0] + v[0] * f[1] - v[4] * f[3] + v[3] * f[4],
        -v[2] * f[4] + v[1] * f[5],
        v[2] * f[3] - v[0] * f[5],
        -v[1] * f[3] + v[0] * f[4],
    ]
}

/// The com-based inertia of a body with principal inertia `inertia` in the
/// frame `mat` (row-major, columns are the principal axes), mass `mass`, and
/// centre of mass at `dif` from the reference point.
#[inline]
pub fn inert_com(inertia: &[f64], mat: &[f64], dif: &[f64], mass: f64, res: &mut [f64]) {
    // R diag(I) R^T
    let (a, b, c) = (inertia[0], inertia[1], inertia[2]);
    let r = mat;
    res[0] = r[0] * r[0] * a + r[1] * r[1] * b + r[2] * r[2] * c;
    res[1] = r[3] * r[3] * a + r[4] * r[4] * b + r[5] * r[5] * c;
    res[2] = r[6] * r[6] * a + r[7] * r[7] * b + r[8] * r[8] * c;
    res[3] = r[0] * r[3] * a + r[1] * r[4] * b + r[2] * r[5] * c;
    res[4] = r[0] * r[6] * a + r[1] * r[7] * b + r[2] * r[8] * c;
    res[5] = r[3] * r[6] * a + r[4] * r[7] * b + r[5] * r[8] * c;
    // parallel axis theorem
    let (x, y, z) = (dif[0], dif[1], dif[2]);
    res[0] += mass * (y * y + z * z);
    res[1] += mass * (x * x + z * z);
    res[2] += mass * (x * x + y * y);
    res[3] -= mass * x * y;
    res[4] -= mass * x * z;
    res[5] -= mass * y * z;
    res[6] = mass * x;
    res[7] = mass * y;
    res[8] = mass * z;
    res[9] = mass;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rot_vec_quat_matches_the_matrix() {
        let mut q = [0.3, -0.5, 0.7, 0.1];
        normalize4(&mut q);
        let mut m = [0.0; 9];
        quat2mat(&q, &mut m);
        let v = [0.2, -1.3, 0.7];
        let a = rot_vec_quat(&v, &q);
        let b = mat_vec3(&m, &v);
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-14);
        }
    }

    #[test]
    fn quat_integrate_then_sub_quat_recovers_the_velocity() {
        let mut q = [0.9, 0.1, -0.2, 0.3];
        normalize4(&mut q);
        let q0 = q;
        let w = [0.4, -0.8, 1.1];
        quat_integrate(&mut q, &w, 0.5);
        let back = sub_quat(&q, &q0);
        for k in 0..3 {
            assert!((back[k] - 0.5 * w[k]).abs() < 1e-12, "{back:?}");
        }
    }

    #[test]
    fn cross_products_are_adjoint() {
        // (v x u) . f == -u . (v x* f)
        let v = [0.1, -0.2, 0.3, 0.5, -0.7, 1.1];
        let u = [-0.4, 0.9, 0.2, -0.3, 0.6, 0.8];
        let f = [0.7, 0.1, -0.5, 0.2, 0.4, -0.9];
        let lhs = dot6(&cross_motion(&v, &u), &f);
        let rhs = -dot6(&u, &cross_force(&v, &f));
        assert!((lhs - rhs).abs() < 1e-14);
    }
}
