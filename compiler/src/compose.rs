//! Composition: agent + task + ground, objects and goal markers -> environment scene.
//!
//! The scene conventions (docs/tasks.md gives the reasons):
//! - the agent comes first, unchanged except its geoms' contact bits and friction;
//! - the world body gets the ground plane `ground`;
//! - the task's bodies follow in the task file's order (the original's component
//!   order): goal markers are mocap bodies whose geom collides with nothing, free
//!   objects get a free joint `<name>_root`;
//! - contact bits: agent contype 1 / conaffinity 2, ground 2 / 1, objects 3 / 3,
//!   markers 0 / 0. So the agent never collides with itself (as in the original)
//!   but touches the ground and the objects; objects touch everything but markers;
//! - options: timestep 0.005 (frame skip 10 gives the original's 0.05 control
//!   step) and gravity -9.8; everything else MuJoCo's defaults.

pub(crate) mod data;
pub mod taskdef;

use crate::agent::Agent;
use crate::blueprint;
use crate::catalogue::{Catalogue, EnvSpec, Morphology};
use crate::error::{Error, Result};
use crate::scene::{Body, Geom, GeomType, Joint, JointType, Scene, SimOptions};
use taskdef::{BodyKind, Shape, TaskSet};

/// Name of the ground geom (in the world body).
pub const GROUND: &str = "ground";
/// Ground plane size: half extents in x and y, and the grid spacing (visual only; the plane's
/// collision surface is infinite). 50 m covers every goal distribution (the farthest is 12 m).
pub const GROUND_SIZE: [f64; 3] = [50.0, 50.0, 0.1];
/// Physics time step: frame skip 10 gives the original's control step of 0.05 s.
pub const TIMESTEP: f64 = 0.005;
/// The original's gravity.
pub const GRAVITY: [f64; 3] = [0.0, 0.0, -9.8];

/// Contact bits (contype, conaffinity): agent, ground, free objects, goal markers.
pub const AGENT_CONTACT: (u32, u32) = (1, 2);
pub const GROUND_CONTACT: (u32, u32) = (2, 1);
pub const OBJECT_CONTACT: (u32, u32) = (3, 3);
pub const MARKER_CONTACT: (u32, u32) = (0, 0);

/// The full scene of catalogue environment `name` (procedural morphologies only).
pub fn compile_env(name: &str) -> Result<Scene> {
    compile_env_in(&Catalogue::load()?, name)
}

/// [`compile_env`] with an already loaded catalogue (compiling many environments).
pub fn compile_env_in(catalogue: &Catalogue, name: &str) -> Result<Scene> {
    let entry = catalogue.entry(name)?;
    match &entry.spec.morphology {
        Morphology::Procedural(m) => {
            let agent = blueprint::build_agent(m)?;
            compose_with(&agent, &entry.spec, catalogue.tasks())
        }
        Morphology::Unimal { id } => Err(Error::invalid(
            format!("environment '{name}'"),
            format!("unimal environments are composed by crate mxt-unimal from the unimal's MJCF (id {id}), not by compile_env"),
        )),
    }
}

/// The environment scene of `spec` around `agent` (procedural or imported).
pub fn compose_env(agent: &Agent, spec: &EnvSpec) -> Result<Scene> {
    compose_with(agent, spec, &TaskSet::load()?)
}

