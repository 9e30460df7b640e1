//! Sensors: MuJoCo's three sensor stages under their names, each called at
//! MuJoCo's point of `forward` (docs/sim.md, "Sensors"):
//!
//! - [`sensor_pos`] (`mj_sensorPos`) after `fwd_position`: positions,
//!   orientations, lengths, limit distances, the magnetometer, the clock;
//! - [`sensor_vel`] (`mj_sensorVel`) after `fwd_velocity`: velocities, with
//!   [`subtree_vel`] (`mj_subtreeVel`) first when a subtree sensor needs it;
//! - [`sensor_acc`] (`mj_sensorAcc`) after `fwd_constraint`: forces and
//!   accelerations, with [`rne_post_constraint`] (`mj_rnePostConstraint`:
//!   `cacc`, `cfrc_int`, `cfrc_ext`) first when a sensor needs it.
//!
//! Each sensor writes `sensor_dim` values at `sensor_adr` of
//! `Data::sensordata`, then its cutoff is applied (real values clamped to
//! `[-cutoff, cutoff]`, positive ones from above, axes and quaternions never).
//! Noise is metadata, as in MuJoCo: no stage adds any. With the sensor
//! disable flag set, the stages leave `sensordata` as it is (as MuJoCo does).

use mxt_math::{cross, mat_t_vec, mat_vec, mul_quat, quat_conj, sub, v3, Vec3, MINVAL};
use mxt_scene::scene::{GeomType, ObjType, SensorDataType, SensorStage, SensorType};

use crate::data::Data;
use crate::efc::ConstraintType;
use crate::model::{disable, Model};
use crate::spatial::{cross_force, mul_inert_vec};

/// Position-dependent sensors (MuJoCo's `mj_sensorPos`).
pub fn sensor_pos(m: &Model, d: &mut Data) {
    run_stage(m, d, SensorStage::Pos);
}

/// Velocity-dependent sensors (MuJoCo's `mj_sensorVel`).
pub fn sensor_vel(m: &Model, d: &mut Data) {
    if m.disabled(disable::SENSOR) {
        return;
    }
    // The subtree momenta are computed only when a sensor reads them, as in MuJoCo.
    if m.sensor_type.iter().any(|t| matches!(t, SensorType::SubtreeLinVel | SensorType::SubtreeAngMom)) {
        subtree_vel(m, d);
    }
    run_stage(m, d, SensorStage::Vel);
}

/// Acceleration- and force-dependent sensors (MuJoCo's `mj_sensorAcc`).
pub fn sensor_acc(m: &Model, d: &mut Data) {
    if m.disabled(disable::SENSOR) {
        return;
    }
    let needs_rne = m.sensor_type.iter().any(|t| {
        matches!(t, SensorType::Accelerometer | SensorType::Force | SensorType::Torque | SensorType::FrameLinAcc | SensorType::FrameAngAcc)
    });
    if needs_rne {
        rne_post_constraint(m, d);
    }
    run_stage(m, d, SensorStage::Acc);
}

fn run_stage(m: &Model, d: &mut Data, stage: SensorStage) {
    if m.disabled(disable::SENSOR) {
        return;
    }
    for i in 0..m.nsensor {
        if m.sensor_needstage[i] != stage {
            continue;
        }
        let mut out = [0.0; 4];
        let dim = m.sensor_dim[i];
        compute(m, d, i, &mut out[..dim]);
        cutoff(m, i, &mut out[..dim]);
        let adr = m.sensor_adr[i];
        d.sensordata[adr..adr + dim].copy_from_slice(&out[..dim]);
    }
}

/// MuJoCo's cutoff: by the sensor's data type.
fn cutoff(m: &Model, i: usize, out: &mut [f64]) {
    let c = m.sensor_cutoff[i];
    if c <= 0.0 {
        return;
    }
    match m.sensor_datatype[i] {
        SensorDataType::Real => out.iter_mut().for_each(|x| *x = x.clamp(-c, c)),
        SensorDataType::Positive => out.iter_mut().for_each(|x| *x = x.min(c)),
        SensorDataType::Axis | SensorDataType::Quaternion => {}
    }
}

