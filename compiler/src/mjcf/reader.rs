//! MJCF text -> [`Scene`]. `docs/mjcf.md` lists what is read, what is
//! dropped (cannot change physics) and what is rejected (would change physics
//! and the IR cannot hold it).
//!
//! Like MuJoCo's parser, sections are handled by kind, not by position:
//! `<compiler>` first (angle units and `eulerseq` matter everywhere), then
//! options, defaults, bodies, contacts and actuators. `<include>` is
//! expanded in place wherever it appears, relative to the main file's folder.

mod attrs;
mod spec;

use std::collections::{HashMap, HashSet};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use roxmltree::Document;

use self::attrs::{El, Tri};
use self::spec::{
    apply_actuator, apply_equality, apply_geom, apply_joint, apply_pair, apply_site, apply_tendon, read_orient, ActKind, Class, Orient,
};
use super::TASK_TEXT_NAME;
use crate::compiled;
use crate::error::{Error, Result};
use crate::scene::{
    Body, CompilerSettings, Cone, EqualityKind, Exclude, Flags, GeomType, InertiaFromGeom, Inertial, Integrator, Jacobian, Joint,
    JointType, Keyframe, ObjType, Quat, Scene, Sensor, SensorDataType, SensorTarget, SensorType, SimOptions, Solver, TendonJoint, TrnType,
    Vec3,
};
use crate::task::Task;
use mxt_math as math;

/// Include files read at most (a guard against runaway include graphs).
const MAX_SOURCES: usize = 256;

/// Deepest element nesting accepted, counting `<mujoco>` as level 1: what
/// MuJoCo accepts (its XML parser, tinyxml2, stops at
/// `TINYXML2_MAX_ELEMENT_DEPTH` = 500 with its own counting: 496 nested
/// bodies load, 497 do not). `docs/mjcf.md`, "Limits".
pub(crate) const MAX_XML_DEPTH: usize = 498;

/// XML nodes (elements, text, comments) accepted per file.
pub(crate) const MAX_XML_NODES: u32 = 1_000_000;

/// Bodies accepted besides the world body.
pub(crate) const MAX_BODIES: usize = 10_000;

/// Joints, geoms, sites, actuators, contact pairs and excludes accepted, together.
pub(crate) const MAX_OBJECTS: usize = 100_000;
/// Most numbers all keyframes may hold once expanded to full states (128 MiB of f64).
const MAX_KEY_NUMBERS: usize = 1 << 24;

/// The vector sizes of a keyframe.
struct KeySizes {
    nq: usize,
    nv: usize,
    nu: usize,
    nmocap: usize,
}

/// `<default>` classes accepted (each holds a full set of defaults).
pub(crate) const MAX_CLASSES: usize = 10_000;

/// One XML text: the main file or an included one.
struct Source {
    file: String,
    text: String,
    /// Resolved include paths of the `<include>` elements in this file.
    includes: Vec<PathBuf>,
}

pub(super) fn read(xml: &str, file: &str) -> Result<Scene> {
    let base = Path::new(file).parent().map(Path::to_path_buf).unwrap_or_default();
    let (sources, index) = load_sources(xml, file, &base)?;
    let docs: Vec<Document> = sources.iter().map(parse).collect::<Result<_>>()?;
    let mut r = Reader {
        sources: &sources,
        docs: &docs,
        base,
        index,
        degree: true,
        eulerseq: *b"xyz",
        autolimits: true,
        classes: HashMap::new(),
        scene: Scene::new("MuJoCo Model"),
        names: Names::default(),
        body_els: vec![None],
        planes: Vec::new(),
        actuator_joints: Vec::new(),
        objects: 0,
        nkey: 0,
    };
    r.scene.option = SimOptions::default();
    r.run()?;
    Ok(r.scene)
}

fn parse(s: &Source) -> Result<Document<'_>> {
    let opt = roxmltree::ParsingOptions { nodes_limit: MAX_XML_NODES, ..Default::default() };
    let doc = Document::parse_with_options(&s.text, opt).map_err(|e| Error::Mjcf {
        file: s.file.clone(),
        line: e.pos().row,
        element: "xml".to_string(),
        attribute: None,
        message: match e {
            roxmltree::Error::NodesLimitReached => format!("more than {MAX_XML_NODES} XML nodes (mxt's limit)"),
            e => format!("malformed XML: {e}"),
        },
    })?;
    check_depth(s, &doc)?;
    Ok(doc)
}

/// Rejects element nesting deeper than [`MAX_XML_DEPTH`], without recursion
/// (node ids are in document order, so a parent's depth is known first).
fn check_depth(s: &Source, doc: &Document) -> Result<()> {
    let mut depth = vec![0usize; doc.descendants().count()];
    for node in doc.descendants().filter(|n| n.is_element()) {
        let d = node.parent().map_or(0, |p| depth[p.id().get_usize()]) + 1;
        depth[node.id().get_usize()] = d;
        if d > MAX_XML_DEPTH {
            let el = El { file: &s.file, text: &s.text, node };
            return Err(el.err(None, format!("elements nested more than {MAX_XML_DEPTH} levels deep (MuJoCo's limit)")));
        }
    }
    Ok(())
}

/// Reads the main text and every file it includes, transitively, and
/// rejects include cycles. Returns the sources and path -> source index.
fn load_sources(xml: &str, file: &str, base: &Path) -> Result<(Vec<Source>, HashMap<PathBuf, usize>)> {
    let mut sources = vec![Source { file: file.to_string(), text: xml.to_string(), includes: Vec::new() }];
    let mut index: HashMap<PathBuf, usize> = HashMap::new();
    let mut i = 0;
    while i < sources.len() {
        let mut found: Vec<PathBuf> = Vec::new();
        let mut new: Vec<Source> = Vec::new();
        {
            let src = &sources[i];
            let doc = parse(src)?;
            if i > 0 && doc.root_element().tag_name().name() != "mujoco" {
                let el = El { file: &src.file, text: &src.text, node: doc.root_element() };
                return Err(el.err(None, "an included file's root element must be <mujoco>"));
            }
            for node in doc.descendants().filter(|n| n.is_element() && n.tag_name().name() == "include") {
                let el = El { file: &src.file, text: &src.text, node };
                el.check(&["file"], &[])?;
                let name = el.get("file").ok_or_else(|| el.err(Some("file"), "missing include file"))?;
                let path = base.join(name);
                let known = index.contains_key(&path) || new.iter().any(|s| Path::new(&s.file) == path);
                if !known {
                    if sources.len() + new.len() >= MAX_SOURCES {
                        return Err(el.err(Some("file"), format!("more than {MAX_SOURCES} included files")));
                    }
                    let text = std::fs::read_to_string(&path)
                        .map_err(|e| el.err(Some("file"), format!("cannot read '{}': {e}", path.display())))?;
                    new.push(Source { file: path.to_string_lossy().into_owned(), text, includes: Vec::new() });
                }
                found.push(path);
            }
        }
        for s in new {
            index.insert(PathBuf::from(&s.file), sources.len());
            sources.push(s);
        }
        sources[i].includes = found;
        i += 1;
    }
    // Depth-first search for a cycle (0 = unvisited, 1 = on the stack, 2 = done).
    fn visit(i: usize, sources: &[Source], index: &HashMap<PathBuf, usize>, state: &mut [u8]) -> std::result::Result<(), String> {
        state[i] = 1;
        for p in &sources[i].includes {
            let j = index[p];
            match state[j] {
                1 => return Err(format!("include cycle through '{}'", p.display())),
                0 => visit(j, sources, index, state)?,
                _ => {}
            }
        }
        state[i] = 2;
        Ok(())
    }
    let mut state = vec![0u8; sources.len()];
    visit(0, &sources, &index, &mut state).map_err(|m| Error::Mjcf {
        file: file.to_string(),
        line: 0,
        element: "include".into(),
        attribute: Some("file".into()),
        message: m,
    })?;
    Ok((sources, index))
}

/// Names seen so far, per object kind (MuJoCo rejects repeats).
#[derive(Default)]
struct Names {
    body: HashSet<String>,
    joint: HashSet<String>,
    geom: HashSet<String>,
    site: HashSet<String>,
    tendon: HashSet<String>,
    equality: HashSet<String>,
    actuator: HashSet<String>,
    sensor: HashSet<String>,
    key: HashSet<String>,
}

