//! Scene -> MJCF text. Every attribute the IR holds is written explicitly so
//! the file does not depend on MuJoCo's defaults (or on a future change of
//! them), and in radians so no angle conversion happens on the way back.

use std::fmt::Write as _;

use super::{fmt_f64, TASK_TEXT_NAME};
use crate::scene::{
    Actuator, BiasType, Body, Cone, ContactPair, DynType, Equality, Exclude, Flags, GainType, Geom, InertiaFromGeom, Integrator, Jacobian,
    Joint, JointType, Keyframe, ObjType, Scene, Sensor, SensorTarget, Site, Solver, Tendon,
};

/// One element's opening tag under construction.
struct Tag {
    text: String,
}

impl Tag {
    fn new(name: &str) -> Self {
        Tag { text: format!("<{name}") }
    }

    fn attr(mut self, name: &str, value: &str) -> Self {
        let _ = write!(self.text, " {name}=\"{}\"", escape(value));
        self
    }

    /// An attribute that is omitted when empty (names: MuJoCo allows unnamed objects).
    fn name(self, value: &str) -> Self {
        if value.is_empty() {
            self
        } else {
            self.attr("name", value)
        }
    }

    fn num(self, name: &str, value: f64) -> Self {
        self.attr(name, &fmt_f64(value))
    }

    fn int(self, name: &str, value: impl std::fmt::Display) -> Self {
        self.attr(name, &value.to_string())
    }

    fn vec(self, name: &str, values: &[f64]) -> Self {
        let s: Vec<String> = values.iter().map(|&v| fmt_f64(v)).collect();
        self.attr(name, &s.join(" "))
    }

    fn bool(self, name: &str, value: bool) -> Self {
        self.attr(name, if value { "true" } else { "false" })
    }

    fn flag(self, name: &str, value: bool) -> Self {
        self.attr(name, if value { "enable" } else { "disable" })
    }

    fn empty(self, out: &mut String, depth: usize) {
        line(out, depth, &format!("{}/>", self.text));
    }

    fn open(self, out: &mut String, depth: usize) {
        line(out, depth, &format!("{}>", self.text));
    }
}

fn line(out: &mut String, depth: usize, text: &str) {
    for _ in 0..depth {
        out.push_str("  ");
    }
    out.push_str(text);
    out.push('\n');
}

fn close(out: &mut String, depth: usize, name: &str) {
    line(out, depth, &format!("</{name}>"));
}

/// XML attribute escaping; control characters become character references
/// so that names and the task JSON survive attribute-value normalisation.
fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "&#{};", c as u32);
            }
            c => out.push(c),
        }
    }
    out
}

