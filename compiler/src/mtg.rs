//! The morphology-task graph (MTG) schema of an environment: the graph the
//! policy reads instead of MJCF (the paper's MTG v1/v2; facts sections 7 and 14).
//!
//! An [`Mtg`] lists the nodes (agent bodies, then objects and goals), the
//! observation rows they expand to (one row per hinge/slide dof, so a
//! multi-dof body is several rows), the action mapping row <-> actuator, the
//! goal slots, and, per observation config of MxT-Bench, the exact column
//! layout. [`Mtg::observe`] builds an observation from simulator state with
//! nothing but the MTG. `docs/mtg.md` documents every field and column;
//! `docs/mtg.schema.json` is the JSON Schema of [`Mtg::to_json`].

pub mod ids;
pub mod layout;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::compiled::{self, Compiled};
use crate::error::{Error, Result};
use crate::scene::{GeomType, JointType, Quat, Scene, TrnType, Vec3};
use crate::task::Metric;
use mxt_math as math;

pub use ids::LimbClass;
pub use layout::{Feature, GoalEncoding};

/// Version of the MTG format; bumped on any change of meaning or shape.
/// `docs/mtg.schema.json` pins the same number.
pub const MTG_VERSION: u32 = 1;

/// Goal slots of the original's goal encoding (3 slots x 2 columns).
pub const GOAL_SLOTS: usize = 3;

/// Clip bounds of the original observer (facts 7.2); `vel` columns lie in `[-VEL_CLIP, VEL_CLIP]`.
pub const VEL_CLIP: f64 = 10.0;
const MASS_CLIP: f64 = 100.0;
const INERTIA_CLIP: f64 = 10.0;
/// Actuator strength scale of the `gear` feature.
const GEAR_SCALE: f64 = 0.01;

/// The morphology-task graph of one environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mtg {
    /// [`MTG_VERSION`].
    pub version: u32,
    /// The environment (the scene's model name).
    pub env: String,
    /// Task family, `null` for a scene without a task.
    pub task: Option<String>,
    /// Number of actuators (MuJoCo `nu`).
    pub action_dim: usize,
    /// MuJoCo `nq`, `nv` and `nbody` (world included) of the scene, so a
    /// consumer can check the state it is given.
    pub nq: usize,
    pub nv: usize,
    pub nbody: usize,
    /// Nodes: the agent root first, the rest of the agent in body order, then
    /// objects and goals in body order.
    pub nodes: Vec<Node>,
    /// Observation rows of all nodes, node-major (a node's rows are consecutive).
    pub rows: Vec<Row>,
    /// Goal slots (at most [`GOAL_SLOTS`]), from `scene.task.goals`.
    pub goals: Vec<GoalSlot>,
    /// For each action index (actuator), the row that carries it.
    pub action_rows: Vec<usize>,
    /// Per row: 1 when the row drives an actuator, else 0.
    pub action_mask: Vec<u8>,
    /// One layout per observation config of MxT-Bench.
    pub layouts: Vec<Layout>,
}

/// What a node is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeKind {
    /// A body of the agent (the root's subtree).
    Agent,
    /// A body outside the agent that has joints (touch ball, push box).
    Object,
    /// A goal marker: a jointless body that is mocap or a goal of the task.
    Goal,
}

/// One graph node: one scene body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Node {
    pub name: String,
    pub kind: NodeKind,
    /// The MJCF body name, or for a body without one its label from
    /// [`body_labels`] (always set by `build_mtg`; `null` is reserved for
    /// goals that are not bodies).
    pub body: Option<String>,
    /// MuJoCo body id (index in `Scene::bodies`).
    pub body_id: Option<usize>,
    /// Parent node: the parent body's node for agent bodies; for other nodes
    /// the root, except a height goal (metric `z`), whose parent is its first target.
    pub parent: Option<usize>,
    /// AMORPHEUS limb class; `null` when the id table does not know the name
    /// (its `id` columns are then zeros).
    pub limb_class: Option<LimbClass>,
    /// The body's joints in model order.
    pub joints: Vec<NodeJoint>,
    /// This node's rows (indices into `Mtg::rows`).
    pub rows: Vec<usize>,
    /// Actuators driving this node's joints.
    pub actuators: Vec<NodeActuator>,
    /// The body's first geom (compiled size), `null` when it has none.
    pub geom: Option<NodeGeom>,
    /// Compiled body mass (MuJoCo `body_mass`).
    pub mass: f64,
    /// Compiled principal inertia (MuJoCo `body_inertia`).
    pub inertia: Vec3,
}

