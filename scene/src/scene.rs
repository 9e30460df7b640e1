//! The scene IR: the single description of a world that every other artefact
//! (MJCF, URDF, MTG, `sim::Model`) is derived from.
//!
//! The IR is MJCF after default classes, `childclass`, `compiler angle`,
//! `eulerseq`, `autolimits` and every orientation form have been resolved:
//! angles are radians, orientations are unit quaternions (w, x, y, z), and every
//! attribute MuJoCo would otherwise default is stored explicitly. Geometric
//! conveniences that MuJoCo compiles itself (`fromto`) are kept as written so
//! that writing a scene and reading it back gives the same scene.
//!
//! Derived physical quantities (body mass and inertia from geoms, `qpos0`)
//! are not stored here; `crate::compiled` computes them as MuJoCo's compiler does.

use serde::{Deserialize, Serialize};

use crate::task::Task;

/// 3-vectors, quaternions (w, x, y, z) and the identity rotation, as in `mxt_math`.
pub use mxt_math::{Quat, Vec3, QUAT_IDENTITY};

/// One world: bodies, actuators, contact rules, options and (optionally) a task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// `<mujoco model=...>`.
    pub model: String,
    /// Compiler settings that change compiled physics.
    pub compiler: CompilerSettings,
    /// `<option>` and its `<flag>`.
    pub option: SimOptions,
    /// `<size>` memory hints (no physical meaning; kept so re-emission is faithful).
    pub size: SizeSettings,
    /// Bodies in MuJoCo's depth-first order. Index 0 is always the world body;
    /// every other body's `parent` is a smaller index.
    pub bodies: Vec<Body>,
    /// Tendons in model order (`<tendon>`; fixed tendons only).
    #[serde(default)]
    pub tendons: Vec<Tendon>,
    /// Equality constraints in model order (`<equality>`: joint and tendon couplings).
    #[serde(default)]
    pub equalities: Vec<Equality>,
    /// Actuators in model order (the action vector order).
    pub actuators: Vec<Actuator>,
    /// `<contact><exclude body1 body2>`: body-name pairs that never collide.
    pub excludes: Vec<Exclude>,
    /// `<contact><pair>`: explicit geom pairs.
    pub pairs: Vec<ContactPair>,
    /// `<sensor>`: in model order (the order of `sensordata`).
    #[serde(default)]
    pub sensors: Vec<Sensor>,
    /// `<keyframe>`: named states to reset to.
    #[serde(default)]
    pub keyframes: Vec<Keyframe>,
    /// The task, when this scene is an environment (procedural or unimal).
    pub task: Option<Task>,
}

/// `<compiler>` attributes that affect the compiled model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompilerSettings {
    /// `inertiafromgeom`: whether body inertia comes from geoms.
    pub inertiafromgeom: InertiaFromGeom,
    /// `boundmass`: lower bound on body mass (0 = off).
    pub boundmass: f64,
    /// `boundinertia`: lower bound on principal inertia (0 = off).
    pub boundinertia: f64,
    /// `settotalmass`: rescale all masses to this total (-1 = off).
    pub settotalmass: f64,
    /// `balanceinertia`: adjust inertias violating the triangle inequality.
    pub balanceinertia: bool,
}

impl Default for CompilerSettings {
    fn default() -> Self {
        Self { inertiafromgeom: InertiaFromGeom::Auto, boundmass: 0.0, boundinertia: 0.0, settotalmass: -1.0, balanceinertia: false }
    }
}

/// `compiler inertiafromgeom`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InertiaFromGeom {
    /// Use geoms only for bodies without an explicit `<inertial>`.
    Auto,
    /// Always use geoms, overriding `<inertial>`.
    True,
    /// Never use geoms; bodies without `<inertial>` are massless.
    False,
}