pub(super) fn write(scene: &Scene) -> String {
    let mut out = String::new();
    Tag::new("mujoco").attr("model", &scene.model).open(&mut out, 0);
    write_compiler(scene, &mut out);
    write_option(scene, &mut out);
    write_size(scene, &mut out);
    if let Some(task) = &scene.task {
        // Task derives Serialize over plain data; serialisation cannot fail.
        let json = serde_json::to_string(task).unwrap_or_default();
        line(&mut out, 1, "<custom>");
        Tag::new("text").attr("name", TASK_TEXT_NAME).attr("data", &json).empty(&mut out, 2);
        close(&mut out, 1, "custom");
    }

    let mut children = vec![Vec::new(); scene.bodies.len()];
    for (i, b) in scene.bodies.iter().enumerate().skip(1) {
        if b.parent < i {
            children[b.parent].push(i);
        }
    }
    line(&mut out, 1, "<worldbody>");
    if let Some(world) = scene.bodies.first() {
        write_body_content(world, &mut out, 2);
        for &c in &children[0] {
            write_body(scene, &children, c, &mut out, 2);
        }
    }
    close(&mut out, 1, "worldbody");

    if !scene.tendons.is_empty() {
        line(&mut out, 1, "<tendon>");
        for t in &scene.tendons {
            write_tendon(t, &mut out);
        }
        close(&mut out, 1, "tendon");
    }
    if !scene.equalities.is_empty() {
        line(&mut out, 1, "<equality>");
        for e in &scene.equalities {
            write_equality(e, &mut out);
        }
        close(&mut out, 1, "equality");
    }
    if !scene.actuators.is_empty() {
        line(&mut out, 1, "<actuator>");
        for a in &scene.actuators {
            write_actuator(a, &mut out);
        }
        close(&mut out, 1, "actuator");
    }
    if !scene.pairs.is_empty() || !scene.excludes.is_empty() {
        line(&mut out, 1, "<contact>");
        for p in &scene.pairs {
            write_pair(p, &mut out);
        }
        for e in &scene.excludes {
            write_exclude(e, &mut out);
        }
        close(&mut out, 1, "contact");
    }
    if !scene.sensors.is_empty() {
        line(&mut out, 1, "<sensor>");
        for sensor in &scene.sensors {
            write_sensor(sensor, &mut out);
        }
        close(&mut out, 1, "sensor");
    }
    if !scene.keyframes.is_empty() {
        line(&mut out, 1, "<keyframe>");
        for k in &scene.keyframes {
            write_key(k, &mut out);
        }
        close(&mut out, 1, "keyframe");
    }
    close(&mut out, 0, "mujoco");
    out
}

fn write_compiler(scene: &Scene, out: &mut String) {
    let c = &scene.compiler;
    let ifg = match c.inertiafromgeom {
        InertiaFromGeom::Auto => "auto",
        InertiaFromGeom::True => "true",
        InertiaFromGeom::False => "false",
    };
    Tag::new("compiler")
        .attr("angle", "radian")
        .attr("eulerseq", "xyz")
        .attr("autolimits", "true")
        .attr("inertiafromgeom", ifg)
        .attr("inertiagrouprange", "0 5")
        .num("boundmass", c.boundmass)
        .num("boundinertia", c.boundinertia)
        .num("settotalmass", c.settotalmass)
        .bool("balanceinertia", c.balanceinertia)
        .empty(out, 1);
}

pub(super) fn integrator_keyword(i: Integrator) -> &'static str {
    match i {
        Integrator::Euler => "Euler",
        Integrator::RK4 => "RK4",
        Integrator::Implicit => "implicit",
        Integrator::ImplicitFast => "implicitfast",
    }
}

pub(super) fn cone_keyword(c: Cone) -> &'static str {
    match c {
        Cone::Pyramidal => "pyramidal",
        Cone::Elliptic => "elliptic",
    }
}

pub(super) fn jacobian_keyword(j: Jacobian) -> &'static str {
    match j {
        Jacobian::Dense => "dense",
        Jacobian::Sparse => "sparse",
        Jacobian::Auto => "auto",
    }
}

pub(super) fn solver_keyword(s: Solver) -> &'static str {
    match s {
        Solver::PGS => "PGS",
        Solver::CG => "CG",
        Solver::Newton => "Newton",
    }
}