/// A joint of a node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeJoint {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: JointType,
    /// MuJoCo `jnt_qposadr`, `jnt_dofadr`.
    pub qpos_adr: usize,
    pub dof_adr: usize,
    /// Range in radians (metres for slides) when limited, else `null`.
    pub range: Option<[f64; 2]>,
}

/// An actuator of a node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeActuator {
    /// MJCF actuator name.
    pub name: String,
    pub joint: String,
    /// Action index (MuJoCo ctrl index).
    pub action: usize,
    /// `gear[0]`.
    pub gear: f64,
}

/// The first geom of a node's body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeGeom {
    #[serde(rename = "type")]
    pub kind: GeomType,
    /// MuJoCo `geom_size` after `fromto` is resolved.
    pub size: Vec3,
}

/// One observation row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The node this row belongs to.
    pub node: usize,
    /// Index of this row's dof within its node (0, 1, 2); `null` for a row without a dof.
    pub dof: Option<usize>,
    /// The hinge or slide joint of this row, `null` for a row without a dof.
    pub joint: Option<String>,
    pub qpos_adr: Option<usize>,
    pub dof_adr: Option<usize>,
    /// Joint range when limited.
    pub range: Option<[f64; 2]>,
    /// Action index of the actuator on this row's joint.
    pub action: Option<usize>,
    /// Goal slots this row's node belongs to (as goal or as target).
    pub goal_slots: Vec<usize>,
    /// The row's state-independent columns.
    #[serde(rename = "static")]
    pub fixed: StaticFeatures,
}

/// Columns that do not depend on the state (docs/mtg.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StaticFeatures {
    pub id: [f64; 4],
    pub range: [f64; 2],
    pub shape: Vec3,
    pub mass: f64,
    pub inertia: Vec3,
    pub gear: f64,
    pub dof_index: [f64; 3],
    pub goal_onehot: [f64; 6],
}

/// One goal slot: the goal node and the nodes that must reach it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoalSlot {
    pub slot: usize,
    /// Goal node index.
    pub goal: usize,
    pub targets: Vec<usize>,
    /// `xy`: v1 columns hold (gx - rx, gy - ry); `z`: (gz - rz, 0).
    pub metric: Metric,
}

/// The column layout of one observation config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// The config name of MxT-Bench (`mtg_v2_base_m`, ...).
    pub config: String,
    pub goal_encoding: GoalEncoding,
    /// The rows of this observation, in order (indices into `Mtg::rows`).
    pub rows: Vec<usize>,
    pub row_count: usize,
    /// Columns per row (the original's F).
    pub width: usize,
    /// `row_count * width`: the flat, row-major observation length.
    pub obs_size: usize,
    pub columns: Vec<Column>,
}

/// A named column range of a row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Column {
    pub feature: Feature,
    pub start: usize,
    pub len: usize,
}

/// Builds the MTG of `scene` (compiling it for mass, inertia and geom sizes).
pub fn build_mtg(scene: &Scene) -> Result<Mtg> {
    let compiled = compiled::compile(scene)?;
    build_mtg_compiled(scene, &compiled)
}

/// [`build_mtg`] with the compiled quantities already at hand.
pub fn build_mtg_compiled(scene: &Scene, compiled: &Compiled) -> Result<Mtg> {
    Builder::new(scene, compiled)?.build()
}

