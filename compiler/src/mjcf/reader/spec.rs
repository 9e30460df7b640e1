//! Per-element-type specifications as a default class holds them, and the
//! attribute parsing shared by `<default>` entries and instances: an
//! instance starts from its class's specification and overrides what it
//! writes, exactly like MuJoCo's default mechanism.

use super::attrs::{El, Tri};
use crate::error::Result;
use crate::scene::{
    Actuator, BiasType, ContactPair, DynType, Equality, EqualityKind, GainType, Geom, GeomType, Joint, JointType, Quat, Site, Tendon, Vec3,
    DEFAULT_SOLIMP, DEFAULT_SOLREF, QUAT_IDENTITY,
};

/// An orientation as written; resolved to a quaternion once `compiler angle`
/// and `eulerseq` are known.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Orient {
    Quat(Quat),
    AxisAngle([f64; 4]),
    Euler(Vec3),
    XyAxes([f64; 6]),
    ZAxis(Vec3),
}

const ORIENT_ATTRS: [&str; 5] = ["quat", "axisangle", "euler", "xyaxes", "zaxis"];

/// The element's orientation, if it writes one (at most one form).
pub(super) fn read_orient(el: &El) -> Result<Option<Orient>> {
    let present: Vec<&str> = ORIENT_ATTRS.iter().copied().filter(|a| el.has(a)).collect();
    if present.len() > 1 {
        return Err(el.err(Some(present[1]), format!("multiple orientation specifiers ({})", present.join(", "))));
    }
    let Some(&which) = present.first() else { return Ok(None) };
    Ok(Some(match which {
        "quat" => Orient::Quat(el.vec::<4>("quat")?.unwrap_or(QUAT_IDENTITY)),
        "axisangle" => Orient::AxisAngle(el.vec::<4>("axisangle")?.unwrap_or_default()),
        "euler" => Orient::Euler(el.vec::<3>("euler")?.unwrap_or_default()),
        "xyaxes" => Orient::XyAxes(el.vec::<6>("xyaxes")?.unwrap_or_default()),
        _ => Orient::ZAxis(el.vec::<3>("zaxis")?.unwrap_or_default()),
    }))
}

/// Joint settings with range/ref/springref in the file's angle unit.
#[derive(Clone, Debug)]
pub(super) struct JointSpec {
    pub j: Joint,
    pub limited: Tri,
}

#[derive(Clone, Debug)]
pub(super) struct GeomSpec {
    pub g: Geom,
    pub orient: Orient,
}

#[derive(Clone, Debug)]
pub(super) struct SiteSpec {
    pub s: Site,
    pub orient: Orient,
}

#[derive(Clone, Debug)]
pub(super) struct ActSpec {
    pub a: Actuator,
    pub ctrllimited: Tri,
    pub forcelimited: Tri,
    pub actlimited: Tri,
}

/// Tendon settings; `limited` is resolved against `range` at the instance.
#[derive(Clone, Debug)]
pub(super) struct TendonSpec {
    pub t: Tendon,
    pub limited: Tri,
}

/// One default class: a specification per element type.
#[derive(Clone, Debug)]
pub(super) struct Class {
    pub joint: JointSpec,
    pub tendon: TendonSpec,
    pub equality: Equality,
    pub geom: GeomSpec,
    pub site: SiteSpec,
    pub act: ActSpec,
    pub pair: ContactPair,
}

impl Class {
    /// MuJoCo's built-in defaults (the parent of class `main`).
    pub fn builtin() -> Self {
        let mut geom = Geom::new(GeomType::Sphere, [0.0; 3]);
        geom.name.clear();
        Class {
            joint: JointSpec { j: Joint::new("", JointType::Hinge), limited: Tri::Auto },
            tendon: TendonSpec { t: Tendon::new(""), limited: Tri::Auto },
            equality: Equality::new(EqualityKind::Joint, "", ""),
            geom: GeomSpec { g: geom, orient: Orient::Quat(QUAT_IDENTITY) },
            site: SiteSpec { s: Site::new(""), orient: Orient::Quat(QUAT_IDENTITY) },
            act: ActSpec { a: Actuator::motor("", "", 1.0), ctrllimited: Tri::Auto, forcelimited: Tri::Auto, actlimited: Tri::Auto },
            pair: ContactPair {
                name: String::new(),
                geom1: String::new(),
                geom2: String::new(),
                condim: 3,
                friction: [1.0, 1.0, 0.005, 0.0001, 0.0001],
                solref: DEFAULT_SOLREF,
                solreffriction: [0.0, 0.0],
                solimp: DEFAULT_SOLIMP,
                margin: 0.0,
                gap: 0.0,
            },
        }
    }
}