/// Every `<flag>` in the IR with its value, in the order they are written.
pub(super) fn flag_list(f: &Flags) -> [(&'static str, bool); 24] {
    [
        ("constraint", f.constraint),
        ("equality", f.equality),
        ("frictionloss", f.frictionloss),
        ("limit", f.limit),
        ("contact", f.contact),
        ("spring", f.spring),
        ("damper", f.damper),
        ("gravity", f.gravity),
        ("clampctrl", f.clampctrl),
        ("warmstart", f.warmstart),
        ("filterparent", f.filterparent),
        ("actuation", f.actuation),
        ("refsafe", f.refsafe),
        ("sensor", f.sensor),
        ("midphase", f.midphase),
        ("eulerdamp", f.eulerdamp),
        ("autoreset", f.autoreset),
        ("nativeccd", f.nativeccd),
        ("island", f.island),
        ("override", f.override_),
        ("energy", f.energy),
        ("fwdinv", f.fwdinv),
        ("invdiscrete", f.invdiscrete),
        ("multiccd", f.multiccd),
    ]
}

fn write_option(scene: &Scene, out: &mut String) {
    let o = &scene.option;
    Tag::new("option")
        .num("timestep", o.timestep)
        .vec("gravity", &o.gravity)
        .vec("wind", &o.wind)
        .vec("magnetic", &o.magnetic)
        .num("density", o.density)
        .num("viscosity", o.viscosity)
        .num("impratio", o.impratio)
        .num("tolerance", o.tolerance)
        .num("ls_tolerance", o.ls_tolerance)
        .num("noslip_tolerance", o.noslip_tolerance)
        .num("ccd_tolerance", o.ccd_tolerance)
        .attr("integrator", integrator_keyword(o.integrator))
        .attr("cone", cone_keyword(o.cone))
        .attr("jacobian", jacobian_keyword(o.jacobian))
        .attr("solver", solver_keyword(o.solver))
        .int("iterations", o.iterations)
        .int("ls_iterations", o.ls_iterations)
        .int("noslip_iterations", o.noslip_iterations)
        .int("ccd_iterations", o.ccd_iterations)
        .num("o_margin", o.o_margin)
        .vec("o_solref", &o.o_solref)
        .vec("o_solimp", &o.o_solimp)
        .vec("o_friction", &o.o_friction)
        .open(out, 1);
    let mut flag = Tag::new("flag");
    for (name, value) in flag_list(&o.flags) {
        flag = flag.flag(name, value);
    }
    flag.empty(out, 2);
    close(out, 1, "option");
}

fn write_size(scene: &Scene, out: &mut String) {
    let s = &scene.size;
    if s.njmax.is_none() && s.nconmax.is_none() && s.nstack.is_none() && s.memory.is_none() {
        return;
    }
    let mut tag = Tag::new("size");
    if let Some(v) = s.njmax {
        tag = tag.int("njmax", v);
    }
    if let Some(v) = s.nconmax {
        tag = tag.int("nconmax", v);
    }
    if let Some(v) = s.nstack {
        tag = tag.int("nstack", v);
    }
    if let Some(v) = &s.memory {
        tag = tag.attr("memory", v);
    }
    tag.empty(out, 1);
}

/// Writes body `i` and its subtree, depth first, with an explicit stack (a
/// scene's nesting depth is not bounded by the call stack).
fn write_body(scene: &Scene, children: &[Vec<usize>], i: usize, out: &mut String, depth: usize) {
    // (body, depth, next child to write)
    let mut stack: Vec<(usize, usize, usize)> = Vec::new();
    let open = |i: usize, depth: usize, out: &mut String| {
        let b = &scene.bodies[i];
        let mut tag = Tag::new("body").name(&b.name).vec("pos", &b.pos).vec("quat", &b.quat);
        if b.mocap {
            tag = tag.bool("mocap", true);
        }
        tag.open(out, depth);
        write_body_content(b, out, depth + 1);
    };
    open(i, depth, out);
    stack.push((i, depth, 0));
    while let Some(top) = stack.last_mut() {
        let (b, d, k) = *top;
        match children[b].get(k) {
            Some(&c) => {
                top.2 += 1;
                open(c, d + 1, out);
                stack.push((c, d + 1, 0));
            }
            None => {
                close(out, d, "body");
                stack.pop();
            }
        }
    }
}

fn write_body_content(b: &Body, out: &mut String, depth: usize) {
    if let Some(inertial) = &b.inertial {
        Tag::new("inertial")
            .vec("pos", &inertial.pos)
            .vec("quat", &inertial.quat)
            .num("mass", inertial.mass)
            .vec("diaginertia", &inertial.diaginertia)
            .empty(out, depth);
    }
    for j in &b.joints {
        write_joint(j, out, depth);
    }
    for g in &b.geoms {
        write_geom(g, out, depth);
    }
    for s in &b.sites {
        write_site(s, out, depth);
    }
}

pub(super) fn joint_keyword(t: JointType) -> &'static str {
    match t {
        JointType::Free => "free",
        JointType::Ball => "ball",
        JointType::Slide => "slide",
        JointType::Hinge => "hinge",
    }
}