/// `<option>`; field names and defaults are MuJoCo's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimOptions {
    pub timestep: f64,
    pub gravity: Vec3,
    pub wind: Vec3,
    pub magnetic: Vec3,
    pub density: f64,
    pub viscosity: f64,
    pub impratio: f64,
    pub tolerance: f64,
    pub ls_tolerance: f64,
    pub noslip_tolerance: f64,
    pub ccd_tolerance: f64,
    pub integrator: Integrator,
    pub cone: Cone,
    pub jacobian: Jacobian,
    pub solver: Solver,
    pub iterations: u32,
    pub ls_iterations: u32,
    pub noslip_iterations: u32,
    pub ccd_iterations: u32,
    /// `o_margin`, `o_solref`, `o_solimp` (used only with the `override` flag).
    pub o_margin: f64,
    pub o_solref: [f64; 2],
    pub o_solimp: [f64; 5],
    pub o_friction: [f64; 5],
    /// `<flag>`: pipeline stages, each enabled (true) or disabled (false).
    pub flags: Flags,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            timestep: 0.002,
            gravity: [0.0, 0.0, -9.81],
            wind: [0.0; 3],
            magnetic: [0.0, -0.5, 0.0],
            density: 0.0,
            viscosity: 0.0,
            impratio: 1.0,
            tolerance: 1e-8,
            ls_tolerance: 0.01,
            noslip_tolerance: 1e-6,
            ccd_tolerance: 1e-6,
            integrator: Integrator::Euler,
            cone: Cone::Pyramidal,
            jacobian: Jacobian::Auto,
            solver: Solver::Newton,
            iterations: 100,
            ls_iterations: 50,
            noslip_iterations: 0,
            ccd_iterations: 35,
            o_margin: 0.0,
            o_solref: [0.02, 1.0],
            o_solimp: [0.9, 0.95, 0.001, 0.5, 2.0],
            o_friction: [1.0, 1.0, 0.005, 0.0001, 0.0001],
            flags: Flags::default(),
        }
    }
}

/// `<option><flag>`. Each field is the flag's value: `true` = "enable".
/// Defaults are MuJoCo 4.0.1's: every stage on, `island` and `multiccd`
/// included (both are disable-bits there); `override`, `energy`, `fwdinv` and
/// `invdiscrete` off.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Flags {
    pub constraint: bool,
    pub equality: bool,
    pub frictionloss: bool,
    pub limit: bool,
    pub contact: bool,
    pub spring: bool,
    pub damper: bool,
    pub gravity: bool,
    pub clampctrl: bool,
    pub warmstart: bool,
    pub filterparent: bool,
    pub actuation: bool,
    pub refsafe: bool,
    pub sensor: bool,
    pub midphase: bool,
    pub eulerdamp: bool,
    pub autoreset: bool,
    pub nativeccd: bool,
    pub island: bool,
    pub override_: bool,
    pub energy: bool,
    pub fwdinv: bool,
    pub invdiscrete: bool,
    pub multiccd: bool,
}

