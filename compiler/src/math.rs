//! Small rotation helpers with MuJoCo's conventions (quaternions w, x, y, z;
//! 3x3 matrices row-major). They follow the formulas of MuJoCo's `mju_*`
//! utilities so compiled quantities match MuJoCo's to rounding.

use crate::scene::{Quat, Vec3, QUAT_IDENTITY};

/// Row-major 3x3 matrix.
pub type Mat3 = [f64; 9];

pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// `a / |a|`, or `a` unchanged when its norm is below 1e-15 (as `mju_normalize3`
/// leaves degenerate vectors to the caller's checks).
pub fn normalize(a: Vec3) -> Vec3 {
    let n = norm(a);
    if n < 1e-15 {
        a
    } else {
        scale(a, 1.0 / n)
    }
}

/// Hamilton product `a * b` (apply `b` first, then `a`).
pub fn quat_mul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

pub fn quat_conj(q: Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// `q / |q|`; the identity for a zero quaternion (as `mju_normalize4`).
pub fn quat_normalize(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n < 1e-15 {
        QUAT_IDENTITY
    } else {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    }
}

/// Rotates `v` by `q`.
pub fn quat_rotate(q: Quat, v: Vec3) -> Vec3 {
    mat_vec(quat_to_mat(q), v)
}

/// Rotation of `angle` radians about unit `axis`.
pub fn axis_angle(axis: Vec3, angle: f64) -> Quat {
    let (s, c) = (0.5 * angle).sin_cos();
    [c, axis[0] * s, axis[1] * s, axis[2] * s]
}

/// Rotation matrix of a unit quaternion (`mju_quat2Mat`).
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

/// Unit quaternion of a rotation matrix (`mju_mat2Quat`).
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

pub fn mat_vec(m: Mat3, v: Vec3) -> Vec3 {
    [m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2], m[6] * v[0] + m[7] * v[1] + m[8] * v[2]]
}

/// The minimal rotation taking +z to `vec` (`mju_quatZ2Vec`), used for
/// `fromto` and `zaxis`.
pub fn quat_z_to_vec(vec: Vec3) -> Quat {
    let z = [0.0, 0.0, 1.0];
    let v = normalize(vec);
    if norm(v) < 1e-15 {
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

/// Pose composition: the frame (`pos2`, `quat2`) given in frame (`pos1`, `quat1`).
pub fn frame_mul(pos1: Vec3, quat1: Quat, pos2: Vec3, quat2: Quat) -> (Vec3, Quat) {
    (add(pos1, quat_rotate(quat1, pos2)), quat_mul(quat1, quat2))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn quaternion_matrix_round_trip() {
        let q = quat_normalize([0.3, -0.5, 0.7, 0.1]);
        let back = mat_to_quat(quat_to_mat(q));
        assert!(close(&q, &back) || close(&q, &back.map(|x| -x)));
    }

    #[test]
    fn z_to_vec_maps_z_onto_the_vector() {
        for v in [[1.0, 0.0, 0.0], [0.0, 0.0, -2.0], [0.3, -0.4, 0.5], [0.0, 0.0, 1.0]] {
            let q = quat_z_to_vec(v);
            assert!(close(&quat_rotate(q, [0.0, 0.0, 1.0]), &normalize(v)), "{v:?}");
        }
    }

    #[test]
    fn axis_angle_rotates_x_to_y_about_z() {
        let q = axis_angle([0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2);
        assert!(close(&quat_rotate(q, [1.0, 0.0, 0.0]), &[0.0, 1.0, 0.0]));
    }
}
