//! Narrow phase: the analytic colliders MuJoCo 4.0.1 uses for primitive
//! shapes, one function per type pair.
//!
//! Every collider takes the two geoms in MuJoCo's type order (plane, sphere,
//! capsule, ellipsoid, cylinder, box) and the detection margin (`margin +
//! gap` of the pair), and appends the contacts it finds, each with
//! `dist <= margin`, to a [`PreContacts`] buffer. Normals point from the
//! first geom to the second; positions are midway between the surfaces.

use super::boxbox;
use super::capsule_box;
use super::{GeomPose, GeomShape};
use mxt_math::*;
use mxt_scene::scene::GeomType;

/// Most contacts one pair can produce (box-box).
pub const MAX_PAIR_CONTACTS: usize = 8;

/// One contact as a collider reports it (MuJoCo's `mjPreContact`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreContact {
    /// Signed distance between the surfaces; negative is penetration.
    pub dist: f64,
    /// Midpoint between the two surfaces.
    pub pos: Vec3,
    /// Unit normal from the first geom to the second.
    pub normal: Vec3,
    /// First tangent of the contact frame, when the collider sets one.
    pub tangent: Option<Vec3>,
}

/// The contacts of one geom pair: a fixed array, so the step never allocates.
#[derive(Clone, Debug)]
pub struct PreContacts {
    items: [PreContact; MAX_PAIR_CONTACTS],
    len: usize,
}

impl Default for PreContacts {
    fn default() -> Self {
        Self::new()
    }
}

impl PreContacts {
    /// An empty buffer.
    pub fn new() -> Self {
        let zero = PreContact { dist: 0.0, pos: [0.0; 3], normal: [0.0; 3], tangent: None };
        Self { items: [zero; MAX_PAIR_CONTACTS], len: 0 }
    }

    /// Empties the buffer.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// The contacts found, in the collider's order.
    pub fn as_slice(&self) -> &[PreContact] {
        &self.items[..self.len]
    }

    /// Number of contacts.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends a contact. Colliders never produce more than
    /// [`MAX_PAIR_CONTACTS`], so a full buffer is a bug in a collider.
    pub(crate) fn push(&mut self, dist: f64, pos: Vec3, normal: Vec3, tangent: Option<Vec3>) {
        debug_assert!(self.len < MAX_PAIR_CONTACTS, "collider produced more than {MAX_PAIR_CONTACTS} contacts");
        if self.len < MAX_PAIR_CONTACTS {
            self.items[self.len] = PreContact { dist, pos, normal, tangent };
            self.len += 1;
        }
    }
}

/// MuJoCo's `mjtGeom` rank of a type; colliders take the lower rank first.
pub fn type_rank(kind: GeomType) -> u8 {
    match kind {
        GeomType::Plane => 0,
        GeomType::Sphere => 2,
        GeomType::Capsule => 3,
        GeomType::Ellipsoid => 4,
        GeomType::Cylinder => 5,
        GeomType::Box => 6,
    }
}

/// How MuJoCo 4.0.1 collides a type pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Collider {
    /// An analytic collider implemented here.
    Analytic,
    /// MuJoCo's general convex collider (native CCD with multi-contact),
    /// not implemented here.
    Convex,
    /// MuJoCo has no collider (plane-plane): such pairs never collide.
    None,
}

/// The collider MuJoCo uses for two types (in either order).
pub fn collider(a: GeomType, b: GeomType) -> Collider {
    use GeomType::*;
    let (a, b) = if type_rank(a) <= type_rank(b) { (a, b) } else { (b, a) };
    match (a, b) {
        (Plane, Plane) => Collider::None,
        (Plane, _) => Collider::Analytic,
        (Sphere, Sphere | Capsule | Cylinder | Box) => Collider::Analytic,
        (Capsule, Capsule | Box) => Collider::Analytic,
        (Box, Box) => Collider::Analytic,
        _ => Collider::Convex,
    }
}