/// [`compose_env`] with given task definitions.
pub fn compose_with(agent: &Agent, spec: &EnvSpec, tasks: &TaskSet) -> Result<Scene> {
    let context = format!("environment '{}'", spec.name);
    let family =
        tasks.family(&spec.task).ok_or_else(|| Error::invalid(&context, format!("no task family '{}' in assets/tasks", spec.task)))?;
    let kind = spec.morphology.kind();
    let variant = family.variant(kind).ok_or_else(|| {
        Error::invalid(
            &context,
            format!("task '{}' has no variant for {kind} ({} serves: {})", spec.task, family.file, family.kinds().join(", ")),
        )
    })?;

    let mut scene = agent.scene.clone();
    check_agent(agent, &context)?;
    let friction = agent.friction;
    for body in scene.bodies.iter_mut().skip(1) {
        for g in &mut body.geoms {
            g.contype = AGENT_CONTACT.0;
            g.conaffinity = AGENT_CONTACT.1;
            g.friction[0] = friction;
        }
    }
    scene.model = spec.name.clone();
    scene.option = SimOptions { timestep: TIMESTEP, gravity: GRAVITY, ..SimOptions::default() };

    let mut ground = Geom::new(GeomType::Plane, GROUND_SIZE);
    ground.name = GROUND.to_string();
    (ground.contype, ground.conaffinity) = GROUND_CONTACT;
    ground.friction = [friction, 0.005, 0.0001];
    ground.rgba = [0.35, 0.4, 0.45, 1.0];
    scene.bodies[0].geoms.push(ground);

    for (tb, pos) in variant.bodies.iter().zip(variant.start_positions()) {
        if scene.body_index(&tb.name).is_some() {
            return Err(Error::invalid(&context, format!("the agent already has a body named '{}', which the task adds", tb.name)));
        }
        if scene.geoms().any(|(_, g)| g.name == tb.name) {
            return Err(Error::invalid(&context, format!("the agent already has a geom named '{}', which the task adds", tb.name)));
        }
        let mut body = Body::new(&tb.name, 0);
        body.pos = pos;
        let mut geom = match tb.shape {
            Shape::Sphere { radius } => Geom::new(GeomType::Sphere, [radius, 0.0, 0.0]),
            Shape::Box { half } => Geom::new(GeomType::Box, half),
        };
        geom.name = tb.name.clone();
        geom.mass = Some(tb.mass);
        geom.rgba = tb.rgba;
        geom.friction = [friction, 0.005, 0.0001];
        match tb.kind {
            BodyKind::Marker => {
                body.mocap = true;
                (geom.contype, geom.conaffinity) = MARKER_CONTACT;
            }
            BodyKind::Free => {
                let joint = format!("{}_root", tb.name);
                if scene.joints().any(|(_, j)| j.name == joint) {
                    return Err(Error::invalid(&context, format!("the agent already has a joint named '{joint}', which the task adds")));
                }
                body.joints.push(Joint::new(joint, JointType::Free));
                (geom.contype, geom.conaffinity) = OBJECT_CONTACT;
            }
        }
        body.geoms.push(geom);
        scene.push_body(body);
    }

    let task = family.instantiate(variant, agent)?;
    for name in
        task.goals.iter().flat_map(|g| g.targets.iter().chain([&g.body])).chain(task.reward.iter().flat_map(|r| r.a.iter().chain([&r.b])))
    {
        if scene.body_index(name).is_none() {
            return Err(Error::invalid(&context, format!("the task refers to body '{name}', which the scene lacks")));
        }
    }
    scene.task = Some(task);
    Ok(scene)
}

/// The agent must be a world body with only the agent's tree under it: the composition
/// owns the world's geoms (the ground) and the scene-level objects.
fn check_agent(agent: &Agent, context: &str) -> Result<()> {
    let s = &agent.scene;
    if s.bodies.len() < 2 {
        return Err(Error::invalid(context, "the agent has no bodies"));
    }
    if !s.bodies[0].geoms.is_empty() {
        return Err(Error::invalid(
            context,
            format!("the agent's world body has {} geom(s); the composition adds the ground itself", s.bodies[0].geoms.len()),
        ));
    }
    if s.bodies[1].name != agent.root {
        return Err(Error::invalid(context, format!("the agent's root '{}' must be body 1, found '{}'", agent.root, s.bodies[1].name)));
    }
    if let Some(other) = s.bodies.iter().skip(2).find(|b| b.parent == 0) {
        return Err(Error::invalid(
            context,
            format!("the agent has a second tree under the world ('{}'); an agent is one tree", other.name),
        ));
    }
    if s.geoms().any(|(_, g)| g.name == GROUND) {
        return Err(Error::invalid(context, format!("the agent has a geom named '{GROUND}', the ground's name")));
    }
    for f in &agent.feet {
        if s.body_index(&f.body).is_none() {
            return Err(Error::invalid(context, format!("end effector '{}' (limb {}) is not a body of the agent", f.body, f.limb)));
        }
    }
    if !(agent.friction.is_finite() && agent.friction > 0.0) {
        return Err(Error::invalid(context, format!("agent friction must be positive, got {}", agent.friction)));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