/// Attributes accepted and ignored everywhere they appear on these elements
/// (visual only, or user data with no physical meaning).
const VISUAL: [&str; 2] = ["material", "user"];

fn instance_attrs<'a>(instance: bool, extra: &'a [&'a str]) -> Vec<&'a str> {
    let mut v: Vec<&str> = extra.to_vec();
    if instance {
        v.extend_from_slice(&["name", "class"]);
    }
    v
}

const GEOM_TYPES: [(&str, GeomType); 6] = [
    ("plane", GeomType::Plane),
    ("sphere", GeomType::Sphere),
    ("capsule", GeomType::Capsule),
    ("ellipsoid", GeomType::Ellipsoid),
    ("cylinder", GeomType::Cylinder),
    ("box", GeomType::Box),
];

fn geom_type(el: &El, name: &str) -> Result<Option<GeomType>> {
    if let Some(v @ ("mesh" | "hfield" | "sdf")) = el.get(name) {
        return Err(el.err(Some(name), format!("geom type '{v}' is not supported by mxt")));
    }
    el.keyword(name, &GEOM_TYPES)
}

pub(super) fn apply_joint(el: &El, spec: &mut JointSpec, instance: bool) -> Result<()> {
    let known = instance_attrs(
        instance,
        &[
            "type",
            "pos",
            "axis",
            "springdamper",
            "limited",
            "actuatorfrclimited",
            "solreflimit",
            "solimplimit",
            "solreffriction",
            "solimpfriction",
            "stiffness",
            "range",
            "actuatorfrcrange",
            "actuatorgravcomp",
            "margin",
            "ref",
            "springref",
            "armature",
            "damping",
            "frictionloss",
        ],
    );
    el.check(&known, &["group", "user"])?;
    if let Some(sd) = el.vec::<2>("springdamper")? {
        if sd != [0.0, 0.0] {
            return Err(el.err(Some("springdamper"), "springdamper (stiffness and damping from the mass matrix) is not supported"));
        }
    }
    if let Some(Tri::True) = el.tri("actuatorfrclimited")? {
        return Err(el.err(Some("actuatorfrclimited"), "joint actuator force limits are not supported"));
    }
    if let Some(r) = el.vec::<2>("actuatorfrcrange")? {
        if r != [0.0, 0.0] {
            return Err(el.err(Some("actuatorfrcrange"), "joint actuator force limits are not supported"));
        }
    }
    if let Some(true) = el.bool("actuatorgravcomp")? {
        return Err(el.err(Some("actuatorgravcomp"), "actuatorgravcomp is not supported"));
    }
    let j = &mut spec.j;
    if let Some(t) = el.keyword(
        "type",
        &[("free", JointType::Free), ("ball", JointType::Ball), ("slide", JointType::Slide), ("hinge", JointType::Hinge)],
    )? {
        j.kind = t;
    }
    if let Some(v) = el.vec::<3>("pos")? {
        j.pos = v;
    }
    if let Some(v) = el.vec::<3>("axis")? {
        j.axis = v;
    }
    if let Some(t) = el.tri("limited")? {
        spec.limited = t;
    }
    el.partial("solreflimit", &mut j.solreflimit)?;
    el.partial("solimplimit", &mut j.solimplimit)?;
    el.partial("solreffriction", &mut j.solreffriction)?;
    el.partial("solimpfriction", &mut j.solimpfriction)?;
    if let Some(v) = el.vec::<2>("range")? {
        j.range = v;
    }
    for (name, dst) in [
        ("stiffness", &mut j.stiffness),
        ("margin", &mut j.margin),
        ("ref", &mut j.ref_),
        ("springref", &mut j.springref),
        ("armature", &mut j.armature),
        ("damping", &mut j.damping),
        ("frictionloss", &mut j.frictionloss),
    ] {
        if let Some(v) = el.f64(name)? {
            *dst = v;
        }
    }
    Ok(())
}

/// A `<default><tendon>` or a `<fixed>` tendon's own attributes. In a
/// default class the visual attributes of spatial tendons are accepted
/// too (they cannot act on a fixed tendon).
pub(super) fn apply_tendon(el: &El, spec: &mut TendonSpec, instance: bool) -> Result<()> {
    let known = instance_attrs(
        instance,
        &[
            "limited",
            "range",
            "margin",
            "stiffness",
            "damping",
            "frictionloss",
            "springlength",
            "solreflimit",
            "solimplimit",
            "solreffriction",
            "solimpfriction",
            "armature",
            "actuatorfrclimited",
            "actuatorfrcrange",
            "springyield",
        ],
    );
    let visual: &[&str] = if instance { &["group", "user"] } else { &["group", "user", "width", "rgba", "material"] };
    el.check(&known, visual)?;
    let t = &mut spec.t;
    if let Some(l) = el.tri("limited")? {
        spec.limited = l;
    }
    if let Some(r) = el.vec::<2>("range")? {
        t.range = r;
    }
    // More than one number makes MuJoCo's polynomial (nonlinear) spring or damper.
    for (name, dst) in [("stiffness", &mut t.stiffness), ("damping", &mut t.damping)] {
        let mut v = [*dst, 0.0, 0.0];
        if el.partial(name, &mut v)? {
            if v[1] != 0.0 || v[2] != 0.0 {
                return Err(el.err(Some(name), format!("polynomial tendon {name} (more than one number) is not supported")));
            }
            *dst = v[0];
        }
    }
    for (name, dst) in [("margin", &mut t.margin), ("frictionloss", &mut t.frictionloss)] {
        if let Some(v) = el.f64(name)? {
            *dst = v;
        }
    }
    // One number sets both ends; NaN marks what the attribute did not write.
    let mut sl = [f64::NAN; 2];
    if el.partial("springlength", &mut sl)? {
        if sl[0].is_nan() {
            return Err(el.err(Some("springlength"), "expected one or two numbers"));
        }
        if sl[1].is_nan() {
            sl[1] = sl[0];
        }
        if sl != [-1.0, -1.0] && sl[0] > sl[1] {
            return Err(el.err(Some("springlength"), format!("the first length {} is above the second {}", sl[0], sl[1])));
        }
        t.springlength = sl;
    }
    el.partial("solreflimit", &mut t.solreflimit)?;
    el.partial("solimplimit", &mut t.solimplimit)?;
    el.partial("solreffriction", &mut t.solreffriction)?;
    el.partial("solimpfriction", &mut t.solimpfriction)?;
    if let Some(g) = el.int_in::<i32>("group", i32::MIN as i64, i32::MAX as i64)? {
        t.group = g;
    }
    if let Some(a) = el.f64("armature")? {
        if a != 0.0 {
            return Err(el.err(Some("armature"), "tendon armature is not supported"));
        }
    }
    if let Some(Tri::True) = el.tri("actuatorfrclimited")? {
        return Err(el.err(Some("actuatorfrclimited"), "tendon actuator force limits are not supported"));
    }
    if let Some(r) = el.vec::<2>("actuatorfrcrange")? {
        if r != [0.0, 0.0] {
            return Err(el.err(Some("actuatorfrcrange"), "tendon actuator force limits are not supported"));
        }
    }
    if let Some(y) = el.f64("springyield")? {
        if y != 0.0 {
            return Err(el.err(Some("springyield"), "plastic tendon springs (springyield) are not supported"));
        }
    }
    Ok(())
}

/// A `<default><equality>` (active, solref, solimp) or a `<joint>`/`<tendon>`
/// equality's own attributes (with `instance`: its objects and polycoef).
pub(super) fn apply_equality(el: &El, e: &mut Equality, instance: bool) -> Result<()> {
    let mut known = instance_attrs(instance, &["active", "solref", "solimp"]);
    if instance {
        known.push("polycoef");
        known.extend_from_slice(&e.kind.object_attrs());
    }
    el.check(&known, &[])?;
    if let Some(a) = el.bool("active")? {
        e.active = a;
    }
    el.partial("solref", &mut e.solref)?;
    el.partial("solimp", &mut e.solimp)?;
    el.partial("polycoef", &mut e.polycoef)?;
    Ok(())
}

pub(super) fn apply_geom(el: &El, spec: &mut GeomSpec, instance: bool, class_has_fromto: bool) -> Result<()> {
    let known = instance_attrs(
        instance,
        &[
            "type",
            "contype",
            "conaffinity",
            "condim",
            "group",
            "priority",
            "size",
            "rgba",
            "friction",
            "mass",
            "density",
            "shellinertia",
            "solmix",
            "solref",
            "solimp",
            "margin",
            "gap",
            "fromto",
            "pos",
            "quat",
            "axisangle",
            "euler",
            "xyaxes",
            "zaxis",
            "fluidshape",
            "mesh",
            "hfield",
        ],
    );
    el.check(&known, &[&VISUAL[..], &["fluidcoef", "fitscale"]].concat())?;
    el.reject("mesh", "mesh geoms are not supported by mxt")?;
    el.reject("hfield", "height-field geoms are not supported by mxt")?;
    if let Some(true) = el.bool("shellinertia")? {
        return Err(el.err(Some("shellinertia"), "shell inertia is not supported"));
    }
    if let Some(true) = el.keyword("fluidshape", &[("none", false), ("ellipsoid", true)])? {
        return Err(el.err(Some("fluidshape"), "fluid forces on ellipsoids are not supported"));
    }
    if el.has("pos") && (el.has("fromto") || (instance && class_has_fromto)) {
        return Err(el.err(Some("pos"), "both pos and fromto defined"));
    }
    let g = &mut spec.g;
    if let Some(t) = geom_type(el, "type")? {
        g.kind = t;
    }
    if let Some(v) = el.int_in::<u32>("contype", 0, u32::MAX as i64)? {
        g.contype = v;
    }
    if let Some(v) = el.int_in::<u32>("conaffinity", 0, u32::MAX as i64)? {
        g.conaffinity = v;
    }
    if let Some(v) = el.keyword("condim", &[("1", 1u32), ("3", 3), ("4", 4), ("6", 6)])? {
        g.condim = v;
    }
    if let Some(v) = el.int_in::<i32>("group", i32::MIN as i64, i32::MAX as i64)? {
        g.group = v;
    }
    if let Some(v) = el.int_in::<i32>("priority", i32::MIN as i64, i32::MAX as i64)? {
        g.priority = v;
    }
    el.partial("size", &mut g.size)?;
    if let Some(v) = el.vec::<4>("rgba")? {
        g.rgba = v;
    }
    el.partial("friction", &mut g.friction)?;
    if let Some(m) = el.f64("mass")? {
        if m < 0.0 {
            return Err(el.err(Some("mass"), "mass must be non-negative"));
        }
        g.mass = Some(m);
    }
    if let Some(d) = el.f64("density")? {
        if d < 0.0 {
            return Err(el.err(Some("density"), "density must be non-negative"));
        }
        g.density = d;
    }
    if let Some(v) = el.f64("solmix")? {
        g.solmix = v;
    }
    el.partial("solref", &mut g.solref)?;
    el.partial("solimp", &mut g.solimp)?;
    if let Some(v) = el.f64("margin")? {
        g.margin = v;
    }
    if let Some(v) = el.f64("gap")? {
        g.gap = v;
    }
    if let Some(v) = el.vec::<6>("fromto")? {
        g.fromto = Some(v);
    }
    if let Some(v) = el.vec::<3>("pos")? {
        g.pos = v;
    }
    if let Some(o) = read_orient(el)? {
        spec.orient = o;
    }
    Ok(())
}

pub(super) fn apply_site(el: &El, spec: &mut SiteSpec, instance: bool, class_has_fromto: bool) -> Result<()> {
    let known =
        instance_attrs(instance, &["type", "group", "rgba", "size", "fromto", "pos", "quat", "axisangle", "euler", "xyaxes", "zaxis"]);
    el.check(&known, &VISUAL)?;
    if el.has("pos") && (el.has("fromto") || (instance && class_has_fromto)) {
        return Err(el.err(Some("pos"), "both pos and fromto defined"));
    }
    let s = &mut spec.s;
    if let Some(t) = geom_type(el, "type")? {
        s.kind = t;
    }
    if let Some(v) = el.int_in::<i32>("group", i32::MIN as i64, i32::MAX as i64)? {
        s.group = v;
    }
    if let Some(v) = el.vec::<4>("rgba")? {
        s.rgba = v;
    }
    el.partial("size", &mut s.size)?;
    if let Some(v) = el.vec::<6>("fromto")? {
        s.fromto = Some(v);
    }
    if let Some(v) = el.vec::<3>("pos")? {
        s.pos = v;
    }
    if let Some(o) = read_orient(el)? {
        spec.orient = o;
    }
    Ok(())
}

/// The actuator elements mxt reads; others (cylinder, muscle, damper, ...) are rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum ActKind {
    General,
    Motor,
    Position,
    Velocity,
}

