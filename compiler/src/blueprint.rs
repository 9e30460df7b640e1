//! Procedural morphology blueprints (data in `assets/blueprints/`) and their
//! expansion into an [`crate::agent::Agent`].
//!
//! A blueprint file holds every number of one family (ant, claw, centipede,
//! worm) in the units of the original Brax v1 configs (degrees, Euler angles,
//! capsule lengths tip to tip); `docs/blueprints.md` documents each field and
//! `docs/physics.md` how the Brax model is mapped onto MuJoCo. The code here
//! only knows the two layouts ([`Layout`]) and the variant rules (missing
//! parts, mass lists, size lists).

mod schema;

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

pub use schema::{Blueprint, Layout};

use crate::agent::{Agent, Foot};
use crate::assets;
use crate::error::{Error, Result};
use crate::scene::{Actuator, Body, Geom, GeomType, Joint, JointType, Quat, Scene, Vec3, QUAT_IDENTITY};
use mxt_math as math;
use schema::{JointDef, LegDef};

/// Procedural morphology families.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    Ant,
    Claw,
    Centipede,
    Worm,
}

impl Family {
    /// The family's name as in environment names and blueprint file names.
    pub fn keyword(self) -> &'static str {
        match self {
            Family::Ant => "ant",
            Family::Claw => "claw",
            Family::Centipede => "centipede",
            Family::Worm => "worm",
        }
    }
}

/// Centipede leg side: `Left` is +y (the original code's side 4, `$ Body 4_j`),
/// `Right` is -y (side 5, `$ Body 5_j`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Left,
    Right,
}

/// A missing part (the `_b...` variants).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Missing {
    /// Ant or claw leg `leg` loses its distal segment and the joint to it.
    Shin { leg: u32 },
    /// Centipede torso `torso` loses the distal segment of its `side` leg.
    CentipedeShin { side: Side, torso: u32 },
    /// Centipede torso `torso` loses its whole `side` leg.
    CentipedeLeg { side: Side, torso: u32 },
}

/// Everything that selects one procedural morphology.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MorphSpec {
    pub family: Family,
    /// Legs (ant, claw) or bodies (centipede, worm).
    pub n: u32,
    pub missing: Vec<Missing>,
    /// Absolute leg masses, taken cyclically (`_mass_a_b_c`).
    pub mass: Option<Vec<f64>>,
    /// Leg scale factors, taken cyclically (`_size_a_b_c`).
    pub size: Option<Vec<f64>>,
}

/// Builds the agent of `spec` from its family's blueprint, `assets/blueprints/<family>.toml`.
pub fn build_agent(spec: &MorphSpec) -> Result<Agent> {
    let (text, label) = assets::asset(&format!("blueprints/{}.toml", spec.family.keyword()))?;
    build_agent_from(spec, &text, &label)
}

/// Builds the agent of `spec` from blueprint text; `file_label` names the text in errors.
pub fn build_agent_from(spec: &MorphSpec, blueprint_text: &str, file_label: &str) -> Result<Agent> {
    let blueprint = Blueprint::parse(blueprint_text, file_label)?;
    expand(&blueprint, spec)
}

/// What one leg slot (a leg of a radial agent, or one side of one chain torso) becomes.
#[derive(Clone, Debug)]
struct LegPlan {
    /// Segments kept, from the torso outwards (all of them unless a part is missing).
    keep: usize,
    /// Mass of every segment, when a mass list overrides the blueprint's.
    mass: Option<f64>,
    /// Size factor for radii, lengths and the scaled parts of the offsets.
    scale: f64,
}

