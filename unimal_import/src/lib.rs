//! mxt-unimal: MetaMorph unimal MJCF -> [`Agent`] -> MxT-Bench unimal environments.
//!
//! A unimal file is read with the compiler's MJCF reader, so the agent is the
//! model MuJoCo itself builds from that file (default classes, `compiler
//! angle="degree"`, joint damping, armature, limits and `solimplimit` as
//! written). On top of that the importer applies the unimal conventions of
//! MxT-Bench and nothing else (docs/unimal.md):
//!
//! - the root is body `torso/0` (MuJoCo body 1, the only tree under the world)
//!   and carries a free joint;
//! - the end effectors are the bodies without child bodies, in MuJoCo's body
//!   order, and `Agent::feet[k].limb = k`; limb 0, the first end effector in
//!   body order, is the limb the hands-up tasks raise;
//! - sliding friction 0.6 on every agent geom (the original's unimal setting);
//! - the model is named after the file stem;
//! - the file's `<sensor>`s and `<keyframe>`s are left out (environments
//!   observe through the MTG and start from the task's initial state).
//!
//! Bodies with two hinges (`limbx/k` and `limby/k` on one body) stay as they
//! are: the MTG gives each hinge its own row and action index.
//!
//! Environments `unimal_<task>_<id>` are composed from the file `<id>.xml` or
//! `<mode>-<id>.xml` of the unimal directory ([`unimal_dir`]).

use std::path::{Path, PathBuf};

use mxt_compiler::agent::{Agent, Foot};
use mxt_compiler::catalogue::{self, Catalogue, EnvSpec, Morphology};
use mxt_compiler::compose::{self, taskdef::TaskSet};
use mxt_compiler::scene::{JointType, Scene};
use mxt_compiler::{mjcf, Error, Result};

/// The root body of every unimal.
pub const ROOT: &str = "torso/0";
/// Sliding friction of unimal environments (the original's unimal setting; the
/// MetaMorph files themselves default to 0.7).
pub const UNIMAL_FRICTION: f64 = 0.6;
/// Environment variable naming the directory of unimal MJCF files.
pub const DIR_ENV: &str = "MXT_UNIMAL_DIR";
/// Default unimal directory, relative to the current directory (the repository
/// root): the shared fixtures next to the checkout.
pub const DEFAULT_DIR: &str = "../shared/fixtures/unimals";

/// Imports the unimal MJCF file at `path` as an agent.
pub fn import_unimal(path: &Path) -> Result<Agent> {
    let scene = mjcf::read_mjcf_file(path)?;
    agent_from_scene(scene, &path.to_string_lossy(), &model_name(path))
}

/// Imports unimal MJCF text; `file` names the source in messages, `model`
/// becomes the agent scene's model name.
pub fn import_unimal_str(xml: &str, file: &str, model: &str) -> Result<Agent> {
    let scene = mjcf::read_mjcf_str(xml, file)?;
    agent_from_scene(scene, file, model)
}

/// The model name of a unimal file: its stem (`floor-5506-0-2-01-15-36-43`).
fn model_name(path: &Path) -> String {
    path.file_stem().map_or_else(|| "unimal".to_string(), |s| s.to_string_lossy().into_owned())
}

