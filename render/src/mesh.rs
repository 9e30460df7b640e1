//! Triangle meshes of MuJoCo's primitive geoms in the geom's own frame, with
//! MuJoCo's size conventions baked in (radius, half-length, half-sizes), so a
//! frame only moves them. Every round shape is a surface of revolution about
//! the local z axis, built from a profile.

use mxt_math::{normalize, Vec3};
use mxt_scene::scene::GeomType;

/// Segments around the axis of round shapes.
const SLICES: usize = 24;
/// Segments from pole to pole of a sphere (even, so capsules split at the equator).
const STACKS: usize = 16;
/// Half extent drawn for an infinite plane (MuJoCo size 0).
pub const INFINITE_PLANE: f64 = 100.0;

/// A mesh in its geom's frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub indices: Vec<u32>,
}

/// One point of a profile: distance from the axis, height, and the normal
/// in the (radial, z) plane.
#[derive(Clone, Copy)]
struct ProfilePoint {
    rho: f64,
    z: f64,
    n_rho: f64,
    n_z: f64,
}

impl Mesh {
    /// The mesh of a geom of `kind` and MuJoCo `size`.
    pub fn of_geom(kind: GeomType, size: Vec3) -> Mesh {
        match kind {
            GeomType::Plane => plane(size),
            GeomType::Sphere => sphere(size[0]),
            GeomType::Ellipsoid => ellipsoid(size),
            GeomType::Capsule => capsule(size[0], size[1]),
            GeomType::Cylinder => cylinder(size[0], size[1]),
            GeomType::Box => cuboid(size),
        }
    }

    fn push(&mut self, p: Vec3, n: Vec3) -> u32 {
        self.positions.push(p);
        self.normals.push(n);
        (self.positions.len() - 1) as u32
    }
}

/// Revolves `profile` (top to bottom) about z: consecutive points are
/// joined by a band of quads. Repeated points with different normals give
/// sharp edges (a cylinder's rims).
fn lathe(profile: &[ProfilePoint]) -> Mesh {
    let mut m = Mesh::default();
    for p in profile {
        for s in 0..SLICES {
            let phi = std::f64::consts::TAU * s as f64 / SLICES as f64;
            let (sin, cos) = phi.sin_cos();
            m.push([p.rho * cos, p.rho * sin, p.z], [p.n_rho * cos, p.n_rho * sin, p.n_z]);
        }
    }
    for ring in 0..profile.len().saturating_sub(1) {
        let a = (ring * SLICES) as u32;
        let b = ((ring + 1) * SLICES) as u32;
        for s in 0..SLICES as u32 {
            let t = (s + 1) % SLICES as u32;
            m.indices.extend_from_slice(&[a + s, b + s, b + t, a + s, b + t, a + t]);
        }
    }
    m
}

/// The arc of a circle of `r` from the top pole (`from = 0`) to the bottom
/// (`to = STACKS`), raised by `dz`.
fn arc(r: f64, dz: f64, from: usize, to: usize) -> impl Iterator<Item = ProfilePoint> {
    (from..=to).map(move |i| {
        let theta = std::f64::consts::PI * i as f64 / STACKS as f64;
        let (sin, cos) = theta.sin_cos();
        ProfilePoint { rho: r * sin, z: r * cos + dz, n_rho: sin, n_z: cos }
    })
}

fn sphere(r: f64) -> Mesh {
    lathe(&arc(r, 0.0, 0, STACKS).collect::<Vec<_>>())
}

/// A unit sphere stretched by the semi-axes; normals follow the inverse
/// stretch so the shading stays right.
fn ellipsoid(size: Vec3) -> Mesh {
    let mut m = sphere(1.0);
    for (p, n) in m.positions.iter_mut().zip(&mut m.normals) {
        *p = [p[0] * size[0], p[1] * size[1], p[2] * size[2]];
        *n = normalize([n[0] / size[0].max(1e-12), n[1] / size[1].max(1e-12), n[2] / size[2].max(1e-12)]);
    }
    m
}

/// Two hemispheres `half` above and below the centre; the equator appears
/// twice, and the band between the copies is the cylindrical side.
fn capsule(r: f64, half: f64) -> Mesh {
    let profile: Vec<_> = arc(r, half, 0, STACKS / 2).chain(arc(r, -half, STACKS / 2, STACKS)).collect();
    lathe(&profile)
}