/// Expands a validated blueprint into the agent `spec` asks for.
pub fn expand(bp: &Blueprint, spec: &MorphSpec) -> Result<Agent> {
    if bp.family != spec.family {
        return Err(Error::data(
            &bp.file,
            "family",
            format!("the blueprint is for '{}', asked for '{}'", bp.family.keyword(), spec.family.keyword()),
        ));
    }
    let what = match bp.layout {
        Layout::Radial => "legs",
        Layout::Chain => "bodies",
    };
    if spec.n < bp.n_min {
        return Err(Error::data(
            &bp.file,
            "n_min",
            format!("{} needs at least {} {what}, got n = {}", bp.family.keyword(), bp.n_min, spec.n),
        ));
    }
    if spec.n > bp.n_max {
        return Err(Error::data(
            &bp.file,
            "n_max",
            format!("{} allows at most {} {what}, got n = {}", bp.family.keyword(), bp.n_max, spec.n),
        ));
    }
    let plans = plan_legs(bp, spec)?;
    let mut b = Builder {
        bp,
        scene: Scene::new(format!("{}_{}", spec.family.keyword(), spec.n)),
        names: HashMap::from([("world".to_string(), "(reserved)".to_string())]),
        joint_names: HashMap::from([(ROOT_JOINT.to_string(), "(reserved)".to_string())]),
        feet: Vec::new(),
    };
    let n = spec.n;
    let root;
    match bp.layout {
        Layout::Radial => {
            root = b.torso(&bp.torso.name, None)?;
            let leg = &bp.legs[0];
            for i in 0..n {
                let angle = 2.0 * std::f64::consts::PI * f64::from(i) / f64::from(n);
                b.leg(root, leg, angle, &plans[i as usize], &[("i", i)], i)?;
            }
        }
        Layout::Chain => {
            let per_torso = bp.legs.len() as u32;
            root = b.torso(&schema::render(&bp.torso.name, &[("j", 0)]), None)?;
            let mut torso = root;
            for j in 0..n {
                if j > 0 {
                    let name = schema::render(&bp.torso.name, &[("j", j)]);
                    let joint = bp.torso_joint.as_ref().ok_or_else(|| Error::data(&bp.file, "torso_joint", "missing"))?;
                    torso = b.torso(&name, Some(TorsoLink { parent: torso, joint, vars: &[("j", j - 1), ("next", j)] }))?;
                }
                for (e, leg) in bp.legs.iter().enumerate() {
                    let e = e as u32;
                    let angle = leg.angle.unwrap_or(0.0);
                    b.leg(torso, leg, angle, &plans[(j * per_torso + e) as usize], &[("j", j)], e * n + j)?;
                }
            }
        }
    }
    // Brax's default-pose rule: lift the tree so its lowest collider point touches z = 0.
    let lowest = lowest_point(&b.scene);
    b.scene.bodies[root].pos[2] -= lowest;
    b.feet.sort_by_key(|f| f.limb);
    Ok(Agent { root: b.scene.bodies[root].name.clone(), scene: b.scene, feet: b.feet, friction: bp.contact.friction[0] })
}

/// Name of the root body's free joint.
pub const ROOT_JOINT: &str = "root";

/// Resolves missing parts, mass lists and size lists into one plan per leg slot.
/// Slots: radial leg i is slot i; chain torso j's leg template e is slot j·L + e
/// (L templates per torso), which is the order the mass and size cycles advance in.
fn plan_legs(bp: &Blueprint, spec: &MorphSpec) -> Result<Vec<LegPlan>> {
    let context = format!("morphology {} (n = {})", spec.family.keyword(), spec.n);
    let (slots, per_torso) = match bp.layout {
        Layout::Radial => (spec.n as usize, 1),
        Layout::Chain => (spec.n as usize * bp.legs.len(), bp.legs.len()),
    };
    let template = |slot: usize| &bp.legs[slot % per_torso.max(1)];
    let mut plans: Vec<LegPlan> = (0..slots).map(|s| LegPlan { keep: template(s).segments.len(), mass: None, scale: 1.0 }).collect();
    let mut touched: Vec<Option<Missing>> = vec![None; slots];
    for &m in &spec.missing {
        let (slot, whole_leg) = match m {
            Missing::Shin { leg } => {
                if bp.layout != Layout::Radial {
                    return Err(Error::invalid(&context, format!("{m:?}: only ant and claw legs have a shin to remove by leg index")));
                }
                if leg >= spec.n {
                    return Err(Error::invalid(&context, format!("{m:?}: there are legs 0 to {} only", spec.n - 1)));
                }
                (leg as usize, false)
            }
            Missing::CentipedeShin { side, torso } | Missing::CentipedeLeg { side, torso } => {
                let e = match bp.layout {
                    Layout::Chain => bp.legs.iter().position(|l| l.side == Some(side)),
                    Layout::Radial => None,
                };
                let e = e.ok_or_else(|| Error::invalid(&context, format!("{m:?}: this family has no {side:?} legs")))?;
                if torso >= spec.n {
                    return Err(Error::invalid(&context, format!("{m:?}: there are torsos 0 to {} only", spec.n - 1)));
                }
                (torso as usize * per_torso + e, matches!(m, Missing::CentipedeLeg { .. }))
            }
        };
        if let Some(earlier) = touched[slot] {
            return Err(Error::invalid(&context, format!("{m:?} and {earlier:?} remove parts of the same leg")));
        }
        touched[slot] = Some(m);
        let segments = template(slot).segments.len();
        // A shin removal drops the distal segment (for a claw, `$ Body 4_i`) and its joint.
        plans[slot].keep = if whole_leg { 0 } else { segments - 1 };
    }
    for (list, label) in [(&spec.mass, "mass"), (&spec.size, "size")] {
        let Some(values) = list else { continue };
        if values.is_empty() {
            return Err(Error::invalid(&context, format!("the {label} list is empty")));
        }
        if let Some(bad) = values.iter().find(|v| !v.is_finite() || **v <= 0.0) {
            return Err(Error::invalid(&context, format!("{label} values must be positive, got {bad}")));
        }
        if slots == 0 {
            return Err(Error::invalid(&context, format!("{} has no legs, so a {label} list does not apply", spec.family.keyword())));
        }
        for (s, plan) in plans.iter_mut().enumerate() {
            let v = values[s % values.len()];
            match label {
                "mass" => plan.mass = Some(v),
                _ => plan.scale = v,
            }
        }
    }
    Ok(plans)
}