impl Mtg {
    /// Pretty JSON with a trailing newline; same MTG, same bytes.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("an MTG always serialises");
        s.push('\n');
        s
    }

    /// Parses [`Mtg::to_json`] output, checking the version.
    pub fn from_json(text: &str, file: &str) -> Result<Mtg> {
        let mtg: Mtg = serde_json::from_str(text).map_err(|e| Error::data(file, format!("line {}", e.line()), e.to_string()))?;
        if mtg.version != MTG_VERSION {
            return Err(Error::data(file, "version", format!("MTG version {} is not the supported version {MTG_VERSION}", mtg.version)));
        }
        Ok(mtg)
    }

    /// The layout of observation config `config`.
    pub fn layout(&self, config: &str) -> Result<&Layout> {
        self.layouts.iter().find(|l| l.config == config).ok_or_else(|| {
            let known: Vec<&str> = self.layouts.iter().map(|l| l.config.as_str()).collect();
            Error::invalid(format!("MTG of {}", self.env), format!("unknown observation config '{config}'; known: {}", known.join(", ")))
        })
    }

    /// The flat observation of `config` (row-major, `obs_size` long) from
    /// simulator state, following docs/mtg.md column by column.
    pub fn observe(&self, config: &str, state: &State<'_>) -> Result<Vec<f64>> {
        let layout = self.layout(config)?;
        let ctx = || format!("MTG of {}: state", self.env);
        if state.bodies.len() != self.nbody || state.qpos.len() != self.nq || state.qvel.len() != self.nv {
            return Err(Error::invalid(
                ctx(),
                format!(
                    "expected {} bodies, nq {}, nv {}; got {}, {}, {}",
                    self.nbody,
                    self.nq,
                    self.nv,
                    state.bodies.len(),
                    state.qpos.len(),
                    state.qvel.len()
                ),
            ));
        }
        let body_of = |node: usize| -> Result<&BodyState> {
            let id = self.nodes[node].body_id.ok_or_else(|| Error::invalid(ctx(), format!("node {node} has no body")))?;
            Ok(&state.bodies[id])
        };
        let root = body_of(0)?;
        let mut obs = Vec::with_capacity(layout.obs_size);
        for &r in &layout.rows {
            let row = &self.rows[r];
            let node = &self.nodes[row.node];
            let b = body_of(row.node)?;
            let parent = match node.parent {
                Some(p) => Some(body_of(p)?),
                None => None,
            };
            for col in &layout.columns {
                match col.feature {
                    Feature::Id => obs.extend(row.fixed.id),
                    Feature::Rp => obs.extend(parent.map_or([0.0; 3], |p| math::sub(b.xipos, p.xipos))),
                    Feature::Pos => obs.extend(math::sub(b.xipos, root.xipos)),
                    Feature::Vel => obs.extend(b.linvel.map(|v| v.clamp(-VEL_CLIP, VEL_CLIP))),
                    Feature::Ang => obs.extend(b.angvel),
                    Feature::Rr => {
                        let q = parent.map_or(b.xquat, |p| math::mul_quat(b.xquat, math::quat_conj(p.xquat)));
                        obs.extend(exp_map(q));
                    }
                    Feature::Rot => obs.extend(exp_map(b.xquat)),
                    Feature::Angle => obs.push(angle_feature(row, state.qpos)),
                    Feature::Range => obs.extend(row.fixed.range),
                    Feature::Jv => obs.push(row.dof_adr.map_or(0.0, |d| state.qvel[d])),
                    Feature::Shape => obs.extend(row.fixed.shape),
                    Feature::Mass => obs.push(row.fixed.mass),
                    Feature::Inertia => obs.extend(row.fixed.inertia),
                    Feature::Gear => obs.push(row.fixed.gear),
                    Feature::DofIndex => obs.extend(row.fixed.dof_index),
                    Feature::GoalOnehot => obs.extend(row.fixed.goal_onehot),
                    Feature::GoalRel => {
                        let mut cols = [0.0; 2 * GOAL_SLOTS];
                        for g in &self.goals {
                            if g.targets.contains(&row.node) {
                                let d = math::sub(body_of(g.goal)?.xipos, root.xipos);
                                let pair = match g.metric {
                                    Metric::Xy => [d[0], d[1]],
                                    Metric::Z => [d[2], 0.0],
                                };
                                cols[2 * g.slot..2 * g.slot + 2].copy_from_slice(&pair);
                            }
                        }
                        obs.extend(cols);
                    }
                }
            }
        }
        debug_assert_eq!(obs.len(), layout.obs_size);
        Ok(obs)
    }
}

/// The kinematic state of one body, as MuJoCo computes it after `mj_forward`
/// (or `mj_kinematics` + `mj_comPos` + velocities).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyState {
    /// `xipos`: the body's centre of mass in world coordinates.
    pub xipos: Vec3,
    /// `xquat`: the body frame's orientation.
    pub xquat: Quat,
    /// Linear velocity of the centre of mass, world frame
    /// (`mj_objectVelocity(mjOBJ_BODY, flg_local=0)[3..6]`).
    pub linvel: Vec3,
    /// Angular velocity, world frame (`mj_objectVelocity(mjOBJ_BODY, flg_local=0)[0..3]`).
    pub angvel: Vec3,
}