fn write_joint(j: &Joint, out: &mut String, depth: usize) {
    Tag::new("joint")
        .name(&j.name)
        .attr("type", joint_keyword(j.kind))
        .vec("pos", &j.pos)
        .vec("axis", &j.axis)
        .bool("limited", j.limited)
        .vec("range", &j.range)
        .num("ref", j.ref_)
        .num("springref", j.springref)
        .num("stiffness", j.stiffness)
        .num("damping", j.damping)
        .num("armature", j.armature)
        .num("frictionloss", j.frictionloss)
        .num("margin", j.margin)
        .vec("solreflimit", &j.solreflimit)
        .vec("solimplimit", &j.solimplimit)
        .vec("solreffriction", &j.solreffriction)
        .vec("solimpfriction", &j.solimpfriction)
        .empty(out, depth);
}

/// A geom or site is placed either by `fromto` or by `pos` + `quat`, never both.
fn placed(tag: Tag, fromto: &Option<[f64; 6]>, pos: &[f64; 3], quat: &[f64; 4]) -> Tag {
    match fromto {
        Some(ft) => tag.vec("fromto", ft),
        None => tag.vec("pos", pos).vec("quat", quat),
    }
}

fn write_geom(g: &Geom, out: &mut String, depth: usize) {
    let mut tag = placed(Tag::new("geom").name(&g.name).attr("type", g.kind.keyword()).vec("size", &g.size), &g.fromto, &g.pos, &g.quat)
        .vec("friction", &g.friction)
        .int("condim", g.condim)
        .int("contype", g.contype)
        .int("conaffinity", g.conaffinity)
        .int("priority", g.priority)
        .num("solmix", g.solmix)
        .vec("solref", &g.solref)
        .vec("solimp", &g.solimp)
        .num("margin", g.margin)
        .num("gap", g.gap);
    if let Some(m) = g.mass {
        tag = tag.num("mass", m);
    }
    tag.num("density", g.density).int("group", g.group).vec("rgba", &g.rgba).empty(out, depth);
}

fn write_site(s: &Site, out: &mut String, depth: usize) {
    let tag = placed(Tag::new("site").name(&s.name).attr("type", s.kind.keyword()).vec("size", &s.size), &s.fromto, &s.pos, &s.quat);
    tag.int("group", s.group).vec("rgba", &s.rgba).empty(out, depth);
}

pub(super) fn dyntype_keyword(d: DynType) -> &'static str {
    match d {
        DynType::None => "none",
        DynType::Integrator => "integrator",
        DynType::Filter => "filter",
        DynType::FilterExact => "filterexact",
    }
}

pub(super) fn gaintype_keyword(g: GainType) -> &'static str {
    match g {
        GainType::Fixed => "fixed",
        GainType::Affine => "affine",
    }
}

pub(super) fn biastype_keyword(b: BiasType) -> &'static str {
    match b {
        BiasType::None => "none",
        BiasType::Affine => "affine",
    }
}

fn write_tendon(t: &Tendon, out: &mut String) {
    Tag::new("fixed")
        .name(&t.name)
        .bool("limited", t.limited)
        .vec("range", &t.range)
        .num("margin", t.margin)
        .num("stiffness", t.stiffness)
        .num("damping", t.damping)
        .num("frictionloss", t.frictionloss)
        .vec("springlength", &t.springlength)
        .vec("solreflimit", &t.solreflimit)
        .vec("solimplimit", &t.solimplimit)
        .vec("solreffriction", &t.solreffriction)
        .vec("solimpfriction", &t.solimpfriction)
        .int("group", t.group)
        .open(out, 2);
    for j in &t.joints {
        Tag::new("joint").attr("joint", &j.joint).num("coef", j.coef).empty(out, 3);
    }
    close(out, 2, "fixed");
}