impl Default for Flags {
    fn default() -> Self {
        Self {
            constraint: true,
            equality: true,
            frictionloss: true,
            limit: true,
            contact: true,
            spring: true,
            damper: true,
            gravity: true,
            clampctrl: true,
            warmstart: true,
            filterparent: true,
            actuation: true,
            refsafe: true,
            sensor: true,
            midphase: true,
            eulerdamp: true,
            autoreset: true,
            nativeccd: true,
            island: true,
            override_: false,
            energy: false,
            fwdinv: false,
            invdiscrete: false,
            multiccd: true,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Integrator {
    Euler,
    RK4,
    Implicit,
    ImplicitFast,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Cone {
    Pyramidal,
    Elliptic,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Jacobian {
    Dense,
    Sparse,
    Auto,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Solver {
    PGS,
    CG,
    Newton,
}

/// `<size>`: memory hints only. `None` = not written.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SizeSettings {
    pub njmax: Option<i64>,
    pub nconmax: Option<i64>,
    pub nstack: Option<i64>,
    pub memory: Option<String>,
}

/// One body. The world body (index 0) has no joints and no inertial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Body {
    pub name: String,
    /// Index of the parent body in `Scene::bodies` (the world's parent is 0).
    pub parent: usize,
    /// Frame position in the parent frame.
    pub pos: Vec3,
    /// Frame orientation in the parent frame.
    pub quat: Quat,
    /// A mocap body: fixed to the world, moved by `mocap_pos`/`mocap_quat`.
    pub mocap: bool,
    /// Explicit `<inertial>`; `None` means "infer from geoms" (see `CompilerSettings`).
    pub inertial: Option<Inertial>,
    /// Joints in declaration order (several joints on one body compose in order).
    pub joints: Vec<Joint>,
    pub geoms: Vec<Geom>,
    pub sites: Vec<Site>,
}

impl Body {
    /// The world body.
    pub fn world() -> Self {
        Self::new("world", 0)
    }

    /// A body at its parent's origin with no joints, geoms or sites.
    pub fn new(name: impl Into<String>, parent: usize) -> Self {
        Self {
            name: name.into(),
            parent,
            pos: [0.0; 3],
            quat: QUAT_IDENTITY,
            mocap: false,
            inertial: None,
            joints: Vec::new(),
            geoms: Vec::new(),
            sites: Vec::new(),
        }
    }
}

/// `<inertial>` with the inertia in principal axes (`fullinertia` is
/// diagonalised by the reader, as MuJoCo does).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Inertial {
    pub pos: Vec3,
    pub quat: Quat,
    pub mass: f64,
    pub diaginertia: Vec3,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointType {
    Free,
    Ball,
    Slide,
    Hinge,
}

impl JointType {
    /// Number of position coordinates (MuJoCo's nq per joint).
    pub fn nq(self) -> usize {
        match self {
            JointType::Free => 7,
            JointType::Ball => 4,
            JointType::Slide | JointType::Hinge => 1,
        }
    }
    /// Number of degrees of freedom (MuJoCo's nv per joint).
    pub fn nv(self) -> usize {
        match self {
            JointType::Free => 6,
            JointType::Ball => 3,
            JointType::Slide | JointType::Hinge => 1,
        }
    }
}

/// One joint; angles (range, ref, springref of hinges and balls) are radians.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    pub name: String,
    pub kind: JointType,
    /// Anchor in the body frame.
    pub pos: Vec3,
    /// Axis in the body frame (unit length after reading).
    pub axis: Vec3,
    pub limited: bool,
    pub range: [f64; 2],
    /// `ref`: the joint value at which the body is in its model pose (qpos0).
    pub ref_: f64,
    pub springref: f64,
    pub stiffness: f64,
    pub damping: f64,
    pub armature: f64,
    pub frictionloss: f64,
    pub margin: f64,
    pub solreflimit: [f64; 2],
    pub solimplimit: [f64; 5],
    pub solreffriction: [f64; 2],
    pub solimpfriction: [f64; 5],
}

impl Joint {
    /// A joint of `kind` with MuJoCo's defaults.
    pub fn new(name: impl Into<String>, kind: JointType) -> Self {
        Self {
            name: name.into(),
            kind,
            pos: [0.0; 3],
            axis: [0.0, 0.0, 1.0],
            limited: false,
            range: [0.0, 0.0],
            ref_: 0.0,
            springref: 0.0,
            stiffness: 0.0,
            damping: 0.0,
            armature: 0.0,
            frictionloss: 0.0,
            margin: 0.0,
            solreflimit: DEFAULT_SOLREF,
            solimplimit: DEFAULT_SOLIMP,
            solreffriction: DEFAULT_SOLREF,
            solimpfriction: DEFAULT_SOLIMP,
        }
    }
}

/// MuJoCo's default `solref`.
pub const DEFAULT_SOLREF: [f64; 2] = [0.02, 1.0];
/// MuJoCo's default `solimp`.
pub const DEFAULT_SOLIMP: [f64; 5] = [0.9, 0.95, 0.001, 0.5, 2.0];

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GeomType {
    Plane,
    Sphere,
    Capsule,
    Ellipsoid,
    Cylinder,
    Box,
}

impl GeomType {
    /// The MJCF keyword.
    pub fn keyword(self) -> &'static str {
        match self {
            GeomType::Plane => "plane",
            GeomType::Sphere => "sphere",
            GeomType::Capsule => "capsule",
            GeomType::Ellipsoid => "ellipsoid",
            GeomType::Cylinder => "cylinder",
            GeomType::Box => "box",
        }
    }
}

/// One geom. `size` has MuJoCo's meaning per type (radius, half-length, half-sizes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Geom {
    /// Empty when unnamed.
    pub name: String,
    pub kind: GeomType,
    pub size: Vec3,
    pub pos: Vec3,
    pub quat: Quat,
    /// As written: when set, MuJoCo derives pos, quat and the length from it
    /// and `pos`/`quat` above are ignored (capsule, cylinder, box, ellipsoid).
    pub fromto: Option<[f64; 6]>,
    pub friction: Vec3,
    pub condim: u32,
    pub contype: u32,
    pub conaffinity: u32,
    pub priority: i32,
    pub solmix: f64,
    pub solref: [f64; 2],
    pub solimp: [f64; 5],
    pub margin: f64,
    pub gap: f64,
    /// Explicit mass (overrides density) or `None`.
    pub mass: Option<f64>,
    pub density: f64,
    pub group: i32,
    /// Visual only.
    pub rgba: [f64; 4],
}

impl Geom {
    /// A geom of `kind` and `size` with MuJoCo's defaults.
    pub fn new(kind: GeomType, size: Vec3) -> Self {
        Self {
            name: String::new(),
            kind,
            size,
            pos: [0.0; 3],
            quat: QUAT_IDENTITY,
            fromto: None,
            friction: [1.0, 0.005, 0.0001],
            condim: 3,
            contype: 1,
            conaffinity: 1,
            priority: 0,
            solmix: 1.0,
            solref: DEFAULT_SOLREF,
            solimp: DEFAULT_SOLIMP,
            margin: 0.0,
            gap: 0.0,
            mass: None,
            density: 1000.0,
            group: 0,
            rgba: [0.5, 0.5, 0.5, 1.0],
        }
    }
}

/// A site: a frame of interest with no physics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Site {
    pub name: String,
    pub kind: GeomType,
    pub size: Vec3,
    pub pos: Vec3,
    pub quat: Quat,
    pub fromto: Option<[f64; 6]>,
    pub group: i32,
    pub rgba: [f64; 4],
}