/// How a non-root torso hangs off the previous one.
#[derive(Clone, Copy)]
struct TorsoLink<'a> {
    parent: usize,
    joint: &'a JointDef,
    vars: &'a [(&'a str, u32)],
}

struct Builder<'a> {
    bp: &'a Blueprint,
    scene: Scene,
    /// Body name -> blueprint field that produced it (for duplicate-name errors).
    names: HashMap<String, String>,
    joint_names: HashMap<String, String>,
    feet: Vec<Foot>,
}

impl Builder<'_> {
    fn claim(&mut self, body: bool, name: &str, field: &str) -> Result<()> {
        let map = if body { &mut self.names } else { &mut self.joint_names };
        if let Some(earlier) = map.insert(name.to_string(), field.to_string()) {
            let what = if body { "body" } else { "joint" };
            return Err(Error::data(
                &self.bp.file,
                field,
                format!("{what} name '{name}' is produced twice (also by {earlier}); names must be unique"),
            ));
        }
        Ok(())
    }

    /// Adds a torso: the root (with a free joint) or a torso jointed to a previous one.
    fn torso(&mut self, name: &str, link: Option<TorsoLink>) -> Result<usize> {
        self.claim(true, name, "torso.name")?;
        let t = &self.bp.torso;
        let mut body;
        let mut hinges = Vec::new();
        match link {
            None => {
                body = Body::new(name, 0);
                body.joints.push(Joint::new(ROOT_JOINT, JointType::Free));
            }
            Some(TorsoLink { parent, joint, vars }) => {
                body = Body::new(name, parent);
                hinges = self.attach(&mut body, joint, vars, 1.0, QUAT_IDENTITY)?;
            }
        }
        let mut geom = self.geom(GeomType::Sphere, [t.radius, 0.0, 0.0], t.mass);
        geom.name = name.to_string();
        body.geoms.push(geom);
        let index = self.scene.push_body(body);
        self.actuate(&hinges, link.map(|l| l.joint.strength).unwrap_or(0.0));
        Ok(index)
    }

    /// Adds the kept segments of one leg mounted on `torso` at `angle` (radians about z).
    fn leg(&mut self, torso: usize, leg: &LegDef, angle: f64, plan: &LegPlan, vars: &[(&str, u32)], limb: u32) -> Result<()> {
        let mount = math::axis_angle([0.0, 0.0, 1.0], angle);
        let mut parent = torso;
        let mut last = None;
        for (k, seg) in leg.segments.iter().enumerate().take(plan.keep) {
            let name = schema::render(&seg.body, vars);
            self.claim(true, &name, &format!("{}.body", seg.field))?;
            let mut body = Body::new(&name, parent);
            // Only the hip sits in the mount frame; later joints are in their parent segment's frame.
            let frame = if k == 0 { mount } else { QUAT_IDENTITY };
            let hinges = self.attach(&mut body, &seg.joint, vars, plan.scale, frame)?;
            let (r, half) = (seg.radius * plan.scale, 0.5 * seg.length * plan.scale);
            let mut geom = self.geom(GeomType::Capsule, [r, half - r, 0.0], plan.mass.unwrap_or(seg.mass));
            // The capsule lies along the segment's local x axis (Brax collider rotation x 90, y -90).
            geom.quat = math::quat_z_to_vec([1.0, 0.0, 0.0]);
            geom.name = name.clone();
            body.geoms.push(geom);
            parent = self.scene.push_body(body);
            self.actuate(&hinges, seg.joint.strength);
            last = Some(name);
        }
        if plan.keep == leg.segments.len() {
            if let Some(body) = last {
                self.feet.push(Foot { limb, body });
            }
        }
        Ok(())
    }

    /// Places `body` through Brax joint `joint` at its default (mid-range)
    /// angles and adds one MuJoCo hinge per DOF. `frame` pre-rotates the
    /// parent-side anchor and the reference rotation (a leg's mount angle).
    /// Returns the hinge names in DOF order.
    fn attach(&mut self, body: &mut Body, joint: &JointDef, vars: &[(&str, u32)], scale: f64, frame: Quat) -> Result<Vec<String>> {
        let parent_anchor = math::quat_rotate(frame, math::add(math::scale(joint.parent_offset, scale), joint.parent_offset_fixed));
        let child_anchor = math::add(math::scale(joint.child_offset, scale), joint.child_offset_fixed);
        let reference = math::mul_quat(frame, joint.reference);
        let pose = default_pose(reference, joint);
        body.quat = pose.quat;
        body.pos = math::sub(parent_anchor, math::quat_rotate(pose.quat, child_anchor));
        let base = schema::render(&joint.name, vars);
        let defaults = &self.bp.joint_defaults;
        let mut names = Vec::with_capacity(joint.limits.len());
        for (k, (&axis, &range)) in pose.axes.iter().zip(&joint.limits).enumerate() {
            let name = if k == 0 { base.clone() } else { format!("{base}_{}", k + 1) };
            self.claim(false, &name, &format!("{}.name", joint.field))?;
            let mut h = Joint::new(&name, JointType::Hinge);
            h.pos = child_anchor;
            // Degree-to-radian rotations leave 1e-16 residues on zero components;
            // snap them so emitted axes read as the blueprint means them.
            h.axis = math::normalize_or_keep(axis).map(|c| if c.abs() < 1e-12 { 0.0 } else { c });
            h.limited = true;
            h.range = range;
            h.ref_ = pose.mids[k];
            h.springref = pose.mids[k];
            h.stiffness = defaults.stiffness;
            h.damping = defaults.damping;
            h.armature = defaults.armature;
            h.frictionloss = defaults.frictionloss;
            body.joints.push(h);
            names.push(name);
        }
        Ok(names)
    }

    fn actuate(&mut self, hinges: &[String], strength: f64) {
        for name in hinges {
            let mut a = Actuator::motor(name, name, strength);
            a.ctrllimited = true;
            a.ctrlrange = self.bp.ctrlrange;
            self.scene.actuators.push(a);
        }
    }

    fn geom(&self, kind: GeomType, size: Vec3, mass: f64) -> Geom {
        let c = &self.bp.contact;
        let mut g = Geom::new(kind, size);
        g.contype = c.contype;
        g.conaffinity = c.conaffinity;
        g.condim = c.condim;
        g.friction = c.friction;
        g.mass = Some(mass);
        g
    }
}