/// Sensor `i`'s values.
fn compute(m: &Model, d: &Data, i: usize, out: &mut [f64]) {
    use SensorType::*;
    let id = m.sensor_objid[i].max(0) as usize;
    let objtype = m.sensor_objtype[i];
    let reference = (m.sensor_refid[i] >= 0).then(|| (m.sensor_reftype[i], m.sensor_refid[i] as usize));
    match m.sensor_type[i] {
        // Position stage.
        Magnetometer => put(out, mat_t_vec(m9(&d.site_xmat, id), m.opt.magnetic)),
        JointPos => out[0] = d.qpos[m.jnt_qposadr[id]],
        TendonPos => out[0] = d.ten_length[id],
        ActuatorPos => out[0] = d.actuator_length[id],
        BallQuat => {
            let a = m.jnt_qposadr[id];
            let mut q = [d.qpos[a], d.qpos[a + 1], d.qpos[a + 2], d.qpos[a + 3]];
            mxt_math::normalize4(&mut q);
            out.copy_from_slice(&q);
        }
        JointLimitPos | JointLimitVel | JointLimitFrc | TendonLimitPos | TendonLimitVel | TendonLimitFrc => {
            let kind = if m.sensor_objtype[i] == ObjType::Joint { ConstraintType::LimitJoint } else { ConstraintType::LimitTendon };
            let e = &d.efc;
            // The first limit row of the object; none (not near its limit) reads 0.
            out[0] = (0..e.nefc).find(|&r| e.efc_type[r] == kind && e.efc_id[r] == id).map_or(0.0, |r| match m.sensor_type[i] {
                JointLimitPos | TendonLimitPos => e.efc_pos[r] - e.efc_margin[r],
                JointLimitVel | TendonLimitVel => e.efc_vel[r],
                _ => e.efc_force[r],
            });
        }
        FramePos => {
            let (pos, _, _) = frame(m, d, objtype, id);
            match reference {
                None => put(out, pos),
                Some((rt, rid)) => {
                    let (rpos, rmat, _) = frame(m, d, rt, rid);
                    put(out, mat_t_vec(rmat, sub(pos, rpos)));
                }
            }
        }
        FrameQuat => {
            let q = frame_quat(m, d, objtype, id);
            let q = match reference {
                None => q,
                Some((rt, rid)) => mul_quat(quat_conj(frame_quat(m, d, rt, rid)), q),
            };
            out.copy_from_slice(&q);
        }
        FrameXAxis | FrameYAxis | FrameZAxis => {
            let k = match m.sensor_type[i] {
                FrameXAxis => 0,
                FrameYAxis => 1,
                _ => 2,
            };
            let (_, mat, _) = frame(m, d, objtype, id);
            let axis = mxt_math::col(mat, k);
            match reference {
                None => put(out, axis),
                Some((rt, rid)) => put(out, mat_t_vec(frame(m, d, rt, rid).1, axis)),
            }
        }
        SubtreeCom => put(out, v3(&d.subtree_com[3 * id..])),
        Clock => out[0] = d.time,

        // Velocity stage.
        Velocimeter => out.copy_from_slice(&object_velocity(m, d, ObjType::Site, id, true)[3..6]),
        Gyro => out.copy_from_slice(&object_velocity(m, d, ObjType::Site, id, true)[0..3]),
        JointVel => out[0] = d.qvel[m.jnt_dofadr[id]],
        TendonVel => out[0] = d.ten_velocity[id],
        ActuatorVel => out[0] = d.actuator_velocity[id],
        BallAngVel => {
            let a = m.jnt_dofadr[id];
            out.copy_from_slice(&d.qvel[a..a + 3]);
        }
        FrameLinVel | FrameAngVel => {
            let lin = m.sensor_type[i] == FrameLinVel;
            let vel = object_velocity(m, d, objtype, id, false);
            match reference {
                None => out.copy_from_slice(if lin { &vel[3..6] } else { &vel[0..3] }),
                Some((rt, rid)) => {
                    // Relative to a moving frame: the difference of the two
                    // velocities, less the frame's rotation carrying the
                    // offset (linear), in the frame's axes.
                    let rvel = object_velocity(m, d, rt, rid, false);
                    let (rpos, rmat, _) = frame(m, d, rt, rid);
                    let rel = if lin {
                        let (pos, _, _) = frame(m, d, objtype, id);
                        let carried = cross(v3(&rvel[0..]), sub(pos, rpos));
                        sub(sub(v3(&vel[3..]), v3(&rvel[3..])), carried)
                    } else {
                        sub(v3(&vel[0..]), v3(&rvel[0..]))
                    };
                    put(out, mat_t_vec(rmat, rel));
                }
            }
        }
        SubtreeLinVel => put(out, v3(&d.subtree_linvel[3 * id..])),
        SubtreeAngMom => put(out, v3(&d.subtree_angmom[3 * id..])),

        // Acceleration stage.
        Touch => out[0] = touch(m, d, id),
        Accelerometer => out.copy_from_slice(&object_acceleration(m, d, ObjType::Site, id, true)[3..6]),
        Force | Torque => {
            let b = m.site_bodyid[id];
            let f = transform_spatial(
                &d.cfrc_int[6 * b..6 * b + 6],
                true,
                v3(&d.site_xpos[3 * id..]),
                v3(&d.subtree_com[3 * m.body_rootid[b]..]),
                Some(m9(&d.site_xmat, id)),
            );
            out.copy_from_slice(if m.sensor_type[i] == Force { &f[3..6] } else { &f[0..3] });
        }
        ActuatorFrc => out[0] = d.actuator_force[id],
        JointActuatorFrc => out[0] = d.qfrc_actuator[m.jnt_dofadr[id]],
        TendonActuatorFrc => {
            out[0] = (0..m.nu)
                .filter(|&a| m.actuator_trntype[a] == crate::model::TrnType::Tendon && m.actuator_trnid[a] == id)
                .map(|a| d.actuator_force[a])
                .sum();
        }
        FrameLinAcc => out.copy_from_slice(&object_acceleration(m, d, objtype, id, false)[3..6]),
        FrameAngAcc => out.copy_from_slice(&object_acceleration(m, d, objtype, id, false)[0..3]),
    }
}

