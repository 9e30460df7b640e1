//! Task definitions as data (`assets/tasks/<family>.toml`, schema in
//! `docs/tasks.md`): per task family, one variant per group of morphology
//! families, each listing the scene bodies the task adds, its goal slots and
//! its reward terms. [`TaskVariant::instantiate`] turns a variant and an agent
//! into a [`Task`] with every body reference resolved to a body name.

use std::collections::HashSet;

use super::data::{self, Table};
use crate::agent::Agent;
use crate::assets;
use crate::error::{Error, Result};
use crate::scene::Vec3;
use crate::task::{Goal, Metric, ObjectInit, RewardKind, RewardTerm, Sampler, Task};

/// Morphology kinds a task variant can serve: the procedural families and imported unimals.
pub const MORPHOLOGY_KINDS: [&str; 5] = ["ant", "claw", "centipede", "worm", "unimal"];

/// Every task family definition.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskSet {
    pub families: Vec<TaskFamily>,
}

/// One task family (one file).
#[derive(Clone, Debug, PartialEq)]
pub struct TaskFamily {
    pub family: String,
    /// The file it was read from (for messages).
    pub file: String,
    pub episode_length: u32,
    pub frame_skip: u32,
    pub variants: Vec<TaskVariant>,
}

/// The task for a group of morphology kinds.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskVariant {
    /// Index of this variant in its file (for messages: `variant[i]`).
    pub index: usize,
    pub morphologies: Vec<String>,
    /// Fewest legs or bodies a procedural agent needs (hands-up tasks with two raised limbs).
    pub min_n: u32,
    pub success_bonus: f64,
    /// Scene bodies the task adds after the agent, in order.
    pub bodies: Vec<TaskBody>,
    pub goals: Vec<GoalDef>,
    pub reward: Vec<RewardDef>,
}

/// How a task body exists in the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyKind {
    /// A goal marker: a mocap body whose geom collides with nothing.
    Marker,
    /// A free object (free joint) that collides with the agent, the ground and other objects.
    Free,
}

/// Shape of a task body's single geom.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    Sphere { radius: f64 },
    Box { half: Vec3 },
}

/// A body the task adds to the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskBody {
    pub name: String,
    pub kind: BodyKind,
    pub shape: Shape,
    pub mass: f64,
    pub rgba: [f64; 4],
    /// Where the body is placed at reset.
    pub sampler: Sampler,
}

/// A reference to scene bodies, resolved against an agent.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BodyRef {
    /// Every end effector of the agent.
    Feet,
    /// Every end effector except those of the listed limbs.
    FeetExcept(Vec<u32>),
    /// The end effector of one limb.
    Foot(u32),
    /// The agent's root body.
    Root,
    /// A body of the task.
    Body(String),
}

/// One goal slot.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalDef {
    pub body: String,
    pub targets: BodyRef,
    pub metric: Metric,
    pub d_min: f64,
    pub d_max: f64,
}

/// One reward term.
#[derive(Clone, Debug, PartialEq)]
pub struct RewardDef {
    pub kind: RewardKind,
    pub a: BodyRef,
    pub b: BodyRef,
    pub scale: f64,
    pub offset: f64,
}

impl TaskSet {
    /// Reads every `assets/tasks/*.toml`.
    pub fn load() -> Result<TaskSet> {
        let mut files = Vec::new();
        for path in assets::list("tasks") {
            let (text, label) = assets::asset(path)?;
            files.push((text.into_owned(), label));
        }
        TaskSet::parse(&files)
    }

    /// Parses task files given as (text, label) pairs; the label names the file in errors
    /// and its stem must equal the file's `family`.
    pub fn parse(files: &[(String, String)]) -> Result<TaskSet> {
        let mut families: Vec<TaskFamily> = Vec::new();
        for (text, label) in files {
            let fam = parse_family(text, label)?;
            if let Some(other) = families.iter().find(|f| f.family == fam.family) {
                return Err(Error::data(label, "family", format!("'{}' is also defined in {}", fam.family, other.file)));
            }
            families.push(fam);
        }
        families.sort_by(|a, b| a.family.cmp(&b.family));
        Ok(TaskSet { families })
    }

    /// The family called `family`.
    pub fn family(&self, family: &str) -> Option<&TaskFamily> {
        self.families.iter().find(|f| f.family == family)
    }