/// Applies the unimal conventions to a scene read from a unimal file.
pub fn agent_from_scene(mut scene: Scene, file: &str, model: &str) -> Result<Agent> {
    let ctx = format!("unimal {file}");
    if let Some(g) = scene.bodies[0].geoms.first() {
        // A floor in the file would be a second ground: environments add their own.
        let name = if g.name.is_empty() { format!("a {} geom", g.kind.keyword()) } else { format!("geom '{}'", shown(&g.name)) };
        return Err(Error::invalid(
            ctx,
            format!(
                "the world body has {name} ({} world geom(s) in all); a unimal is only its body tree, environments add the ground",
                scene.bodies[0].geoms.len()
            ),
        ));
    }
    match scene.bodies.get(1) {
        Some(b) if b.name == ROOT => {}
        Some(b) => return Err(Error::invalid(ctx, format!("the first body is '{}'; a unimal's root body is '{ROOT}'", shown(&b.name)))),
        None => return Err(Error::invalid(ctx, format!("the file has no bodies; a unimal's root body is '{ROOT}'"))),
    }
    if let Some(other) = scene.bodies.iter().skip(2).find(|b| b.parent == 0) {
        return Err(Error::invalid(
            ctx,
            format!("body '{}' is a second tree under the world; a unimal is one tree under '{ROOT}'", shown(&other.name)),
        ));
    }
    let root = &scene.bodies[1];
    if !(root.joints.len() == 1 && root.joints[0].kind == JointType::Free) {
        let found: Vec<String> = root.joints.iter().map(|j| format!("'{}' ({:?})", shown(&j.name), j.kind)).collect();
        return Err(Error::invalid(
            ctx,
            format!(
                "the root '{ROOT}' must carry exactly one free joint, it has {}",
                if found.is_empty() { "none".to_string() } else { found.join(", ") }
            ),
        ));
    }

    let feet: Vec<Foot> = (2..scene.bodies.len())
        .filter(|&i| scene.children(i).next().is_none())
        .enumerate()
        .map(|(k, i)| Foot { limb: k as u32, body: scene.bodies[i].name.clone() })
        .collect();
    if feet.is_empty() {
        return Err(Error::invalid(ctx, format!("no end effector: '{ROOT}' has no limbs")));
    }

    for body in scene.bodies.iter_mut().skip(1) {
        for g in &mut body.geoms {
            g.friction[0] = UNIMAL_FRICTION;
        }
    }
    scene.model = model.to_string();
    scene.task = None;
    // MetaMorph's sensors (accelerometer, gyro, touch zones, ...) and any
    // keyframes are the file's, not the agent's: environments observe through
    // the MTG and start from the task's initial state, as before mxt read them.
    scene.sensors.clear();
    scene.keyframes.clear();
    Ok(Agent { scene, root: ROOT.to_string(), feet, friction: UNIMAL_FRICTION })
}

/// A name as quoted in a message: whole when short, else its start and
/// length (names can be megabytes long).
fn shown(name: &str) -> String {
    const MAX: usize = 64;
    if name.len() <= MAX {
        return name.to_string();
    }
    let mut end = MAX;
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}... ({} bytes)", &name[..end], name.len())
}

/// The unimal id a file stem names: the stem itself when it is an id (groups
/// of digits joined by dashes, `5506-0-2-01-15-36-43`), or what follows a mode prefix without digits
/// (`floor-`, `vt-`, `mvt-`).
pub fn unimal_id(stem: &str) -> Option<&str> {
    let is_id = |s: &str| s.split('-').all(|g| !g.is_empty() && g.bytes().all(|c| c.is_ascii_digit()));
    if is_id(stem) {
        return Some(stem);
    }
    let (mode, id) = stem.split_once('-')?;
    (!mode.is_empty() && !mode.bytes().any(|c| c.is_ascii_digit()) && is_id(id)).then_some(id)
}

/// The unimal directory: `$MXT_UNIMAL_DIR` when set (not checked here), else
/// [`DEFAULT_DIR`] relative to the current directory when it exists, else the
/// same directory relative to this crate's source (for tests run from any
/// directory). An error when none is set or exists.
pub fn unimal_dir() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os(DIR_ENV).filter(|d| !d.is_empty()) {
        return Ok(PathBuf::from(dir));
    }
    let candidates = [PathBuf::from(DEFAULT_DIR), Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(DEFAULT_DIR)];
    if let Some(dir) = candidates.iter().find(|d| d.is_dir()) {
        return Ok(dir.clone());
    }
    Err(Error::invalid(
        "unimal directory",
        format!(
            "{DIR_ENV} is not set and neither {} nor {} exists; set {DIR_ENV} to the directory of the unimal MJCF files",
            candidates[0].display(),
            candidates[1].display()
        ),
    ))
}