#[inline]
fn put(out: &mut [f64], v: Vec3) {
    out.copy_from_slice(&v);
}

#[inline]
fn m9(mats: &[f64], id: usize) -> [f64; 9] {
    mxt_math::m9(&mats[9 * id..])
}

/// An object's frame: position, orientation (row-major, columns the axes)
/// and body. `Body` is the body's inertial frame, `XBody` its own frame.
fn frame(m: &Model, d: &Data, objtype: ObjType, id: usize) -> (Vec3, [f64; 9], usize) {
    match objtype {
        ObjType::Body => (v3(&d.xipos[3 * id..]), m9(&d.ximat, id), id),
        ObjType::Geom => (v3(&d.geom_xpos[3 * id..]), m9(&d.geom_xmat, id), m.geom_bodyid[id]),
        ObjType::Site => (v3(&d.site_xpos[3 * id..]), m9(&d.site_xmat, id), m.site_bodyid[id]),
        // XBody, and (never reached: the model admits frames only) the rest.
        _ => (v3(&d.xpos[3 * id..]), m9(&d.xmat, id), id),
    }
}

/// An object's orientation as a quaternion, composed from its body's (as
/// MuJoCo does, rather than converted back from the matrix).
fn frame_quat(m: &Model, d: &Data, objtype: ObjType, id: usize) -> [f64; 4] {
    let xquat = |b: usize| mxt_math::q4(&d.xquat[4 * b..]);
    match objtype {
        ObjType::Body => mul_quat(xquat(id), mxt_math::q4(&m.body_iquat[4 * id..])),
        ObjType::Geom => mul_quat(xquat(m.geom_bodyid[id]), mxt_math::q4(&m.geom_quat[4 * id..])),
        ObjType::Site => mul_quat(xquat(m.site_bodyid[id]), mxt_math::q4(&m.site_quat[4 * id..])),
        _ => xquat(id),
    }
}

