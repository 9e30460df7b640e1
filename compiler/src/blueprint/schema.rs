//! The blueprint file format (`assets/blueprints/*.toml`, documented field by
//! field in `docs/blueprints.md`) and its validation into a [`Blueprint`].
//!
//! Parsing is two steps: serde reads the TOML into raw structs (unknown fields
//! are rejected), then [`Blueprint::parse`] checks every value and converts
//! the Brax conventions the numbers are written in (degrees, Euler angles,
//! `rotation`-defined joint axes) into MuJoCo's (radians, quaternions, axis
//! vectors). Every error names the file and the field, as a dotted path with
//! array indices (`leg[0].segment[1].radius`).

use serde::Deserialize;

use super::{Family, Side};
use crate::error::{Error, Result};
use crate::scene::{Quat, Vec3};
use mxt_math as math;

/// How the legs of a family are laid out (see `docs/blueprints.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// One torso; `n` copies of the single leg template at angles 360·i/n degrees.
    Radial,
    /// `n` torsos chained along +x by `torso_joint`; each carries every leg template.
    Chain,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBlueprint {
    family: Family,
    layout: Layout,
    n_min: u32,
    n_max: u32,
    torso: RawTorso,
    torso_joint: Option<RawJoint>,
    joints: RawJointDefaults,
    actuators: RawActuators,
    contact: RawContact,
    #[serde(default)]
    leg: Vec<RawLeg>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTorso {
    name: String,
    radius: f64,
    mass: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJointDefaults {
    damping: f64,
    armature: f64,
    stiffness: f64,
    frictionloss: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawActuators {
    ctrlrange: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawContact {
    contype: u32,
    conaffinity: u32,
    condim: u32,
    friction: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLeg {
    side: Option<Side>,
    angle: Option<f64>,
    segment: Vec<RawSegment>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSegment {
    body: String,
    length: f64,
    radius: f64,
    mass: f64,
    joint: RawJoint,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    name: String,
    parent_offset: Vec<f64>,
    parent_offset_fixed: Option<Vec<f64>>,
    child_offset: Vec<f64>,
    child_offset_fixed: Option<Vec<f64>>,
    rotation: Vec<f64>,
    reference_rotation: Vec<f64>,
    angle_limits: Vec<Vec<f64>>,
    strength: f64,
}

/// A validated blueprint, in MuJoCo units.
#[derive(Clone, Debug)]
pub struct Blueprint {
    /// The label errors name (`assets/blueprints/ant.toml`).
    pub file: String,
    /// The family the file describes.
    pub family: Family,
    /// How legs and torsos are arranged.
    pub layout: Layout,
    /// Smallest and largest `n` (legs for radial, torsos for chain).
    pub n_min: u32,
    pub n_max: u32,
    /// The torso (every torso, in the chain layout).
    pub torso: Torso,
    /// The joint from torso j to torso j + 1 (chain layout only).
    pub torso_joint: Option<JointDef>,
    pub joint_defaults: JointDefaults,
    /// Actuator control range (each actuator is a motor with gear = strength).
    pub ctrlrange: [f64; 2],
    /// Contact parameters of every agent geom.
    pub contact: Contact,
    /// Leg templates (exactly one for radial; one per side for chain).
    pub legs: Vec<LegDef>,
}

/// The torso: a sphere.
#[derive(Clone, Debug)]
pub struct Torso {
    /// Body name template (`torso`, `torso_{j}`).
    pub name: String,
    /// Sphere radius.
    pub radius: f64,
    /// Mass (not affected by mass lists).
    pub mass: f64,
}

/// Parameters every agent joint (not the root) shares.
#[derive(Clone, Debug)]
pub struct JointDefaults {
    /// MuJoCo joint damping (Brax angular_damping).
    pub damping: f64,
    pub armature: f64,
    pub stiffness: f64,
    pub frictionloss: f64,
}

/// Contact parameters of every agent geom.
#[derive(Clone, Debug)]
pub struct Contact {
    /// MuJoCo collision bitmasks.
    pub contype: u32,
    pub conaffinity: u32,
    /// Contact dimensionality.
    pub condim: u32,
    /// Sliding, torsional, rolling friction.
    pub friction: Vec3,
}

/// One leg template.
#[derive(Clone, Debug)]
pub struct LegDef {
    /// Chain layout: which side the leg is on (names `Missing` variants).
    pub side: Option<Side>,
    /// Chain layout: mount angle about the torso's z axis, radians.
    pub angle: Option<f64>,
    /// Segments from the torso outwards; the last one is the foot.
    pub segments: Vec<SegmentDef>,
}

/// One leg segment: a capsule along the body's local x axis, centred at the body origin.
#[derive(Clone, Debug)]
pub struct SegmentDef {
    /// Body name template.
    pub body: String,
    /// Brax capsule length (tip to tip), before size scaling.
    pub length: f64,
    /// Capsule radius, before size scaling.
    pub radius: f64,
    /// Segment mass (replaced by a mass list).
    pub mass: f64,
    /// The joint to the parent segment or torso.
    pub joint: JointDef,
    /// Field path of this segment, for errors found while expanding.
    pub field: String,
}

/// One Brax joint (1 to 3 DOF), in MuJoCo units.
#[derive(Clone, Debug)]
pub struct JointDef {
    /// Name template of DOF 0's hinge (DOF k >= 1 adds `_{k+1}`).
    pub name: String,
    /// Anchor in the parent frame: `parent_offset` (scaled by the leg's size
    /// factor) and `parent_offset_fixed` (not scaled).
    pub parent_offset: Vec3,
    pub parent_offset_fixed: Vec3,
    /// Anchor in the child frame, scaled and fixed parts.
    pub child_offset: Vec3,
    pub child_offset_fixed: Vec3,
    /// Brax DOF axes in the child frame: unit x, y, z rotated by `rotation`,
    /// one per angle limit.
    pub axes: Vec<Vec3>,
    /// Brax `reference_rotation` as a quaternion.
    pub reference: Quat,
    /// Limits per DOF, radians.
    pub limits: Vec<[f64; 2]>,
    /// Motor gear.
    pub strength: f64,
    /// Field path of this joint, for errors found while expanding.
    pub field: String,
}

impl Blueprint {
    /// Parses and validates blueprint text; `file` labels errors.
    pub fn parse(text: &str, file: &str) -> Result<Blueprint> {
        let raw: RawBlueprint = toml::from_str(text).map_err(|e| toml_error(file, text, &e))?;
        let v = Validator { file };
        if raw.n_min < 1 {
            return Err(v.err("n_min", "must be at least 1"));
        }
        if raw.n_max < raw.n_min {
            return Err(v.err("n_max", format!("{} is below n_min = {}", raw.n_max, raw.n_min)));
        }
        let torso_vars: &[&str] = match raw.layout {
            Layout::Radial => &[],
            Layout::Chain => &["j"],
        };
        v.template("torso.name", &raw.torso.name, torso_vars)?;
        let torso = Torso {
            name: raw.torso.name,
            radius: v.positive("torso.radius", raw.torso.radius)?,
            mass: v.positive("torso.mass", raw.torso.mass)?,
        };
        let torso_joint = match (raw.layout, raw.torso_joint) {
            (Layout::Chain, Some(j)) => Some(v.joint("torso_joint", j, &["j", "next"])?),
            (Layout::Chain, None) => return Err(v.err("torso_joint", "the chain layout needs a torso_joint table")),
            (Layout::Radial, Some(_)) => return Err(v.err("torso_joint", "only the chain layout has a torso joint")),
            (Layout::Radial, None) => None,
        };
        let joint_defaults = JointDefaults {
            damping: v.non_negative("joints.damping", raw.joints.damping)?,
            armature: v.non_negative("joints.armature", raw.joints.armature)?,
            stiffness: v.non_negative("joints.stiffness", raw.joints.stiffness)?,
            frictionloss: v.non_negative("joints.frictionloss", raw.joints.frictionloss)?,
        };
        let ctrlrange = v.finite_vec::<2>("actuators.ctrlrange", &raw.actuators.ctrlrange)?;
        if ctrlrange[0] >= ctrlrange[1] {
            return Err(v.err("actuators.ctrlrange", "the lower bound must be below the upper bound"));
        }
        if ![1, 3, 4, 6].contains(&raw.contact.condim) {
            return Err(v.err("contact.condim", format!("{} is not one of MuJoCo's 1, 3, 4, 6", raw.contact.condim)));
        }
        let friction = v.finite_vec::<3>("contact.friction", &raw.contact.friction)?;
        if friction.iter().any(|&f| f < 0.0) {
            return Err(v.err("contact.friction", "coefficients must be non-negative"));
        }
        let contact = Contact { contype: raw.contact.contype, conaffinity: raw.contact.conaffinity, condim: raw.contact.condim, friction };

        let leg_vars: &[&str] = match raw.layout {
            Layout::Radial => &["i"],
            Layout::Chain => &["j"],
        };
        if raw.layout == Layout::Radial && raw.leg.len() != 1 {
            return Err(v.err("leg", format!("the radial layout needs exactly one leg template, found {}", raw.leg.len())));
        }
        let mut legs = Vec::with_capacity(raw.leg.len());
        for (li, leg) in raw.leg.into_iter().enumerate() {
            let lf = format!("leg[{li}]");
            let (side, angle) = match raw.layout {
                Layout::Radial => {
                    if leg.side.is_some() {
                        return Err(v.err(format!("{lf}.side"), "radial legs have no side (they are numbered)"));
                    }
                    if leg.angle.is_some() {
                        return Err(v.err(format!("{lf}.angle"), "radial legs are mounted at 360*i/n degrees; no angle is given"));
                    }
                    (None, None)
                }
                Layout::Chain => {
                    let side = leg.side.ok_or_else(|| v.err(format!("{lf}.side"), "chain legs need a side (\"left\" or \"right\")"))?;
                    if legs.iter().any(|l: &LegDef| l.side == Some(side)) {
                        return Err(v.err(format!("{lf}.side"), format!("two legs on side {side:?}")));
                    }
                    let angle = leg.angle.ok_or_else(|| v.err(format!("{lf}.angle"), "chain legs need a mount angle (degrees)"))?;
                    (Some(side), Some(v.finite(&format!("{lf}.angle"), angle)?.to_radians()))
                }
            };
            if leg.segment.is_empty() {
                return Err(v.err(format!("{lf}.segment"), "a leg needs at least one segment"));
            }
            let mut segments = Vec::with_capacity(leg.segment.len());
            for (si, seg) in leg.segment.into_iter().enumerate() {
                let sf = format!("{lf}.segment[{si}]");
                v.template(&format!("{sf}.body"), &seg.body, leg_vars)?;
                let radius = v.positive(&format!("{sf}.radius"), seg.radius)?;
                let length = v.positive(&format!("{sf}.length"), seg.length)?;
                if length <= 2.0 * radius {
                    return Err(v.err(
                        format!("{sf}.length"),
                        format!("{length} is not longer than the capsule's diameter {}; a capsule needs length > 2 radius", 2.0 * radius),
                    ));
                }
                let mass = v.positive(&format!("{sf}.mass"), seg.mass)?;
                let joint = v.joint(&format!("{sf}.joint"), seg.joint, leg_vars)?;
                segments.push(SegmentDef { body: seg.body, length, radius, mass, joint, field: sf });
            }
            legs.push(LegDef { side, angle, segments });
        }
        Ok(Blueprint {
            file: file.to_string(),
            family: raw.family,
            layout: raw.layout,
            n_min: raw.n_min,
            n_max: raw.n_max,
            torso,
            torso_joint,
            joint_defaults,
            ctrlrange,
            contact,
            legs,
        })
    }
}

/// Field checks that produce `Error::Data` for one file.
struct Validator<'a> {
    file: &'a str,
}

impl Validator<'_> {
    fn err(&self, field: impl Into<String>, message: impl Into<String>) -> Error {
        Error::data(self.file, field, message)
    }

    fn finite(&self, field: &str, x: f64) -> Result<f64> {
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(field, format!("{x} is not a finite number")))
        }
    }

    fn positive(&self, field: &str, x: f64) -> Result<f64> {
        if self.finite(field, x)? > 0.0 {
            Ok(x)
        } else {
            Err(self.err(field, format!("{x} must be positive")))
        }
    }

    fn non_negative(&self, field: &str, x: f64) -> Result<f64> {
        if self.finite(field, x)? >= 0.0 {
            Ok(x)
        } else {
            Err(self.err(field, format!("{x} must not be negative")))
        }
    }

    fn finite_vec<const N: usize>(&self, field: &str, xs: &[f64]) -> Result<[f64; N]> {
        let out: [f64; N] = xs.try_into().map_err(|_| self.err(field, format!("needs {N} numbers, found {}", xs.len())))?;
        for (k, &x) in out.iter().enumerate() {
            self.finite(&format!("{field}[{k}]"), x)?;
        }
        Ok(out)
    }

    /// Checks that `template` uses only `{name}` placeholders from `allowed`.
    fn template(&self, field: &str, template: &str, allowed: &[&str]) -> Result<()> {
        if template.is_empty() {
            return Err(self.err(field, "a name must not be empty"));
        }
        for placeholder in placeholders(template).map_err(|m| self.err(field, m))? {
            if !allowed.contains(&placeholder) {
                let known = if allowed.is_empty() {
                    "none are allowed here".to_string()
                } else {
                    allowed.iter().map(|a| format!("{{{a}}}")).collect::<Vec<_>>().join(", ")
                };
                return Err(self.err(field, format!("unknown placeholder {{{placeholder}}} in '{template}' ({known})")));
            }
        }
        Ok(())
    }

    fn joint(&self, field: &str, raw: RawJoint, vars: &[&str]) -> Result<JointDef> {
        self.template(&format!("{field}.name"), &raw.name, vars)?;
        let vec3 = |name: &str, xs: &[f64]| self.finite_vec::<3>(&format!("{field}.{name}"), xs);
        let opt3 = |name: &str, xs: &Option<Vec<f64>>| xs.as_ref().map_or(Ok([0.0; 3]), |xs| vec3(name, xs));
        let rotation = math_euler(vec3("rotation", &raw.rotation)?);
        let reference = math_euler(vec3("reference_rotation", &raw.reference_rotation)?);
        let lf = format!("{field}.angle_limits");
        if raw.angle_limits.is_empty() || raw.angle_limits.len() > 3 {
            return Err(self.err(&lf, format!("needs 1 to 3 [min, max] pairs (one per DOF), found {}", raw.angle_limits.len())));
        }
        let mut limits = Vec::with_capacity(raw.angle_limits.len());
        let mut axes = Vec::with_capacity(raw.angle_limits.len());
        for (k, pair) in raw.angle_limits.iter().enumerate() {
            let f = format!("{lf}[{k}]");
            let [lo, hi] = self.finite_vec::<2>(&f, pair)?;
            if lo >= hi {
                return Err(self.err(&f, format!("min {lo} must be below max {hi} (MuJoCo needs a non-empty range)")));
            }
            if lo < -360.0 || hi > 360.0 {
                return Err(self.err(&f, "limits are degrees within [-360, 360]"));
            }
            limits.push([lo.to_radians(), hi.to_radians()]);
            let mut e = [0.0; 3];
            e[k] = 1.0;
            axes.push(math::quat_rotate(rotation, e));
        }
        let strength = self.positive(&format!("{field}.strength"), raw.strength)?;
        Ok(JointDef {
            name: raw.name,
            parent_offset: vec3("parent_offset", &raw.parent_offset)?,
            parent_offset_fixed: opt3("parent_offset_fixed", &raw.parent_offset_fixed)?,
            child_offset: vec3("child_offset", &raw.child_offset)?,
            child_offset_fixed: opt3("child_offset_fixed", &raw.child_offset_fixed)?,
            axes,
            reference,
            limits,
            strength,
            field: field.to_string(),
        })
    }
}

/// Brax v1 Euler angles (degrees, intrinsic x, then y', then z'') as a quaternion.
pub fn math_euler(deg: Vec3) -> Quat {
    let [x, y, z] = deg.map(f64::to_radians);
    let q = math::mul_quat(math::axis_angle([1.0, 0.0, 0.0], x), math::axis_angle([0.0, 1.0, 0.0], y));
    math::mul_quat(q, math::axis_angle([0.0, 0.0, 1.0], z))
}

/// The `{name}` placeholders of a name template, or a message when braces do not pair up.
fn placeholders(template: &str) -> Result<Vec<&str>, String> {
    let mut out = Vec::new();
    let mut rest = template;
    while let Some(open) = rest.find(['{', '}']) {
        if rest.as_bytes()[open] == b'}' {
            return Err(format!("unpaired '}}' in '{template}'"));
        }
        let after = &rest[open + 1..];
        let close = after.find('}').ok_or_else(|| format!("unpaired '{{' in '{template}'"))?;
        let name = &after[..close];
        if name.is_empty() || name.contains('{') {
            return Err(format!("bad placeholder in '{template}'"));
        }
        out.push(name);
        rest = &after[close + 1..];
    }
    Ok(out)
}

/// Substitutes `{name}` placeholders (already checked by `Validator::template`).
pub fn render(template: &str, vars: &[(&str, u32)]) -> String {
    let mut s = template.to_string();
    for (name, value) in vars {
        s = s.replace(&format!("{{{name}}}"), &value.to_string());
    }
    s
}

/// Turns a TOML/serde error into `Error::Data`, recovering the field path from
/// the error's byte span (serde reports where, not which key).
fn toml_error(file: &str, text: &str, err: &toml::de::Error) -> Error {
    let message = err.message().trim().replace('\n', "; ");
    let located = err.span().map(|s| locate(text, s.start));
    let (table, key) = located.unwrap_or_default();
    let join = |k: &str| if table.is_empty() { k.to_string() } else { format!("{table}.{k}") };
    let field = if let Some(missing) = backticked(&message, "missing field `") {
        join(missing)
    } else if let Some(unknown) = backticked(&message, "unknown field `") {
        join(unknown)
    } else if let Some(k) = key {
        join(&k)
    } else if table.is_empty() {
        "(document)".to_string()
    } else {
        table
    };
    let line = err.span().map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
    let message = match line {
        Some(l) => format!("{message} (line {l})"),
        None => message,
    };
    Error::data(file, field, message)
}

fn backticked<'m>(message: &'m str, prefix: &str) -> Option<&'m str> {
    let rest = message.strip_prefix(prefix)?;
    rest.find('`').map(|end| &rest[..end])
}

