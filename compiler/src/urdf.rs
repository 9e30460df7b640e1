//! URDF of an environment's agent (the root's subtree; without a task, the
//! subtree of the first body). docs/mtg.md ("URDF") states the rules:
//!
//! - one link per agent body, its frame = the MuJoCo body frame, with the
//!   compiled inertial (mass, ipos, iquat, principal inertia);
//! - hinges become `revolute` joints (`continuous` when unlimited), slides
//!   `prismatic`; limits are radians (metres) relative to the joint's `ref`;
//!   `effort` = |gear| times the control bound (and the force bound);
//! - a body with several joints gets a chain of massless links
//!   `{link}__dof{k}`, one per joint after the first, so each URDF joint
//!   turns about its own MuJoCo anchor; a non-zero anchor of the last joint
//!   adds a `{link}__anchor` link and a fixed joint back to the body frame;
//! - a free root is the base link; any other root hangs from a `world` link;
//! - geoms become visual + collision elements: sphere, box, cylinder as
//!   such; a capsule (URDF has none) as a cylinder plus two end spheres;
//!   only geoms that can collide (contype or conaffinity) get collisions;
//! - names keep `[A-Za-z0-9_]` and map every other character to `_`; a
//!   clash gets `_2`, `_3`, ... in body order ([`link_names`]).

use std::collections::BTreeSet;
use std::fmt::Write;

use crate::compiled::{self, Compiled};
use crate::error::{Error, Result};
use crate::scene::{Actuator, Body, GeomType, JointType, Quat, Scene, Vec3, QUAT_IDENTITY};
use mxt_math as math;

/// Stands for "no limit" in the URDF `velocity` attribute, which URDF requires
/// and MuJoCo does not have.
pub const UNBOUNDED_VELOCITY: f64 = 1000.0;

/// Mass (kg) and principal inertia (kg m^2) of the `{link}__dof{k}` links
/// between two joints of one body. Simulators (MuJoCo's URDF loader among
/// them) reject a massless link that moves on its own joint; these values
/// are far below any body of the benchmark, so the dynamics stay those of the
/// MJCF to well under its solver tolerance.
pub const DOF_LINK_MASS: f64 = 1e-6;
pub const DOF_LINK_INERTIA: f64 = 1e-9;

/// The agent as URDF (compiling the scene for inertials and geom frames).
pub fn write_urdf(scene: &Scene) -> Result<String> {
    let compiled = compiled::compile(scene)?;
    write_urdf_compiled(scene, &compiled)
}

/// [`write_urdf`] with the compiled quantities at hand.
pub fn write_urdf_compiled(scene: &Scene, compiled: &Compiled) -> Result<String> {
    if compiled.bodies.len() != scene.bodies.len() || compiled.geoms.len() != scene.bodies.len() {
        return Err(Error::invalid(format!("URDF of {}", scene.model), "compiled quantities do not match the scene's bodies"));
    }
    let mut w = Writer { scene, compiled, out: String::new(), names: Names::default() };
    w.write()?;
    Ok(w.out)
}

/// The agent's bodies (scene indices) and their URDF link names, in body order.
pub fn link_names(scene: &Scene) -> Result<Vec<(usize, String)>> {
    let root = agent_root(scene)?;
    let mut names = Names::default();
    Ok(agent_bodies(scene, root).into_iter().map(|b| (b, names.unique(&scene.bodies[b].name, &format!("body{b}")))).collect())
}

/// `name` with every character outside `[A-Za-z0-9_]` replaced by `_`.
pub fn sanitize(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect()
}

fn agent_root(scene: &Scene) -> Result<usize> {
    let ctx = || format!("URDF of {}", scene.model);
    if scene.bodies.len() < 2 {
        return Err(Error::invalid(ctx(), "the scene has no body besides the world"));
    }
    match &scene.task {
        Some(t) => scene
            .body_index(&t.root)
            .filter(|&i| i != 0)
            .ok_or_else(|| Error::invalid(ctx(), format!("task root '{}' is not a body of the scene", t.root))),
        None => Ok(1),
    }
}

fn agent_bodies(scene: &Scene, root: usize) -> Vec<usize> {
    let mut inside = vec![false; scene.bodies.len()];
    let mut v = Vec::new();
    for (i, b) in scene.bodies.iter().enumerate().skip(1) {
        if i == root || (b.parent != 0 && inside[b.parent]) {
            inside[i] = true;
            v.push(i);
        }
    }
    v
}

/// Unique URDF names (links and joints share one pool, so a name is never
/// ambiguous in tools that mix them).
#[derive(Default)]
struct Names {
    taken: BTreeSet<String>,
}