impl Site {
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            kind: GeomType::Sphere,
            size: [0.005, 0.005, 0.005],
            pos: [0.0; 3],
            quat: QUAT_IDENTITY,
            fromto: None,
            group: 0,
            rgba: [0.5, 0.5, 0.5, 1.0],
        }
    }
}

/// Actuator dynamics type (`dyntype`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DynType {
    None,
    Integrator,
    Filter,
    FilterExact,
}

/// Actuator gain type (`gaintype`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GainType {
    Fixed,
    Affine,
}

/// Actuator bias type (`biastype`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BiasType {
    None,
    Affine,
}

/// What an actuator's transmission acts on (MuJoCo's `mjtTrn`, the kinds mxt has).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrnType {
    /// A hinge or slide joint: length = gear * qpos.
    #[default]
    Joint,
    /// A tendon: length = gear * ten_length, moment = gear * ten_J.
    Tendon,
}

impl TrnType {
    /// The actuator attribute that names the target (`joint`, `tendon`).
    pub fn keyword(self) -> &'static str {
        match self {
            TrnType::Joint => "joint",
            TrnType::Tendon => "tendon",
        }
    }
}

/// An actuator, in MuJoCo's `<general>` form: `<motor>` and `<position>`
/// are shortcuts the reader expands into these parameters, exactly as
/// MuJoCo does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Actuator {
    pub name: String,
    /// Whether [`Actuator::joint`] names a joint or a tendon.
    #[serde(default)]
    pub trntype: TrnType,
    /// The joint (or, with `trntype` Tendon, the tendon) this actuator drives.
    pub joint: String,
    pub gear: [f64; 6],
    pub ctrllimited: bool,
    pub ctrlrange: [f64; 2],
    pub forcelimited: bool,
    pub forcerange: [f64; 2],
    pub actlimited: bool,
    pub actrange: [f64; 2],
    pub dyntype: DynType,
    pub gaintype: GainType,
    pub biastype: BiasType,
    pub dynprm: [f64; 10],
    pub gainprm: [f64; 10],
    pub biasprm: [f64; 10],
}

impl Actuator {
    /// A `<motor>`: force = gear * ctrl.
    pub fn motor(name: impl Into<String>, joint: impl Into<String>, gear: f64) -> Self {
        let mut gainprm = [0.0; 10];
        gainprm[0] = 1.0;
        let mut dynprm = [0.0; 10];
        dynprm[0] = 1.0;
        Self {
            name: name.into(),
            trntype: TrnType::Joint,
            joint: joint.into(),
            gear: [gear, 0.0, 0.0, 0.0, 0.0, 0.0],
            ctrllimited: false,
            ctrlrange: [0.0, 0.0],
            forcelimited: false,
            forcerange: [0.0, 0.0],
            actlimited: false,
            actrange: [0.0, 0.0],
            dyntype: DynType::None,
            gaintype: GainType::Fixed,
            biastype: BiasType::None,
            dynprm,
            gainprm,
            biasprm: [0.0; 10],
        }
    }
}

/// One term of a fixed tendon: `coef` times the joint's coordinate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TendonJoint {
    pub joint: String,
    pub coef: f64,
}

