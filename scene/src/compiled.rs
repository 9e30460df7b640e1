//! MuJoCo's compiled quantities computed from the scene: body mass, inertia,
//! ipos, iquat; resolved geom frames and sizes; qpos0. The simulator and the
//! MTG read these, so mxt needs no MuJoCo at run time.
//!
//! The rules are MuJoCo's compiler's (checked against MuJoCo 4.0.1):
//! - a geom's frame comes from `fromto` when set: centre at the midpoint,
//!   +z along `from - to`, half-length `|to - from| / 2` in `size[1]`
//!   (capsule, cylinder) or `size[2]` with `size[1] = size[0]` (box, ellipsoid);
//! - a geom's mass is `mass` when given, else `density * volume`;
//! - a body's inertia comes from its geoms (groups 0..=5, planes and geoms of
//!   mass <= 1e-14 excluded)
//!   when `inertiafromgeom` is `true`, or `auto` without `<inertial>`. One geom:
//!   the body's inertial frame is the geom's frame and its diagonal inertia is
//!   the geom's, unsorted. Several: the full inertia about the common centre
//!   of mass is diagonalised by [`principal_axes`];
//! - a body with no mass source keeps ipos/iquat = its own pos/quat (MuJoCo's quirk);
//! - then `boundmass`, `boundinertia`, `balanceinertia` (in that order) on every
//!   body but the world, and `settotalmass` on the whole model;
//! - qpos0: free joints hold the body's pos and quat, balls the identity,
//!   hinges and slides their `ref`.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::scene::{Body, GeomType, InertiaFromGeom, Inertial, JointType, Quat, Scene, Vec3, QUAT_IDENTITY};
use mxt_math::{self as math, Mat3, MINVAL};

/// Compiled inertial properties of one body (MuJoCo's body_mass, body_ipos,
/// body_iquat, body_inertia).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompiledBody {
    pub mass: f64,
    pub ipos: Vec3,
    pub iquat: Quat,
    pub inertia: Vec3,
}

/// A geom's compiled frame and size (MuJoCo's geom_pos, geom_quat, geom_size)
/// after `fromto` is resolved, and its mass.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompiledGeom {
    pub pos: Vec3,
    pub quat: Quat,
    pub size: Vec3,
    pub mass: f64,
}

/// Everything `compile` derives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Compiled {
    /// One per scene body (index 0 = world, all zeros).
    pub bodies: Vec<CompiledBody>,
    /// Per body, one per geom in declaration order.
    pub geoms: Vec<Vec<CompiledGeom>>,
    /// MuJoCo's qpos0 (nq).
    pub qpos0: Vec<f64>,
}

/// Geoms of this mass or less do not take part in a body's inertia (so a
/// massless decoration next to one real geom leaves the one-geom rule in force).
const MASS_EPS: f64 = 1e-14;

/// Geom groups whose geoms contribute to body inertia (MuJoCo's default
/// `compiler inertiagrouprange`; the reader rejects any other range).
const INERTIA_GROUPS: std::ops::RangeInclusive<i32> = 0..=5;