/// Simulator state an observation is built from.
#[derive(Clone, Copy, Debug)]
pub struct State<'a> {
    /// Per MuJoCo body id (world first), `nbody` long.
    pub bodies: &'a [BodyState],
    pub qpos: &'a [f64],
    pub qvel: &'a [f64],
}

/// Exp-map (axis * angle) of a rotation, angle in [0, pi] (the original's
/// fold of angles above pi to the other hemisphere gives the same vector).
pub fn exp_map(q: Quat) -> Vec3 {
    let q = math::quat_normalize(q);
    let q = if q[0] < 0.0 { q.map(|x| -x) } else { q };
    let s = (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if s < 1e-12 {
        return [0.0; 3];
    }
    let angle = 2.0 * s.atan2(q[0]);
    [q[1] / s * angle, q[2] / s * angle, q[3] / s * angle]
}

fn angle_feature(row: &Row, qpos: &[f64]) -> f64 {
    let Some(adr) = row.qpos_adr else { return 0.0 };
    let q = qpos[adr];
    match row.range {
        Some([lo, hi]) if hi > lo => (q - lo) / (hi - lo),
        Some(_) => 0.5,
        None => {
            let wrapped = (q + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI);
            wrapped / (2.0 * std::f64::consts::PI)
        }
    }
}

/// The static `range` columns: (pi + [lo, hi]) / (2 pi), the original's
/// (180 + [min, max]) / 360 in radians; unlimited -> the full turn (0, 1).
fn range_feature(row_range: Option<[f64; 2]>, has_dof: bool) -> [f64; 2] {
    use std::f64::consts::PI;
    if !has_dof {
        return [0.0, 0.0];
    }
    match row_range {
        Some([lo, hi]) => [(PI + lo) / (2.0 * PI), (PI + hi) / (2.0 * PI)],
        None => [0.0, 1.0],
    }
}

/// The `shape` columns of a geom (facts 7.2): capsule (r, r, full length),
/// sphere (r, r, r), box half-sizes; cylinder (r, r, length), ellipsoid radii.
fn shape_feature(geom: Option<&NodeGeom>) -> Vec3 {
    let Some(g) = geom else { return [0.0; 3] };
    let s = g.size;
    match g.kind {
        GeomType::Sphere => [s[0]; 3],
        GeomType::Capsule => [s[0], s[0], 2.0 * s[1] + 2.0 * s[0]],
        GeomType::Cylinder => [s[0], s[0], 2.0 * s[1]],
        GeomType::Box | GeomType::Ellipsoid => s,
        GeomType::Plane => [0.0; 3],
    }
}

struct Builder<'a> {
    scene: &'a Scene,
    compiled: &'a Compiled,
    /// Per scene body: qpos/dof address of each joint.
    jnt_adr: Vec<Vec<(usize, usize)>>,
    nq: usize,
    nv: usize,
    root: usize,
}

impl<'a> Builder<'a> {
    fn new(scene: &'a Scene, compiled: &'a Compiled) -> Result<Self> {
        let ctx = format!("MTG of {}", scene.model);
        if scene.bodies.len() < 2 {
            return Err(Error::invalid(ctx, "the scene has no body besides the world"));
        }
        if compiled.bodies.len() != scene.bodies.len() || compiled.geoms.len() != scene.bodies.len() {
            return Err(Error::invalid(ctx, "compiled quantities do not match the scene's bodies"));
        }
        let (mut nq, mut nv) = (0, 0);
        let mut jnt_adr = Vec::with_capacity(scene.bodies.len());
        for b in &scene.bodies {
            let mut v = Vec::with_capacity(b.joints.len());
            for j in &b.joints {
                v.push((nq, nv));
                nq += j.kind.nq();
                nv += j.kind.nv();
            }
            jnt_adr.push(v);
        }
        let root = match &scene.task {
            Some(task) => scene
                .body_index(&task.root)
                .filter(|&i| i != 0)
                .ok_or_else(|| Error::invalid(format!("{ctx}: task"), format!("root body '{}' is not a body of the scene", task.root)))?,
            None => 1,
        };
        Ok(Self { scene, compiled, jnt_adr, nq, nv, root })
    }

    fn ctx(&self) -> String {
        format!("MTG of {}", self.scene.model)
    }

    /// Whether body `i` is in the root's subtree (parents precede children).
    fn in_agent(&self, mut i: usize) -> bool {
        while i != 0 {
            if i == self.root {
                return true;
            }
            i = self.scene.bodies[i].parent;
        }
        false
    }