/// A fixed tendon (`<tendon><fixed>`): its length is a linear combination
/// of hinge and slide coordinates, `sum coef * qpos`. Field names and
/// defaults are MuJoCo's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tendon {
    /// Empty when unnamed.
    pub name: String,
    /// The terms, in declaration order (MuJoCo's wrap objects).
    pub joints: Vec<TendonJoint>,
    pub limited: bool,
    pub range: [f64; 2],
    pub margin: f64,
    pub stiffness: f64,
    pub damping: f64,
    pub frictionloss: f64,
    /// `springlength`: the spring is slack between the two lengths; `[-1, -1]`
    /// (the default) means the tendon's length at qpos0, as MuJoCo computes it.
    pub springlength: [f64; 2],
    pub solreflimit: [f64; 2],
    pub solimplimit: [f64; 5],
    pub solreffriction: [f64; 2],
    pub solimpfriction: [f64; 5],
    /// Visual only.
    pub group: i32,
}

impl Tendon {
    /// A fixed tendon with MuJoCo's defaults and no terms.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            joints: Vec::new(),
            limited: false,
            range: [0.0, 0.0],
            margin: 0.0,
            stiffness: 0.0,
            damping: 0.0,
            frictionloss: 0.0,
            springlength: [-1.0, -1.0],
            solreflimit: DEFAULT_SOLREF,
            solimplimit: DEFAULT_SOLIMP,
            solreffriction: DEFAULT_SOLREF,
            solimpfriction: DEFAULT_SOLIMP,
            group: 0,
        }
    }
}

/// What an equality constraint couples (MuJoCo's `mjtEq`, the kinds mxt has).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EqualityKind {
    /// `<joint joint1 joint2 polycoef>`: hinge or slide coordinates.
    Joint,
    /// `<tendon tendon1 tendon2 polycoef>`: tendon lengths.
    Tendon,
}

impl EqualityKind {
    /// The `<equality>` child element (`joint`, `tendon`).
    pub fn keyword(self) -> &'static str {
        match self {
            EqualityKind::Joint => "joint",
            EqualityKind::Tendon => "tendon",
        }
    }

    /// The attributes naming the first and second object (`joint1`, `joint2`, ...).
    pub fn object_attrs(self) -> [&'static str; 2] {
        match self {
            EqualityKind::Joint => ["joint1", "joint2"],
            EqualityKind::Tendon => ["tendon1", "tendon2"],
        }
    }
}

/// One `<equality>` constraint: `x1 - x1_0 = poly(x2 - x2_0)` over joint
/// coordinates or tendon lengths (`x_0` at qpos0), with
/// `poly(y) = c0 + c1 y + ... + c4 y^4`; without a second object,
/// `x1 - x1_0 = c0`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Equality {
    /// Empty when unnamed.
    pub name: String,
    pub kind: EqualityKind,
    /// The joint or tendon names; `obj2` empty when there is no second.
    pub obj1: String,
    pub obj2: String,
    /// Whether the constraint is on at reset (`active`; `Data::eq_active` switches it).
    pub active: bool,
    pub polycoef: [f64; 5],
    pub solref: [f64; 2],
    pub solimp: [f64; 5],
}

impl Equality {
    /// A joint or tendon equality with MuJoCo's defaults.
    pub fn new(kind: EqualityKind, obj1: impl Into<String>, obj2: impl Into<String>) -> Self {
        Self {
            name: String::new(),
            kind,
            obj1: obj1.into(),
            obj2: obj2.into(),
            active: true,
            polycoef: [0.0, 1.0, 0.0, 0.0, 0.0],
            solref: DEFAULT_SOLREF,
            solimp: DEFAULT_SOLIMP,
        }
    }
}

/// `<contact><exclude>`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Exclude {
    pub name: String,
    pub body1: String,
    pub body2: String,
}

/// `<contact><pair>`: an explicit geom pair with its own contact parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactPair {
    pub name: String,
    pub geom1: String,
    pub geom2: String,
    pub condim: u32,
    pub friction: [f64; 5],
    pub solref: [f64; 2],
    pub solreffriction: [f64; 2],
    pub solimp: [f64; 5],
    pub margin: f64,
    pub gap: f64,
}