/// Collides two geoms given in MuJoCo's type order (`type_rank(s1.kind) <=
/// type_rank(s2.kind)`), appending contacts with `dist <= margin` to `out`.
/// Returns `false` (and adds nothing) for pairs without an analytic
/// collider ([`collider`] tells which).
pub fn collide(s1: &GeomShape, p1: &GeomPose, s2: &GeomShape, p2: &GeomPose, margin: f64, out: &mut PreContacts) -> bool {
    use GeomType::*;
    debug_assert!(type_rank(s1.kind) <= type_rank(s2.kind), "geoms must come in MuJoCo's type order");
    match (s1.kind, s2.kind) {
        (Plane, Sphere) => plane_sphere(p1, p2, s2.size[0], margin, out),
        (Plane, Capsule) => plane_capsule(p1, p2, s2.size, margin, out),
        (Plane, Ellipsoid) => plane_ellipsoid(p1, p2, s2.size, margin, out),
        (Plane, Cylinder) => plane_cylinder(p1, p2, s2.size, margin, out),
        (Plane, Box) => plane_box(p1, p2, s2.size, margin, out),
        (Sphere, Sphere) => sphere_sphere(p1.pos, s1.size[0], p2.pos, s2.size[0], margin, out),
        (Sphere, Capsule) => sphere_capsule(p1, s1.size[0], p2, s2.size, margin, out),
        (Sphere, Cylinder) => sphere_cylinder(p1, s1.size[0], p2, s2.size, margin, out),
        (Sphere, Box) => sphere_box(p1.pos, s1.size[0], p2, s2.size, margin, out),
        (Capsule, Capsule) => capsule_capsule(p1, s1.size, p2, s2.size, margin, out),
        (Capsule, Box) => capsule_box::capsule_box(p1, s1.size, p2, s2.size, margin, out),
        (Box, Box) => boxbox::box_box(p1, s1.size, p2, s2.size, margin, out),
        _ => return false,
    }
    true
}

/// Two spheres (also the building block of the capsule colliders). Normal
/// along the centre line; (1, 0, 0) when the centres coincide.
pub(crate) fn sphere_sphere(c1: Vec3, r1: f64, c2: Vec3, r2: f64, margin: f64, out: &mut PreContacts) {
    let d = sub(c2, c1);
    let len = norm(d);
    let dist = len - r1 - r2;
    if dist > margin {
        return;
    }
    let n = if len < MINVAL { [1.0, 0.0, 0.0] } else { scale(d, 1.0 / len) };
    out.push(dist, add_scaled(c1, n, r1 + dist / 2.0), n, None);
}

/// The plane's normal is its z axis; planes are infinite for collision.
fn plane_sphere(plane: &GeomPose, sphere: &GeomPose, r: f64, margin: f64, out: &mut PreContacts) {
    let n = col(plane.mat, 2);
    let dist = dot(n, sub(sphere.pos, plane.pos)) - r;
    if dist > margin {
        return;
    }
    out.push(dist, add_scaled(sphere.pos, n, -(r + dist / 2.0)), n, None);
}

/// One contact per end sphere, the +axis end first; the frame's first
/// tangent is the capsule axis projected on the plane.
fn plane_capsule(plane: &GeomPose, cap: &GeomPose, size: Vec3, margin: f64, out: &mut PreContacts) {
    let n = col(plane.mat, 2);
    let axis = col(cap.mat, 2);
    let tangent = normalize(add_scaled(axis, n, -dot(n, axis)));
    let (r, half) = (size[0], size[1]);
    for sign in [1.0, -1.0] {
        let end = add_scaled(cap.pos, axis, sign * half);
        let dist = dot(n, sub(end, plane.pos)) - r;
        if dist <= margin {
            out.push(dist, add_scaled(end, n, -(r + dist / 2.0)), n, Some(tangent));
        }
    }
}

/// The support point of the ellipsoid against the plane normal.
fn plane_ellipsoid(plane: &GeomPose, ell: &GeomPose, size: Vec3, margin: f64, out: &mut PreContacts) {
    let n = col(plane.mat, 2);
    let local = mat_t_vec(ell.mat, n);
    let scaled = [local[0] * size[0], local[1] * size[1], local[2] * size[2]];
    let sup = scale(normalize(scaled), -1.0);
    let pos = add(ell.pos, mat_vec(ell.mat, [sup[0] * size[0], sup[1] * size[1], sup[2] * size[2]]));
    let dist = dot(n, sub(pos, plane.pos));
    if dist > margin {
        return;
    }
    out.push(dist, add_scaled(pos, n, -dist / 2.0), n, None);
}