/// Computes the compiled quantities exactly as MuJoCo's compiler does.
pub fn compile(scene: &Scene) -> Result<Compiled> {
    let mut bodies = Vec::with_capacity(scene.bodies.len());
    let mut geoms = Vec::with_capacity(scene.bodies.len());
    for (i, body) in scene.bodies.iter().enumerate() {
        let mut compiled_geoms = Vec::with_capacity(body.geoms.len());
        let mut geom_inertia = Vec::with_capacity(body.geoms.len());
        for (k, g) in body.geoms.iter().enumerate() {
            let ctx = || geom_context(scene, i, k);
            let (pos, quat, size) = geom_frame(g.kind, g.size, g.pos, g.quat, g.fromto.as_ref()).map_err(|m| Error::invalid(ctx(), m))?;
            check_size(g.kind, size).map_err(|m| Error::invalid(ctx(), m))?;
            let mass = match g.mass {
                Some(m) => m,
                None => g.density * volume(g.kind, size),
            };
            if mass < 0.0 {
                return Err(Error::invalid(ctx(), format!("negative mass {mass}")));
            }
            geom_inertia.push(shape_inertia(g.kind, size, mass));
            compiled_geoms.push(CompiledGeom { pos, quat, size, mass });
        }
        let cb = if i == 0 { world_body() } else { body_inertial(scene, i, body, &compiled_geoms, &geom_inertia)? };
        bodies.push(cb);
        geoms.push(compiled_geoms);
    }

    let settotalmass = scene.compiler.settotalmass;
    if settotalmass > 0.0 {
        let total: f64 = bodies.iter().map(|b| b.mass).sum();
        if total < MINVAL {
            return Err(Error::invalid(&scene.model, "settotalmass: the model has no mass to rescale"));
        }
        let s = settotalmass / total;
        for b in bodies.iter_mut().skip(1) {
            b.mass *= s;
            b.inertia = math::scale(b.inertia, s);
        }
    }

    for (i, body) in scene.bodies.iter().enumerate().skip(1) {
        let b = &bodies[i];
        if !body.joints.is_empty() && (b.mass < MINVAL || b.inertia.iter().any(|&x| x < MINVAL)) {
            return Err(Error::invalid(
                body_context(scene, i),
                format!("mass and inertia of moving bodies must be larger than {MINVAL} (mass {}, inertia {:?})", b.mass, b.inertia),
            ));
        }
    }

    let mut qpos0 = Vec::new();
    for body in &scene.bodies {
        for j in &body.joints {
            match j.kind {
                JointType::Free => {
                    qpos0.extend_from_slice(&body.pos);
                    qpos0.extend_from_slice(&math::quat_normalize(body.quat));
                }
                JointType::Ball => qpos0.extend_from_slice(&QUAT_IDENTITY),
                JointType::Hinge | JointType::Slide => qpos0.push(j.ref_),
            }
        }
    }
    Ok(Compiled { bodies, geoms, qpos0 })
}

fn world_body() -> CompiledBody {
    CompiledBody { mass: 0.0, ipos: [0.0; 3], iquat: QUAT_IDENTITY, inertia: [0.0; 3] }
}

fn body_context(scene: &Scene, i: usize) -> String {
    let name = &scene.bodies[i].name;
    if name.is_empty() {
        format!("{}: body #{i}", scene.model)
    } else {
        format!("{}: body '{name}'", scene.model)
    }
}

fn geom_context(scene: &Scene, i: usize, k: usize) -> String {
    let g = &scene.bodies[i].geoms[k];
    if g.name.is_empty() {
        format!("{}: geom #{k}", body_context(scene, i))
    } else {
        format!("{}: geom '{}'", body_context(scene, i), g.name)
    }
}

/// MuJoCo's rotation taking +z onto `v` (not necessarily unit): about
/// `z x v`, or a half turn about x when `v` is (nearly) antiparallel to z.
pub fn z_to_vec_quat(v: Vec3) -> Quat {
    // z x v, unnormalised.
    let axis = [-v[1], v[0], 0.0];
    let s = math::norm(axis);
    let axis = if s < 1e-10 { [1.0, 0.0, 0.0] } else { math::scale(axis, 1.0 / s) };
    let angle = s.atan2(v[2]);
    math::axis_angle(axis, angle)
}

/// MuJoCo's frame of a `fromto` segment: +z points from `to` towards `from`.
pub fn fromto_quat(fromto: &[f64; 6]) -> Quat {
    z_to_vec_quat([fromto[0] - fromto[3], fromto[1] - fromto[4], fromto[2] - fromto[5]])
}

/// A geom's (or site's) position, orientation and size after `fromto`.
/// Errors name the problem (fromto on a type that has no axis).
pub fn geom_frame(
    kind: GeomType,
    size: Vec3,
    pos: Vec3,
    quat: Quat,
    fromto: Option<&[f64; 6]>,
) -> std::result::Result<(Vec3, Quat, Vec3), String> {
    let Some(ft) = fromto else {
        return Ok((pos, math::quat_normalize(quat), size));
    };
    let half = 0.5 * math::norm([ft[3] - ft[0], ft[4] - ft[1], ft[5] - ft[2]]);
    let size = match kind {
        GeomType::Capsule | GeomType::Cylinder => [size[0], half, size[2]],
        GeomType::Box | GeomType::Ellipsoid => [size[0], size[0], half],
        GeomType::Sphere | GeomType::Plane => {
            return Err(format!("fromto requires capsule, cylinder, box or ellipsoid, not {}", kind.keyword()));
        }
    };
    let center = [0.5 * (ft[0] + ft[3]), 0.5 * (ft[1] + ft[4]), 0.5 * (ft[2] + ft[5])];
    Ok((center, fromto_quat(ft), size))
}