    /// Family names, longest first (the order that parses env names unambiguously:
    /// `reach_hard_handsup` before `reach_hard` before `reach`).
    pub fn names_longest_first(&self) -> Vec<&str> {
        let mut v: Vec<&str> = self.families.iter().map(|f| f.family.as_str()).collect();
        v.sort_by(|a, b| b.len().cmp(&a.len()).then(a.cmp(b)));
        v
    }
}

impl TaskFamily {
    /// The variant serving morphology kind `kind` (`ant`, ..., `unimal`).
    pub fn variant(&self, kind: &str) -> Option<&TaskVariant> {
        self.variants.iter().find(|v| v.morphologies.iter().any(|m| m == kind))
    }

    /// Morphology kinds this family serves, in variant order.
    pub fn kinds(&self) -> Vec<&str> {
        self.variants.iter().flat_map(|v| v.morphologies.iter().map(String::as_str)).collect()
    }

    /// The task `variant` makes for `agent`: body references resolved to names.
    pub fn instantiate(&self, variant: &TaskVariant, agent: &Agent) -> Result<Task> {
        let context = format!("{} variant[{}] for agent '{}'", self.file, variant.index, agent.root);
        let resolve = |r: &BodyRef| -> Result<Vec<String>> { resolve_ref(r, agent).map_err(|m| Error::invalid(&context, m)) };
        let one = |r: &BodyRef| -> Result<String> {
            let v = resolve(r)?;
            match v.as_slice() {
                [b] => Ok(b.clone()),
                _ => Err(Error::invalid(&context, format!("{r:?} must name exactly one body, it names {}", v.len()))),
            }
        };
        let mut goals = Vec::with_capacity(variant.goals.len());
        for g in &variant.goals {
            let body =
                variant.body(&g.body).ok_or_else(|| Error::invalid(&context, format!("goal body '{}' is not a task body", g.body)))?;
            goals.push(Goal {
                body: g.body.clone(),
                targets: resolve(&g.targets)?,
                metric: g.metric,
                // A free object is placed through `Task::objects`, so its goal has no sampler.
                sampler: (body.kind == BodyKind::Marker).then(|| body.sampler.clone()),
                d_min: g.d_min,
                d_max: g.d_max,
            });
        }
        let objects = variant
            .bodies
            .iter()
            .filter(|b| b.kind == BodyKind::Free)
            .map(|b| ObjectInit { body: b.name.clone(), sampler: b.sampler.clone() })
            .collect();
        let mut reward = Vec::with_capacity(variant.reward.len());
        for r in &variant.reward {
            reward.push(RewardTerm { kind: r.kind, a: resolve(&r.a)?, b: one(&r.b)?, scale: r.scale, offset: r.offset });
        }
        Ok(Task {
            family: self.family.clone(),
            root: agent.root.clone(),
            goals,
            objects,
            reward,
            success_bonus: variant.success_bonus,
            episode_length: self.episode_length,
            frame_skip: self.frame_skip,
        })
    }
}

impl TaskVariant {
    /// The task body called `name`.
    pub fn body(&self, name: &str) -> Option<&TaskBody> {
        self.bodies.iter().find(|b| b.name == name)
    }