/// A sensor type (MuJoCo's `mjtSensor`, the kinds mxt simulates); the
/// discriminant is MuJoCo's code.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorType {
    Touch = 0,
    Accelerometer = 1,
    Velocimeter = 2,
    Gyro = 3,
    Force = 4,
    Torque = 5,
    Magnetometer = 6,
    JointPos = 9,
    JointVel = 10,
    TendonPos = 11,
    TendonVel = 12,
    ActuatorPos = 13,
    ActuatorVel = 14,
    ActuatorFrc = 15,
    JointActuatorFrc = 16,
    TendonActuatorFrc = 17,
    BallQuat = 18,
    BallAngVel = 19,
    JointLimitPos = 20,
    JointLimitVel = 21,
    JointLimitFrc = 22,
    TendonLimitPos = 23,
    TendonLimitVel = 24,
    TendonLimitFrc = 25,
    FramePos = 26,
    FrameQuat = 27,
    FrameXAxis = 28,
    FrameYAxis = 29,
    FrameZAxis = 30,
    FrameLinVel = 31,
    FrameAngVel = 32,
    FrameLinAcc = 33,
    FrameAngAcc = 34,
    SubtreeCom = 35,
    SubtreeLinVel = 36,
    SubtreeAngMom = 37,
    Clock = 45,
}

/// How a sensor names its object in MJCF.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorTarget {
    /// `site="..."`.
    Site,
    /// `joint="..."` (hinge or slide unless the type says ball).
    Joint,
    /// `tendon="..."`.
    Tendon,
    /// `actuator="..."`.
    Actuator,
    /// `body="..."` (the subtree sensors).
    Body,
    /// `objtype` + `objname`, optionally `reftype` + `refname`.
    Frame,
    /// No object (`clock`).
    None,
}

impl SensorType {
    /// Every type, in MuJoCo's code order.
    pub const ALL: [SensorType; 37] = {
        use SensorType::*;
        [
            Touch,
            Accelerometer,
            Velocimeter,
            Gyro,
            Force,
            Torque,
            Magnetometer,
            JointPos,
            JointVel,
            TendonPos,
            TendonVel,
            ActuatorPos,
            ActuatorVel,
            ActuatorFrc,
            JointActuatorFrc,
            TendonActuatorFrc,
            BallQuat,
            BallAngVel,
            JointLimitPos,
            JointLimitVel,
            JointLimitFrc,
            TendonLimitPos,
            TendonLimitVel,
            TendonLimitFrc,
            FramePos,
            FrameQuat,
            FrameXAxis,
            FrameYAxis,
            FrameZAxis,
            FrameLinVel,
            FrameAngVel,
            FrameLinAcc,
            FrameAngAcc,
            SubtreeCom,
            SubtreeLinVel,
            SubtreeAngMom,
            Clock,
        ]
    };