/// True when the gain, bias and dynamics parameters are MuJoCo's stock ones.
fn pristine(a: &Actuator) -> bool {
    let stock = Actuator::motor("", "", 1.0);
    a.dyntype == stock.dyntype
        && a.gaintype == stock.gaintype
        && a.biastype == stock.biastype
        && a.dynprm == stock.dynprm
        && a.gainprm == stock.gainprm
        && a.biasprm == stock.biasprm
}

fn unit10(x: f64) -> [f64; 10] {
    let mut p = [0.0; 10];
    p[0] = x;
    p
}

pub(super) fn apply_actuator(el: &El, spec: &mut ActSpec, kind: ActKind, instance: bool) -> Result<()> {
    let mut known = instance_attrs(
        instance,
        &[
            "ctrllimited",
            "forcelimited",
            "actlimited",
            "ctrlrange",
            "forcerange",
            "actrange",
            "gear",
            "cranklength",
            "tendon",
            "site",
            "refsite",
            "body",
            "cranksite",
            "slidersite",
            "jointinparent",
        ],
    );
    if instance {
        known.push("joint");
    }
    match kind {
        ActKind::General => {
            known.extend_from_slice(&["dyntype", "gaintype", "biastype", "dynprm", "gainprm", "biasprm", "actdim", "actearly"])
        }
        ActKind::Motor => {}
        ActKind::Position => known.extend_from_slice(&["kp", "kv", "dampratio", "timeconst", "inheritrange"]),
        ActKind::Velocity => known.push("kv"),
    }
    el.check(&known, &["group", "user", "lengthrange"])?;
    if !instance {
        el.reject("tendon", "a default class cannot name a transmission target")?;
    }
    for t in ["site", "refsite", "body", "cranksite", "slidersite", "jointinparent"] {
        el.reject(t, "only joint and tendon transmissions are supported")?;
    }
    if let Some(c) = el.f64("cranklength")? {
        if c != 0.0 {
            return Err(el.err(Some("cranklength"), "slider-crank transmissions are not supported"));
        }
    }
    let a = &mut spec.a;
    for (name, dst) in
        [("ctrllimited", &mut spec.ctrllimited), ("forcelimited", &mut spec.forcelimited), ("actlimited", &mut spec.actlimited)]
    {
        if let Some(t) = el.tri(name)? {
            *dst = t;
        }
    }
    for (name, dst) in [("ctrlrange", &mut a.ctrlrange), ("forcerange", &mut a.forcerange), ("actrange", &mut a.actrange)] {
        if let Some(v) = el.vec::<2>(name)? {
            *dst = v;
        }
    }
    el.partial("gear", &mut a.gear)?;

    match kind {
        ActKind::General => {
            if let Some(v) = el.keyword(
                "dyntype",
                &[
                    ("none", DynType::None),
                    ("integrator", DynType::Integrator),
                    ("filter", DynType::Filter),
                    ("filterexact", DynType::FilterExact),
                ],
            )? {
                a.dyntype = v;
            }
            if let Some(v) = el.keyword("gaintype", &[("fixed", GainType::Fixed), ("affine", GainType::Affine)])? {
                a.gaintype = v;
            }
            if let Some(v) = el.keyword("biastype", &[("none", BiasType::None), ("affine", BiasType::Affine)])? {
                a.biastype = v;
            }
            el.partial("dynprm", &mut a.dynprm)?;
            el.partial("gainprm", &mut a.gainprm)?;
            el.partial("biasprm", &mut a.biasprm)?;
            if let Some(d) = el.int("actdim")? {
                let natural = if a.dyntype == DynType::None { 0 } else { 1 };
                if d != -1 && d != natural {
                    return Err(el.err(Some("actdim"), "actdim other than the dynamics type's own is not supported"));
                }
            }
            if let Some(true) = el.bool("actearly")? {
                return Err(el.err(Some("actearly"), "actearly is not supported"));
            }
        }
        ActKind::Motor => {
            a.dyntype = DynType::None;
            a.gaintype = GainType::Fixed;
            a.biastype = BiasType::None;
            a.dynprm = unit10(1.0);
            a.gainprm = unit10(1.0);
            a.biasprm = [0.0; 10];
        }
        ActKind::Position => {
            el.reject("dampratio", "dampratio (damping from the mass matrix) is not supported; give kv")?;
            if let Some(v) = el.f64("inheritrange")? {
                if v != 0.0 {
                    return Err(el.err(Some("inheritrange"), "inheritrange is not supported; give ctrlrange"));
                }
            }
            // Unset kp, kv and timeconst come from the class, as in MuJoCo.
            let kp = el.f64("kp")?.unwrap_or(a.gainprm[0]);
            let kv = match el.f64("kv")? {
                Some(v) => v,
                None if a.biasprm[2] > 0.0 => {
                    return Err(el.err(None, "the class's positive biasprm[2] would be a dampratio, which is not supported; give kv"));
                }
                None => -a.biasprm[2],
            };
            let timeconst = el.f64("timeconst")?.unwrap_or(if a.dyntype == DynType::FilterExact { a.dynprm[0] } else { 0.0 });
            for (name, v) in [("kp", kp), ("kv", kv), ("timeconst", timeconst)] {
                if v < 0.0 {
                    return Err(el.err(Some(name), format!("{name} must be non-negative")));
                }
            }
            a.gaintype = GainType::Fixed;
            a.gainprm = unit10(kp);
            a.biastype = BiasType::Affine;
            a.biasprm = [0.0; 10];
            a.biasprm[1] = -kp;
            a.biasprm[2] = -kv;
            if timeconst > 0.0 {
                a.dyntype = DynType::FilterExact;
                a.dynprm = unit10(timeconst);
            } else {
                a.dyntype = DynType::None;
                a.dynprm = unit10(1.0);
            }
        }
        ActKind::Velocity => {
            let kv = match el.f64("kv")? {
                Some(v) => v,
                // MuJoCo's inherited kv for <velocity> does not follow the class's
                // gain parameters in any simple way; only the stock case is certain.
                None if pristine(a) => 1.0,
                None => return Err(el.err(None, "velocity actuator inheriting customised gain/bias parameters: give kv explicitly")),
            };
            if kv < 0.0 {
                return Err(el.err(Some("kv"), "kv must be non-negative"));
            }
            a.dyntype = DynType::None;
            a.dynprm = unit10(1.0);
            a.gaintype = GainType::Fixed;
            a.gainprm = unit10(kv);
            a.biastype = BiasType::Affine;
            a.biasprm = [0.0; 10];
            a.biasprm[2] = -kv;
        }
    }
    Ok(())
}

pub(super) fn apply_pair(el: &El, p: &mut ContactPair, instance: bool) -> Result<()> {
    let mut known = instance_attrs(instance, &["condim", "friction", "solref", "solreffriction", "solimp", "margin", "gap"]);
    if instance {
        known.extend_from_slice(&["geom1", "geom2"]);
    }
    el.check(&known, &[])?;
    if let Some(v) = el.keyword("condim", &[("1", 1u32), ("3", 3), ("4", 4), ("6", 6)])? {
        p.condim = v;
    }
    el.partial("friction", &mut p.friction)?;
    el.partial("solref", &mut p.solref)?;
    el.partial("solreffriction", &mut p.solreffriction)?;
    el.partial("solimp", &mut p.solimp)?;
    if let Some(v) = el.f64("margin")? {
        p.margin = v;
    }
    if let Some(v) = el.f64("gap")? {
        p.gap = v;
    }
    Ok(())
}