/// Up to four contacts: the deepest rim point of the near cap, the rim point
/// of the far cap on the same side, and two more points on the near cap rim
/// (120 degrees either side of the first) placed halfway in.
fn plane_cylinder(plane: &GeomPose, cyl: &GeomPose, size: Vec3, margin: f64, out: &mut PreContacts) {
    let n = col(plane.mat, 2);
    let mut axis = col(cyl.mat, 2);
    let mut prjaxis = dot(n, axis);
    // Make the axis point towards the plane.
    if prjaxis > 0.0 {
        axis = scale(axis, -1.0);
        prjaxis = -prjaxis;
    }
    // Radial direction towards the plane, scaled to the radius; when the
    // axis is along the normal any radial direction will do: the
    // cylinder's x axis.
    let mut vec = sub(scale(axis, prjaxis), n);
    let len = norm(vec);
    vec = if len >= MINVAL { scale(vec, size[0] / len) } else { scale(col(cyl.mat, 0), size[0]) };
    let prjvec = dot(vec, n);
    let axis = scale(axis, size[1]);
    let prjaxis = prjaxis * size[1];
    let dist0 = dot(n, sub(cyl.pos, plane.pos));

    let d1 = dist0 + prjaxis + prjvec;
    if d1 > margin {
        return;
    }
    out.push(d1, add_scaled(add(add(cyl.pos, vec), axis), n, -d1 / 2.0), n, None);

    let d2 = dist0 - prjaxis + prjvec;
    if d2 <= margin {
        out.push(d2, add_scaled(sub(add(cyl.pos, vec), axis), n, -d2 / 2.0), n, None);
    }

    let d3 = dist0 + prjaxis - prjvec * 0.5;
    if d3 <= margin {
        let side = scale(normalize(cross(vec, axis)), size[0] * 3f64.sqrt() * 0.5);
        let base = add_scaled(add(cyl.pos, axis), vec, -0.5);
        out.push(d3, add_scaled(add(base, side), n, -d3 / 2.0), n, None);
        out.push(d3, add_scaled(sub(base, side), n, -d3 / 2.0), n, None);
    }
}

/// The box corners on the plane's side of the box centre, in corner order
/// (x fastest), at most four.
fn plane_box(plane: &GeomPose, bx: &GeomPose, size: Vec3, margin: f64, out: &mut PreContacts) {
    let n = col(plane.mat, 2);
    let dist = dot(n, sub(bx.pos, plane.pos));
    let mut found = 0;
    for i in 0..8 {
        let local = [
            if i & 1 != 0 { size[0] } else { -size[0] },
            if i & 2 != 0 { size[1] } else { -size[1] },
            if i & 4 != 0 { size[2] } else { -size[2] },
        ];
        let corner = mat_vec(bx.mat, local);
        let ldist = dot(n, corner);
        if dist + ldist > margin || ldist > 0.0 {
            continue;
        }
        let cdist = dist + ldist;
        out.push(cdist, add_scaled(add(corner, bx.pos), n, -cdist / 2.0), n, None);
        found += 1;
        if found >= 4 {
            break;
        }
    }
}

/// The sphere against the closest point of the capsule's segment.
fn sphere_capsule(sph: &GeomPose, r: f64, cap: &GeomPose, size: Vec3, margin: f64, out: &mut PreContacts) {
    let axis = col(cap.mat, 2);
    let t = dot(sub(sph.pos, cap.pos), axis).clamp(-size[1], size[1]);
    sphere_sphere(sph.pos, r, add_scaled(cap.pos, axis, t), size[0], margin, out);
}

/// Closest points of the two segments, one contact; two contacts when the
/// axes are parallel (`1 - (a1.a2)^2 < 1e-8`), at the ends of the overlap of
/// the segments along the axis (duplicated when they do not overlap).
fn capsule_capsule(c1: &GeomPose, s1: Vec3, c2: &GeomPose, s2: Vec3, margin: f64, out: &mut PreContacts) {
    let (a1, a2) = (col(c1.mat, 2), col(c2.mat, 2));
    let (h1, h2) = (s1[1], s2[1]);
    let d = sub(c1.pos, c2.pos);
    let b = dot(a1, a2);
    let e1 = dot(a1, d);
    let e2 = dot(a2, d);
    let den = 1.0 - b * b;
    if den < 1e-8 {
        // Segment 2's ends, projected on axis 1, bound the overlap; each end
        // of the overlap is an endpoint of one segment, which is kept exact
        // while its partner is the closest point on the other segment.
        let s = -e1;
        let reach = h2 * b.abs();
        let sg = if b >= 0.0 { 1.0 } else { -1.0 };
        for lower in [true, false] {
            let proj = if lower { s - reach } else { s + reach };
            let lim = if lower { -h1 } else { h1 };
            let inner = if lower { proj > lim } else { proj < lim };
            let (q1, q2) = if inner {
                let q2 = add_scaled(c2.pos, a2, if lower { -sg * h2 } else { sg * h2 });
                (add_scaled(c1.pos, a1, dot(a1, sub(q2, c1.pos)).clamp(-h1, h1)), q2)
            } else {
                let q1 = add_scaled(c1.pos, a1, lim);
                (q1, add_scaled(c2.pos, a2, dot(a2, sub(q1, c2.pos)).clamp(-h2, h2)))
            };
            sphere_sphere(q1, s1[0], q2, s2[0], margin, out);
        }
        return;
    }
    let t = ((b * e2 - e1) / den).clamp(-h1, h1);
    let u = (b * t + e2).clamp(-h2, h2);
    let t = (b * u - e1).clamp(-h1, h1);
    sphere_sphere(add_scaled(c1.pos, a1, t), s1[0], add_scaled(c2.pos, a2, u), s2[0], margin, out);
}