/// A Brax joint at its default angles, in MuJoCo terms.
struct DefaultPose {
    /// Child frame in the parent frame: reference · R(a0, m0) · R(a1, m1) · …
    quat: Quat,
    /// MuJoCo hinge axes in the child body frame.
    axes: Vec<Vec3>,
    /// Default angle (mid-range) per DOF, radians: MuJoCo's `ref`/qpos0.
    mids: Vec<f64>,
}

/// Brax composes a joint's DOFs intrinsically from the reference rotation:
/// child = ref · R(a0, q0) · R(a1, q1) · …, each `a_k` fixed in the child frame.
/// MuJoCo instead starts from the body's model pose B (here the default pose,
/// q = m) and applies R(b0, q0 − m0) · R(b1, q1 − m1) · … Choosing
/// b_k = (R(a_{k+1}, m_{k+1}) ⋯ R(a_K, m_K))⁻¹ a_k makes the two agree for
/// every q, not only at the default pose.
fn default_pose(reference: Quat, joint: &JointDef) -> DefaultPose {
    let mids: Vec<f64> = joint.limits.iter().map(|[lo, hi]| 0.5 * (lo + hi)).collect();
    let rots: Vec<Quat> = joint.axes.iter().zip(&mids).map(|(&a, &m)| math::axis_angle(math::normalize_or_keep(a), m)).collect();
    let quat = math::quat_normalize(rots.iter().fold(reference, |q, r| math::mul_quat(q, *r)));
    let axes = (0..rots.len())
        .map(|k| {
            let tail = rots[k + 1..].iter().fold(QUAT_IDENTITY, |q, r| math::mul_quat(q, *r));
            math::quat_rotate(math::quat_conj(tail), joint.axes[k])
        })
        .collect();
    DefaultPose { quat, axes, mids }
}