fn write_equality(e: &Equality, out: &mut String) {
    let [a1, a2] = e.kind.object_attrs();
    let mut t = Tag::new(e.kind.keyword()).name(&e.name).attr(a1, &e.obj1);
    if !e.obj2.is_empty() {
        t = t.attr(a2, &e.obj2);
    }
    t.bool("active", e.active).vec("polycoef", &e.polycoef).vec("solref", &e.solref).vec("solimp", &e.solimp).empty(out, 2);
}

fn write_actuator(a: &Actuator, out: &mut String) {
    Tag::new("general")
        .name(&a.name)
        .attr(a.trntype.keyword(), &a.joint)
        .vec("gear", &a.gear)
        .bool("ctrllimited", a.ctrllimited)
        .vec("ctrlrange", &a.ctrlrange)
        .bool("forcelimited", a.forcelimited)
        .vec("forcerange", &a.forcerange)
        .bool("actlimited", a.actlimited)
        .vec("actrange", &a.actrange)
        .attr("dyntype", dyntype_keyword(a.dyntype))
        .attr("gaintype", gaintype_keyword(a.gaintype))
        .attr("biastype", biastype_keyword(a.biastype))
        .vec("dynprm", &a.dynprm)
        .vec("gainprm", &a.gainprm)
        .vec("biasprm", &a.biasprm)
        .empty(out, 2);
}

fn write_pair(p: &ContactPair, out: &mut String) {
    Tag::new("pair")
        .name(&p.name)
        .attr("geom1", &p.geom1)
        .attr("geom2", &p.geom2)
        .int("condim", p.condim)
        .vec("friction", &p.friction)
        .vec("solref", &p.solref)
        .vec("solreffriction", &p.solreffriction)
        .vec("solimp", &p.solimp)
        .num("margin", p.margin)
        .num("gap", p.gap)
        .empty(out, 2);
}

fn write_sensor(s: &Sensor, out: &mut String) {
    let mut t = Tag::new(s.kind.keyword()).name(&s.name);
    t = match s.kind.target() {
        SensorTarget::Site => t.attr("site", &s.objname),
        SensorTarget::Joint => t.attr("joint", &s.objname),
        SensorTarget::Tendon => t.attr("tendon", &s.objname),
        SensorTarget::Actuator => t.attr("actuator", &s.objname),
        SensorTarget::Body => t.attr("body", &s.objname),
        SensorTarget::Frame => t.attr("objtype", s.objtype.keyword()).attr("objname", &s.objname),
        SensorTarget::None => t,
    };
    if s.reftype != ObjType::Unknown {
        t = t.attr("reftype", s.reftype.keyword()).attr("refname", &s.refname);
    }
    t.num("noise", s.noise).num("cutoff", s.cutoff).empty(out, 2);
}

/// A keyframe's vectors as given (MuJoCo fills the rest from the model's defaults).
fn write_key(k: &Keyframe, out: &mut String) {
    let mut t = Tag::new("key").name(&k.name).num("time", k.time);
    for (attr, v) in [("qpos", &k.qpos), ("qvel", &k.qvel), ("act", &k.act), ("ctrl", &k.ctrl), ("mpos", &k.mpos), ("mquat", &k.mquat)] {
        if !v.is_empty() {
            t = t.vec(attr, v);
        }
    }
    t.empty(out, 2);
}

fn write_exclude(e: &Exclude, out: &mut String) {
    Tag::new("exclude").name(&e.name).attr("body1", &e.body1).attr("body2", &e.body2).empty(out, 2);
}