fn cylinder(r: f64, half: f64) -> Mesh {
    let p = |rho, z, n_rho, n_z| ProfilePoint { rho, z, n_rho, n_z };
    lathe(&[
        p(0.0, half, 0.0, 1.0),
        p(r, half, 0.0, 1.0),
        p(r, half, 1.0, 0.0),
        p(r, -half, 1.0, 0.0),
        p(r, -half, 0.0, -1.0),
        p(0.0, -half, 0.0, -1.0),
    ])
}

/// Six faces of four corners each, so every face has its own normal.
fn cuboid(h: Vec3) -> Mesh {
    let mut m = Mesh::default();
    for axis in 0..3 {
        for sign in [1.0, -1.0] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let mut n = [0.0; 3];
            n[axis] = sign;
            let corner = |a: f64, b: f64| {
                let mut p = [0.0; 3];
                p[axis] = sign * h[axis];
                p[u] = a * h[u];
                p[v] = b * sign * h[v];
                p
            };
            let i = m.push(corner(-1.0, -1.0), n);
            m.push(corner(1.0, -1.0), n);
            m.push(corner(1.0, 1.0), n);
            m.push(corner(-1.0, 1.0), n);
            m.indices.extend_from_slice(&[i, i + 1, i + 2, i, i + 2, i + 3]);
        }
    }
    m
}

/// MuJoCo's plane: half extents x and y (0 = infinite), facing +z.
fn plane(size: Vec3) -> Mesh {
    let half = |s: f64| if s > 0.0 { s } else { INFINITE_PLANE };
    let (hx, hy) = (half(size[0]), half(size[1]));
    let mut m = Mesh::default();
    let n = [0.0, 0.0, 1.0];
    for (x, y) in [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)] {
        m.push([x, y, 0.0], n);
    }
    m.indices = vec![0, 1, 2, 0, 2, 3];
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use mxt_math::{dot, norm, sub};

    fn all_kinds() -> Vec<(GeomType, Vec3)> {
        vec![
            (GeomType::Plane, [2.0, 3.0, 0.1]),
            (GeomType::Sphere, [0.3, 0.0, 0.0]),
            (GeomType::Ellipsoid, [0.3, 0.2, 0.1]),
            (GeomType::Capsule, [0.1, 0.4, 0.0]),
            (GeomType::Cylinder, [0.2, 0.5, 0.0]),
            (GeomType::Box, [0.1, 0.2, 0.3]),
        ]
    }

    /// Indices are in range, normals are unit, and each shape's extent is
    /// the one MuJoCo's sizes give.
    #[test]
    fn meshes_are_well_formed_and_sized() {
        for (kind, size) in all_kinds() {
            let m = Mesh::of_geom(kind, size);
            assert!(!m.indices.is_empty() && m.indices.len().is_multiple_of(3), "{kind:?}");
            assert!(m.indices.iter().all(|&i| (i as usize) < m.positions.len()), "{kind:?}");
            assert!(m.normals.iter().all(|n| (norm(*n) - 1.0).abs() < 1e-9), "{kind:?}");
            let max = |k: usize| m.positions.iter().map(|p| p[k]).fold(f64::MIN, f64::max);
            let want = match kind {
                GeomType::Plane => [size[0], size[1], 0.0],
                GeomType::Sphere => [size[0]; 3],
                GeomType::Ellipsoid | GeomType::Box => size,
                GeomType::Capsule => [size[0], size[0], size[0] + size[1]],
                GeomType::Cylinder => [size[0], size[0], size[1]],
            };
            for (k, w) in want.iter().enumerate() {
                assert!((max(k) - w).abs() < 1e-9, "{kind:?} axis {k}: {} vs {w}", max(k));
            }
        }
    }

    /// Closed shapes' normals point away from their centre.
    #[test]
    fn normals_point_outwards() {
        for (kind, size) in all_kinds().into_iter().skip(1) {
            let m = Mesh::of_geom(kind, size);
            for (p, n) in m.positions.iter().zip(&m.normals) {
                // On a capsule's or cylinder's axis the radial part is zero; compare with the axis point.
                let c = match kind {
                    GeomType::Capsule => [0.0, 0.0, p[2].clamp(-size[1], size[1])],
                    _ => [0.0; 3],
                };
                assert!(dot(sub(*p, c), *n) >= -1e-9, "{kind:?} at {p:?}");
            }
        }
    }
}