    fn depth_in_agent(&self, mut i: usize) -> usize {
        let mut d = 0;
        while i != self.root && i != 0 {
            i = self.scene.bodies[i].parent;
            d += 1;
        }
        d
    }

    fn build(self) -> Result<Mtg> {
        let scene = self.scene;
        let task = scene.task.as_ref();
        let goal_bodies: Vec<&str> = task.map(|t| t.goals.iter().map(|g| g.body.as_str()).collect()).unwrap_or_default();

        // Node bodies: agent subtree first, then every other body that can
        // move or that marks a goal; static scenery (a ground body) is no node.
        let agent: Vec<usize> = (1..scene.bodies.len()).filter(|&i| self.in_agent(i)).collect();
        let mut others = Vec::new();
        for i in 1..scene.bodies.len() {
            if self.in_agent(i) {
                continue;
            }
            let b = &scene.bodies[i];
            let kind = if !b.joints.is_empty() {
                NodeKind::Object
            } else if b.mocap || goal_bodies.contains(&b.name.as_str()) {
                NodeKind::Goal
            } else {
                continue;
            };
            others.push((i, kind));
        }
        let node_bodies: Vec<(usize, NodeKind)> = agent.iter().map(|&i| (i, NodeKind::Agent)).chain(others).collect();
        let node_of_body: BTreeMap<usize, usize> = node_bodies.iter().enumerate().map(|(n, &(b, _))| (b, n)).collect();

        // Goal slots.
        let mut goals = Vec::new();
        if let Some(task) = task {
            if task.goals.len() > GOAL_SLOTS {
                return Err(Error::invalid(
                    format!("{}: task", self.ctx()),
                    format!("{} goals; the MTG has {GOAL_SLOTS} goal slots", task.goals.len()),
                ));
            }
            for (slot, g) in task.goals.iter().enumerate() {
                let field = format!("{}: task.goals[{slot}]", self.ctx());
                let node_named = |name: &str, what: &str| -> Result<usize> {
                    scene
                        .body_index(name)
                        .and_then(|b| node_of_body.get(&b).copied())
                        .ok_or_else(|| Error::invalid(field.clone(), format!("{what} '{name}' is not a body of the scene")))
                };
                let goal = node_named(&g.body, "goal body")?;
                if node_bodies[goal].1 == NodeKind::Agent {
                    return Err(Error::invalid(field, format!("goal body '{}' is part of the agent", g.body)));
                }
                let targets = g.targets.iter().map(|t| node_named(t, "target")).collect::<Result<Vec<_>>>()?;
                goals.push(GoalSlot { slot, goal, targets, metric: g.metric });
            }
        }

        // Actuators by the joint whose row carries their action: a joint
        // transmission's joint, a tendon's first joint.
        let mut actuator_of_joint: BTreeMap<&str, usize> = BTreeMap::new();
        let mut row_joint: Vec<&str> = Vec::with_capacity(scene.actuators.len());
        for (a, act) in scene.actuators.iter().enumerate() {
            let joint = match act.trntype {
                TrnType::Joint => act.joint.as_str(),
                TrnType::Tendon => {
                    scene.tendons.iter().find(|t| t.name == act.joint).and_then(|t| t.joints.first()).map(|j| j.joint.as_str()).ok_or_else(
                        || Error::invalid(format!("{}: actuator '{}'", self.ctx(), act.name), format!("unknown tendon '{}'", act.joint)),
                    )?
                }
            };
            row_joint.push(joint);
            if let Some(prev) = actuator_of_joint.insert(joint, a) {
                return Err(Error::invalid(
                    format!("{}: actuator '{}'", self.ctx(), act.name),
                    format!(
                        "joint '{}' is already driven by actuator '{}'; an MTG row carries one action",
                        joint, scene.actuators[prev].name
                    ),
                ));
            }
        }

        let labels = body_labels(scene);
        let mut nodes = Vec::with_capacity(node_bodies.len());
        let mut rows: Vec<Row> = Vec::new();
        for (n, &(bi, kind)) in node_bodies.iter().enumerate() {
            let body = &scene.bodies[bi];
            let bctx = || format!("{}: body '{}'", self.ctx(), labels[bi]);
            let parent = if n == 0 {
                None
            } else if kind == NodeKind::Agent {
                node_of_body.get(&body.parent).copied()
            } else {
                let z_goal = goals.iter().find(|g| g.goal == n && g.metric == Metric::Z).and_then(|g| g.targets.first().copied());
                Some(z_goal.or_else(|| node_of_body.get(&body.parent).copied()).unwrap_or(0))
            };
            let place = (kind == NodeKind::Agent)
                .then(|| ids::TreePlace { depth: self.depth_in_agent(bi), leaf: scene.children(bi).next().is_none() });
            let limb_class = if kind == NodeKind::Agent { ids::limb_class(&body.name, place) } else { Some(LimbClass::Zeros) };

            let mut joints = Vec::new();
            let mut dof_joints = Vec::new();
            for (ji, j) in body.joints.iter().enumerate() {
                let (qpos_adr, dof_adr) = self.jnt_adr[bi][ji];
                let range = j.limited.then_some(j.range);
                joints.push(NodeJoint { name: j.name.clone(), kind: j.kind, qpos_adr, dof_adr, range });
                match j.kind {
                    JointType::Hinge | JointType::Slide => dof_joints.push(ji),
                    JointType::Free if bi == self.root || kind != NodeKind::Agent => {}
                    JointType::Free => {
                        return Err(Error::invalid(
                            bctx(),
                            format!("free joint '{}' below the agent root; the MTG has no row for it", j.name),
                        ))
                    }
                    JointType::Ball => {
                        return Err(Error::invalid(
                            bctx(),
                            format!("ball joint '{}': MTG rows are per hinge/slide dof; write it as three hinges", j.name),
                        ))
                    }
                }
            }
            if dof_joints.len() > 3 {
                return Err(Error::invalid(
                    bctx(),
                    format!("{} hinge/slide joints on one body; the dof-index one-hot has 3 columns", dof_joints.len()),
                ));
            }

            let geom =
                body.geoms.first().map(|g| NodeGeom { kind: g.kind, size: self.compiled.geoms[bi].first().map_or(g.size, |cg| cg.size) });
            let cb = &self.compiled.bodies[bi];
            let mut node = Node {
                name: labels[bi].clone(),
                kind,
                body: Some(labels[bi].clone()),
                body_id: Some(bi),
                parent,
                limb_class,
                joints,
                rows: Vec::new(),
                actuators: Vec::new(),
                geom,
                mass: cb.mass,
                inertia: cb.inertia,
            };
            let goal_slots: Vec<usize> = goals.iter().filter(|g| g.goal == n || g.targets.contains(&n)).map(|g| g.slot).collect();
            let mut goal_onehot = [0.0; 2 * GOAL_SLOTS];
            for &s in &goal_slots {
                goal_onehot[2 * s] = 1.0;
                goal_onehot[2 * s + 1] = 1.0;
            }
            let fixed_base = StaticFeatures {
                id: limb_class.map_or([0.0; 4], |c| c.one_hot()),
                range: [0.0; 2],
                shape: shape_feature(node.geom.as_ref()),
                mass: node.mass.clamp(0.0, MASS_CLIP),
                inertia: node.inertia.map(|x| x.clamp(0.0, INERTIA_CLIP)),
                gear: 0.0,
                dof_index: [0.0; 3],
                goal_onehot,
            };
            let mut push_row = |row: Row, node: &mut Node| {
                node.rows.push(rows.len());
                rows.push(row);
            };
            if dof_joints.is_empty() {
                let row = Row {
                    node: n,
                    dof: None,
                    joint: None,
                    qpos_adr: None,
                    dof_adr: None,
                    range: None,
                    action: None,
                    goal_slots: goal_slots.clone(),
                    fixed: fixed_base.clone(),
                };
                push_row(row, &mut node);
            }
            for (k, &ji) in dof_joints.iter().enumerate() {
                let j = &body.joints[ji];
                let nj = &node.joints[ji];
                let action = actuator_of_joint.get(j.name.as_str()).copied();
                let mut fixed = fixed_base.clone();
                fixed.range = range_feature(nj.range, true);
                fixed.dof_index[k] = 1.0;
                if let Some(a) = action {
                    let act = &scene.actuators[a];
                    fixed.gear = act.gear[0] * GEAR_SCALE;
                    node.actuators.push(NodeActuator { name: act.name.clone(), joint: j.name.clone(), action: a, gear: act.gear[0] });
                }
                let row = Row {
                    node: n,
                    dof: Some(k),
                    joint: Some(j.name.clone()),
                    qpos_adr: Some(nj.qpos_adr),
                    dof_adr: Some(nj.dof_adr),
                    range: nj.range,
                    action,
                    goal_slots: goal_slots.clone(),
                    fixed,
                };
                push_row(row, &mut node);
            }
            nodes.push(node);
        }

        // Every actuator must land on a row.
        let mut action_rows = vec![usize::MAX; scene.actuators.len()];
        for (r, row) in rows.iter().enumerate() {
            if let Some(a) = row.action {
                action_rows[a] = r;
            }
        }
        if let Some(a) = action_rows.iter().position(|&r| r == usize::MAX) {
            let act = &scene.actuators[a];
            return Err(Error::invalid(
                format!("{}: actuator '{}'", self.ctx(), act.name),
                format!("joint '{}' is not a hinge or slide joint of a graph node", row_joint[a]),
            ));
        }
        let action_mask = rows.iter().map(|r| u8::from(r.action.is_some())).collect();

        let goal_nodes: Vec<usize> = goals.iter().map(|g| g.goal).collect();
        let layouts = layout::CONFIGS
            .iter()
            .map(|c| {
                let rows_of: Vec<usize> = match c.goal {
                    GoalEncoding::V1 => (0..rows.len()).filter(|&r| !goal_nodes.contains(&rows[r].node)).collect(),
                    GoalEncoding::None | GoalEncoding::V2 => (0..rows.len()).collect(),
                };
                let mut start = 0;
                let columns = c
                    .features()
                    .into_iter()
                    .map(|feature| {
                        let col = Column { feature, start, len: feature.width() };
                        start += col.len;
                        col
                    })
                    .collect();
                Layout {
                    config: c.name.to_string(),
                    goal_encoding: c.goal,
                    row_count: rows_of.len(),
                    width: start,
                    obs_size: rows_of.len() * start,
                    rows: rows_of,
                    columns,
                }
            })
            .collect();

        let mtg = Mtg {
            version: MTG_VERSION,
            env: scene.model.clone(),
            task: task.map(|t| t.family.clone()),
            action_dim: scene.actuators.len(),
            nq: self.nq,
            nv: self.nv,
            nbody: scene.bodies.len(),
            nodes,
            rows,
            goals,
            action_rows,
            action_mask,
            layouts,
        };
        check_finite(&mtg)?;
        Ok(mtg)
    }
}

