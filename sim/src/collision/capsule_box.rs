//! Capsule-box, as MuJoCo 4.0.1 does it: up to two sphere-box contacts at
//! chosen points of the capsule's segment.
//!
//! The first point is the segment point closest to the box, found among
//! (a) the segment ends against the box faces and (b) the segment against
//! the twelve box edges. The second point, when the closest feature allows
//! the capsule to lie along the box, is where the segment, followed from the
//! first point, stops being "over" the box: at the other end of the segment,
//! or where it crosses the boundary of the face (or edge span) it rests on.
//!
//! All coordinates below are in the box frame, with the segment written as
//! `c + ha * t`, `t` in [-1, 1] (`ha` the half axis).

use super::narrow::{sphere_box, PreContacts};
use super::GeomPose;
use mxt_math::*;

/// The feature that gave the closest point.
enum Closest {
    /// A segment end (`end` = -1 or 1) nearest to a face (`face` = the
    /// clamped axis) or inside the box (`face` = None).
    End { end: f64, face: Option<usize> },
    /// The segment against an edge along axis `edge` that starts at box
    /// corner `corner`; `at_corner` when the closest edge point is an edge
    /// end (then `corner` is that end).
    Edge { edge: usize, corner: usize, at_corner: bool, edge_param: f64 },
}

fn bit(x: usize, k: usize) -> bool {
    x & (1 << k) != 0
}

fn single_bit(x: usize) -> Option<usize> {
    match x {
        1 => Some(0),
        2 => Some(1),
        4 => Some(2),
        _ => None,
    }
}

