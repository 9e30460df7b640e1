//! Spatial (6D) kernels with MuJoCo's conventions: spatial vectors stored
//! rotation first (`[ang, lin]`), and the 10-number com-based inertia
//! `[Ixx, Iyy, Izz, Ixy, Ixz, Iyz, m*dx, m*dy, m*dz, m]`. Written for the hot
//! loop (no allocation, `#[inline]`) on slices of `Data`'s flat arrays.
//! 3-vectors, 3x3 matrices and quaternions are `mxt_math`'s.

/// `a . b` for 6-vectors.
#[inline]
pub fn dot6(a: &[f64], b: &[f64]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]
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
