//! Box-box: separating-axis test over the 15 axes, then either a face
//! manifold (the incident face clipped to the reference face, up to eight
//! points) or a single edge-edge contact.
//!
//! Axis choice: face axes of the two boxes interleaved (box 1 axis i, then
//! box 2 axis i), each taking over only on a strictly smaller overlap; the
//! smallest edge-axis overlap wins over the best face only when smaller by
//! 5% of the face overlap's magnitude (MuJoCo prefers face contacts; the 5%
//! was measured against MuJoCo 4.0.1 and reproduces its choice in shallow
//! contacts, see docs/collision.md). Any axis separating the boxes by more
//! than the margin means no contact.

use super::narrow::PreContacts;
use super::GeomPose;
use mxt_math::*;

/// An edge axis must beat the best face axis by this fraction of the face
/// overlap to be used.
const FACE_PREFERENCE: f64 = 0.05;

/// A polygon in the reference face frame: (u, v, height over the face).
struct Poly {
    pts: [Vec3; 8],
    len: usize,
}

impl Poly {
    fn push(&mut self, p: Vec3) {
        if self.len < 8 {
            self.pts[self.len] = p;
            self.len += 1;
        }
    }

    /// Keeps the part with `sign * (p[axis] - bound) <= 0`, walking the
    /// edges in order: each inside vertex, then the crossing point of an edge
    /// that leaves or enters.
    fn clip(&self, axis: usize, bound: f64, sign: f64) -> Poly {
        let mut out = Poly { pts: [[0.0; 3]; 8], len: 0 };
        for i in 0..self.len {
            let a = self.pts[i];
            let b = self.pts[(i + 1) % self.len];
            let fa = sign * (a[axis] - bound);
            let fb = sign * (b[axis] - bound);
            let (ina, inb) = (fa <= 0.0, fb <= 0.0);
            if ina {
                out.push(a);
            }
            if ina != inb {
                let t = fa / (fa - fb);
                out.push(add_scaled(a, sub(b, a), t));
            }
        }
        out
    }
}

pub(crate) fn box_box(b1: &GeomPose, s1: [f64; 3], b2: &GeomPose, s2: [f64; 3], margin: f64, out: &mut PreContacts) {
    let pos21 = mat_t_vec(b1.mat, sub(b2.pos, b1.pos));
    let pos12 = mat_t_vec(b2.mat, sub(b1.pos, b2.pos));
    let rot21 = mat_t_mat(b1.mat, b2.mat); // box 2's axes (columns) in box 1's frame
    let rot12 = transpose(rot21);
    let ra = abs_mat(rot21);
    let rat = transpose(ra);
    let plen2 = mat_vec(ra, s2); // box 2's half extent along box 1's axes
    let plen1 = mat_vec(rat, s1);

    // Face axes. `code` 0..5: face of box 1 (axis, +3 for the negative side);
    // 6..11: face of box 2; 12..: edge pair.
    let mut sep = margin + 3.0 * (s1[0] + s1[1] + s1[2] + s2[0] + s2[1] + s2[2]);
    let mut code = usize::MAX;
    for i in 0..3 {
        let c1 = -pos21[i].abs() + s1[i] + plen2[i];
        let c2 = -pos12[i].abs() + s2[i] + plen1[i];
        if c1 < -margin || c2 < -margin {
            return;
        }
        if c1 < sep {
            sep = c1;
            code = i + if pos21[i] < 0.0 { 3 } else { 0 };
        }
        if c2 < sep {
            sep = c2;
            code = 6 + i + if pos12[i] < 0.0 { 3 } else { 0 };
        }
    }

    // Edge axes: box 1 axis i cross box 2 axis j, in box 1's frame.
    let mut edge: Option<(usize, usize, Vec3)> = None;
    let mut edge_sep = f64::INFINITY;
    for i in 0..3 {
        for j in 0..3 {
            let r = [rot12[3 * j], rot12[3 * j + 1], rot12[3 * j + 2]];
            let mut ax = match i {
                0 => [0.0, -r[2], r[1]],
                1 => [r[2], 0.0, -r[0]],
                _ => [-r[1], r[0], 0.0],
            };
            let len = norm(ax);
            if len < MINVAL {
                continue;
            }
            ax = scale(ax, 1.0 / len);
            let along = dot(pos21, ax);
            let mut c3 = 0.0;
            for k in 0..3 {
                if k != i {
                    c3 += s1[k] * ax[k].abs();
                }
                if k != j {
                    c3 += s2[k] * ra[3 * i + (3 - k - j)] / len;
                }
            }
            c3 -= along.abs();
            if c3 < -margin {
                return;
            }
            if c3 < edge_sep {
                edge_sep = c3;
                edge = Some((i, j, if along < 0.0 { scale(ax, -1.0) } else { ax }));
            }
        }
    }
    match edge {
        Some((i, j, ax)) if edge_sep < sep - FACE_PREFERENCE * sep.abs() => {
            edge_contact(b1, s1, b2, s2, i, j, mat_vec(b1.mat, ax), edge_sep, out)
        }
        _ if code != usize::MAX => face_contacts(b1, s1, b2, s2, code, margin, out),
        _ => {}
    }
}