/// Checks the size entries MuJoCo requires to be positive for `kind`.
pub fn check_size(kind: GeomType, size: Vec3) -> std::result::Result<(), String> {
    let n = match kind {
        GeomType::Plane => 0,
        GeomType::Sphere => 1,
        GeomType::Capsule | GeomType::Cylinder => 2,
        GeomType::Ellipsoid | GeomType::Box => 3,
    };
    for (k, &s) in size.iter().enumerate().take(n) {
        // NaN fails too.
        if s.is_nan() || s <= 0.0 {
            return Err(format!("{} size[{k}] = {s} must be positive", kind.keyword()));
        }
    }
    Ok(())
}

/// Volume of a shape (planes have none).
pub fn volume(kind: GeomType, size: Vec3) -> f64 {
    use std::f64::consts::PI;
    match kind {
        GeomType::Plane => 0.0,
        GeomType::Sphere => 4.0 / 3.0 * PI * size[0] * size[0] * size[0],
        GeomType::Capsule => PI * size[0] * size[0] * (2.0 * size[1] + 4.0 / 3.0 * size[0]),
        GeomType::Cylinder => PI * size[0] * size[0] * 2.0 * size[1],
        GeomType::Ellipsoid => 4.0 / 3.0 * PI * size[0] * size[1] * size[2],
        GeomType::Box => 8.0 * size[0] * size[1] * size[2],
    }
}

/// Principal moments of a solid shape of `mass` about its centre, in the
/// shape's frame (the axis of capsules and cylinders is z).
pub fn shape_inertia(kind: GeomType, size: Vec3, mass: f64) -> Vec3 {
    match kind {
        GeomType::Plane => [0.0; 3],
        GeomType::Sphere => {
            let i = 0.4 * mass * size[0] * size[0];
            [i, i, i]
        }
        GeomType::Capsule => {
            // A cylinder of height h plus two hemispheres whose centres of
            // mass sit 3r/8 beyond its ends (parallel-axis theorem).
            let (r, h) = (size[0], 2.0 * size[1]);
            let v_sphere = 4.0 / 3.0 * r;
            let m_sphere = mass * v_sphere / (v_sphere + h);
            let m_cyl = mass - m_sphere;
            let ix_cyl = m_cyl * (3.0 * r * r + h * h) / 12.0;
            let iz_cyl = 0.5 * m_cyl * r * r;
            let i_sphere = 0.4 * m_sphere * r * r;
            let ix = ix_cyl + i_sphere + m_sphere * h * (3.0 * r + 2.0 * h) / 8.0;
            [ix, ix, iz_cyl + i_sphere]
        }
        GeomType::Cylinder => {
            let (r, h) = (size[0], 2.0 * size[1]);
            let ix = mass * (3.0 * r * r + h * h) / 12.0;
            [ix, ix, 0.5 * mass * r * r]
        }
        GeomType::Ellipsoid => {
            let [a, b, c] = [size[0] * size[0], size[1] * size[1], size[2] * size[2]];
            [mass * (b + c) / 5.0, mass * (a + c) / 5.0, mass * (a + b) / 5.0]
        }
        GeomType::Box => {
            let [a, b, c] = [size[0] * size[0], size[1] * size[1], size[2] * size[2]];
            [mass * (b + c) / 3.0, mass * (a + c) / 3.0, mass * (a + b) / 3.0]
        }
    }
}

fn body_inertial(scene: &Scene, i: usize, body: &Body, geoms: &[CompiledGeom], inertia: &[Vec3]) -> Result<CompiledBody> {
    let from_geoms = match scene.compiler.inertiafromgeom {
        InertiaFromGeom::True => true,
        InertiaFromGeom::False => false,
        InertiaFromGeom::Auto => body.inertial.is_none(),
    };
    let mut cb = if from_geoms {
        let sel: Vec<usize> = (0..geoms.len())
            .filter(|&k| body.geoms[k].kind != GeomType::Plane && INERTIA_GROUPS.contains(&body.geoms[k].group) && geoms[k].mass > MASS_EPS)
            .collect();
        combine_geoms(scene, i, body, &sel, geoms, inertia)?
    } else if let Some(Inertial { pos, quat, mass, diaginertia }) = &body.inertial {
        CompiledBody { mass: *mass, ipos: *pos, iquat: math::quat_normalize(*quat), inertia: *diaginertia }
    } else {
        massless(body)
    };

    let c = &scene.compiler;
    if cb.mass < c.boundmass {
        cb.mass = c.boundmass;
    }
    for x in cb.inertia.iter_mut() {
        if *x < c.boundinertia {
            *x = c.boundinertia;
        }
    }
    if cb.mass < 0.0 || cb.inertia.iter().any(|&x| x < 0.0) {
        return Err(Error::invalid(body_context(scene, i), "mass and inertia cannot be negative"));
    }
    let [a, b, d] = cb.inertia;
    if a + b < d || a + d < b || b + d < a {
        if c.balanceinertia {
            let mean = (a + b + d) / 3.0;
            cb.inertia = [mean; 3];
        } else {
            return Err(Error::invalid(
                body_context(scene, i),
                format!("inertia {:?} must satisfy A + B >= C; use 'balanceinertia' to fix", cb.inertia),
            ));
        }
    }
    Ok(cb)
}