/// A spatial vector (`[angular, linear]`) given at `from` seen at `to`: a
/// motion (the linear part changes) or, with `force`, a force (the moment
/// changes); then, with `rot`, in the axes of that frame (MuJoCo's
/// `mju_transformSpatial`).
fn transform_spatial(v: &[f64], force: bool, to: Vec3, from: Vec3, rot: Option<[f64; 9]>) -> [f64; 6] {
    let dif = sub(to, from);
    let (mut ang, mut lin) = (v3(&v[0..]), v3(&v[3..]));
    if force {
        ang = sub(ang, cross(dif, lin));
    } else {
        lin = sub(lin, cross(dif, ang));
    }
    if let Some(r) = rot {
        ang = mat_t_vec(r, ang);
        lin = mat_t_vec(r, lin);
    }
    [ang[0], ang[1], ang[2], lin[0], lin[1], lin[2]]
}

/// The velocity of an object's frame, `[angular, linear]`, in world axes or
/// (`local`) in the object's own (MuJoCo's `mj_objectVelocity`).
pub fn object_velocity(m: &Model, d: &Data, objtype: ObjType, id: usize, local: bool) -> [f64; 6] {
    let (pos, mat, b) = frame(m, d, objtype, id);
    let root = m.body_rootid[b];
    transform_spatial(&d.cvel[6 * b..6 * b + 6], false, pos, v3(&d.subtree_com[3 * root..]), local.then_some(mat))
}

/// The acceleration of an object's frame, `[angular, linear]` (MuJoCo's
/// `mj_objectAcceleration`): `cacc` of [`rne_post_constraint`] seen at the
/// frame, plus the centripetal term `omega x v`; gravity reads as an upward
/// acceleration, as an accelerometer's does.
pub fn object_acceleration(m: &Model, d: &Data, objtype: ObjType, id: usize, local: bool) -> [f64; 6] {
    let (pos, mat, b) = frame(m, d, objtype, id);
    let root = m.body_rootid[b];
    let mut acc = transform_spatial(&d.cacc[6 * b..6 * b + 6], false, pos, v3(&d.subtree_com[3 * root..]), local.then_some(mat));
    let vel = object_velocity(m, d, objtype, id, local);
    let c = cross(v3(&vel[0..]), v3(&vel[3..]));
    for k in 0..3 {
        acc[3 + k] += c[k];
    }
    acc
}

/// The force of contact `i` in its own frame, `[normal, tangent 1, tangent
/// 2, torsional and rolling torques]` (MuJoCo's `mj_contactForce`): its rows'
/// forces, pyramidal rows turned back into normal and tangent components.
/// Zero for a contact without rows.
pub fn contact_force(m: &Model, d: &Data, i: usize) -> [f64; 6] {
    let _ = m;
    let mut out = [0.0; 6];
    let Some(c) = d.contact.as_slice().get(i) else { return out };
    let a = c.efc_address;
    if a >= d.efc.nefc {
        return out;
    }
    let dim = (c.dim as usize).min(6);
    let f = &d.efc.efc_force;
    if d.efc.efc_type[a] == ConstraintType::ContactPyramidal && dim > 1 {
        // Each tangent direction k has the edge pair (2k, 2k+1); the normal is their sum.
        out[0] = f[a..a + 2 * (dim - 1)].iter().sum();
        for k in 0..dim - 1 {
            out[k + 1] = (f[a + 2 * k] - f[a + 2 * k + 1]) * c.friction[k];
        }
    } else {
        out[..dim].copy_from_slice(&f[a..a + dim]);
    }
    out
}