/// The reference face (of box 1 for codes 0..5, of box 2 for 6..11) and
/// the face of the other box most opposed to it, clipped to the reference
/// face rectangle; vertices higher than `margin` over the face are dropped.
fn face_contacts(b1: &GeomPose, s1: Vec3, b2: &GeomPose, s2: Vec3, code: usize, margin: f64, out: &mut PreContacts) {
    let on_box2 = code >= 6;
    let k0 = code % 3;
    let sign = if code % 6 >= 3 { -1.0 } else { 1.0 };
    let (rf, rs, inc, is) = if on_box2 { (b2, s2, b1, s1) } else { (b1, s1, b2, s2) };
    // Outward normal of the reference face, towards the other box.
    let w = scale(col(rf.mat, k0), sign);
    let (a1, a2) = ((k0 + 1) % 3, (k0 + 2) % 3);
    let (u, v) = (col(rf.mat, a1), col(rf.mat, a2));
    let (hu, hv) = (rs[a1], rs[a2]);
    let origin = add_scaled(rf.pos, w, rs[k0]);

    let dots = mat_t_vec(inc.mat, w);
    let mut k = 0;
    for i in 1..3 {
        if dots[i].abs() > dots[k].abs() {
            k = i;
        }
    }
    let side = if dots[k] > 0.0 { -1.0 } else { 1.0 };
    let (i1, i2) = ((k + 1) % 3, (k + 2) % 3);
    let center = add_scaled(inc.pos, col(inc.mat, k), side * is[k]);
    let mut poly = Poly { pts: [[0.0; 3]; 8], len: 0 };
    for (a, b) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
        let q = sub(add_scaled(add_scaled(center, col(inc.mat, i1), a * is[i1]), col(inc.mat, i2), b * is[i2]), origin);
        poly.push([dot(q, u), dot(q, v), dot(q, w)]);
    }
    let poly = poly.clip(0, hu, 1.0).clip(0, -hu, -1.0).clip(1, hv, 1.0).clip(1, -hv, -1.0);
    let normal = if on_box2 { scale(w, -1.0) } else { w };
    for p in &poly.pts[..poly.len] {
        if p[2] <= margin {
            let pos = add_scaled(add_scaled(add_scaled(origin, u, p[0]), v, p[1]), w, p[2] / 2.0);
            out.push(p[2], pos, normal, None);
        }
    }
}

/// One contact midway between the closest points of the two supporting
/// edges (box 1's edge along axis i farthest along the normal, box 2's edge
/// along axis j farthest against it); the distance is the overlap along the
/// edge axis.
#[allow(clippy::too_many_arguments)]
fn edge_contact(b1: &GeomPose, s1: Vec3, b2: &GeomPose, s2: Vec3, i: usize, j: usize, normal: Vec3, sep: f64, out: &mut PreContacts) {
    let d1 = mat_t_vec(b1.mat, normal);
    let d2 = mat_t_vec(b2.mat, normal);
    let mut l1 = [0.0; 3];
    let mut l2 = [0.0; 3];
    for k in 0..3 {
        if k != i {
            l1[k] = if d1[k] > 0.0 { s1[k] } else { -s1[k] };
        }
        if k != j {
            l2[k] = if d2[k] > 0.0 { -s2[k] } else { s2[k] };
        }
    }
    let e1 = add(b1.pos, mat_vec(b1.mat, l1));
    let e2 = add(b2.pos, mat_vec(b2.mat, l2));
    let (a1, a2) = (col(b1.mat, i), col(b2.mat, j));
    let (h1, h2) = (s1[i], s2[j]);
    let d = sub(e1, e2);
    let b = dot(a1, a2);
    let c1 = dot(a1, d);
    let c2 = dot(a2, d);
    let den = 1.0 - b * b;
    let t = ((b * c2 - c1) / den).clamp(-h1, h1);
    let uu = (b * t + c2).clamp(-h2, h2);
    let t = (b * uu - c1).clamp(-h1, h1);
    let mid = scale(add(add_scaled(e1, a1, t), add_scaled(e2, a2, uu)), 0.5);
    out.push(-sep, mid, normal, None);
}