/// Side, cap or rim contact, whichever region of the cylinder holds the
/// sphere centre; inside, the nearer of side and cap.
fn sphere_cylinder(sph: &GeomPose, r: f64, cyl: &GeomPose, size: Vec3, margin: f64, out: &mut PreContacts) {
    let axis = col(cyl.mat, 2);
    let v = sub(sph.pos, cyl.pos);
    let x = dot(v, axis);
    let along = scale(axis, x);
    let radial = sub(v, along);
    let radial2 = dot(radial, radial);
    let mut side = x.abs() < size[1];
    let mut cap = radial2 < size[0] * size[0];
    if side && cap {
        let dcap = size[1] - x.abs();
        let drad = size[0] - radial2.sqrt();
        if dcap < drad {
            side = false;
        } else {
            cap = false;
        }
    }
    if side {
        sphere_sphere(sph.pos, r, add(cyl.pos, along), size[0], margin, out);
        return;
    }
    let top = x > 0.0;
    if cap {
        let normal = if top { axis } else { scale(axis, -1.0) };
        let cap_center = add_scaled(cyl.pos, normal, size[1]);
        let dist = dot(sub(sph.pos, cap_center), normal) - r;
        if dist <= margin {
            out.push(dist, add_scaled(sph.pos, normal, -(r + dist / 2.0)), scale(normal, -1.0), None);
        }
        return;
    }
    let rim = add(add_scaled(cyl.pos, axis, if top { size[1] } else { -size[1] }), scale(radial, size[0] / radial2.sqrt()));
    sphere_sphere(sph.pos, r, rim, 0.0, margin, out);
}

/// Closest point of the box to the sphere centre; a centre inside the box
/// is pushed out through the face of least penetration (the first such axis
/// on ties; a centre on a mid-plane counts as on its negative side).
pub(crate) fn sphere_box(center: Vec3, r: f64, bx: &GeomPose, size: Vec3, margin: f64, out: &mut PreContacts) {
    let c = mat_t_vec(bx.mat, sub(center, bx.pos));
    let cl = [c[0].clamp(-size[0], size[0]), c[1].clamp(-size[1], size[1]), c[2].clamp(-size[2], size[2])];
    let diff = sub(c, cl);
    let len = norm(diff);
    if len > MINVAL {
        let dist = len - r;
        if dist > margin {
            return;
        }
        let n = mat_vec(bx.mat, scale(diff, -1.0 / len));
        let on_box = add(bx.pos, mat_vec(bx.mat, cl));
        let on_sphere = add_scaled(center, n, r);
        out.push(dist, scale(add(on_sphere, on_box), 0.5), n, None);
        return;
    }
    let pen = [size[0] - c[0].abs(), size[1] - c[1].abs(), size[2] - c[2].abs()];
    let mut k = 0;
    for i in 1..3 {
        if pen[i] < pen[k] {
            k = i;
        }
    }
    let dist = -pen[k] - r;
    if dist > margin {
        return;
    }
    let side = if c[k] > 0.0 { 1.0 } else { -1.0 };
    let mut nl = [0.0; 3];
    nl[k] = -side;
    let n = mat_vec(bx.mat, nl);
    let mut face = c;
    face[k] = side * size[k];
    let on_box = add(bx.pos, mat_vec(bx.mat, face));
    let on_sphere = add_scaled(center, n, r);
    out.push(dist, scale(add(on_sphere, on_box), 0.5), n, None);
}