impl Names {
    fn unique(&mut self, raw: &str, fallback: &str) -> String {
        let base = if raw.is_empty() { fallback.to_string() } else { sanitize(raw) };
        let mut name = base.clone();
        let mut n = 2;
        while self.taken.contains(&name) {
            name = format!("{base}_{n}");
            n += 1;
        }
        self.taken.insert(name.clone());
        name
    }
}

struct Writer<'a> {
    scene: &'a Scene,
    compiled: &'a Compiled,
    out: String,
    names: Names,
}

/// A number as URDF text: shortest round-trip form, never `-0`; exponent
/// form for very small or large magnitudes (which plain decimals would spell
/// out in dozens of digits).
fn num(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if x.abs() < 1e-5 || x.abs() >= 1e15 {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

fn vec3(v: Vec3) -> String {
    format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]))
}

/// URDF `rpy` (fixed axes X, Y, Z: R = Rz(yaw) Ry(pitch) Rx(roll)) of a quaternion.
pub fn quat_to_rpy(q: Quat) -> Vec3 {
    let m = math::quat_to_mat(math::quat_normalize(q));
    let sp = (-m[6]).clamp(-1.0, 1.0);
    let pitch = sp.asin();
    if sp.abs() < 1.0 - 1e-12 {
        [m[7].atan2(m[8]), pitch, m[3].atan2(m[0])]
    } else {
        // Gimbal lock: only roll -/+ yaw is defined; put it all in yaw.
        [0.0, pitch, (-m[1]).atan2(m[4])]
    }
}