/// JSON has no NaN or infinity; a non-finite number means a broken scene.
fn check_finite(mtg: &Mtg) -> Result<()> {
    for n in &mtg.nodes {
        let mut vals = vec![n.mass];
        vals.extend(n.inertia);
        if let Some(g) = &n.geom {
            vals.extend(g.size);
        }
        for j in &n.joints {
            vals.extend(j.range.into_iter().flatten());
        }
        vals.extend(n.actuators.iter().map(|a| a.gear));
        if vals.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(format!("MTG of {}: body '{}'", mtg.env, n.name), "non-finite mass, inertia, size, range or gear"));
        }
    }
    Ok(())
}

/// A stable label per body of `scene` (MTG node names): the body's name,
/// or for an unnamed body `PARENT/K`, with PARENT its parent's label and K
/// its place among the parent's children (from 0), e.g. `front_left_leg/0`
/// (`world/2` for the world's third child). A label that another body's
/// name already takes gets `#ID` (the body id) appended. Renaming or adding
/// bodies elsewhere in the tree leaves the labels of a subtree unchanged.
pub fn body_labels(scene: &Scene) -> Vec<String> {
    let taken: std::collections::HashSet<&str> = scene.bodies.iter().map(|b| b.name.as_str()).filter(|n| !n.is_empty()).collect();
    let mut labels: Vec<String> = Vec::with_capacity(scene.bodies.len());
    let mut children = vec![0usize; scene.bodies.len()];
    for (i, b) in scene.bodies.iter().enumerate() {
        let label = if i == 0 {
            if b.name.is_empty() {
                "world".to_string()
            } else {
                b.name.clone()
            }
        } else {
            let k = children[b.parent];
            children[b.parent] += 1;
            if !b.name.is_empty() {
                b.name.clone()
            } else {
                let l = format!("{}/{k}", labels[b.parent]);
                if taken.contains(l.as_str()) {
                    format!("{l}#{i}")
                } else {
                    l
                }
            }
        };
        labels.push(label);
    }
    labels
}