/// Touch: the normal forces of the contacts of the site's body whose ray,
/// from the contact point along the normal away from that body, meets the
/// site's volume (MuJoCo's rule; a contact point inside the site always
/// does).
fn touch(m: &Model, d: &Data, site: usize) -> f64 {
    let body = m.site_bodyid[site];
    let pos = v3(&d.site_xpos[3 * site..]);
    let mat = m9(&d.site_xmat, site);
    let size = v3(&m.site_size[3 * site..]);
    let mut sum = 0.0;
    for (ci, c) in d.contact.as_slice().iter().enumerate() {
        if c.efc_address >= d.efc.nefc {
            continue;
        }
        let (b1, b2) = (m.geom_bodyid[c.geom[0]], m.geom_bodyid[c.geom[1]]);
        if body != b1 && body != b2 {
            continue;
        }
        let f = contact_force(m, d, ci);
        if f[0] <= 0.0 {
            continue;
        }
        let mut ray = [c.frame[0] * f[0], c.frame[1] * f[0], c.frame[2] * f[0]];
        mxt_math::normalize3(&mut ray);
        if body == b2 {
            ray = [-ray[0], -ray[1], -ray[2]];
        }
        if ray_geom(pos, mat, size, c.pos, ray, m.site_type[site]) >= 0.0 {
            sum += f[0];
        }
    }
    sum
}

/// Distance along the ray `pnt + t vec` (t >= 0) to the surface of a geom
/// shape of `kind` and `size` at `pos`, `mat`; -1 when it misses. A ray
/// from inside meets the surface on its way out.
pub fn ray_geom(pos: Vec3, mat: [f64; 9], size: Vec3, pnt: Vec3, vec: Vec3, kind: GeomType) -> f64 {
    // In the shape's frame.
    let p = mat_t_vec(mat, sub(pnt, pos));
    let v = mat_t_vec(mat, vec);
    let mut best = f64::INFINITY;
    let mut take = |t: f64| {
        if t >= 0.0 && t < best {
            best = t;
        }
    };
    match kind {
        GeomType::Sphere => quadratic_hits(p, v, size[0], 1.0, &mut take),
        GeomType::Ellipsoid => {
            let s = size;
            let ps = [p[0] / s[0], p[1] / s[1], p[2] / s[2]];
            let vs = [v[0] / s[0], v[1] / s[1], v[2] / s[2]];
            quadratic_hits(ps, vs, 1.0, 1.0, &mut take);
        }
        GeomType::Cylinder | GeomType::Capsule => {
            let (r, h) = (size[0], size[1]);
            // The side: radial distance r with |z| <= h.
            let flat_p = [p[0], p[1], 0.0];
            let flat_v = [v[0], v[1], 0.0];
            quadratic_hits(flat_p, flat_v, r, 1.0, &mut |t| {
                if (p[2] + t * v[2]).abs() <= h {
                    take(t)
                }
            });
            if kind == GeomType::Capsule {
                for z in [-h, h] {
                    quadratic_hits([p[0], p[1], p[2] - z], v, r, 1.0, &mut |t| {
                        if (p[2] + t * v[2] - z) * z >= 0.0 {
                            take(t)
                        }
                    });
                }
            } else if v[2].abs() >= MINVAL {
                for z in [-h, h] {
                    let t = (z - p[2]) / v[2];
                    let (x, y) = (p[0] + t * v[0], p[1] + t * v[1]);
                    if x * x + y * y <= r * r {
                        take(t);
                    }
                }
            }
        }
        GeomType::Box => {
            // Each face: the plane of one axis at +-size, within the other two.
            for k in 0..3 {
                if v[k].abs() < MINVAL {
                    continue;
                }
                for s in [-size[k], size[k]] {
                    let t = (s - p[k]) / v[k];
                    let inside = (0..3).filter(|&j| j != k).all(|j| (p[j] + t * v[j]).abs() <= size[j]);
                    if inside {
                        take(t);
                    }
                }
            }
        }
        GeomType::Plane => {
            // The plane z = 0, from either side.
            if v[2].abs() >= MINVAL {
                take(-p[2] / v[2]);
            }
        }
    }
    if best.is_finite() {
        best
    } else {
        -1.0
    }
}