/// A body with no mass source: MuJoCo leaves its inertial frame at the
/// body's own pose relative to the parent (body_pos, body_quat).
fn massless(body: &Body) -> CompiledBody {
    CompiledBody { mass: 0.0, ipos: body.pos, iquat: math::quat_normalize(body.quat), inertia: [0.0; 3] }
}

fn combine_geoms(scene: &Scene, i: usize, body: &Body, sel: &[usize], geoms: &[CompiledGeom], inertia: &[Vec3]) -> Result<CompiledBody> {
    match sel {
        [] => Ok(massless(body)),
        [k] => {
            let g = &geoms[*k];
            Ok(CompiledBody { mass: g.mass, ipos: g.pos, iquat: g.quat, inertia: inertia[*k] })
        }
        _ => {
            let mut mass = 0.0;
            let mut com = [0.0; 3];
            for &k in sel {
                mass += geoms[k].mass;
                com = math::add(com, math::scale(geoms[k].pos, geoms[k].mass));
            }
            if mass < MINVAL {
                return Err(Error::invalid(body_context(scene, i), "body mass is too small, cannot compute center of mass"));
            }
            com = math::scale(com, 1.0 / mass);
            // Full inertia about the centre of mass: xx, yy, zz, xy, xz, yz.
            let mut full = [0.0; 6];
            for &k in sel {
                let g = &geoms[k];
                let r = math::quat_to_mat(g.quat);
                let d = math::sub(g.pos, com);
                let m = g.mass;
                let rot = rotated_inertia(&r, inertia[k]);
                let off = [
                    m * (d[1] * d[1] + d[2] * d[2]),
                    m * (d[0] * d[0] + d[2] * d[2]),
                    m * (d[0] * d[0] + d[1] * d[1]),
                    -m * d[0] * d[1],
                    -m * d[0] * d[2],
                    -m * d[1] * d[2],
                ];
                for n in 0..6 {
                    full[n] += rot[n] + off[n];
                }
            }
            let (values, quat) = principal_axes(full);
            Ok(CompiledBody { mass, ipos: com, iquat: quat, inertia: values })
        }
    }
}

/// `R diag(d) R^T` as xx, yy, zz, xy, xz, yz.
fn rotated_inertia(r: &Mat3, d: Vec3) -> [f64; 6] {
    let e = |a: usize, b: usize| (0..3).map(|k| r[3 * a + k] * d[k] * r[3 * b + k]).sum::<f64>();
    [e(0, 0), e(1, 1), e(2, 2), e(0, 1), e(0, 2), e(1, 2)]
}