fn claim(set: &mut HashSet<String>, name: &str, kind: &str, el: &El) -> Result<()> {
    if !name.is_empty() && !set.insert(name.to_string()) {
        return Err(el.err(Some("name"), format!("repeated {kind} name '{}'", attrs::shown(name))));
    }
    Ok(())
}

struct Reader<'a> {
    sources: &'a [Source],
    docs: &'a [Document<'a>],
    base: PathBuf,
    index: HashMap<PathBuf, usize>,
    degree: bool,
    eulerseq: [u8; 3],
    autolimits: bool,
    classes: HashMap<String, Class>,
    scene: Scene,
    names: Names,
    /// The element of each body (None for the world), for late checks.
    body_els: Vec<Option<El<'a>>>,
    /// Plane geoms by body, checked once all joints are known.
    planes: Vec<(usize, El<'a>)>,
    actuator_joints: Vec<(El<'a>, String)>,
    /// Object elements read so far (see [`MAX_OBJECTS`]).
    objects: usize,
    /// `<size nkey>`: keyframes the model has at least.
    nkey: usize,
}

impl<'a> Reader<'a> {
    fn root(&self, i: usize) -> El<'a> {
        El { file: &self.sources[i].file, text: &self.sources[i].text, node: self.docs[i].root_element() }
    }

    /// Element children of `el`, with `<include>` replaced by the included file's top-level elements.
    fn children(&self, el: El<'a>) -> Result<Vec<El<'a>>> {
        let mut out = Vec::new();
        for node in el.node.children().filter(|n| n.is_element()) {
            let c = El { node, ..el };
            if c.tag() == "include" {
                let path = self.base.join(c.get("file").unwrap_or_default());
                let i = *self.index.get(&path).ok_or_else(|| c.err(Some("file"), "include file was not loaded"))?;
                out.extend(self.children(self.root(i))?);
            } else {
                out.push(c);
            }
        }
        Ok(out)
    }

    fn run(&mut self) -> Result<()> {
        let root = self.root(0);
        if root.tag() != "mujoco" {
            return Err(root.err(None, "the root element must be <mujoco>"));
        }
        root.check(&["model"], &[])?;
        if let Some(m) = root.get("model") {
            self.scene.model = m.to_string();
        }
        let top = self.children(root)?;
        for el in &top {
            match el.tag() {
                "compiler" | "option" | "size" | "default" | "custom" | "worldbody" | "contact" | "tendon" | "equality" | "actuator"
                | "sensor" | "keyframe" => {}
                // Rendering: no effect on the model's dynamics.
                "asset" | "visual" | "statistic" => {}
                "deformable" | "extension" => {
                    if let Some(c) = el.node.children().find(|n| n.is_element()) {
                        let c = El { node: c, ..*el };
                        return Err(c.err(None, format!("<{}> elements are not supported by mxt", el.tag())));
                    }
                }
                other => return Err(el.err(None, format!("unknown or unsupported element <{other}>"))),
            }
        }
        let of = |tag: &'static str| top.iter().copied().filter(move |e| e.tag() == tag);
        for el in of("compiler") {
            self.read_compiler(el)?;
        }
        for el in of("option") {
            self.read_option(el)?;
        }
        for el in of("size") {
            self.read_size(el)?;
        }
        self.classes.insert("main".to_string(), Class::builtin());
        for el in of("default") {
            if let Some(c) = el.get("class") {
                if c != "main" {
                    return Err(el.err(Some("class"), "the top-level default class must be 'main'"));
                }
            }
            self.read_default(el, "main", None)?;
        }
        for el in of("custom") {
            self.read_custom(el)?;
        }
        self.names.body.insert("world".to_string());
        for el in of("worldbody") {
            el.check(&[], &[])?;
            self.read_body_children(el, 0, "main")?;
        }
        for el in of("contact") {
            self.read_contact(el)?;
        }
        for el in of("tendon") {
            self.read_tendons(el)?;
        }
        for el in of("equality") {
            self.read_equalities(el)?;
        }
        for el in of("actuator") {
            self.read_actuators(el)?;
        }
        self.late_checks()?;
        for el in of("sensor") {
            self.read_sensors(el)?;
        }
        for el in of("keyframe") {
            self.read_keyframes(el)?;
        }
        // `<size nkey>` asks for at least that many keyframes; MuJoCo adds default ones.
        while self.scene.keyframes.len() < self.nkey {
            self.scene.keyframes.push(Keyframe::default());
        }
        // Each keyframe becomes a full state in the simulator's model.
        let z = self.key_sizes();
        let numbers = self.scene.keyframes.len().saturating_mul(1 + z.nq + z.nv + z.nu + 7 * z.nmocap);
        if numbers > MAX_KEY_NUMBERS {
            let n = self.scene.keyframes.len();
            return Err(root.err(
                None,
                format!(
                    "{n} keyframes (<size nkey>, <key>) of {} numbers each: more than mxt's limit of {MAX_KEY_NUMBERS} numbers",
                    numbers / n.max(1)
                ),
            ));
        }
        Ok(())
    }

    fn read_compiler(&mut self, el: El<'a>) -> Result<()> {
        el.check(
            &[
                "angle",
                "eulerseq",
                "inertiafromgeom",
                "autolimits",
                "boundmass",
                "boundinertia",
                "settotalmass",
                "balanceinertia",
                "inertiagrouprange",
                "coordinate",
                "fusestatic",
                "discardvisual",
                "alignfree",
            ],
            // Asset lookup, threading and debugging output.
            &["strippath", "meshdir", "texturedir", "assetdir", "usethread", "exactmeshinertia", "fitaabb", "saveinertial"],
        )?;
        for c in self.children(el)? {
            // Muscle length ranges only; muscles are rejected.
            if c.tag() != "lengthrange" {
                return Err(c.err(None, "unknown or unsupported element"));
            }
        }
        if let Some(d) = el.keyword("angle", &[("degree", true), ("radian", false)])? {
            self.degree = d;
        }
        if let Some(seq) = el.get("eulerseq") {
            let b = seq.as_bytes();
            if b.len() != 3 || !b.iter().all(|c| b"xyzXYZ".contains(c)) {
                return Err(el.err(Some("eulerseq"), format!("'{}' is not three of x, y, z, X, Y, Z", attrs::shown(seq))));
            }
            self.eulerseq = [b[0], b[1], b[2]];
        }
        let c: &mut CompilerSettings = &mut self.scene.compiler;
        if let Some(v) = el.keyword(
            "inertiafromgeom",
            &[("auto", InertiaFromGeom::Auto), ("true", InertiaFromGeom::True), ("false", InertiaFromGeom::False)],
        )? {
            c.inertiafromgeom = v;
        }
        if let Some(v) = el.bool("autolimits")? {
            self.autolimits = v;
        }
        if let Some(v) = el.f64("boundmass")? {
            c.boundmass = v;
        }
        if let Some(v) = el.f64("boundinertia")? {
            c.boundinertia = v;
        }
        if let Some(v) = el.f64("settotalmass")? {
            c.settotalmass = v;
        }
        if let Some(v) = el.bool("balanceinertia")? {
            c.balanceinertia = v;
        }
        if let Some(r) = el.vec::<2>("inertiagrouprange")? {
            if r != [0.0, 5.0] {
                return Err(el.err(Some("inertiagrouprange"), "only the default inertiagrouprange \"0 5\" is supported"));
            }
        }
        // MuJoCo 3 and later know only local coordinates.
        el.keyword("coordinate", &[("local", ())])?;
        for (name, what) in
            [("fusestatic", "fusing static bodies"), ("discardvisual", "discarding visual geoms"), ("alignfree", "aligning free bodies")]
        {
            if let Some(true) = el.bool(name)? {
                return Err(el.err(Some(name), format!("{what} is not supported")));
            }
        }
        Ok(())
    }

    fn read_option(&mut self, el: El<'a>) -> Result<()> {
        el.check(
            &[
                "timestep",
                "gravity",
                "wind",
                "magnetic",
                "density",
                "viscosity",
                "impratio",
                "tolerance",
                "ls_tolerance",
                "noslip_tolerance",
                "ccd_tolerance",
                "integrator",
                "cone",
                "jacobian",
                "solver",
                "iterations",
                "ls_iterations",
                "noslip_iterations",
                "ccd_iterations",
                "o_margin",
                "o_solref",
                "o_solimp",
                "o_friction",
                "actuatorgroupdisable",
            ],
            // Only used by signed-distance-field geoms and sleeping, both rejected.
            &["sdf_iterations", "sdf_initpoints", "sleep_tolerance"],
        )?;
        el.reject("actuatorgroupdisable", "disabling actuator groups is not supported")?;
        let o = &mut self.scene.option;
        for (name, dst) in [
            ("timestep", &mut o.timestep),
            ("density", &mut o.density),
            ("viscosity", &mut o.viscosity),
            ("impratio", &mut o.impratio),
            ("tolerance", &mut o.tolerance),
            ("ls_tolerance", &mut o.ls_tolerance),
            ("noslip_tolerance", &mut o.noslip_tolerance),
            ("ccd_tolerance", &mut o.ccd_tolerance),
            ("o_margin", &mut o.o_margin),
        ] {
            if let Some(v) = el.f64(name)? {
                *dst = v;
            }
        }
        if o.timestep <= 0.0 {
            return Err(el.err(Some("timestep"), "timestep must be positive"));
        }
        for (name, dst) in [("gravity", &mut o.gravity), ("wind", &mut o.wind), ("magnetic", &mut o.magnetic)] {
            if let Some(v) = el.vec::<3>(name)? {
                *dst = v;
            }
        }
        el.partial("o_solref", &mut o.o_solref)?;
        el.partial("o_solimp", &mut o.o_solimp)?;
        el.partial("o_friction", &mut o.o_friction)?;
        if let Some(v) = el.keyword(
            "integrator",
            &[
                ("Euler", Integrator::Euler),
                ("RK4", Integrator::RK4),
                ("implicit", Integrator::Implicit),
                ("implicitfast", Integrator::ImplicitFast),
            ],
        )? {
            o.integrator = v;
        }
        if let Some(v) = el.keyword("cone", &[("pyramidal", Cone::Pyramidal), ("elliptic", Cone::Elliptic)])? {
            o.cone = v;
        }
        if let Some(v) = el.keyword("jacobian", &[("dense", Jacobian::Dense), ("sparse", Jacobian::Sparse), ("auto", Jacobian::Auto)])? {
            o.jacobian = v;
        }
        if let Some(v) = el.keyword("solver", &[("PGS", Solver::PGS), ("CG", Solver::CG), ("Newton", Solver::Newton)])? {
            o.solver = v;
        }
        for (name, dst) in [
            ("iterations", &mut o.iterations),
            ("ls_iterations", &mut o.ls_iterations),
            ("noslip_iterations", &mut o.noslip_iterations),
            ("ccd_iterations", &mut o.ccd_iterations),
        ] {
            if let Some(v) = el.int_in::<u32>(name, 0, u32::MAX as i64)? {
                *dst = v;
            }
        }
        for c in self.children(el)? {
            if c.tag() != "flag" {
                return Err(c.err(None, "unknown or unsupported element"));
            }
            self.read_flags(c)?;
        }
        Ok(())
    }

    fn read_flags(&mut self, el: El<'a>) -> Result<()> {
        const UNSUPPORTED: [&str; 4] = ["sleep", "speculative", "diagexact", "ipc"];
        let f = &mut self.scene.option.flags;
        let names: Vec<&str> = super::writer::flag_list(f).iter().map(|(n, _)| *n).collect();
        el.check(&[&names[..], &UNSUPPORTED[..]].concat(), &[])?;
        for name in UNSUPPORTED {
            if let Some(true) = el.keyword(name, &[("enable", true), ("disable", false)])? {
                return Err(el.err(Some(name), format!("the '{name}' flag is not supported")));
            }
        }
        for name in names {
            if let Some(v) = el.keyword(name, &[("enable", true), ("disable", false)])? {
                set_flag(f, name, v);
            }
        }
        Ok(())
    }

    fn read_size(&mut self, el: El<'a>) -> Result<()> {
        el.check(
            &["njmax", "nconmax", "nstack", "memory", "nkey"],
            // User-data sizes: user data is dropped.
            &[
                "nuserdata",
                "nuser_body",
                "nuser_jnt",
                "nuser_geom",
                "nuser_site",
                "nuser_cam",
                "nuser_tendon",
                "nuser_actuator",
                "nuser_sensor",
            ],
        )?;
        let s = &mut self.scene.size;
        // MuJoCo's ranges: an int, -1 meaning "automatic".
        let hi = i64::from(i32::MAX);
        if let Some(v) = el.int_in::<i64>("njmax", -1, hi)? {
            s.njmax = Some(v);
        }
        if let Some(v) = el.int_in::<i64>("nconmax", -1, hi)? {
            s.nconmax = Some(v);
        }
        if let Some(v) = el.int_in::<i64>("nstack", -1, hi)? {
            s.nstack = Some(v);
        }
        // Each keyframe holds a full state, so the count is bounded like other objects.
        if let Some(v) = el.int_in::<usize>("nkey", 0, MAX_OBJECTS as i64)? {
            self.nkey = v;
        }
        if el.has("memory") && (el.has("njmax") || s.njmax.is_some()) {
            return Err(el.err(Some("memory"), "at most one of 'memory', 'njmax' can be specified"));
        }
        if let Some(v) = el.string("memory") {
            if memory_bytes(&v).is_none() {
                return Err(el.err(
                    Some("memory"),
                    format!(
                        "expected -1 or an unsigned integer with an optional suffix K, M, G, T, P or E, at most 2^63-1 bytes; got '{}'",
                        attrs::shown(&v)
                    ),
                ));
            }
            s.memory = Some(v);
        }
        Ok(())
    }

    /// Reads a `<default>` element into class `name` (a copy of `parent`'s
    /// class, or of the built-in defaults), then its nested classes, which
    /// inherit the completed class whatever their position. Nested classes
    /// go through a worklist: their depth is input-driven.
    fn read_default(&mut self, el: El<'a>, name: &str, parent: Option<&str>) -> Result<()> {
        let children = self.read_default_one(el, name, parent)?;
        // (element, parent class), reversed so that classes are read in document order.
        let mut work: Vec<(El<'a>, String)> = children.into_iter().rev().map(|c| (c, name.to_string())).collect();
        while let Some((c, parent)) = work.pop() {
            let child = c.get("class").ok_or_else(|| c.err(Some("class"), "a nested default needs a class name"))?;
            let children = self.read_default_one(c, child, Some(&parent))?;
            work.extend(children.into_iter().rev().map(|g| (g, child.to_string())));
        }
        Ok(())
    }

    /// One `<default>` element's own settings; returns its nested `<default>` elements.
    fn read_default_one(&mut self, el: El<'a>, name: &str, parent: Option<&str>) -> Result<Vec<El<'a>>> {
        el.check(&["class"], &[])?;
        // `classes` holds 'main' besides the nested classes.
        if self.classes.len() > MAX_CLASSES {
            return Err(el.err(None, format!("more than {MAX_CLASSES} default classes (mxt's limit)")));
        }
        if parent.is_some() && self.classes.contains_key(name) {
            return Err(el.err(Some("class"), format!("repeated default class '{}'", attrs::shown(name))));
        }
        let mut class = match parent {
            Some(p) => {
                self.classes.get(p).cloned().ok_or_else(|| el.err(Some("class"), format!("unknown parent class '{}'", attrs::shown(p))))?
            }
            None => self.classes.get(name).cloned().unwrap_or_else(Class::builtin),
        };
        let children = self.children(el)?;
        for c in &children {
            match c.tag() {
                "default" => {}
                "joint" => apply_joint(c, &mut class.joint, false)?,
                "geom" => apply_geom(c, &mut class.geom, false, false)?,
                "site" => apply_site(c, &mut class.site, false, false)?,
                "general" => apply_actuator(c, &mut class.act, ActKind::General, false)?,
                "motor" => apply_actuator(c, &mut class.act, ActKind::Motor, false)?,
                "position" => apply_actuator(c, &mut class.act, ActKind::Position, false)?,
                "velocity" => apply_actuator(c, &mut class.act, ActKind::Velocity, false)?,
                "pair" => apply_pair(c, &mut class.pair, false)?,
                "tendon" => apply_tendon(c, &mut class.tendon, false)?,
                "equality" => apply_equality(c, &mut class.equality, false)?,
                // Defaults of rendering objects, and of objects that are rejected
                // wherever they are instantiated (so their defaults cannot act).
                "camera" | "light" | "material" | "mesh" | "texture" | "flex" | "skin" => {}
                t @ ("cylinder" | "muscle" | "adhesion" | "damper" | "intvelocity" | "plugin") => {
                    return Err(c.err(None, format!("<{t}> actuators are not supported by mxt")));
                }
                t => return Err(c.err(None, format!("unknown or unsupported element <{t}> in <default>"))),
            }
        }
        self.classes.insert(name.to_string(), class);
        Ok(children.into_iter().filter(|c| c.tag() == "default").collect())
    }

    fn read_custom(&mut self, el: El<'a>) -> Result<()> {
        el.check(&[], &[])?;
        for c in self.children(el)? {
            match c.tag() {
                "text" => {
                    c.check(&["name", "data"], &[])?;
                    if c.get("name") == Some(TASK_TEXT_NAME) {
                        let data = c.get("data").unwrap_or_default();
                        let task: Task = serde_json::from_str(data).map_err(|e| c.err(Some("data"), format!("bad mxt task JSON: {e}")))?;
                        self.scene.task = Some(task);
                    }
                }
                // Custom numbers carry no physics.
                "numeric" | "tuple" => {}
                t => return Err(c.err(None, format!("unknown element <{t}> in <custom>"))),
            }
        }
        Ok(())
    }

    /// Counts one more object element against [`MAX_OBJECTS`].
    fn count_object(&mut self, el: &El<'a>) -> Result<()> {
        self.objects += 1;
        if self.objects > MAX_OBJECTS {
            return Err(el.err(None, format!("more than {MAX_OBJECTS} joints, geoms, sites, actuators, pairs and excludes (mxt's limit)")));
        }
        Ok(())
    }

    fn class(&self, el: &El<'a>, inherited: &str) -> Result<&Class> {
        let name = el.get("class").unwrap_or(inherited);
        self.classes.get(name).ok_or_else(|| el.err(Some("class"), format!("unknown default class '{}'", attrs::shown(name))))
    }

    fn angle(&self, a: f64) -> f64 {
        if self.degree {
            a * (PI / 180.0)
        } else {
            a
        }
    }

    /// A quaternion from any orientation form, as MuJoCo computes it, unit
    /// to within rounding (so that writing and reading it again keeps its bits).
    fn resolve_orient(&self, el: &El<'a>, o: &Orient) -> Result<Quat> {
        let q = self.orient_quat(el, o)?;
        unit_quat(q).ok_or_else(|| el.err(None, "degenerate orientation"))
    }

    fn orient_quat(&self, el: &El<'a>, o: &Orient) -> Result<Quat> {
        match o {
            Orient::Quat(q) => unit_quat(*q).ok_or_else(|| el.err(Some("quat"), "zero quaternion is not allowed")),
            Orient::AxisAngle(v) => {
                let axis = unit_vec([v[0], v[1], v[2]]).ok_or_else(|| el.err(Some("axisangle"), "axis too small"))?;
                Ok(math::axis_angle(axis, self.angle(v[3])))
            }
            Orient::Euler(e) => {
                let mut q = crate::scene::QUAT_IDENTITY;
                for (k, &c) in self.eulerseq.iter().enumerate() {
                    let axis = match c.to_ascii_lowercase() {
                        b'x' => [1.0, 0.0, 0.0],
                        b'y' => [0.0, 1.0, 0.0],
                        _ => [0.0, 0.0, 1.0],
                    };
                    let r = math::axis_angle(axis, self.angle(e[k]));
                    // Lower case: axes that move with the frame (post-multiply).
                    q = if c.is_ascii_lowercase() { math::mul_quat(q, r) } else { math::mul_quat(r, q) };
                }
                Ok(q)
            }
            Orient::XyAxes(v) => {
                let x = unit_vec([v[0], v[1], v[2]]).ok_or_else(|| el.err(Some("xyaxes"), "x axis too small"))?;
                let y0 = [v[3], v[4], v[5]];
                let y = unit_vec(math::sub(y0, math::scale(x, math::dot(x, y0))))
                    .ok_or_else(|| el.err(Some("xyaxes"), "y axis parallel to x"))?;
                let z = math::cross(x, y);
                Ok(math::mat_to_quat([x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]]))
            }
            Orient::ZAxis(v) => {
                let z = unit_vec(*v).ok_or_else(|| el.err(Some("zaxis"), "zaxis too small"))?;
                Ok(compiled::z_to_vec_quat(z))
            }
        }
    }

    fn resolve_limited(&self, el: &El<'a>, t: Tri, range: [f64; 2], attr: &str, range_attr: &str) -> Result<bool> {
        match t {
            Tri::True => Ok(true),
            Tri::False => Ok(false),
            Tri::Auto => {
                let has = range != [0.0, 0.0];
                if has && !self.autolimits {
                    return Err(el.err(Some(attr), format!("'{range_attr}' is given but '{attr}' is not, and compiler autolimits is off")));
                }
                Ok(has)
            }
        }
    }

    /// Reads a `<body>` element's own attributes and adds the body; returns
    /// its index and the class its children inherit.
    fn read_body(&mut self, el: El<'a>, parent: usize, inherited: &str) -> Result<(usize, String)> {
        if self.scene.bodies.len() > MAX_BODIES {
            return Err(el.err(None, format!("more than {MAX_BODIES} bodies (mxt's limit)")));
        }
        el.check(&["name", "childclass", "pos", "quat", "axisangle", "euler", "xyaxes", "zaxis", "mocap", "gravcomp"], &["user"])?;
        if let Some(g) = el.f64("gravcomp")? {
            if g != 0.0 {
                return Err(el.err(Some("gravcomp"), "gravity compensation is not supported"));
            }
        }
        let childclass = match el.get("childclass") {
            Some(c) if !self.classes.contains_key(c) => {
                return Err(el.err(Some("childclass"), format!("unknown default class '{}'", attrs::shown(c))))
            }
            Some(c) => c.to_string(),
            None => inherited.to_string(),
        };
        let mut body = Body::new(el.get("name").unwrap_or_default(), parent);
        claim(&mut self.names.body, &body.name, "body", &el)?;
        if let Some(p) = el.vec::<3>("pos")? {
            body.pos = p;
        }
        if let Some(o) = read_orient(&el)? {
            body.quat = self.resolve_orient(&el, &o)?;
        }
        body.mocap = el.bool("mocap")?.unwrap_or(false);
        let idx = self.scene.push_body(body);
        self.body_els.push(Some(el));
        Ok((idx, childclass))
    }

    /// Reads the body tree under `el` (the world body, index 0) in document
    /// order, depth first as MuJoCo numbers bodies, with an explicit stack:
    /// nesting depth is input-driven and must not be able to exhaust the
    /// call stack.
    fn read_body_children(&mut self, el: El<'a>, idx: usize, cls: &str) -> Result<()> {
        struct Level<'a> {
            children: std::vec::IntoIter<El<'a>>,
            idx: usize,
            cls: String,
            /// The pose of the enclosing `<frame>`s in the body's frame.
            frame: Option<(Vec3, Quat)>,
        }
        let mut stack = vec![Level { children: self.children(el)?.into_iter(), idx, cls: cls.to_string(), frame: None }];
        while let Some(top) = stack.last_mut() {
            let Some(c) = top.children.next() else {
                stack.pop();
                continue;
            };
            let (idx, cls, frame) = (top.idx, top.cls.clone(), top.frame);
            if matches!(c.tag(), "body" | "frame") && stack.len() > MAX_XML_DEPTH {
                // Per file the XML depth check bounds this; included files nest further.
                return Err(
                    c.err(None, format!("bodies nested more than {MAX_XML_DEPTH} levels deep, counting included files (MuJoCo's limit)"))
                );
            }
            match c.tag() {
                "body" => {
                    let (child, child_cls) = self.read_body(c, idx, &cls)?;
                    if let Some(f) = frame {
                        let b = &mut self.scene.bodies[child];
                        (b.pos, b.quat) = in_frame(f, b.pos, b.quat);
                    }
                    stack.push(Level { children: self.children(c)?.into_iter(), idx: child, cls: child_cls, frame: None });
                }
                "frame" => {
                    // A pose and a childclass for what it holds, composed into them (MuJoCo 3's <frame>).
                    c.check(&["name", "childclass", "pos", "quat", "axisangle", "euler", "xyaxes", "zaxis"], &[])?;
                    let pos = c.vec::<3>("pos")?.unwrap_or([0.0; 3]);
                    let quat = match read_orient(&c)? {
                        Some(o) => self.resolve_orient(&c, &o)?,
                        None => crate::scene::QUAT_IDENTITY,
                    };
                    let child_cls = match c.get("childclass") {
                        Some(k) => {
                            self.class(&c, k)?;
                            k.to_string()
                        }
                        None => cls,
                    };
                    let pose = match frame {
                        Some(f) => in_frame(f, pos, quat),
                        None => (pos, quat),
                    };
                    stack.push(Level { children: self.children(c)?.into_iter(), idx, cls: child_cls, frame: Some(pose) });
                }
                _ => {
                    if frame.is_some() && c.tag() == "inertial" {
                        return Err(c.err(None, "an <inertial> cannot be inside a <frame>"));
                    }
                    let b = &self.scene.bodies[idx];
                    let before = (b.joints.len(), b.geoms.len(), b.sites.len());
                    self.read_body_item(c, idx, &cls)?;
                    if let Some(f) = frame {
                        let b = &mut self.scene.bodies[idx];
                        for j in &mut b.joints[before.0..] {
                            j.pos = in_frame(f, j.pos, crate::scene::QUAT_IDENTITY).0;
                            j.axis = math::quat_rotate(f.1, j.axis);
                        }
                        for g in &mut b.geoms[before.1..] {
                            place_in_frame(f, g.kind, &mut g.size, &mut g.pos, &mut g.quat, &mut g.fromto);
                        }
                        for st in &mut b.sites[before.2..] {
                            place_in_frame(f, st.kind, &mut st.size, &mut st.pos, &mut st.quat, &mut st.fromto);
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// One non-body child element of body `idx`.
    fn read_body_item(&mut self, c: El<'a>, idx: usize, cls: &str) -> Result<()> {
        self.count_object(&c)?;
        match c.tag() {
            "joint" | "freejoint" if idx == 0 => return Err(c.err(None, "the world body cannot have joints")),
            "joint" => {
                let j = self.read_joint(&c, cls)?;
                let after_ball = self.scene.bodies[idx].joints.iter().any(|p| p.kind == JointType::Ball);
                if after_ball && matches!(j.kind, JointType::Hinge | JointType::Ball) {
                    return Err(c.err(Some("type"), "ball joint followed by a rotation in the same body"));
                }
                self.scene.bodies[idx].joints.push(j);
            }
            "freejoint" => {
                c.check(&["name", "align"], &["group"])?;
                if let Some(true) = c.keyword("align", &[("false", false), ("auto", false), ("true", true)])? {
                    return Err(c.err(Some("align"), "aligning free bodies is not supported"));
                }
                // <freejoint> ignores default classes.
                let j = Joint::new(c.get("name").unwrap_or_default(), JointType::Free);
                claim(&mut self.names.joint, &j.name, "joint", &c)?;
                self.scene.bodies[idx].joints.push(j);
            }
            "inertial" => {
                if idx == 0 {
                    return Err(c.err(None, "the world body cannot have an inertial"));
                }
                if self.scene.bodies[idx].inertial.is_some() {
                    return Err(c.err(None, "a body can have only one <inertial>"));
                }
                let i = self.read_inertial(&c)?;
                self.scene.bodies[idx].inertial = Some(i);
            }
            "geom" => {
                let g = self.read_geom(&c, cls)?;
                if g.kind == GeomType::Plane {
                    self.planes.push((idx, c));
                }
                self.scene.bodies[idx].geoms.push(g);
            }
            "site" => {
                let s = self.read_site(&c, cls)?;
                self.scene.bodies[idx].sites.push(s);
            }
            // Rendering only.
            "camera" | "light" => {}
            t @ ("composite" | "flexcomp" | "replicate" | "attach" | "plugin") => {
                return Err(c.err(None, format!("<{t}> is not supported by mxt")));
            }
            t => return Err(c.err(None, format!("unknown or unsupported element <{t}> in a body"))),
        }
        Ok(())
    }

    fn read_joint(&mut self, el: &El<'a>, cls: &str) -> Result<Joint> {
        let mut spec = self.class(el, cls)?.joint.clone();
        apply_joint(el, &mut spec, true)?;
        let mut j = spec.j;
        j.name = el.get("name").unwrap_or_default().to_string();
        claim(&mut self.names.joint, &j.name, "joint", el)?;
        j.limited = self.resolve_limited(el, spec.limited, j.range, "limited", "range")?;
        if matches!(j.kind, JointType::Hinge | JointType::Ball) {
            // MuJoCo converts the range of limited joints only.
            if j.limited {
                j.range = [self.angle(j.range[0]), self.angle(j.range[1])];
            }
            j.ref_ = self.angle(j.ref_);
            j.springref = self.angle(j.springref);
        }
        match unit_vec(j.axis) {
            Some(a) => j.axis = a,
            None if matches!(j.kind, JointType::Hinge | JointType::Slide) => return Err(el.err(Some("axis"), "axis too small")),
            None => {}
        }
        if j.limited {
            match j.kind {
                JointType::Hinge | JointType::Slide if j.range[0] >= j.range[1] => {
                    return Err(el.err(Some("range"), "range[0] should be smaller than range[1]"));
                }
                JointType::Ball if j.range[0] != 0.0 => return Err(el.err(Some("range"), "range[0] should be 0 in ball joint")),
                _ => {}
            }
        }
        Ok(j)
    }

    fn read_geom(&mut self, el: &El<'a>, cls: &str) -> Result<crate::scene::Geom> {
        let mut spec = self.class(el, cls)?.geom.clone();
        let class_fromto = spec.g.fromto.is_some();
        apply_geom(el, &mut spec, true, class_fromto)?;
        let mut g = spec.g;
        g.name = el.get("name").unwrap_or_default().to_string();
        claim(&mut self.names.geom, &g.name, "geom", el)?;
        g.quat = self.resolve_orient(el, &spec.orient)?;
        if g.fromto.is_some() {
            // MuJoCo ignores them; a canonical value keeps the round trip exact.
            g.pos = [0.0; 3];
            g.quat = crate::scene::QUAT_IDENTITY;
        }
        let (_, _, size) = compiled::geom_frame(g.kind, g.size, g.pos, g.quat, g.fromto.as_ref()).map_err(|m| el.err(Some("fromto"), m))?;
        compiled::check_size(g.kind, size).map_err(|m| el.err(Some("size"), m))?;
        Ok(g)
    }

    fn read_site(&mut self, el: &El<'a>, cls: &str) -> Result<crate::scene::Site> {
        let mut spec = self.class(el, cls)?.site.clone();
        let class_fromto = spec.s.fromto.is_some();
        apply_site(el, &mut spec, true, class_fromto)?;
        let mut s = spec.s;
        s.name = el.get("name").unwrap_or_default().to_string();
        claim(&mut self.names.site, &s.name, "site", el)?;
        s.quat = self.resolve_orient(el, &spec.orient)?;
        if s.fromto.is_some() {
            s.pos = [0.0; 3];
            s.quat = crate::scene::QUAT_IDENTITY;
        }
        compiled::geom_frame(s.kind, s.size, s.pos, s.quat, s.fromto.as_ref()).map_err(|m| el.err(Some("fromto"), m))?;
        Ok(s)
    }

    fn read_inertial(&self, el: &El<'a>) -> Result<Inertial> {
        el.check(&["pos", "quat", "axisangle", "euler", "xyaxes", "zaxis", "mass", "diaginertia", "fullinertia"], &[])?;
        let pos = el.vec::<3>("pos")?.ok_or_else(|| el.err(Some("pos"), "missing required attribute"))?;
        let mass = el.f64("mass")?.ok_or_else(|| el.err(Some("mass"), "missing required attribute"))?;
        if mass < 0.0 {
            return Err(el.err(Some("mass"), "mass must be non-negative"));
        }
        let orient = read_orient(el)?;
        let (quat, diaginertia) = match (el.vec::<3>("diaginertia")?, el.vec::<6>("fullinertia")?) {
            (Some(_), Some(_)) => return Err(el.err(Some("fullinertia"), "both diaginertia and fullinertia given")),
            (None, None) => return Err(el.err(Some("diaginertia"), "missing diaginertia or fullinertia")),
            (Some(d), None) => {
                if d.iter().any(|&x| x < 0.0) {
                    return Err(el.err(Some("diaginertia"), "inertia must be non-negative"));
                }
                let q = match &orient {
                    Some(o) => self.resolve_orient(el, o)?,
                    None => crate::scene::QUAT_IDENTITY,
                };
                (q, d)
            }
            (None, Some(f)) => {
                if orient.is_some() {
                    return Err(el.err(Some("fullinertia"), "fullinertia and an inertial orientation cannot both be given"));
                }
                let (values, q) = compiled::principal_axes(f);
                if values[2] < 1e-15 {
                    return Err(el.err(Some("fullinertia"), "inertia must have positive eigenvalues"));
                }
                (q, values)
            }
        };
        Ok(Inertial { pos, quat, mass, diaginertia })
    }

    fn read_contact(&mut self, el: El<'a>) -> Result<()> {
        el.check(&[], &[])?;
        for c in self.children(el)? {
            self.count_object(&c)?;
            match c.tag() {
                "exclude" => {
                    c.check(&["name", "body1", "body2"], &[])?;
                    let body = |a: &str| -> Result<String> {
                        let b = c.get(a).ok_or_else(|| c.err(Some(a), "missing required attribute"))?;
                        if !self.names.body.contains(b) {
                            return Err(c.err(Some(a), format!("unknown body '{}'", attrs::shown(b))));
                        }
                        Ok(b.to_string())
                    };
                    let (body1, body2) = (body("body1")?, body("body2")?);
                    self.scene.excludes.push(Exclude { name: c.get("name").unwrap_or_default().to_string(), body1, body2 });
                }
                "pair" => {
                    let mut p = self.class(&c, "main")?.pair.clone();
                    apply_pair(&c, &mut p, true)?;
                    p.name = c.get("name").unwrap_or_default().to_string();
                    for (a, dst) in [("geom1", &mut p.geom1), ("geom2", &mut p.geom2)] {
                        let g = c.get(a).ok_or_else(|| c.err(Some(a), "missing required attribute"))?;
                        if !self.names.geom.contains(g) {
                            return Err(c.err(Some(a), format!("unknown geom '{}'", attrs::shown(g))));
                        }
                        *dst = g.to_string();
                    }
                    self.scene.pairs.push(p);
                }
                t => return Err(c.err(None, format!("unknown or unsupported element <{t}> in <contact>"))),
            }
        }
        Ok(())
    }

    /// `<tendon>`: fixed tendons, each a list of `<joint joint coef>`
    /// terms on hinge or slide joints; spatial tendons are refused.
    fn read_tendons(&mut self, el: El<'a>) -> Result<()> {
        el.check(&[], &[])?;
        for c in self.children(el)? {
            self.count_object(&c)?;
            match c.tag() {
                "fixed" => {}
                "spatial" => return Err(c.err(None, "spatial tendons are not supported by mxt (fixed tendons are)")),
                t => return Err(c.err(None, format!("unknown element <{t}> in <tendon>"))),
            }
            let mut spec = self.class(&c, "main")?.tendon.clone();
            apply_tendon(&c, &mut spec, true)?;
            let mut t = spec.t;
            t.name = c.get("name").unwrap_or_default().to_string();
            claim(&mut self.names.tendon, &t.name, "tendon", &c)?;
            t.limited = self.resolve_limited(&c, spec.limited, t.range, "limited", "range")?;
            if t.limited && t.range[0] >= t.range[1] {
                return Err(c.err(Some("range"), format!("a limited tendon needs range[0] < range[1], got {} {}", t.range[0], t.range[1])));
            }
            for w in self.children(c)? {
                self.count_object(&w)?;
                if w.tag() != "joint" {
                    return Err(w.err(None, format!("unknown or unsupported element <{}> in a fixed tendon", w.tag())));
                }
                w.check(&["joint", "coef"], &[])?;
                let joint = w.get("joint").ok_or_else(|| w.err(Some("joint"), "missing required attribute"))?;
                let coef = w.f64("coef")?.ok_or_else(|| w.err(Some("coef"), "missing required attribute"))?;
                let kind = self.scene.joints().find(|(_, j)| j.name == joint).map(|(_, j)| j.kind);
                match kind {
                    None => return Err(w.err(Some("joint"), format!("unknown joint '{}'", attrs::shown(joint)))),
                    Some(JointType::Hinge | JointType::Slide) => {}
                    Some(k) => {
                        return Err(w.err(
                            Some("joint"),
                            format!("joint '{}' is {k:?}; a fixed tendon takes hinge and slide joints", attrs::shown(joint)),
                        ))
                    }
                }
                if t.joints.iter().any(|j| j.joint == joint) {
                    return Err(w.err(Some("joint"), format!("joint '{}' is repeated in the tendon", attrs::shown(joint))));
                }
                t.joints.push(TendonJoint { joint: joint.to_string(), coef });
            }
            if t.joints.is_empty() {
                return Err(c.err(None, "a fixed tendon needs at least one <joint>"));
            }
            self.scene.tendons.push(t);
        }
        Ok(())
    }

    /// `<equality>`: joint and tendon couplings; connect, weld and flex
    /// constraints are refused.
    fn read_equalities(&mut self, el: El<'a>) -> Result<()> {
        el.check(&[], &[])?;
        for c in self.children(el)? {
            self.count_object(&c)?;
            let kind = match c.tag() {
                "joint" => EqualityKind::Joint,
                "tendon" => EqualityKind::Tendon,
                t @ ("connect" | "weld" | "flex" | "flexvert" | "flexstrain") => {
                    return Err(c.err(None, format!("<{t}> equality constraints are not supported by mxt (joint and tendon are)")))
                }
                t => return Err(c.err(None, format!("unknown element <{t}> in <equality>"))),
            };
            let mut e = self.class(&c, "main")?.equality.clone();
            e.kind = kind;
            apply_equality(&c, &mut e, true)?;
            e.name = c.get("name").unwrap_or_default().to_string();
            claim(&mut self.names.equality, &e.name, "equality", &c)?;
            let [a1, a2] = kind.object_attrs();
            let (what, known) = (kind.keyword(), if kind == EqualityKind::Joint { &self.names.joint } else { &self.names.tendon });
            let obj1 = c.get(a1).ok_or_else(|| c.err(Some(a1), "missing required attribute"))?;
            let obj2 = c.get(a2).unwrap_or_default();
            for (attr, name) in [(a1, obj1), (a2, obj2)] {
                if !name.is_empty() && !known.contains(name) {
                    return Err(c.err(Some(attr), format!("unknown {what} '{}'", attrs::shown(name))));
                }
            }
            if kind == EqualityKind::Joint {
                for (attr, name) in [(a1, obj1), (a2, obj2)] {
                    match self.scene.joints().find(|(_, j)| j.name == name).map(|(_, j)| j.kind) {
                        None | Some(JointType::Hinge | JointType::Slide) => {}
                        Some(k) => {
                            return Err(c.err(
                                Some(attr),
                                format!("joint '{}' is {k:?}; joint equalities take hinges and slides", attrs::shown(name)),
                            ))
                        }
                    }
                }
            }
            (e.obj1, e.obj2) = (obj1.to_string(), obj2.to_string());
            self.scene.equalities.push(e);
        }
        Ok(())
    }

    fn read_actuators(&mut self, el: El<'a>) -> Result<()> {
        el.check(&[], &[])?;
        for c in self.children(el)? {
            self.count_object(&c)?;
            let kind = match c.tag() {
                "general" => ActKind::General,
                "motor" => ActKind::Motor,
                "position" => ActKind::Position,
                "velocity" => ActKind::Velocity,
                t @ ("cylinder" | "muscle" | "adhesion" | "damper" | "intvelocity" | "plugin") => {
                    return Err(c.err(None, format!("<{t}> actuators are not supported by mxt")));
                }
                t => return Err(c.err(None, format!("unknown or unsupported element <{t}> in <actuator>"))),
            };
            let mut spec = self.class(&c, "main")?.act.clone();
            apply_actuator(&c, &mut spec, kind, true)?;
            let mut a = spec.a;
            a.name = c.get("name").unwrap_or_default().to_string();
            claim(&mut self.names.actuator, &a.name, "actuator", &c)?;
            (a.trntype, a.joint) = match (c.get("joint"), c.get("tendon")) {
                (Some(j), None) => (TrnType::Joint, j.to_string()),
                (None, Some(t)) => (TrnType::Tendon, t.to_string()),
                (Some(_), Some(_)) => {
                    return Err(c.err(Some("tendon"), "an actuator has one transmission target: give 'joint' or 'tendon'"))
                }
                (None, None) => {
                    return Err(c.err(Some("joint"), "missing transmission target (mxt supports joint and tendon transmissions)"))
                }
            };
            a.ctrllimited = self.resolve_limited(&c, spec.ctrllimited, a.ctrlrange, "ctrllimited", "ctrlrange")?;
            a.forcelimited = self.resolve_limited(&c, spec.forcelimited, a.forcerange, "forcelimited", "forcerange")?;
            a.actlimited = self.resolve_limited(&c, spec.actlimited, a.actrange, "actlimited", "actrange")?;
            if a.trntype == TrnType::Tendon {
                if !self.names.tendon.contains(&a.joint) {
                    return Err(c.err(Some("tendon"), format!("unknown tendon '{}'", attrs::shown(&a.joint))));
                }
            } else {
                self.actuator_joints.push((c, a.joint.clone()));
            }
            self.scene.actuators.push(a);
        }
        Ok(())
    }

    /// `<sensor>`: the types mxt simulates (docs/sim.md, "Sensors"), each
    /// naming its object as MuJoCo's schema says; the others are refused by name.
    fn read_sensors(&mut self, el: El<'a>) -> Result<()> {
        el.check(&[], &[])?;
        for c in self.children(el)? {
            self.count_object(&c)?;
            let Some(kind) = SensorType::from_keyword(c.tag()) else {
                return Err(match c.tag() {
                    t @ ("rangefinder" | "camprojection" | "geomdist" | "geomnormal" | "geomfromto" | "insidesite" | "contact"
                    | "tactile" | "e_potential" | "e_kinetic" | "user" | "plugin") => {
                        c.err(None, format!("<{t}> sensors are not supported by mxt"))
                    }
                    t => c.err(None, format!("unknown element <{t}> in <sensor>")),
                });
            };
            let target = kind.target();
            let object_attrs: &[&str] = match target {
                SensorTarget::Site => &["site"],
                SensorTarget::Joint => &["joint"],
                SensorTarget::Tendon => &["tendon"],
                SensorTarget::Actuator => &["actuator"],
                SensorTarget::Body => &["body"],
                SensorTarget::Frame if kind.takes_reference() => &["objtype", "objname", "reftype", "refname"],
                SensorTarget::Frame => &["objtype", "objname"],
                SensorTarget::None => &[],
            };
            let common = ["name", "noise", "cutoff", "nsample", "interp", "delay", "interval"];
            c.check(&[&common[..], object_attrs].concat(), &["user"])?;
            // Sensor history and sampling intervals change what sensordata holds at each step.
            for (attr, default) in [("nsample", "0"), ("interp", "zoh"), ("delay", "0"), ("interval", "0")] {
                if let Some(v) = c.get(attr) {
                    let is_default = v.trim() == default || v.split_ascii_whitespace().all(|t| t.parse::<f64>() == Ok(0.0));
                    if !is_default {
                        return Err(
                            c.err(Some(attr), "sensor history and sampling (nsample, interp, delay, interval) are not supported by mxt")
                        );
                    }
                }
            }
            let mut s = Sensor::new(kind, ObjType::Unknown, "");
            s.name = c.get("name").unwrap_or_default().to_string();
            claim(&mut self.names.sensor, &s.name, "sensor", &c)?;
            for (attr, dst) in [("noise", &mut s.noise), ("cutoff", &mut s.cutoff)] {
                if let Some(v) = c.f64(attr)? {
                    if v < 0.0 {
                        return Err(c.err(Some(attr), format!("negative {attr} in sensor")));
                    }
                    *dst = v;
                }
            }
            // Clamping a unit vector or quaternion would denormalize it; MuJoCo refuses it too.
            if s.cutoff > 0.0 && matches!(kind.datatype(), SensorDataType::Axis | SensorDataType::Quaternion) {
                return Err(
                    c.err(Some("cutoff"), format!("cutoff applied to <{}>, whose values are a unit axis or quaternion", kind.keyword()))
                );
            }
            let required = |a: &str| c.get(a).ok_or_else(|| c.err(Some(a), "missing required attribute"));
            match target {
                SensorTarget::Site => (s.objtype, s.objname) = (ObjType::Site, required("site")?.to_string()),
                SensorTarget::Joint => (s.objtype, s.objname) = (ObjType::Joint, required("joint")?.to_string()),
                SensorTarget::Tendon => (s.objtype, s.objname) = (ObjType::Tendon, required("tendon")?.to_string()),
                SensorTarget::Actuator => (s.objtype, s.objname) = (ObjType::Actuator, required("actuator")?.to_string()),
                SensorTarget::Body => (s.objtype, s.objname) = (ObjType::Body, required("body")?.to_string()),
                SensorTarget::Frame => {
                    s.objtype = self.frame_objtype(&c, "objtype")?.ok_or_else(|| c.err(Some("objtype"), "missing required attribute"))?;
                    s.objname = required("objname")?.to_string();
                    match (c.has("reftype"), c.has("refname")) {
                        (false, false) => {}
                        (true, true) => {
                            s.reftype = self.frame_objtype(&c, "reftype")?.unwrap_or_default();
                            s.refname = required("refname")?.to_string();
                        }
                        _ => return Err(c.err(Some("reftype"), "attributes 'reftype' and 'refname' must be given together")),
                    }
                }
                SensorTarget::None => {}
            }
            let attr = match target {
                SensorTarget::Frame => "objname",
                SensorTarget::Site => "site",
                SensorTarget::Joint => "joint",
                SensorTarget::Tendon => "tendon",
                SensorTarget::Actuator => "actuator",
                SensorTarget::Body => "body",
                SensorTarget::None => "",
            };
            if target != SensorTarget::None {
                self.check_sensor_object(&c, attr, kind, s.objtype, &s.objname)?;
            }
            if s.reftype != ObjType::Unknown {
                self.check_sensor_object(&c, "refname", kind, s.reftype, &s.refname)?;
            }
            self.scene.sensors.push(s);
        }
        Ok(())
    }

    /// `objtype`/`reftype`: a body, body frame, geom or site (cameras are dropped, so refused here).
    fn frame_objtype(&self, c: &El<'a>, attr: &str) -> Result<Option<ObjType>> {
        if c.get(attr) == Some("camera") {
            return Err(c.err(Some(attr), "camera frames are not supported by mxt (cameras are dropped)"));
        }
        c.keyword(attr, &ObjType::FRAMES)
    }

    /// The sensor's object (or reference) must exist and be of a kind the sensor takes.
    fn check_sensor_object(&self, c: &El<'a>, attr: &str, kind: SensorType, objtype: ObjType, name: &str) -> Result<()> {
        let known = match objtype {
            ObjType::Site => self.names.site.contains(name),
            ObjType::Joint => self.names.joint.contains(name),
            ObjType::Tendon => self.names.tendon.contains(name),
            ObjType::Actuator => self.names.actuator.contains(name),
            ObjType::Body | ObjType::XBody => self.names.body.contains(name),
            ObjType::Geom => self.names.geom.contains(name),
            ObjType::Unknown => false,
        };
        if !known {
            return Err(c.err(Some(attr), format!("unknown {} '{}'", objtype.keyword(), attrs::shown(name))));
        }
        let limit_sensor = kind.reads_limit();
        if objtype == ObjType::Joint {
            let Some(joint) = self.scene.joints().find(|(_, j)| j.name == name).map(|(_, j)| j) else { return Ok(()) };
            let ball = matches!(kind, SensorType::BallQuat | SensorType::BallAngVel);
            match joint.kind {
                JointType::Ball if ball => {}
                JointType::Hinge | JointType::Slide if !ball => {}
                // Limit sensors read the joint's limit row, which ball joints have too.
                JointType::Ball if limit_sensor => {}
                k => {
                    let want = if ball { "ball" } else { "slide or hinge" };
                    return Err(
                        c.err(Some(attr), format!("joint '{}' is {k:?}; <{}> takes a {want} joint", attrs::shown(name), kind.keyword()))
                    );
                }
            }
            if limit_sensor && !joint.limited {
                return Err(
                    c.err(Some(attr), format!("joint '{}' is not limited; <{}> reads its limit", attrs::shown(name), kind.keyword()))
                );
            }
        }
        if objtype == ObjType::Tendon && limit_sensor && self.scene.tendons.iter().any(|t| t.name == name && !t.limited) {
            return Err(c.err(Some(attr), format!("tendon '{}' is not limited; <{}> reads its limit", attrs::shown(name), kind.keyword())));
        }
        Ok(())
    }

    /// `<keyframe><key>`: each vector given is exactly the model's size (an
    /// absent or empty one is MuJoCo's default, filled by the simulator).
    fn read_keyframes(&mut self, el: El<'a>) -> Result<()> {
        el.check(&[], &[])?;
        let sizes = self.key_sizes();
        for c in self.children(el)? {
            self.count_object(&c)?;
            if c.tag() != "key" {
                return Err(c.err(None, format!("unknown element <{}> in <keyframe>", c.tag())));
            }
            c.check(&["name", "time", "qpos", "qvel", "act", "ctrl", "mpos", "mquat", "plastic"], &[])?;
            let mut k = Keyframe { name: c.get("name").unwrap_or_default().to_string(), ..Keyframe::default() };
            claim(&mut self.names.key, &k.name, "key", &c)?;
            k.time = c.f64("time")?.unwrap_or(0.0);
            let mut plastic = Vec::new();
            for (attr, dst, n) in [
                ("qpos", &mut k.qpos, sizes.nq),
                ("qvel", &mut k.qvel, sizes.nv),
                ("act", &mut k.act, 0),
                ("ctrl", &mut k.ctrl, sizes.nu),
                ("mpos", &mut k.mpos, 3 * sizes.nmocap),
                ("mquat", &mut k.mquat, 4 * sizes.nmocap),
                ("plastic", &mut plastic, 0),
            ] {
                let what = match attr {
                    "qpos" => format!("nq = {n}"),
                    "qvel" => format!("nv = {n}"),
                    "ctrl" => format!("nu = {n}"),
                    "mpos" => format!("3 per mocap body, {n}"),
                    "mquat" => format!("4 per mocap body, {n}"),
                    // mxt has no actuator activations (dyntype none only) and no plasticity.
                    _ => "the model has none".to_string(),
                };
                if let Some(v) = c.exact_or_empty(attr, n, &what)? {
                    *dst = v;
                }
            }
            self.scene.keyframes.push(k);
        }
        Ok(())
    }

    /// The sizes a keyframe's vectors take.
    fn key_sizes(&self) -> KeySizes {
        KeySizes {
            nq: self.scene.joints().map(|(_, j)| j.kind.nq()).sum(),
            nv: self.scene.joints().map(|(_, j)| j.kind.nv()).sum(),
            nu: self.scene.actuators.len(),
            nmocap: self.scene.bodies.iter().filter(|b| b.mocap).count(),
        }
    }

    /// Checks that need the whole body tree.
    fn late_checks(&self) -> Result<()> {
        for (el, joint) in &self.actuator_joints {
            if !self.names.joint.contains(joint) {
                return Err(el.err(Some("joint"), format!("unknown joint '{}'", attrs::shown(joint))));
            }
        }
        let n = self.scene.bodies.len();
        let mut moving = vec![false; n];
        for i in 1..n {
            let b = &self.scene.bodies[i];
            moving[i] = moving[b.parent] || !b.joints.is_empty();
            if b.mocap && (b.parent != 0 || !b.joints.is_empty()) {
                if let Some(el) = &self.body_els[i] {
                    return Err(el.err(Some("mocap"), "a mocap body must be a child of the world body without joints"));
                }
            }
        }
        for (i, el) in &self.planes {
            if moving[*i] {
                return Err(el.err(Some("type"), "plane only allowed in static bodies"));
            }
        }
        Ok(())
    }
}

/// The pose (`pos`, `quat`) given in `frame`, in the frame's parent (quaternion kept unit).
fn in_frame(frame: (Vec3, Quat), pos: Vec3, quat: Quat) -> (Vec3, Quat) {
    let (p, q) = math::frame_mul(frame.0, frame.1, pos, quat);
    (p, unit_quat(q).unwrap_or(q))
}

/// A geom's or site's placement moved out of `frame`. A `fromto` is first
/// resolved to its pose and size in the frame (MuJoCo composes that pose,
/// which fixes the roll about the segment), so it is not kept.
fn place_in_frame(frame: (Vec3, Quat), kind: GeomType, size: &mut Vec3, pos: &mut Vec3, quat: &mut Quat, fromto: &mut Option<[f64; 6]>) {
    if let Some(ft) = fromto.as_ref() {
        // The reader has already refused a fromto on a type without an axis.
        if let Ok((p, q, sz)) = compiled::geom_frame(kind, *size, *pos, *quat, Some(ft)) {
            (*pos, *quat, *size) = (p, q, sz);
            *fromto = None;
        }
    }
    (*pos, *quat) = in_frame(frame, *pos, *quat);
}

/// `<size memory>` in bytes as MuJoCo reads it (-1: automatic), or None.
fn memory_bytes(v: &str) -> Option<i64> {
    if v == "-1" {
        return Some(-1);
    }
    let (digits, suffix) = match v.char_indices().last()? {
        (i, c) if c.is_ascii_alphabetic() => (&v[..i], Some(c.to_ascii_uppercase())),
        _ => (v, None),
    };
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let shift = match suffix {
        None => 0,
        Some(c) => 10 * (1 + "KMGTPE".find(c)? as u32),
    };
    let n: i64 = digits.parse().ok()?;
    n.checked_mul(1i64.checked_shl(shift)?).filter(|_| shift < 63)
}

fn set_flag(f: &mut Flags, name: &str, v: bool) {
    match name {
        "constraint" => f.constraint = v,
        "equality" => f.equality = v,
        "frictionloss" => f.frictionloss = v,
        "limit" => f.limit = v,
        "contact" => f.contact = v,
        "spring" => f.spring = v,
        "damper" => f.damper = v,
        "gravity" => f.gravity = v,
        "clampctrl" => f.clampctrl = v,
        "warmstart" => f.warmstart = v,
        "filterparent" => f.filterparent = v,
        "actuation" => f.actuation = v,
        "refsafe" => f.refsafe = v,
        "sensor" => f.sensor = v,
        "midphase" => f.midphase = v,
        "eulerdamp" => f.eulerdamp = v,
        "autoreset" => f.autoreset = v,
        "nativeccd" => f.nativeccd = v,
        "island" => f.island = v,
        "override" => f.override_ = v,
        "energy" => f.energy = v,
        "fwdinv" => f.fwdinv = v,
        "invdiscrete" => f.invdiscrete = v,
        "multiccd" => f.multiccd = v,
        _ => {}
    }
}

/// Rescales to unit length unless already unit to within rounding, so that
/// reading a written (already normalised) value gives back the same bits.
fn unit_quat(q: Quat) -> Option<Quat> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if !n.is_finite() {
        if q.iter().any(|x| !x.is_finite()) {
            return None;
        }
        // Components near f64::MAX: the squares overflow; scale down first.
        let m = q.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        return unit_quat([q[0] / m, q[1] / m, q[2] / m, q[3] / m]);
    }
    if n < 1e-15 {
        None
    } else if (n - 1.0).abs() <= 4.0 * f64::EPSILON {
        Some(q)
    } else {
        Some([q[0] / n, q[1] / n, q[2] / n, q[3] / n])
    }
}

/// As [`unit_quat`] for 3-vectors.
fn unit_vec(v: crate::scene::Vec3) -> Option<crate::scene::Vec3> {
    let n = math::norm(v);
    if !n.is_finite() {
        if v.iter().any(|x| !x.is_finite()) {
            return None;
        }
        // As in unit_quat: finite components whose squares overflow.
        let m = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        return unit_vec(math::scale(v, 1.0 / m));
    }
    if n < 1e-15 {
        None
    } else if (n - 1.0).abs() <= 4.0 * f64::EPSILON {
        Some(v)
    } else {
        Some(math::scale(v, 1.0 / n))
    }
}