/// The roots `t` of `|p + t v|^2 = (r s)^2` passed to `hit` (none when the
/// ray misses or grazes the sphere).
fn quadratic_hits(p: Vec3, v: Vec3, r: f64, s: f64, hit: &mut dyn FnMut(f64)) {
    let a = mxt_math::dot(v, v);
    let b = mxt_math::dot(p, v);
    let c = mxt_math::dot(p, p) - r * r * s * s;
    let det = b * b - a * c;
    if a < MINVAL || det < MINVAL {
        return;
    }
    let sq = det.sqrt();
    hit((-b - sq) / a);
    hit((-b + sq) / a);
}

/// Subtree momenta (MuJoCo's `mj_subtreeVel`): per body, the linear
/// velocity of its subtree's centre of mass (`subtree_linvel`) and the
/// subtree's angular momentum about it (`subtree_angmom`).
pub fn subtree_vel(m: &Model, d: &mut Data) {
    let nb = m.nbody;
    let body_vel = |d: &Data, i: usize| {
        let root = m.body_rootid[i];
        transform_spatial(&d.cvel[6 * i..6 * i + 6], false, v3(&d.xipos[3 * i..]), v3(&d.subtree_com[3 * root..]), None)
    };
    // Each body's own momenta: linear (at its centre of mass), angular about it.
    for i in 0..nb {
        let v = body_vel(d, i);
        let mass = m.body_mass[i];
        let ximat = m9(&d.ximat, i);
        let mut w = mat_t_vec(ximat, v3(&v[0..]));
        for k in 0..3 {
            w[k] *= m.body_inertia[3 * i + k];
            d.subtree_linvel[3 * i + k] = mass * v[3 + k];
        }
        d.subtree_angmom[3 * i..3 * i + 3].copy_from_slice(&mat_vec(ximat, w));
    }
    // Momenta summed up the tree (children come after their parents), then
    // divided by the subtree's mass.
    for i in (0..nb).rev() {
        if i > 0 {
            let p = m.body_parentid[i];
            for k in 0..3 {
                d.subtree_linvel[3 * p + k] += d.subtree_linvel[3 * i + k];
            }
        }
        let inv = 1.0 / m.body_subtreemass[i].max(MINVAL);
        for k in 0..3 {
            d.subtree_linvel[3 * i + k] *= inv;
        }
    }
    // Angular momenta: each body's about its subtree's centre of mass, then
    // each subtree's about its parent's.
    for i in (1..nb).rev() {
        let p = m.body_parentid[i];
        let v = body_vel(d, i);
        let dx = sub(v3(&d.xipos[3 * i..]), v3(&d.subtree_com[3 * i..]));
        let dv = sub(v3(&v[3..]), v3(&d.subtree_linvel[3 * i..]));
        let own = cross(dx, mxt_math::scale(dv, m.body_mass[i]));
        for k in 0..3 {
            d.subtree_angmom[3 * i + k] += own[k];
            d.subtree_angmom[3 * p + k] += d.subtree_angmom[3 * i + k];
        }
        let dx = sub(v3(&d.subtree_com[3 * i..]), v3(&d.subtree_com[3 * p..]));
        let dv = sub(v3(&d.subtree_linvel[3 * i..]), v3(&d.subtree_linvel[3 * p..]));
        let carried = cross(dx, mxt_math::scale(dv, m.body_subtreemass[i]));
        for k in 0..3 {
            d.subtree_angmom[3 * p + k] += carried[k];
        }
    }
}