/// The table path (`leg[1].segment[0].joint`) and key in effect at byte `offset`.
fn locate(text: &str, offset: usize) -> (String, Option<String>) {
    let mut table = String::new();
    // Arrays of tables seen so far and how many elements each has.
    let mut counts: Vec<(String, usize)> = Vec::new();
    let mut key: Option<String> = None;
    let mut depth = 0i32;
    let mut start = 0;
    for line in text.split_inclusive('\n') {
        let code = strip_comment(line);
        let trimmed = code.trim();
        if depth == 0 && trimmed.starts_with('[') {
            let array = trimmed.starts_with("[[");
            let inner = trimmed.trim_start_matches('[').trim_end_matches(']').trim();
            let parts: Vec<&str> = inner.split('.').map(|p| p.trim().trim_matches('"')).collect();
            let name = parts.join(".");
            if array {
                counts.retain(|(p, _)| !p.starts_with(&format!("{name}.")));
                match counts.iter_mut().find(|(p, _)| *p == name) {
                    Some((_, c)) => *c += 1,
                    None => counts.push((name.clone(), 1)),
                }
            }
            let mut path = String::new();
            for (k, part) in parts.iter().enumerate() {
                let prefix = parts[..=k].join(".");
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(part);
                if let Some((_, c)) = counts.iter().find(|(p, _)| *p == prefix) {
                    path.push_str(&format!("[{}]", c - 1));
                }
            }
            table = path;
            key = None;
        } else if depth == 0 {
            if let Some(eq) = code.find('=') {
                let k = code[..eq].trim();
                if !k.is_empty() {
                    key = Some(k.trim_matches('"').to_string());
                }
            }
            depth += bracket_delta(code.find('=').map_or(code, |eq| &code[eq + 1..]));
        } else {
            depth += bracket_delta(code);
        }
        let end = start + line.len();
        if offset < end {
            return (table, key);
        }
        if depth <= 0 {
            depth = 0;
        }
        start = end;
    }
    (table, key)
}