    /// The `<sensor>` child element.
    pub fn keyword(self) -> &'static str {
        use SensorType::*;
        match self {
            Touch => "touch",
            Accelerometer => "accelerometer",
            Velocimeter => "velocimeter",
            Gyro => "gyro",
            Force => "force",
            Torque => "torque",
            Magnetometer => "magnetometer",
            JointPos => "jointpos",
            JointVel => "jointvel",
            TendonPos => "tendonpos",
            TendonVel => "tendonvel",
            ActuatorPos => "actuatorpos",
            ActuatorVel => "actuatorvel",
            ActuatorFrc => "actuatorfrc",
            JointActuatorFrc => "jointactuatorfrc",
            TendonActuatorFrc => "tendonactuatorfrc",
            BallQuat => "ballquat",
            BallAngVel => "ballangvel",
            JointLimitPos => "jointlimitpos",
            JointLimitVel => "jointlimitvel",
            JointLimitFrc => "jointlimitfrc",
            TendonLimitPos => "tendonlimitpos",
            TendonLimitVel => "tendonlimitvel",
            TendonLimitFrc => "tendonlimitfrc",
            FramePos => "framepos",
            FrameQuat => "framequat",
            FrameXAxis => "framexaxis",
            FrameYAxis => "frameyaxis",
            FrameZAxis => "framezaxis",
            FrameLinVel => "framelinvel",
            FrameAngVel => "frameangvel",
            FrameLinAcc => "framelinacc",
            FrameAngAcc => "frameangacc",
            SubtreeCom => "subtreecom",
            SubtreeLinVel => "subtreelinvel",
            SubtreeAngMom => "subtreeangmom",
            Clock => "clock",
        }
    }

    /// The type whose element is `keyword`.
    pub fn from_keyword(keyword: &str) -> Option<SensorType> {
        SensorType::ALL.iter().copied().find(|t| t.keyword() == keyword)
    }

    /// MuJoCo's `mjtSensor` code.
    pub fn code(self) -> i32 {
        self as i32
    }

    /// What the MJCF element names its object by.
    pub fn target(self) -> SensorTarget {
        use SensorType::*;
        match self {
            Touch | Accelerometer | Velocimeter | Gyro | Force | Torque | Magnetometer => SensorTarget::Site,
            JointPos | JointVel | JointActuatorFrc | BallQuat | BallAngVel | JointLimitPos | JointLimitVel | JointLimitFrc => {
                SensorTarget::Joint
            }
            TendonPos | TendonVel | TendonActuatorFrc | TendonLimitPos | TendonLimitVel | TendonLimitFrc => SensorTarget::Tendon,
            ActuatorPos | ActuatorVel | ActuatorFrc => SensorTarget::Actuator,
            SubtreeCom | SubtreeLinVel | SubtreeAngMom => SensorTarget::Body,
            FramePos | FrameQuat | FrameXAxis | FrameYAxis | FrameZAxis | FrameLinVel | FrameAngVel | FrameLinAcc | FrameAngAcc => {
                SensorTarget::Frame
            }
            Clock => SensorTarget::None,
        }
    }

    /// Number of `sensordata` values (MuJoCo's `sensor_dim`).
    pub fn dim(self) -> usize {
        use SensorType::*;
        match self {
            Touch | JointPos | JointVel | TendonPos | TendonVel | ActuatorPos | ActuatorVel | ActuatorFrc | JointActuatorFrc
            | TendonActuatorFrc | JointLimitPos | JointLimitVel | JointLimitFrc | TendonLimitPos | TendonLimitVel | TendonLimitFrc
            | Clock => 1,
            BallQuat | FrameQuat => 4,
            _ => 3,
        }
    }

    /// What the values are (MuJoCo's `sensor_datatype`): it decides how a cutoff applies.
    pub fn datatype(self) -> SensorDataType {
        use SensorType::*;
        match self {
            Touch => SensorDataType::Positive,
            FrameXAxis | FrameYAxis | FrameZAxis => SensorDataType::Axis,
            BallQuat | FrameQuat => SensorDataType::Quaternion,
            _ => SensorDataType::Real,
        }
    }

    /// The stage after which the values can be computed (MuJoCo's `sensor_needstage`).
    pub fn stage(self) -> SensorStage {
        use SensorType::*;
        match self {
            Magnetometer | JointPos | TendonPos | ActuatorPos | BallQuat | JointLimitPos | TendonLimitPos | FramePos | FrameQuat
            | FrameXAxis | FrameYAxis | FrameZAxis | SubtreeCom | Clock => SensorStage::Pos,
            Velocimeter | Gyro | JointVel | TendonVel | ActuatorVel | BallAngVel | JointLimitVel | TendonLimitVel | FrameLinVel
            | FrameAngVel | SubtreeLinVel | SubtreeAngMom => SensorStage::Vel,
            Touch | Accelerometer | Force | Torque | ActuatorFrc | JointActuatorFrc | TendonActuatorFrc | JointLimitFrc
            | TendonLimitFrc | FrameLinAcc | FrameAngAcc => SensorStage::Acc,
        }
    }

    /// Whether the type reads a joint's or tendon's limit row (so needs a limited one).
    pub fn reads_limit(self) -> bool {
        use SensorType::*;
        matches!(self, JointLimitPos | JointLimitVel | JointLimitFrc | TendonLimitPos | TendonLimitVel | TendonLimitFrc)
    }

    /// Whether MuJoCo takes a reference frame (`reftype`, `refname`) for this type.
    pub fn takes_reference(self) -> bool {
        use SensorType::*;
        matches!(self, FramePos | FrameQuat | FrameXAxis | FrameYAxis | FrameZAxis | FrameLinVel | FrameAngVel)
    }
}

/// What a sensor's values are (MuJoCo's `mjtDataType`, same codes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorDataType {
    /// Any real values: a cutoff clamps both sides.
    Real = 0,
    /// Non-negative values (touch): a cutoff clamps from above.
    Positive = 1,
    /// A unit 3-vector: never clamped.
    Axis = 2,
    /// A unit quaternion: never clamped.
    Quaternion = 3,
}

/// The stage a sensor's values need (MuJoCo's `mjtStage`, same codes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum SensorStage {
    Pos = 1,
    Vel = 2,
    Acc = 3,
}

/// The kind of object a sensor reads (MuJoCo's `mjtObj`, the kinds
/// sensors take in mxt); the discriminant is MuJoCo's code.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjType {
    /// No object (`mjOBJ_UNKNOWN`).
    #[default]
    Unknown = 0,
    /// A body's inertial frame (`objtype="body"`).
    Body = 1,
    /// A body's own frame (`objtype="xbody"`).
    XBody = 2,
    Joint = 3,
    Geom = 5,
    Site = 6,
    Tendon = 18,
    Actuator = 19,
}