pub(crate) fn capsule_box(cap: &GeomPose, csize: [f64; 3], bx: &GeomPose, s: [f64; 3], margin: f64, out: &mut PreContacts) {
    let (radius, half) = (csize[0], csize[1]);
    let c = mat_t_vec(bx.mat, sub(cap.pos, bx.pos));
    let axis = mat_t_vec(bx.mat, col(cap.mat, 2));
    let ha = scale(axis, half);
    // Which octant the half axis points into, one bit per positive component.
    let axisdir = (ha[0] > 0.0) as usize + 2 * (ha[1] > 0.0) as usize + 4 * (ha[2] > 0.0) as usize;

    // Squared distances are compared against this linear bound on purpose:
    // it only has to exceed any candidate MuJoCo would accept.
    let mut best = margin + 2.0 * (radius + half + s[0] + s[1] + s[2]);
    let mut seg = 0.0;
    let mut closest: Option<Closest> = None;

    // (a) Segment ends against faces: skipped when the end is outside the
    // box along two or more axes (an edge or corner is nearer then).
    for end in [-1.0, 1.0] {
        let tip = add_scaled(c, ha, end);
        let mut on_box = tip;
        let mut outside = 0;
        let mut face = None;
        for j in 0..3 {
            if on_box[j] < -s[j] {
                outside += 1;
                face = Some(j);
                on_box[j] = -s[j];
            } else if on_box[j] > s[j] {
                outside += 1;
                face = Some(j);
                on_box[j] = s[j];
            }
        }
        if outside > 1 {
            continue;
        }
        let d = sub(on_box, tip);
        let d2 = dot(d, d);
        if d2 < best {
            best = d2;
            seg = end;
            closest = Some(Closest::End { end, face });
        }
    }

    // (b) The segment against each edge: edge along axis j from the corner
    // with bit j clear, parametrized from its midpoint by x1 in [-1, 1].
    for corner in 0..8 {
        for j in 0..3 {
            if bit(corner, j) {
                continue;
            }
            let mut mid = [
                if bit(corner, 0) { s[0] } else { -s[0] },
                if bit(corner, 1) { s[1] } else { -s[1] },
                if bit(corner, 2) { s[2] } else { -s[2] },
            ];
            mid[j] = 0.0;
            let mut dif = sub(mid, c);
            // Normal equations of min |mid + e_j s_j x1 - c - ha x2|.
            let u = -s[j] * dif[j];
            let v = dot(ha, dif);
            let ma = s[j] * s[j];
            let mb = -s[j] * ha[j];
            let mc = half * half;
            let det = ma * mc - mb * mb;
            if det.abs() < MINVAL {
                continue;
            }
            let idet = 1.0 / det;
            let mut x1 = (mc * u - mb * v) * idet;
            let mut x2 = (ma * v - mb * u) * idet;
            let mut edge_end = 1; // 0: low end, 1: interior, 2: high end
            if x1 > 1.0 {
                x1 = 1.0;
                edge_end = 2;
                x2 = (v - mb) / mc;
            } else if x1 < -1.0 {
                x1 = -1.0;
                edge_end = 0;
                x2 = (v + mb) / mc;
            }
            // Segment parameter out of range: clamp it, then re-solve and
            // clamp the edge parameter.
            let clamped = if x2 > 1.0 {
                Some((1.0, (u - mb) / ma))
            } else if x2 < -1.0 {
                Some((-1.0, (u + mb) / ma))
            } else {
                None
            };
            if let Some((c2, c1)) = clamped {
                x2 = c2;
                x1 = c1;
                if x1 > 1.0 {
                    x1 = 1.0;
                    edge_end = 2;
                } else if x1 < -1.0 {
                    x1 = -1.0;
                    edge_end = 0;
                }
            }
            dif = add_scaled(dif, ha, -x2);
            dif[j] += s[j] * x1;
            let d2 = dot(dif, dif);
            if d2 < best - MINVAL {
                best = d2;
                seg = x2;
                let at_high = edge_end == 2;
                closest = Some(Closest::Edge {
                    edge: j,
                    corner: corner + if at_high { 1 << j } else { 0 },
                    at_corner: edge_end != 1,
                    edge_param: x1,
                });
            }
        }
    }
    let Some(closest) = closest else {
        return;
    };

    // The offset (in units of the half axis) from the first point to the second.
    let second: Option<f64> = match closest {
        Closest::Edge { corner, at_corner: true, .. } => {
            // Corner: the capsule can run along one box axis (the one whose
            // octant bit differs from the corner's, or the two that agree).
            let rel = axisdir ^ corner;
            if rel == 0 || rel == 7 {
                None
            } else {
                let (mul, k) = match single_bit(rel) {
                    Some(k) => (1.0, k),
                    None => (-1.0, single_bit(7 - rel).unwrap_or(0)),
                };
                let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
                let off = if axis[k] * axis[k] > 0.5 {
                    // Mostly along that axis: slide along the edge.
                    (1.0 - mul * seg).min(2.0 * s[k] / ha[k].abs())
                } else {
                    // Mostly across: slide over the face.
                    -(1.0 + mul * seg).min(2.0 * (s[k1] / ha[k1].abs()).min(s[k2] / ha[k2].abs()))
                };
                Some(off * mul)
            }
        }
        Closest::Edge { edge, corner, at_corner: false, edge_param } => {
            // Edge interior: a second point only when the capsule crosses the
            // edge towards one adjacent face ("X" rather than "T").
            let rel = (axisdir ^ corner) & (7 - (1 << edge));
            single_bit(rel).map(|_| {
                let k = edge;
                let (mut k1, k2) = ((edge + 1) % 3, (edge + 2) % 3);
                // Of the two faces at the edge, the one the axis is flatter to.
                if axis[k1].abs() > axis[k2].abs() {
                    k1 = k2;
                }
                let k2 = 3 - k - k1;
                let (mul, mut off) = if bit(rel, k2) { (1.0, 1.0 - seg) } else { (-1.0, 1.0 + seg) };
                off = off.min(2.0 * s[k2] / ha[k2].abs());
                let room = if bit(axisdir, k) == bit(rel, k2) { 1.0 - edge_param } else { 1.0 + edge_param };
                off = off.min(s[k] * room / ha[k].abs());
                off * mul
            })
        }
        Closest::End { face: None, .. } => None,
        Closest::End { end, face: Some(f) } => {
            // An end over a face: go towards the other end, stopping where
            // the segment leaves the face's slab.
            let mul = -end;
            let tip = add_scaled(c, ha, -mul);
            let mut off: f64 = 2.0;
            for i in 0..3 {
                if i == f {
                    continue;
                }
                let inv = mul / ha[i];
                for bound in [s[i], -s[i]] {
                    let e = (bound - tip[i]) * inv;
                    if 0.0 < e && e < off {
                        off = e;
                    }
                }
            }
            Some(off * mul)
        }
    };

    let world_axis = col(cap.mat, 2);
    sphere_box(add_scaled(cap.pos, world_axis, half * seg), radius, bx, s, margin, out);
    if let Some(off) = second {
        sphere_box(add_scaled(cap.pos, world_axis, half * (seg + off)), radius, bx, s, margin, out);
    }
}