/// The line without a trailing `#` comment (ignoring `#` inside strings).
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '#') => return &line[..i],
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            _ => {}
        }
    }
    line
}

/// Net count of `[` minus `]` outside strings.
fn bracket_delta(code: &str) -> i32 {
    let mut quote: Option<char> = None;
    let mut d = 0;
    for c in code.chars() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '[' | '{') => d += 1,
            (None, ']' | '}') => d -= 1,
            _ => {}
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locate_tracks_arrays_of_tables_and_keys() {
        let text = "a = 1\n[[leg]]\nx = 1\n[[leg.segment]]\ny = 2\n[[leg.segment]]\nlimits = [\n  [1, 2],\n]\nz = 3\n[leg.segment.joint]\nw = 4\n[[leg]]\n[[leg.segment]]\nq = 5\n";
        let at = |needle: &str| locate(text, text.find(needle).unwrap());
        assert_eq!(at("a ="), (String::new(), Some("a".into())));
        assert_eq!(at("x ="), ("leg[0]".into(), Some("x".into())));
        assert_eq!(at("y ="), ("leg[0].segment[0]".into(), Some("y".into())));
        assert_eq!(at("[1, 2]"), ("leg[0].segment[1]".into(), Some("limits".into())));
        assert_eq!(at("z ="), ("leg[0].segment[1]".into(), Some("z".into())));
        assert_eq!(at("w ="), ("leg[0].segment[1].joint".into(), Some("w".into())));
        assert_eq!(at("q ="), ("leg[1].segment[0]".into(), Some("q".into())));
    }

    #[test]
    fn placeholders_are_parsed_and_checked() {
        assert_eq!(placeholders("torso_{j}_torso_{next}").unwrap(), vec!["j", "next"]);
        assert!(placeholders("a{b").is_err());
        assert!(placeholders("a}b").is_err());
        assert!(placeholders("a{}b").is_err());
        assert_eq!(render("Aux 1_{i}", &[("i", 3)]), "Aux 1_3");
    }

    #[test]
    fn brax_euler_is_intrinsic_xyz() {
        // Brax's leg collider rotation (x 90, y -90) sends the capsule's z axis to -x.
        let q = math_euler([90.0, -90.0, 0.0]);
        let z = math::quat_rotate(q, [0.0, 0.0, 1.0]);
        assert!((z[0] + 1.0).abs() < 1e-12 && z[1].abs() < 1e-12 && z[2].abs() < 1e-12, "{z:?}");
        // Hip rotation y -90: DOF 0 axis vertical, DOF 1 axis y.
        let q = math_euler([0.0, -90.0, 0.0]);
        let x = math::quat_rotate(q, [1.0, 0.0, 0.0]);
        assert!((x[2] - 1.0).abs() < 1e-12, "{x:?}");
    }
}