/// The MJCF file of unimal `id` in `dir`: `<id>.xml` or `<mode>-<id>.xml`.
/// `env` names the environment asking, for the error message.
pub fn find_unimal_file(dir: &Path, id: &str, env: &str) -> Result<PathBuf> {
    let ctx = || format!("environment '{env}'");
    let entries = std::fs::read_dir(dir).map_err(|e| {
        Error::invalid(ctx(), format!("cannot search unimal directory {} for the MJCF of unimal id {id}: {e}", dir.display()))
    })?;
    let mut found = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        if path.extension().is_some_and(|x| x == "xml") && stem.as_deref().and_then(unimal_id) == Some(id) {
            found.push(path);
        }
    }
    found.sort();
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(Error::invalid(
            ctx(),
            format!(
                "no MJCF for unimal id {id} in {} (looked for {id}.xml and <mode>-{id}.xml; set {DIR_ENV} to another directory)",
                dir.display()
            ),
        )),
        _ => {
            let names: Vec<String> = found.iter().map(|p| p.display().to_string()).collect();
            Err(Error::invalid(ctx(), format!("unimal id {id} names {} files in {}: {}", found.len(), dir.display(), names.join(", "))))
        }
    }
}

/// The full scene of unimal environment `name` (`unimal_<task>_<id>`), the
/// unimal read from [`unimal_dir`].
pub fn compile_unimal_env(name: &str) -> Result<Scene> {
    let spec = catalogue::parse_env_name(name)?;
    let dir = unimal_dir().map_err(|e| Error::invalid(format!("environment '{name}'"), e.to_string()))?;
    compose_unimal(&spec, &dir, &TaskSet::load()?)
}

/// [`compile_unimal_env`] with the unimal read from `dir`.
pub fn compile_unimal_env_in(name: &str, dir: &Path) -> Result<Scene> {
    let spec = catalogue::parse_env_name(name)?;
    compose_unimal(&spec, dir, &TaskSet::load()?)
}

/// The scene of a parsed unimal environment, its unimal read from `dir`, its
/// task from `tasks` (`mxt compile` passes the catalogue's).
pub fn compose_unimal(spec: &EnvSpec, dir: &Path, tasks: &TaskSet) -> Result<Scene> {
    let Morphology::Unimal { id } = &spec.morphology else {
        return Err(Error::invalid(
            format!("environment '{}'", spec.name),
            "not a unimal environment; procedural environments are compiled by compose::compile_env",
        ));
    };
    let file = find_unimal_file(dir, id, &spec.name)?;
    let agent = import_unimal(&file)?;
    compose::compose_with(&agent, spec, tasks)
}

/// The one resolver of environment names, used by every command: a
/// catalogue name becomes its full scene, procedural names from their
/// blueprint (`compose::compile_env_in`), unimal names from their MJCF in the
/// unimal directory ([`unimal_dir`]; its absence is reported only when a
/// unimal environment is asked for).
pub struct EnvResolver {
    catalogue: Catalogue,
    unimals: std::result::Result<PathBuf, String>,
}

impl EnvResolver {
    /// The built-in catalogue and the unimal directory.
    pub fn load() -> Result<EnvResolver> {
        Ok(EnvResolver::new(Catalogue::load()?, unimal_dir().map_err(|e| e.to_string())))
    }

    /// A resolver over `catalogue`, with unimals from `unimals` (or the
    /// reason there are none).
    pub fn new(catalogue: Catalogue, unimals: std::result::Result<PathBuf, String>) -> EnvResolver {
        EnvResolver { catalogue, unimals }
    }

    /// The catalogue.
    pub fn catalogue(&self) -> &Catalogue {
        &self.catalogue
    }

    /// The unimal directory, when there is one.
    pub fn unimal_dir(&self) -> Option<&Path> {
        self.unimals.as_deref().ok().filter(|d| d.is_dir())
    }

    /// The environments of `division`, or else `names` checked against the
    /// catalogue (an unknown name is the catalogue's error, with suggestions).
    pub fn names(&self, division: Option<&str>, names: &[String]) -> Result<Vec<String>> {
        match division {
            Some(d) => Ok(self.catalogue.division(d)?.into_iter().map(String::from).collect()),
            None => {
                for n in names {
                    self.catalogue.entry(n)?;
                }
                Ok(names.to_vec())
            }
        }
    }