impl ObjType {
    /// The frame objects of `objtype`/`reftype` (cameras are dropped by the reader, so not here).
    pub const FRAMES: [(&'static str, ObjType); 4] =
        [("body", ObjType::Body), ("xbody", ObjType::XBody), ("geom", ObjType::Geom), ("site", ObjType::Site)];

    /// The MJCF keyword of a frame object.
    pub fn keyword(self) -> &'static str {
        match self {
            ObjType::Unknown => "unknown",
            ObjType::Body => "body",
            ObjType::XBody => "xbody",
            ObjType::Joint => "joint",
            ObjType::Geom => "geom",
            ObjType::Site => "site",
            ObjType::Tendon => "tendon",
            ObjType::Actuator => "actuator",
        }
    }

    /// MuJoCo's `mjtObj` code.
    pub fn code(self) -> i32 {
        self as i32
    }
}

/// One `<sensor>` child. Its values go to `sensordata` at the stage its
/// type needs (docs/sim.md, "Sensors"). `user` data is not kept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    /// Empty when unnamed.
    pub name: String,
    pub kind: SensorType,
    /// What `objname` names (`Unknown` for `clock`).
    pub objtype: ObjType,
    pub objname: String,
    /// The reference frame of frame sensors (`Unknown`: the world).
    pub reftype: ObjType,
    pub refname: String,
    /// Stored only: MuJoCo does not add noise in its step either.
    pub noise: f64,
    /// Positive: values are clamped to `[-cutoff, cutoff]` (`[.., cutoff]`
    /// for touch); 0 = off. Quaternions and axes are never clamped.
    pub cutoff: f64,
}

impl Sensor {
    /// A sensor of `kind` on object `objname` of `objtype`, MuJoCo's defaults otherwise.
    pub fn new(kind: SensorType, objtype: ObjType, objname: impl Into<String>) -> Self {
        Self {
            name: String::new(),
            kind,
            objtype,
            objname: objname.into(),
            reftype: ObjType::Unknown,
            refname: String::new(),
            noise: 0.0,
            cutoff: 0.0,
        }
    }
}

/// One `<keyframe><key>`: a state to reset to. Each vector holds what the
/// file gives: empty or shorter than the model's size means the rest comes
/// from the model's defaults (`qpos0`, zeros, the mocap bodies' poses), as
/// MuJoCo fills it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    /// Empty when unnamed.
    pub name: String,
    pub time: f64,
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub act: Vec<f64>,
    pub ctrl: Vec<f64>,
    pub mpos: Vec<f64>,
    pub mquat: Vec<f64>,
}

impl Scene {
    /// An empty scene: the world body only, MuJoCo's default options.
    pub fn new(model: impl Into<String>) -> Self {
        Self {
            model: model.into(),
            compiler: CompilerSettings::default(),
            option: SimOptions::default(),
            size: SizeSettings::default(),
            bodies: vec![Body::world()],
            tendons: Vec::new(),
            equalities: Vec::new(),
            actuators: Vec::new(),
            excludes: Vec::new(),
            pairs: Vec::new(),
            sensors: Vec::new(),
            keyframes: Vec::new(),
            task: None,
        }
    }

    /// Index of the body called `name`.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// Appends `body` and returns its index. Keeps MuJoCo's depth-first order
    /// only if callers add each body right after its parent's subtree so far.
    pub fn push_body(&mut self, body: Body) -> usize {
        assert!(body.parent < self.bodies.len(), "parent must be added before its children");
        self.bodies.push(body);
        self.bodies.len() - 1
    }

    /// Children of body `i`, in order.
    pub fn children(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        self.bodies.iter().enumerate().skip(1).filter(move |(_, b)| b.parent == i).map(|(j, _)| j)
    }

    /// All joints in model order (MuJoCo's jnt order: body order, then declaration order).
    pub fn joints(&self) -> impl Iterator<Item = (usize, &Joint)> + '_ {
        self.bodies.iter().enumerate().flat_map(|(i, b)| b.joints.iter().map(move |j| (i, j)))
    }

    /// All geoms in model order with their body index.
    pub fn geoms(&self) -> impl Iterator<Item = (usize, &Geom)> + '_ {
        self.bodies.iter().enumerate().flat_map(|(i, b)| b.geoms.iter().map(move |g| (i, g)))
    }
}