/// Body accelerations and forces after the constraint solve (MuJoCo's
/// `mj_rnePostConstraint`): `cfrc_ext` (applied wrenches and contact
/// forces), `cacc` (with `qacc`, gravity as the world's acceleration) and
/// `cfrc_int` (the force each body receives from its parent), com-based as
/// `cvel` is.
pub fn rne_post_constraint(m: &Model, d: &mut Data) {
    let nb = m.nbody;
    d.cfrc_ext.fill(0.0);
    for i in 1..nb {
        let x = &d.xfrc_applied[6 * i..6 * i + 6];
        if x.iter().all(|&v| v == 0.0) {
            continue;
        }
        // xfrc_applied is force then torque at the body's centre of mass.
        let spatial = [x[3], x[4], x[5], x[0], x[1], x[2]];
        let root = m.body_rootid[i];
        let f = transform_spatial(&spatial, true, v3(&d.subtree_com[3 * root..]), v3(&d.xipos[3 * i..]), None);
        d.cfrc_ext[6 * i..6 * i + 6].copy_from_slice(&f);
    }
    for ci in 0..d.contact.len() {
        let c = d.contact.as_slice()[ci];
        if c.efc_address >= d.efc.nefc {
            continue;
        }
        let lf = contact_force(m, d, ci);
        // The contact frame's rows are its axes: world = frame' * local.
        let frame = c.frame;
        let force = mat_t_vec(frame, [lf[0], lf[1], lf[2]]);
        let torque = mat_t_vec(frame, [lf[3], lf[4], lf[5]]);
        let spatial = [torque[0], torque[1], torque[2], force[0], force[1], force[2]];
        // The normal points from geom 1 to geom 2: geom 2's body receives
        // the force, geom 1's the opposite; the world takes none (MuJoCo's
        // `cfrc_ext` of body 0 stays zero).
        for (g, sign) in [(c.geom[0], -1.0), (c.geom[1], 1.0)] {
            let b = m.geom_bodyid[g];
            if b == 0 {
                continue;
            }
            let root = m.body_rootid[b];
            let f = transform_spatial(&spatial, true, v3(&d.subtree_com[3 * root..]), c.pos, None);
            for k in 0..6 {
                d.cfrc_ext[6 * b + k] += sign * f[k];
            }
        }
    }
    d.cacc[0..6].fill(0.0);
    if !m.disabled(disable::GRAVITY) {
        for k in 0..3 {
            d.cacc[3 + k] = -m.opt.gravity[k];
        }
    }
    d.cfrc_int[0..6].fill(0.0);
    for i in 1..nb {
        let p = m.body_parentid[i];
        let mut acc = [0.0; 6];
        acc.copy_from_slice(&d.cacc[6 * p..6 * p + 6]);
        if m.body_dofadr[i] >= 0 {
            let a = m.body_dofadr[i] as usize;
            let (mut dv, mut da) = ([0.0; 6], [0.0; 6]);
            for j in a..a + m.body_dofnum[i] {
                for k in 0..6 {
                    dv[k] += d.cdof_dot[6 * j + k] * d.qvel[j];
                    da[k] += d.cdof[6 * j + k] * d.qacc[j];
                }
            }
            for k in 0..6 {
                acc[k] += dv[k] + da[k];
            }
        }
        d.cacc[6 * i..6 * i + 6].copy_from_slice(&acc);
        let inert = &d.cinert[10 * i..10 * i + 10];
        let cvel = &d.cvel[6 * i..6 * i + 6];
        let f = mul_inert_vec(inert, &acc);
        let gyro = cross_force(cvel, &mul_inert_vec(inert, cvel));
        for k in 0..6 {
            d.cfrc_int[6 * i + k] = f[k] + gyro[k] - d.cfrc_ext[6 * i + k];
        }
    }
    for i in (1..nb).rev() {
        let p = m.body_parentid[i];
        for k in 0..6 {
            d.cfrc_int[6 * p + k] += d.cfrc_int[6 * i + k];
        }
    }
}