    /// The scene of environment `name`; an error naming it when it is unknown
    /// or cannot be built.
    pub fn scene(&self, name: &str) -> Result<Scene> {
        let spec = &self.catalogue.entry(name)?.spec;
        match &spec.morphology {
            Morphology::Procedural(_) => compose::compile_env_in(&self.catalogue, name),
            Morphology::Unimal { .. } => {
                let dir = self.unimals.as_deref().map_err(|e| Error::invalid(format!("environment '{name}'"), e.clone()))?;
                compose_unimal(spec, dir, self.catalogue.tasks())
            }
        }
    }

    /// The scenes of `names`, in order; the first failure is the error.
    pub fn scenes<S: AsRef<str>>(&self, names: &[S]) -> Result<Vec<Scene>> {
        names.iter().map(|n| self.scene(n.as_ref())).collect()
    }
}

/// The full scene of any catalogue environment ([`EnvResolver::scene`] of
/// the built-in catalogue and unimal directory).
pub fn env_scene(name: &str) -> Result<Scene> {
    EnvResolver::load()?.scene(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_come_from_stems_with_or_without_a_mode_prefix() {
        assert_eq!(unimal_id("floor-5506-0-2-01-15-36-43"), Some("5506-0-2-01-15-36-43"));
        assert_eq!(unimal_id("mvt-5506-1-13-17-12-03-16"), Some("5506-1-13-17-12-03-16"));
        assert_eq!(unimal_id("5506-8-5-02-21-39-20"), Some("5506-8-5-02-21-39-20"));
        assert_eq!(unimal_id("floor-5506-x"), None);
        assert_eq!(unimal_id("floor"), None);
        assert_eq!(unimal_id("-5506"), None);
        assert_eq!(unimal_id("vt-5506--1"), None);
        // A digit in the prefix means the prefix is part of some other id.
        assert_eq!(unimal_id("f1-5506"), None);
    }

    #[test]
    fn conventions_are_checked() {
        let agent = |body: &str| {
            format!(r#"<mujoco><worldbody>{body}</worldbody><actuator><motor joint="limbx/0" gear="100"/></actuator></mujoco>"#)
        };
        let limb =
            r#"<body name="limb/0"><joint name="limbx/0" type="hinge"/><geom type="capsule" size="0.05" fromto="0 0 0 0 0 -0.3"/></body>"#;
        let ok = agent(&format!(r#"<body name="torso/0"><joint type="free"/><geom type="sphere" size="0.1"/>{limb}</body>"#));
        let a = import_unimal_str(&ok, "ok.xml", "ok").unwrap();
        assert_eq!(a.feet, vec![Foot { limb: 0, body: "limb/0".into() }]);
        assert_eq!(a.scene.bodies[2].geoms[0].friction[0], UNIMAL_FRICTION);

        let floor = agent(&format!(
            r#"<geom name="floor" type="plane" size="5 5 1"/><body name="torso/0"><joint type="free"/><geom type="sphere" size="0.1"/>{limb}</body>"#
        ));
        let e = import_unimal_str(&floor, "floor.xml", "f").unwrap_err().to_string();
        assert!(e.contains("floor.xml") && e.contains("geom 'floor'"), "{e}");

        let badroot = agent(&format!(r#"<body name="torso"><joint type="free"/><geom type="sphere" size="0.1"/>{limb}</body>"#));
        let e = import_unimal_str(&badroot, "r.xml", "r").unwrap_err().to_string();
        assert!(e.contains("'torso'") && e.contains("torso/0"), "{e}");

        let fixed = agent(&format!(r#"<body name="torso/0"><geom type="sphere" size="0.1"/>{limb}</body>"#));
        let e = import_unimal_str(&fixed, "x.xml", "x").unwrap_err().to_string();
        assert!(e.contains("free joint") && e.contains("none"), "{e}");

        let two = agent(&format!(
            r#"<body name="torso/0"><joint type="free"/><geom type="sphere" size="0.1"/>{limb}</body><body name="b"><geom size="0.1"/></body>"#
        ));
        let e = import_unimal_str(&two, "t.xml", "t").unwrap_err().to_string();
        assert!(e.contains("'b'") && e.contains("second tree"), "{e}");
    }
}