    /// Limbs whose end effector this variant singles out (`foot:k`, `feet_except:k`).
    pub fn named_limbs(&self) -> Vec<u32> {
        let mut v = Vec::new();
        let refs = self.goals.iter().map(|g| &g.targets).chain(self.reward.iter().flat_map(|r| [&r.a, &r.b]));
        for r in refs {
            match r {
                BodyRef::Foot(k) => v.push(*k),
                BodyRef::FeetExcept(ks) => v.extend(ks.iter().copied()),
                _ => {}
            }
        }
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The start positions written into the scene (the runtime resamples at reset):
    /// a fixed point of each body's distribution, in body order.
    pub fn start_positions(&self) -> Vec<Vec3> {
        let mut out: Vec<Vec3> = Vec::with_capacity(self.bodies.len());
        for b in &self.bodies {
            let p = match &b.sampler {
                Sampler::Annulus { r_min, r_max, z } => [0.5 * (r_min + r_max), 0.0, *z],
                Sampler::Sector { r_min, r_max, t_min, t_max, reference, z } => {
                    let base = self.bodies.iter().position(|o| &o.name == reference).map(|i| out[i]).unwrap_or([1.0, 0.0, 0.0]);
                    let phi = base[1].atan2(base[0]) + std::f64::consts::TAU * 0.5 * (t_min + t_max);
                    let r = 0.5 * (r_min + r_max);
                    [r * phi.cos(), r * phi.sin(), *z]
                }
                Sampler::UniformZ { z_min, z_max } => [0.0, 0.0, 0.5 * (z_min + z_max)],
            };
            out.push(p);
        }
        out
    }
}

fn resolve_ref(r: &BodyRef, agent: &Agent) -> std::result::Result<Vec<String>, String> {
    let feet = |keep: &dyn Fn(u32) -> bool| -> std::result::Result<Vec<String>, String> {
        let v: Vec<String> = agent.feet.iter().filter(|f| keep(f.limb)).map(|f| f.body.clone()).collect();
        if v.is_empty() {
            Err(format!("{r:?}: the agent has no such end effector"))
        } else {
            Ok(v)
        }
    };
    match r {
        BodyRef::Feet => feet(&|_| true),
        BodyRef::FeetExcept(ks) => feet(&|l| !ks.contains(&l)),
        BodyRef::Foot(k) => {
            let v = feet(&|l| l == *k).map_err(|_| format!("the agent has no end effector of limb {k} (feet: {})", limbs(agent)))?;
            if v.len() > 1 {
                return Err(format!("limb {k} has {} end effectors ({}); the raised limb must be one body", v.len(), v.join(", ")));
            }
            Ok(v)
        }
        BodyRef::Root => Ok(vec![agent.root.clone()]),
        BodyRef::Body(name) => Ok(vec![name.clone()]),
    }
}

fn limbs(agent: &Agent) -> String {
    let v: Vec<String> = agent.feet.iter().map(|f| format!("{}={}", f.limb, f.body)).collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

fn parse_family(text: &str, label: &str) -> Result<TaskFamily> {
    let root = data::parse(text, label)?;
    let t = Table::root(label, &root);
    t.only(&["family", "episode_length", "frame_skip", "variant"])?;
    let family = t.str("family")?.to_string();
    let stem = label.rsplit('/').next().unwrap_or(label).trim_end_matches(".toml");
    if family != stem {
        return Err(t.err("family", format!("'{family}' must equal the file name '{stem}'")));
    }
    if family.is_empty() || !family.bytes().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'_') {
        return Err(t.err("family", "expected snake_case"));
    }
    let episode_length = positive_u32(&t, "episode_length")?;
    let frame_skip = positive_u32(&t, "frame_skip")?;
    let mut variants = Vec::new();
    let mut served: HashSet<String> = HashSet::new();
    for (i, v) in t.tables("variant")?.iter().enumerate() {
        let variant = parse_variant(v, i)?;
        for m in &variant.morphologies {
            if !served.insert(m.clone()) {
                return Err(v.err("morphologies", format!("'{m}' is served by an earlier variant too")));
            }
        }
        variants.push(variant);
    }
    if variants.is_empty() {
        return Err(t.err("variant", "at least one [[variant]] is needed"));
    }
    Ok(TaskFamily { family, file: label.to_string(), episode_length, frame_skip, variants })
}

fn positive_u32(t: &Table, key: &str) -> Result<u32> {
    let v = t.u32(key)?;
    if v == 0 {
        return Err(t.err(key, "must be positive"));
    }
    Ok(v)
}

fn parse_variant(v: &Table, index: usize) -> Result<TaskVariant> {
    v.only(&["morphologies", "min_n", "success_bonus", "body", "goal", "reward"])?;
    let morphologies: Vec<String> = v.str_list("morphologies")?.into_iter().map(String::from).collect();
    if morphologies.is_empty() {
        return Err(v.err("morphologies", "must not be empty"));
    }
    if let Some(bad) = morphologies.iter().find(|m| !MORPHOLOGY_KINDS.contains(&m.as_str())) {
        return Err(v.err("morphologies", format!("unknown morphology '{bad}' (expected one of: {})", MORPHOLOGY_KINDS.join(", "))));
    }
    let min_n = v.opt_u32("min_n")?.unwrap_or(1);
    let success_bonus = v.opt_f64("success_bonus")?.unwrap_or(0.0);
    let mut bodies: Vec<TaskBody> = Vec::new();
    for b in v.tables("body")? {
        let body = parse_body(&b, &bodies)?;
        bodies.push(body);
    }
    let names: Vec<&str> = bodies.iter().map(|b| b.name.as_str()).collect();
    let mut goals = Vec::new();
    for g in v.tables("goal")? {
        g.only(&["body", "targets", "metric", "d_min", "d_max"])?;
        let body = g.str("body")?;
        if !names.contains(&body) {
            return Err(g.err("body", format!("'{body}' is not one of this variant's bodies ({})", names.join(", "))));
        }
        let targets = parse_ref(&g, "targets", &names)?;
        let metric = match g.str("metric")? {
            "xy" => Metric::Xy,
            "z" => Metric::Z,
            other => return Err(g.err("metric", format!("unknown metric '{other}' (expected xy or z)"))),
        };
        let d_min = g.f64("d_min")?;
        let d_max = g.f64("d_max")?;
        if d_min < 0.0 {
            return Err(g.err("d_min", "must be non-negative"));
        }
        if d_max <= d_min {
            return Err(g.err("d_max", format!("must exceed d_min ({d_min})")));
        }
        goals.push(GoalDef { body: body.to_string(), targets, metric, d_min, d_max });
    }
    if goals.is_empty() {
        return Err(v.err("goal", "at least one [[variant.goal]] is needed"));
    }
    let mut reward = Vec::new();
    for r in v.tables("reward")? {
        r.only(&["kind", "a", "b", "scale", "offset"])?;
        let kind = match r.str("kind")? {
            "nearest" => RewardKind::Nearest,
            "distance_xy" => RewardKind::DistanceXy,
            "distance_z" => RewardKind::DistanceZ,
            "moving" => RewardKind::Moving,
            "fraction" => RewardKind::Fraction,
            other => {
                return Err(
                    r.err("kind", format!("unknown reward kind '{other}' (expected nearest, distance_xy, distance_z, moving or fraction)"))
                )
            }
        };
        let a = parse_ref(&r, "a", &names)?;
        if kind != RewardKind::Nearest && matches!(a, BodyRef::Feet | BodyRef::FeetExcept(_)) {
            return Err(r.err("a", "only a `nearest` term takes several bodies"));
        }
        let b = parse_ref(&r, "b", &names)?;
        if matches!(b, BodyRef::Feet | BodyRef::FeetExcept(_)) {
            return Err(r.err("b", "must name one body"));
        }
        reward.push(RewardDef { kind, a, b, scale: r.f64("scale")?, offset: r.opt_f64("offset")?.unwrap_or(0.0) });
    }
    if reward.is_empty() {
        return Err(v.err("reward", "at least one [[variant.reward]] is needed"));
    }
    Ok(TaskVariant { index, morphologies, min_n, success_bonus, bodies, goals, reward })
}

fn parse_body(b: &Table, earlier: &[TaskBody]) -> Result<TaskBody> {
    b.only(&["name", "kind", "shape", "size", "mass", "rgba", "sampler"])?;
    let name = b.str("name")?.to_string();
    if name.is_empty() || name.chars().any(|c| c.is_whitespace()) {
        return Err(b.err("name", "must be a non-empty name without spaces"));
    }
    if earlier.iter().any(|o| o.name == name) {
        return Err(b.err("name", format!("'{name}' is used twice")));
    }
    let kind = match b.str("kind")? {
        "marker" => BodyKind::Marker,
        "free" => BodyKind::Free,
        other => return Err(b.err("kind", format!("unknown body kind '{other}' (expected marker or free)"))),
    };
    let size = b.f64_list("size")?;
    if size.iter().any(|s| *s <= 0.0) {
        return Err(b.err("size", "sizes must be positive"));
    }
    let shape = match (b.str("shape")?, size.as_slice()) {
        ("sphere", [r]) => Shape::Sphere { radius: *r },
        ("box", [x, y, z]) => Shape::Box { half: [*x, *y, *z] },
        ("sphere", _) => return Err(b.err("size", "a sphere takes [radius]")),
        ("box", _) => return Err(b.err("size", "a box takes [half_x, half_y, half_z]")),
        (other, _) => return Err(b.err("shape", format!("unknown shape '{other}' (expected sphere or box)"))),
    };
    let mass = b.f64("mass")?;
    if mass <= 0.0 {
        return Err(b.err("mass", "must be positive"));
    }
    let rgba: [f64; 4] = b.f64_list("rgba")?.try_into().map_err(|_| b.err("rgba", "expected 4 numbers"))?;
    if rgba.iter().any(|c| !(0.0..=1.0).contains(c)) {
        return Err(b.err("rgba", "components must lie in [0, 1]"));
    }
    let sampler = parse_sampler(&b.table("sampler")?, earlier)?;
    Ok(TaskBody { name, kind, shape, mass, rgba, sampler })
}

fn parse_sampler(s: &Table, earlier: &[TaskBody]) -> Result<Sampler> {
    let radii = |s: &Table| -> Result<(f64, f64)> {
        let (r_min, r_max) = (s.f64("r_min")?, s.f64("r_max")?);
        if r_min < 0.0 {
            return Err(s.err("r_min", "must be non-negative"));
        }
        if r_max < r_min {
            return Err(s.err("r_max", format!("must be at least r_min ({r_min})")));
        }
        Ok((r_min, r_max))
    };
    match s.str("kind")? {
        "annulus" => {
            s.only(&["kind", "r_min", "r_max", "z"])?;
            let (r_min, r_max) = radii(s)?;
            Ok(Sampler::Annulus { r_min, r_max, z: s.f64("z")? })
        }
        "sector" => {
            s.only(&["kind", "r_min", "r_max", "t_min", "t_max", "reference", "z"])?;
            let (r_min, r_max) = radii(s)?;
            let (t_min, t_max) = (s.f64("t_min")?, s.f64("t_max")?);
            if t_max < t_min {
                return Err(s.err("t_max", format!("must be at least t_min ({t_min})")));
            }
            let reference = s.str("reference")?.to_string();
            // The reference is placed first at reset, so it must come earlier in body order.
            if !earlier.iter().any(|b| b.name == reference) {
                return Err(s.err("reference", format!("'{reference}' must be a body listed before this one")));
            }
            Ok(Sampler::Sector { r_min, r_max, t_min, t_max, reference, z: s.f64("z")? })
        }
        "uniform_z" => {
            s.only(&["kind", "z_min", "z_max"])?;
            let (z_min, z_max) = (s.f64("z_min")?, s.f64("z_max")?);
            if z_max < z_min {
                return Err(s.err("z_max", format!("must be at least z_min ({z_min})")));
            }
            Ok(Sampler::UniformZ { z_min, z_max })
        }
        other => Err(s.err("kind", format!("unknown sampler '{other}' (expected annulus, sector or uniform_z)"))),
    }
}

/// Parses a body reference: `feet`, `feet_except:0,2`, `foot:0`, `root`, `body:NAME`.
fn parse_ref(t: &Table, key: &str, bodies: &[&str]) -> Result<BodyRef> {
    let s = t.str(key)?;
    let limbs = |list: &str| -> Result<Vec<u32>> {
        list.split(',').map(|x| x.trim().parse::<u32>().map_err(|_| t.err(key, format!("'{s}': '{x}' is not a limb index")))).collect()
    };
    let r = match s.split_once(':') {
        None if s == "feet" => BodyRef::Feet,
        None if s == "root" => BodyRef::Root,
        Some(("feet_except", l)) => BodyRef::FeetExcept(limbs(l)?),
        Some(("foot", l)) => {
            let v = limbs(l)?;
            match v.as_slice() {
                [k] => BodyRef::Foot(*k),
                _ => return Err(t.err(key, format!("'{s}': foot takes one limb index"))),
            }
        }
        Some(("body", name)) => {
            if !bodies.contains(&name) {
                return Err(t.err(key, format!("'{s}': '{name}' is not one of this variant's bodies ({})", bodies.join(", "))));
            }
            BodyRef::Body(name.to_string())
        }
        _ => return Err(t.err(key, format!("'{s}' is not a body reference (feet, feet_except:K,..., foot:K, root, body:NAME)"))),
    };
    Ok(r)
}