/// Diagonalises a symmetric inertia `full = [xx, yy, zz, xy, xz, yz]`:
/// returns the principal moments in decreasing order and the unit
/// quaternion of the frame whose axes are the principal axes, following
/// MuJoCo's conventions (Jacobi rotations accumulated as a quaternion,
/// started from the identity, then sorted with quarter turns) so that
/// degenerate cases pick the same axes as MuJoCo.
pub fn principal_axes(full: [f64; 6]) -> (Vec3, Quat) {
    const EPS: f64 = 1e-12;
    let m: Mat3 = [full[0], full[3], full[4], full[3], full[1], full[5], full[4], full[5], full[2]];
    let mut q = QUAT_IDENTITY;
    let mut values = [full[0], full[1], full[2]];
    for _ in 0..500 {
        let d = congruent(&math::quat_to_mat(q), &m);
        values = [d[0], d[4], d[8]];
        // The largest off-diagonal entry (p, r) and the third axis k that the
        // plane rotation turns about; earlier pairs win ties.
        let (a01, a02, a12) = (d[1].abs(), d[2].abs(), d[5].abs());
        let (p, r, k) = if a01 > a02 && a01 > a12 {
            (0, 1, 2)
        } else if a02 > a12 {
            (0, 2, 1)
        } else {
            (1, 2, 0)
        };
        let off = d[3 * p + r];
        if off.abs() < EPS {
            break;
        }
        let tau = (d[4 * r] - d[4 * p]) / (2.0 * off);
        // tau = 0 (equal diagonal entries) takes the negative root, as MuJoCo does.
        let t = if tau > 0.0 { 1.0 / (tau + (1.0 + tau * tau).sqrt()) } else { -1.0 / (-tau + (1.0 + tau * tau).sqrt()) };
        // The plane rotation has tan = t in entry (p, r); as a rotation about
        // axis k its angle's sign depends on whether (p, r, k) is a cyclic
        // permutation of (0, 1, 2) (only (0, 2, 1) is not). The half angle
        // comes from atan so that tiny rotations stay accurate.
        let half = 0.5 * t.atan();
        let cyclic = k != 1;
        let mut g = [half.cos(), 0.0, 0.0, 0.0];
        g[k + 1] = if cyclic { -half.sin() } else { half.sin() };
        q = math::quat_normalize(math::mul_quat(q, g));
    }
    // Sort decreasingly by swapping neighbours (0,1), (1,2), (0,1); each swap
    // is a quarter turn about the remaining axis.
    for j in [0usize, 1, 0] {
        if values[j] < values[j + 1] {
            values.swap(j, j + 1);
            let axis = (j + 2) % 3;
            let mut g = [std::f64::consts::FRAC_1_SQRT_2, 0.0, 0.0, 0.0];
            g[axis + 1] = std::f64::consts::FRAC_1_SQRT_2;
            q = math::quat_normalize(math::mul_quat(q, g));
        }
    }
    (values, q)
}

/// `R^T M R`.
fn congruent(r: &Mat3, m: &Mat3) -> Mat3 {
    let mut tmp = [0.0; 9];
    for a in 0..3 {
        for b in 0..3 {
            tmp[3 * a + b] = (0..3).map(|k| r[3 * k + a] * m[3 * k + b]).sum();
        }
    }
    let mut out = [0.0; 9];
    for a in 0..3 {
        for b in 0..3 {
            out[3 * a + b] = (0..3).map(|k| tmp[3 * a + k] * r[3 * k + b]).sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reconstruct(values: Vec3, q: Quat) -> [f64; 6] {
        rotated_inertia(&math::quat_to_mat(q), values)
    }

    #[test]
    fn principal_axes_reconstruct_the_matrix_and_sort_decreasingly() {
        for full in [
            [3.0, 2.0, 1.0, 0.3, -0.2, 0.1],
            [1.0, 1.0, 2.0, 0.0, 0.0, 0.0],
            [0.5, 2.0, 1.0, 0.0, 0.0, 0.0],
            [2.0, 2.0, 2.0, 0.5, 0.5, 0.5],
        ] {
            let (v, q) = principal_axes(full);
            assert!(v[0] >= v[1] && v[1] >= v[2], "{v:?}");
            let back = reconstruct(v, q);
            for n in 0..6 {
                assert!((back[n] - full[n]).abs() < 1e-10, "{full:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn capsule_inertia_matches_cylinder_plus_shifted_hemispheres() {
        // A capsule of half-length 0 is a sphere.
        let i = shape_inertia(GeomType::Capsule, [0.2, 0.0, 0.0], 3.0);
        let s = shape_inertia(GeomType::Sphere, [0.2, 0.0, 0.0], 3.0);
        for k in 0..3 {
            assert!((i[k] - s[k]).abs() < 1e-14);
        }
        assert!((volume(GeomType::Capsule, [0.2, 0.0, 0.0]) - volume(GeomType::Sphere, [0.2, 0.0, 0.0])).abs() < 1e-14);
    }

    #[test]
    fn fromto_points_z_from_to_towards_from() {
        let q = fromto_quat(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        let z = math::quat_rotate(q, [0.0, 0.0, 1.0]);
        assert!((z[0] + 1.0).abs() < 1e-15 && z[1].abs() < 1e-15 && z[2].abs() < 1e-15);
        assert_eq!(fromto_quat(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), QUAT_IDENTITY);
    }
}