/// World pose of every body at the model pose (every joint at qpos0).
pub fn body_world_poses(scene: &Scene) -> Vec<(Vec3, Quat)> {
    let mut poses: Vec<(Vec3, Quat)> = Vec::with_capacity(scene.bodies.len());
    for (i, b) in scene.bodies.iter().enumerate() {
        let pose = if i == 0 {
            ([0.0; 3], QUAT_IDENTITY)
        } else {
            let (pp, pq) = poses[b.parent];
            math::frame_mul(pp, pq, b.pos, b.quat)
        };
        poses.push(pose);
    }
    poses
}

/// Lowest z of any sphere or capsule geom of the agent at the model pose.
pub fn lowest_point(scene: &Scene) -> f64 {
    let poses = body_world_poses(scene);
    let mut lowest = f64::INFINITY;
    for (bi, g) in scene.geoms() {
        let (bp, bq) = poses[bi];
        let (centre, q) = math::frame_mul(bp, bq, g.pos, g.quat);
        let reach = match g.kind {
            GeomType::Sphere => 0.0,
            GeomType::Capsule => math::quat_rotate(q, [0.0, 0.0, g.size[1]])[2].abs(),
            _ => continue,
        };
        lowest = lowest.min(centre[2] - reach - g.size[0]);
    }
    lowest
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(family: Family, n: u32) -> MorphSpec {
        MorphSpec { family, n, missing: Vec::new(), mass: None, size: None }
    }

    #[test]
    fn every_embedded_blueprint_parses_and_matches_its_file_name() {
        for path in assets::list("blueprints") {
            let (text, label) = assets::asset(path).unwrap();
            let bp = Blueprint::parse(&text, &label).unwrap();
            assert_eq!(format!("blueprints/{}.toml", bp.family.keyword()), path);
        }
        assert_eq!(assets::list("blueprints").len(), 4);
    }

    #[test]
    fn multi_dof_axes_reproduce_brax_composition_away_from_the_default_pose() {
        // A 2-DOF joint with non-zero midpoints, where naive axes would not agree.
        let joint = JointDef {
            name: "j".into(),
            parent_offset: [0.0; 3],
            parent_offset_fixed: [0.0; 3],
            child_offset: [0.0; 3],
            child_offset_fixed: [0.0; 3],
            axes: vec![[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]],
            reference: math::axis_angle([0.0, 0.0, 1.0], 0.7),
            limits: vec![[0.1, 0.9], [0.2, 1.2]],
            strength: 1.0,
            field: String::new(),
        };
        let pose = default_pose(joint.reference, &joint);
        for q in [[0.3, 0.4], [0.85, 1.1], [0.1, 0.2]] {
            let brax = math::mul_quat(
                math::mul_quat(joint.reference, math::axis_angle(joint.axes[0], q[0])),
                math::axis_angle(joint.axes[1], q[1]),
            );
            let mujoco = math::mul_quat(
                math::mul_quat(pose.quat, math::axis_angle(pose.axes[0], q[0] - pose.mids[0])),
                math::axis_angle(pose.axes[1], q[1] - pose.mids[1]),
            );
            let same = brax.iter().zip(&mujoco).all(|(a, b)| (a - b).abs() < 1e-12);
            let opposite = brax.iter().zip(&mujoco).all(|(a, b)| (a + b).abs() < 1e-12);
            assert!(same || opposite, "{brax:?} vs {mujoco:?}");
        }
    }

    #[test]
    fn leg_slots_cycle_masses_across_centipede_torsos() {
        let mut s = spec(Family::Centipede, 2);
        s.mass = Some(vec![0.5, 1.0, 3.0]);
        let (text, label) = assets::asset("blueprints/centipede.toml").unwrap();
        let bp = Blueprint::parse(&text, &label).unwrap();
        let plans = plan_legs(&bp, &s).unwrap();
        let masses: Vec<f64> = plans.iter().map(|p| p.mass.unwrap()).collect();
        // torso 0 left, torso 0 right, torso 1 left, torso 1 right
        assert_eq!(masses, vec![0.5, 1.0, 3.0, 0.5]);
    }
}