fn origin(pos: Vec3, quat: Quat) -> String {
    let rpy = if quat == QUAT_IDENTITY { [0.0; 3] } else { quat_to_rpy(quat) };
    format!("<origin xyz=\"{}\" rpy=\"{}\"/>", vec3(pos), vec3(rpy))
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Largest force the actuators on `joint` can apply: |gear| x the control
/// bound (1 without `ctrllimited`), capped by the force bound. Tendon
/// actuators have no one joint and URDF no tendons: they are left out.
fn effort(actuators: &[Actuator], joint: &str) -> f64 {
    actuators
        .iter()
        .filter(|a| a.trntype == crate::scene::TrnType::Joint && a.joint == joint)
        .map(|a| {
            let mut e = a.gear[0].abs();
            if a.ctrllimited {
                e *= a.ctrlrange[0].abs().max(a.ctrlrange[1].abs());
            }
            if a.forcelimited {
                e = e.min(a.forcerange[0].abs().max(a.forcerange[1].abs()));
            }
            e
        })
        .sum()
}

impl Writer<'_> {
    fn ctx(&self, body: &Body) -> String {
        format!("URDF of {}: body '{}'", self.scene.model, body.name)
    }

    fn write(&mut self) -> Result<()> {
        let scene = self.scene;
        let root = agent_root(scene)?;
        let bodies = agent_bodies(scene, root);
        let links = link_names(scene)?;
        for (_, l) in &links {
            self.names.taken.insert(l.clone());
        }
        let link_of = |b: usize| links.iter().find(|(i, _)| *i == b).map(|(_, l)| l.clone());
        let robot = xml_escape(&sanitize(&scene.model));
        let _ = writeln!(self.out, "<?xml version=\"1.0\"?>");
        let _ = writeln!(self.out, "<robot name=\"{robot}\">");

        let root_body = &scene.bodies[root];
        let free_root = root_body.joints.iter().any(|j| j.kind == JointType::Free);
        if free_root && root_body.joints.len() > 1 {
            return Err(Error::invalid(self.ctx(root_body), "a free joint together with other joints on the root"));
        }
        let world = if free_root {
            None
        } else {
            let w = self.names.unique("world", "world");
            let _ = writeln!(self.out, "  <link name=\"{w}\"/>");
            Some(w)
        };
        for &b in &bodies {
            let body = &scene.bodies[b];
            let link = link_of(b).expect("every agent body has a link name");
            self.write_link(b, &link)?;
            let parent_link = if b == root {
                match &world {
                    Some(w) => w.clone(),
                    None => continue,
                }
            } else {
                link_of(body.parent).expect("an agent body's parent is an agent body")
            };
            self.write_joints(b, &parent_link, &link)?;
        }
        let _ = writeln!(self.out, "</robot>");
        Ok(())
    }

    fn write_link(&mut self, b: usize, link: &str) -> Result<()> {
        let body = &self.scene.bodies[b];
        let cb = &self.compiled.bodies[b];
        let _ = writeln!(self.out, "  <link name=\"{link}\">");
        if cb.mass > 0.0 {
            let i = cb.inertia;
            let _ = writeln!(self.out, "    <inertial>");
            let _ = writeln!(self.out, "      {}", origin(cb.ipos, cb.iquat));
            let _ = writeln!(self.out, "      <mass value=\"{}\"/>", num(cb.mass));
            let _ = writeln!(
                self.out,
                "      <inertia ixx=\"{}\" ixy=\"0\" ixz=\"0\" iyy=\"{}\" iyz=\"0\" izz=\"{}\"/>",
                num(i[0]),
                num(i[1]),
                num(i[2])
            );
            let _ = writeln!(self.out, "    </inertial>");
        }
        for (gi, g) in body.geoms.iter().enumerate() {
            let cg = &self.compiled.geoms[b][gi];
            // (geometry element, pose in the body frame) pieces of this geom.
            let mut pieces: Vec<(String, Vec3, Quat)> = Vec::new();
            match g.kind {
                GeomType::Sphere => pieces.push((format!("<sphere radius=\"{}\"/>", num(cg.size[0])), cg.pos, cg.quat)),
                GeomType::Box => pieces.push((format!("<box size=\"{}\"/>", vec3(cg.size.map(|s| 2.0 * s))), cg.pos, cg.quat)),
                GeomType::Cylinder => pieces.push((
                    format!("<cylinder radius=\"{}\" length=\"{}\"/>", num(cg.size[0]), num(2.0 * cg.size[1])),
                    cg.pos,
                    cg.quat,
                )),
                GeomType::Capsule => {
                    let (r, h) = (cg.size[0], cg.size[1]);
                    pieces.push((format!("<cylinder radius=\"{}\" length=\"{}\"/>", num(r), num(2.0 * h)), cg.pos, cg.quat));
                    for sign in [1.0, -1.0] {
                        let end = math::add(cg.pos, math::quat_rotate(cg.quat, [0.0, 0.0, sign * h]));
                        pieces.push((format!("<sphere radius=\"{}\"/>", num(r)), end, cg.quat));
                    }
                }
                GeomType::Ellipsoid | GeomType::Plane => {
                    return Err(Error::invalid(self.ctx(body), format!("geom {gi} is a {}, which URDF cannot express", g.kind.keyword())))
                }
            }
            let collides = g.contype != 0 || g.conaffinity != 0;
            let rgba = g.rgba.map(num).join(" ");
            for (geometry, pos, quat) in &pieces {
                let _ = writeln!(self.out, "    <visual>");
                let _ = writeln!(self.out, "      {}", origin(*pos, *quat));
                let _ = writeln!(self.out, "      <geometry>{geometry}</geometry>");
                let _ = writeln!(self.out, "      <material name=\"{link}_geom{gi}\"><color rgba=\"{rgba}\"/></material>");
                let _ = writeln!(self.out, "    </visual>");
                if collides {
                    let _ = writeln!(self.out, "    <collision>");
                    let _ = writeln!(self.out, "      {}", origin(*pos, *quat));
                    let _ = writeln!(self.out, "      <geometry>{geometry}</geometry>");
                    let _ = writeln!(self.out, "    </collision>");
                }
            }
        }
        let _ = writeln!(self.out, "  </link>");
        Ok(())
    }

    /// The joints from `parent_link` to body `b`'s link (see the module doc).
    fn write_joints(&mut self, b: usize, parent_link: &str, link: &str) -> Result<()> {
        let body = &self.scene.bodies[b];
        if body.joints.is_empty() {
            let name = self.names.unique(&format!("{link}__fixed"), "fixed");
            self.joint_fixed(&name, parent_link, link, body.pos, body.quat);
            return Ok(());
        }
        let mut prev_link = parent_link.to_string();
        // Pose of the next joint frame in `prev_link`'s frame.
        let mut next_pos = body.pos;
        let mut next_quat = body.quat;
        let mut prev_anchor = [0.0; 3];
        let n = body.joints.len();
        for (k, j) in body.joints.iter().enumerate() {
            let kind = match j.kind {
                JointType::Hinge if j.limited => "revolute",
                JointType::Hinge => "continuous",
                JointType::Slide if j.limited => "prismatic",
                JointType::Slide => {
                    return Err(Error::invalid(
                        self.ctx(body),
                        format!("slide joint '{}' is unlimited; URDF prismatic joints need limits", j.name),
                    ))
                }
                JointType::Free | JointType::Ball => {
                    let what = if j.kind == JointType::Free { "free" } else { "ball" };
                    return Err(Error::invalid(self.ctx(body), format!("{what} joint '{}' below the base link has no URDF form", j.name)));
                }
            };
            // Joint frame k: the body frame moved to anchor k (same orientation).
            let offset = math::sub(j.pos, prev_anchor);
            let pos = math::add(next_pos, math::quat_rotate(next_quat, offset));
            let last = k + 1 == n;
            let child = if last && j.pos == [0.0; 3] {
                link.to_string()
            } else if last {
                self.names.unique(&format!("{link}__anchor"), "anchor")
            } else {
                self.names.unique(&format!("{link}__dof{}", k + 1), "dof")
            };
            if last && child != link {
                let _ = writeln!(self.out, "  <link name=\"{child}\"/>");
            } else if !last {
                let (m, i) = (num(DOF_LINK_MASS), num(DOF_LINK_INERTIA));
                let _ = writeln!(self.out, "  <link name=\"{child}\">");
                let _ = writeln!(self.out, "    <inertial>");
                let _ = writeln!(self.out, "      <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>");
                let _ = writeln!(self.out, "      <mass value=\"{m}\"/>");
                let _ = writeln!(self.out, "      <inertia ixx=\"{i}\" ixy=\"0\" ixz=\"0\" iyy=\"{i}\" iyz=\"0\" izz=\"{i}\"/>");
                let _ = writeln!(self.out, "    </inertial>");
                let _ = writeln!(self.out, "  </link>");
            }
            let name = self.names.unique(&j.name, &format!("{link}__joint{k}"));
            let e = effort(&self.scene.actuators, &j.name);
            let _ = writeln!(self.out, "  <joint name=\"{name}\" type=\"{kind}\">");
            let _ = writeln!(self.out, "    <parent link=\"{prev_link}\"/>");
            let _ = writeln!(self.out, "    <child link=\"{child}\"/>");
            let _ = writeln!(self.out, "    {}", origin(pos, next_quat));
            let _ = writeln!(self.out, "    <axis xyz=\"{}\"/>", vec3(math::normalize_or_keep(j.axis)));
            if j.limited {
                let _ = writeln!(
                    self.out,
                    "    <limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
                    num(j.range[0] - j.ref_),
                    num(j.range[1] - j.ref_),
                    num(e),
                    num(UNBOUNDED_VELOCITY)
                );
            } else {
                let _ = writeln!(self.out, "    <limit effort=\"{}\" velocity=\"{}\"/>", num(e), num(UNBOUNDED_VELOCITY));
            }
            let _ = writeln!(self.out, "  </joint>");
            if last && child != link {
                let name = self.names.unique(&format!("{link}__anchor_fixed"), "fixed");
                self.joint_fixed(&name, &child, link, math::scale(j.pos, -1.0), QUAT_IDENTITY);
            }
            prev_link = child;
            prev_anchor = j.pos;
            next_pos = [0.0; 3];
            next_quat = QUAT_IDENTITY;
        }
        Ok(())
    }

    fn joint_fixed(&mut self, name: &str, parent: &str, child: &str, pos: Vec3, quat: Quat) {
        let _ = writeln!(self.out, "  <joint name=\"{name}\" type=\"fixed\">");
        let _ = writeln!(self.out, "    <parent link=\"{parent}\"/>");
        let _ = writeln!(self.out, "    <child link=\"{child}\"/>");
        let _ = writeln!(self.out, "    {}", origin(pos, quat));
        let _ = writeln!(self.out, "  </joint>");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_reproduces_the_rotation() {
        for q in [[0.3, -0.5, 0.7, 0.1], [1.0, 0.0, 0.0, 0.0], [0.5f64.sqrt(), 0.0, 0.5f64.sqrt(), 0.0], [0.0, 0.0, 0.0, 1.0]] {
            let q = math::quat_normalize(q);
            let [r, p, y] = quat_to_rpy(q);
            let back = math::mul_quat(
                math::axis_angle([0.0, 0.0, 1.0], y),
                math::mul_quat(math::axis_angle([0.0, 1.0, 0.0], p), math::axis_angle([1.0, 0.0, 0.0], r)),
            );
            let (m1, m2) = (math::quat_to_mat(q), math::quat_to_mat(back));
            assert!(m1.iter().zip(&m2).all(|(a, b)| (a - b).abs() < 1e-9), "{q:?}");
        }
    }

    #[test]
    fn sanitize_keeps_only_identifier_characters() {
        assert_eq!(sanitize("$ Body 4_0"), "__Body_4_0");
        assert_eq!(sanitize("torso/0"), "torso_0");
    }
}
