//! `Model`: the static part of a simulation, as MuJoCo's `mjModel` — flat
//! arrays indexed by body, joint, dof, geom, site and actuator id, with the
//! same names and layouts (3 numbers per position, 4 per quaternion, 10 per
//! actuator parameter vector, ...).

use mxt_scene::compiled::{self, Compiled};
use mxt_scene::scene::{
    self, BiasType, DynType, EqualityKind, GainType, GeomType, Integrator, JointType, ObjType, Scene, SensorDataType, SensorStage,
    SensorTarget, SensorType,
};
use mxt_scene::{Error, Result};

/// MuJoCo's disable bits (`mjtDisableBit`), same values.
pub mod disable {
    pub const CONSTRAINT: u32 = 1 << 0;
    pub const EQUALITY: u32 = 1 << 1;
    pub const FRICTIONLOSS: u32 = 1 << 2;
    pub const LIMIT: u32 = 1 << 3;
    pub const CONTACT: u32 = 1 << 4;
    pub const SPRING: u32 = 1 << 5;
    pub const DAMPER: u32 = 1 << 6;
    pub const GRAVITY: u32 = 1 << 7;
    pub const CLAMPCTRL: u32 = 1 << 8;
    pub const WARMSTART: u32 = 1 << 9;
    pub const FILTERPARENT: u32 = 1 << 10;
    pub const ACTUATION: u32 = 1 << 11;
    pub const REFSAFE: u32 = 1 << 12;
    pub const SENSOR: u32 = 1 << 13;
    pub const MIDPHASE: u32 = 1 << 14;
    pub const EULERDAMP: u32 = 1 << 15;
    pub const AUTORESET: u32 = 1 << 16;
    pub const NATIVECCD: u32 = 1 << 17;
    pub const ISLAND: u32 = 1 << 18;
    pub const MULTICCD: u32 = 1 << 19;
}

/// MuJoCo's enable bits (`mjtEnableBit`) that mxt reads.
pub mod enable {
    pub const OVERRIDE: u32 = 1 << 0;
    pub const ENERGY: u32 = 1 << 1;
    pub const FWDINV: u32 = 1 << 2;
    pub const INVDISCRETE: u32 = 1 << 3;
}

/// Actuator transmission type (`mjtTrn`): joints and tendons so far.
pub use mxt_scene::scene::TrnType;

/// `mjOption`: the options the smooth dynamics read, plus those the
/// constraint stages will read.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    pub timestep: f64,
    pub gravity: [f64; 3],
    pub wind: [f64; 3],
    pub magnetic: [f64; 3],
    pub density: f64,
    pub viscosity: f64,
    pub impratio: f64,
    pub tolerance: f64,
    pub integrator: Integrator,
    pub cone: scene::Cone,
    pub solver: scene::Solver,
    pub iterations: u32,
    pub ls_iterations: u32,
    /// Line-search tolerance of Newton and CG (relative to `tolerance`).
    pub ls_tolerance: f64,
    /// Iterations of MuJoCo's noslip post-pass (read; mxt runs no noslip pass, see docs/solver.md).
    pub noslip_iterations: u32,
    pub noslip_tolerance: f64,
    /// Contact parameters of the `override` flag (`o_margin`, `o_solref`, `o_solimp`, `o_friction`).
    pub o_margin: f64,
    pub o_solref: [f64; 2],
    pub o_solimp: [f64; 5],
    pub o_friction: [f64; 5],
    /// `mjtDisableBit` flags.
    pub disableflags: u32,
    /// `mjtEnableBit` flags.
    pub enableflags: u32,
}

impl Default for Options {
    /// The options of a default `<option>`.
    fn default() -> Self {
        options(&scene::SimOptions::default())
    }
}

/// The static model. Field names and layouts are MuJoCo's; ids that MuJoCo
/// marks absent with -1 are `i32` here too.
///
/// The per-step stages read these arrays and nothing else, so editing a
/// field (`geom_friction`, `body_mass`, `opt.timestep`, ...) takes effect at
/// the next step; quantities MuJoCo derives once (`body_subtreemass`,
/// `geom_rbound`, `*_invweight0`) follow only after [`crate::setconst`], as
/// after `mj_setConst`. See docs/sim.md, "Editing a Model".
#[derive(Clone, Debug, Default)]
pub struct Model {
    /// Model name (`<mujoco model=...>`), used in error messages.
    pub name: String,
    pub nq: usize,
    pub nv: usize,
    pub nu: usize,
    pub nbody: usize,
    pub njnt: usize,
    pub ngeom: usize,
    pub nsite: usize,
    pub nmocap: usize,
    /// Non-zeros of the tree-sparse inertia (`qM`, `qLD`, `qH`).
    pub nM: usize,
    /// Kinematic trees: the sets of dofs joined by `dof_parentid` (a free
    /// body with its descendants), each a contiguous range of dofs; `qM` is
    /// block-diagonal over them. (Bodies out of depth-first order, possible
    /// only in a Scene built by hand, give one tree of every dof.)
    pub ntree: usize,
    pub tree_dofadr: Vec<usize>,
    pub tree_dofnum: Vec<usize>,
    pub dof_treeid: Vec<usize>,
    pub opt: Options,

    pub body_parentid: Vec<usize>,
    pub body_rootid: Vec<usize>,
    pub body_weldid: Vec<usize>,
    pub body_mocapid: Vec<i32>,
    pub body_jntnum: Vec<usize>,
    pub body_jntadr: Vec<i32>,
    pub body_dofnum: Vec<usize>,
    pub body_dofadr: Vec<i32>,
    pub body_geomnum: Vec<usize>,
    pub body_geomadr: Vec<i32>,
    pub body_pos: Vec<f64>,
    pub body_quat: Vec<f64>,
    pub body_ipos: Vec<f64>,
    pub body_iquat: Vec<f64>,
    pub body_mass: Vec<f64>,
    pub body_subtreemass: Vec<f64>,
    pub body_inertia: Vec<f64>,
    /// Mean inverse translational and rotational inertia of each body's
    /// centre of mass at qpos0 (2 per body, MuJoCo's `mj_setConst`).
    pub body_invweight0: Vec<f64>,

    pub jnt_type: Vec<JointType>,
    pub jnt_qposadr: Vec<usize>,
    pub jnt_dofadr: Vec<usize>,
    pub jnt_bodyid: Vec<usize>,
    pub jnt_pos: Vec<f64>,
    pub jnt_axis: Vec<f64>,
    pub jnt_stiffness: Vec<f64>,
    pub jnt_range: Vec<f64>,
    pub jnt_limited: Vec<bool>,
    pub jnt_margin: Vec<f64>,
    pub jnt_solref: Vec<f64>,
    pub jnt_solimp: Vec<f64>,

    pub dof_bodyid: Vec<usize>,
    pub dof_jntid: Vec<usize>,
    pub dof_parentid: Vec<i32>,
    /// Address of dof i's diagonal in the tree-sparse `qM`; row i holds
    /// M(i,i), M(i,parent(i)), M(i,parent(parent(i))), ... (MuJoCo's classic layout).
    pub dof_Madr: Vec<usize>,
    pub dof_armature: Vec<f64>,
    pub dof_damping: Vec<f64>,
    pub dof_frictionloss: Vec<f64>,
    /// Friction-loss `solref` (2 per dof, the joint's `solreffriction`).
    pub dof_solref: Vec<f64>,
    /// Friction-loss `solimp` (5 per dof, the joint's `solimpfriction`).
    pub dof_solimp: Vec<f64>,
    /// Inverse inertia of each dof at qpos0 (MuJoCo's `mj_setConst`), used by
    /// the constraint rows' diagonal approximation.
    pub dof_invweight0: Vec<f64>,

    pub geom_type: Vec<GeomType>,
    pub geom_bodyid: Vec<usize>,
    pub geom_pos: Vec<f64>,
    pub geom_quat: Vec<f64>,
    pub geom_size: Vec<f64>,
    pub geom_contype: Vec<u32>,
    pub geom_conaffinity: Vec<u32>,
    pub geom_condim: Vec<u32>,
    pub geom_friction: Vec<f64>,
    pub geom_solref: Vec<f64>,
    pub geom_solimp: Vec<f64>,
    pub geom_margin: Vec<f64>,
    pub geom_gap: Vec<f64>,
    pub geom_priority: Vec<i32>,
    pub geom_solmix: Vec<f64>,
    /// Radius of each geom's bounding sphere (0 for planes), from its type
    /// and size (MuJoCo's `geom_rbound`, recomputed by [`crate::setconst`]).
    pub geom_rbound: Vec<f64>,

    /// Explicit `<contact><pair>`s (MuJoCo's `pair_*`): geoms, condim and
    /// the contact parameters, which replace the mixed geom attributes.
    pub npair: usize,
    pub pair_geom1: Vec<usize>,
    pub pair_geom2: Vec<usize>,
    pub pair_dim: Vec<u32>,
    /// 5 per pair: sliding (2), torsional, rolling (2).
    pub pair_friction: Vec<f64>,
    pub pair_solref: Vec<f64>,
    pub pair_solreffriction: Vec<f64>,
    pub pair_solimp: Vec<f64>,
    pub pair_margin: Vec<f64>,
    pub pair_gap: Vec<f64>,
    /// `<contact><exclude>` body pairs, MuJoCo's `(body1 << 16) + body2`.
    pub nexclude: usize,
    pub exclude_signature: Vec<i32>,

    pub site_bodyid: Vec<usize>,
    pub site_type: Vec<GeomType>,
    /// The site's size after `fromto` (3 per site): the zone of a touch sensor.
    pub site_size: Vec<f64>,
    pub site_pos: Vec<f64>,
    pub site_quat: Vec<f64>,

    /// Fixed tendons (MuJoCo's `tendon_*`, `wrap_*`): tendon `t`'s terms
    /// are wraps `tendon_adr[t] .. + tendon_num[t]`, each a joint
    /// (`wrap_objid`) and its coefficient (`wrap_prm`).
    pub ntendon: usize,
    pub nwrap: usize,
    pub tendon_adr: Vec<usize>,
    pub tendon_num: Vec<usize>,
    pub wrap_objid: Vec<usize>,
    pub wrap_prm: Vec<f64>,
    pub tendon_limited: Vec<bool>,
    pub tendon_range: Vec<f64>,
    pub tendon_margin: Vec<f64>,
    pub tendon_stiffness: Vec<f64>,
    pub tendon_damping: Vec<f64>,
    pub tendon_frictionloss: Vec<f64>,
    /// The spring's slack interval (2 per tendon); `[-1, -1]` in the scene
    /// becomes the length at `qpos_spring` ([`crate::setconst`]).
    pub tendon_lengthspring: Vec<f64>,
    /// Length at `qpos0` ([`crate::setconst`]).
    pub tendon_length0: Vec<f64>,
    /// `J M^-1 J'` at `qpos0`: the diagonal approximation of the tendon's rows ([`crate::setconst`]).
    pub tendon_invweight0: Vec<f64>,
    pub tendon_solref_lim: Vec<f64>,
    pub tendon_solimp_lim: Vec<f64>,
    pub tendon_solref_fri: Vec<f64>,
    pub tendon_solimp_fri: Vec<f64>,
    /// The sparsity of `Data::ten_J`, fixed when the model compiles as in
    /// MuJoCo 4: tendon `t`'s row holds its joints' dofs, ascending, at
    /// `ten_J_rowadr[t] .. + ten_J_rownnz[t]` of `ten_J_colind` (`nJten`
    /// in all). They are also the columns of its constraint rows and of a
    /// tendon actuator's moment.
    pub nJten: usize,
    pub ten_J_rownnz: Vec<usize>,
    pub ten_J_rowadr: Vec<usize>,
    pub ten_J_colind: Vec<usize>,
    /// The scene's `springlength` per tendon, kept so that
    /// [`crate::setconst`] can recompute the automatic ones.
    pub tendon_springlength_spec: Vec<f64>,

    /// Equality constraints (MuJoCo's `eq_*`): joint and tendon couplings,
    /// `eq_obj2id` -1 without a second object; `eq_data` holds the 5
    /// polynomial coefficients (MuJoCo's 12 numbers per constraint).
    pub neq: usize,
    pub eq_type: Vec<EqualityKind>,
    pub eq_obj1id: Vec<usize>,
    pub eq_obj2id: Vec<i32>,
    pub eq_active0: Vec<bool>,
    pub eq_solref: Vec<f64>,
    pub eq_solimp: Vec<f64>,
    pub eq_data: Vec<f64>,

    pub actuator_trntype: Vec<TrnType>,
    /// The joint or tendon id of each actuator (per `actuator_trntype`).
    pub actuator_trnid: Vec<usize>,
    pub actuator_gear: Vec<f64>,
    pub actuator_dyntype: Vec<DynType>,
    pub actuator_gaintype: Vec<GainType>,
    pub actuator_biastype: Vec<BiasType>,
    pub actuator_dynprm: Vec<f64>,
    pub actuator_gainprm: Vec<f64>,
    pub actuator_biasprm: Vec<f64>,
    pub actuator_ctrllimited: Vec<bool>,
    pub actuator_ctrlrange: Vec<f64>,
    pub actuator_forcelimited: Vec<bool>,
    pub actuator_forcerange: Vec<f64>,

    pub qpos0: Vec<f64>,
    pub qpos_spring: Vec<f64>,

    /// Sensors (MuJoCo's `sensor_*`; docs/sim.md, "Sensors"): sensor `i`
    /// writes `sensor_dim[i]` values at `Data::sensordata[sensor_adr[i]..]`
    /// in the stage `sensor_needstage[i]`. `sensor_objid` is the id among
    /// the objects of `sensor_objtype` (a body id for `XBody`), -1 for none;
    /// `sensor_refid` -1 means the world frame.
    pub nsensor: usize,
    pub nsensordata: usize,
    pub sensor_type: Vec<SensorType>,
    pub sensor_datatype: Vec<SensorDataType>,
    pub sensor_needstage: Vec<SensorStage>,
    pub sensor_objtype: Vec<ObjType>,
    pub sensor_objid: Vec<i32>,
    pub sensor_reftype: Vec<ObjType>,
    pub sensor_refid: Vec<i32>,
    pub sensor_dim: Vec<usize>,
    pub sensor_adr: Vec<usize>,
    /// Positive: the values are clamped (see [`SensorDataType`]); 0: off.
    pub sensor_cutoff: Vec<f64>,
    /// Noise standard deviation: metadata, as in MuJoCo (its step adds none).
    pub sensor_noise: Vec<f64>,

    /// Keyframes (MuJoCo's `key_*`), full states with the model's defaults
    /// where the scene gave none: key `k`'s `qpos` is `key_qpos[k * nq..][..nq]`,
    /// and so on. `na` is 0 (no activations), so `key_act` is empty.
    pub nkey: usize,
    pub key_time: Vec<f64>,
    pub key_qpos: Vec<f64>,
    pub key_qvel: Vec<f64>,
    pub key_act: Vec<f64>,
    pub key_ctrl: Vec<f64>,
    pub key_mpos: Vec<f64>,
    pub key_mquat: Vec<f64>,

    /// Bodies that carry a free joint and no jointed descendant: MuJoCo's
    /// `implicitfast` integrates their gyroscopic forces implicitly.
    pub free_standalone: Vec<usize>,
    /// Number of non-zeros of each actuator's moment row.
    pub actuator_momentnum: Vec<usize>,

    pub names_body: Vec<String>,
    pub names_jnt: Vec<String>,
    pub names_geom: Vec<String>,
    pub names_site: Vec<String>,
    pub names_tendon: Vec<String>,
    pub names_actuator: Vec<String>,
    pub names_sensor: Vec<String>,
    pub names_key: Vec<String>,

    /// MuJoCo's `stat.meaninertia`: the mean diagonal of the inertia at
    /// `qpos0`, computed when the model is built (MuJoCo's compiler; 4.0.1's
    /// `mj_setConst` leaves it alone, and so does [`crate::setconst`]). It
    /// scales the solvers' tolerances.
    pub stat_meaninertia: f64,

    /// The structural collision table derived from the `geom_*`, `pair_*`,
    /// `exclude_*` and `body_*` fields (candidate pairs, contact bound); the
    /// step reads every geom attribute from the fields themselves.
    /// [`Model::build_collision`] recomputes it.
    pub collision: crate::collision::CollisionTable,
    /// Capacity of `Data::contact` (MuJoCo's `nconmax`): `<size nconmax>`
    /// when given, else the exact worst case capped as docs/sim.md says
    /// ([`capacity`]). Contacts beyond it are counted in
    /// `Data::warning_contactfull`.
    pub ncon_max: usize,
    /// Capacity of `Data::efc` (MuJoCo's `njmax`): `<size njmax>` when
    /// given, else the exact worst case capped ([`capacity`]). Rows beyond it
    /// are counted in `Data::warning_cnstrfull`.
    pub nefc_max: usize,
    /// Column slots of a constraint row (`Data::efc` is row-sparse): twice
    /// the most dofs on one body's ancestor chain, at most `nv`. A contact
    /// row's columns are the dofs moving exactly one of its two bodies.
    pub efc_row_cap: usize,
    /// Most bytes one `Data` may take ([`Model::memory_per_world`]);
    /// `Data::try_new` refuses a larger one. `<size memory>` when given,
    /// else [`capacity::DEFAULT_MEMORY`].
    pub memory_limit: usize,
}

/// MuJoCo's parameter vector lengths.
pub const NEQDATA: usize = 12;
pub const NDYN: usize = 10;
pub const NGAIN: usize = 10;
pub const NBIAS: usize = 10;

impl Model {
    /// The last dof that moves `body` (its own, else its nearest moving
    /// ancestor's), -1 when none does; `dof_parentid` walks the rest.
    pub fn last_dof_of_body(&self, body: usize) -> i32 {
        let mut b = body;
        while b > 0 {
            if self.body_dofnum[b] > 0 {
                return (self.body_dofadr[b] as usize + self.body_dofnum[b] - 1) as i32;
            }
            b = self.body_parentid[b];
        }
        -1
    }

    /// Builds the model from a scene, with the derived inertial quantities of
    /// [`compiled::compile`].
    pub fn from_scene(scene: &Scene) -> Result<Model> {
        let compiled = compiled::compile(scene)?;
        Model::from_compiled(scene, &compiled)
    }

    /// Builds the model from a scene and its compiled quantities, in the
    /// steps of MuJoCo's compiler: bodies, joints and dofs, geoms and sites,
    /// the tree-sparse inertia layout, actuators, contact pairs and
    /// excludes, the collision table, then [`crate::setconst`] and the
    /// statistics, then the capacities.
    pub fn from_compiled(scene: &Scene, c: &Compiled) -> Result<Model> {
        check_supported(scene)?;
        let nbody = scene.bodies.len();
        if c.bodies.len() != nbody || c.geoms.len() != nbody {
            return Err(Error::invalid(ctx(scene, "compiled"), "compiled quantities do not match the scene's bodies"));
        }
        let nq: usize = scene.joints().map(|(_, j)| j.kind.nq()).sum();
        if c.qpos0.len() != nq {
            return Err(Error::invalid(ctx(scene, "compiled"), format!("qpos0 has {} numbers, the joints need {nq}", c.qpos0.len())));
        }
        let mut m = Model {
            name: scene.model.clone(),
            opt: options(&scene.option),
            qpos0: c.qpos0.clone(),
            qpos_spring: c.qpos0.clone(),
            ..Model::default()
        };
        m.bodies_joints_and_dofs(scene, c)?;
        m.geoms_and_sites(scene, c)?;
        m.tree_sparse_layout();
        m.tendons(scene)?;
        m.equalities(scene)?;
        m.actuators(scene)?;
        m.contact_pairs(scene)?;
        m.sensors(scene)?;
        m.keyframes(scene)?;
        // A model built with contacts off may hold geom pairs mxt has no
        // collider for: they are left out rather than refused.
        let contacts_on = scene.option.flags.contact && scene.option.flags.constraint;
        m.build_collision_named(contacts_on, &|g| crate::collision::SceneRefs::geom_label_of(scene, g))?;
        crate::setconst::setconst(&mut m);
        crate::setconst::set_stat(&mut m);
        m.set_capacities(&scene.size).map_err(|e| Error::invalid(ctx(scene, "<size>"), e))?;
        Ok(m)
    }

    /// Bodies (tree, weld groups, mocap ids, frames, inertials), their
    /// joints and the joints' dofs, in MuJoCo's order.
    fn bodies_joints_and_dofs(&mut self, scene: &Scene, c: &Compiled) -> Result<()> {
        let m = self;
        let nbody = scene.bodies.len();
        m.nbody = nbody;
        m.body_subtreemass = vec![0.0; nbody];
        m.body_invweight0 = vec![0.0; 2 * nbody];
        let mut last_dof_of_body: Vec<i32> = vec![-1; nbody];
        let (mut qadr, mut vadr) = (0usize, 0usize);
        for (i, body) in scene.bodies.iter().enumerate() {
            let parent = if i == 0 { 0 } else { body.parent };
            if i > 0 && parent >= i {
                return Err(Error::invalid(ctx(scene, &format!("body '{}'", body.name)), "parent must come before the body"));
            }
            m.body_parentid.push(parent);
            m.body_rootid.push(if i == 0 {
                0
            } else if parent == 0 {
                i
            } else {
                m.body_rootid[parent]
            });
            let welded_here = i == 0 || !body.joints.is_empty() || body.mocap;
            m.body_weldid.push(if welded_here { i } else { m.body_weldid[parent] });
            if body.mocap {
                m.body_mocapid.push(m.nmocap as i32);
                m.nmocap += 1;
            } else {
                m.body_mocapid.push(-1);
            }
            m.body_pos.extend_from_slice(&body.pos);
            m.body_quat.extend_from_slice(&body.quat);
            let cb = &c.bodies[i];
            m.body_ipos.extend_from_slice(&cb.ipos);
            m.body_iquat.extend_from_slice(&cb.iquat);
            m.body_mass.push(cb.mass);
            m.body_inertia.extend_from_slice(&cb.inertia);
            m.names_body.push(body.name.clone());

            m.body_jntnum.push(body.joints.len());
            m.body_jntadr.push(if body.joints.is_empty() { -1 } else { m.jnt_type.len() as i32 });
            let dofnum: usize = body.joints.iter().map(|j| j.kind.nv()).sum();
            m.body_dofnum.push(dofnum);
            m.body_dofadr.push(if dofnum == 0 { -1 } else { vadr as i32 });
            // The dof chain continues from the nearest ancestor with dofs.
            let mut parent_dof = if i == 0 { -1 } else { last_dof_of_body[parent] };
            for joint in &body.joints {
                let jid = m.jnt_type.len();
                m.jnt_type.push(joint.kind);
                m.jnt_qposadr.push(qadr);
                m.jnt_dofadr.push(vadr);
                m.jnt_bodyid.push(i);
                m.jnt_pos.extend_from_slice(&joint.pos);
                // MuJoCo stores +z for ball and free joints, whose axis has no meaning.
                match joint.kind {
                    JointType::Ball | JointType::Free => m.jnt_axis.extend_from_slice(&[0.0, 0.0, 1.0]),
                    _ => m.jnt_axis.extend_from_slice(&joint.axis),
                }
                m.jnt_stiffness.push(joint.stiffness);
                m.jnt_range.extend_from_slice(&joint.range);
                m.jnt_limited.push(joint.limited);
                m.jnt_margin.push(joint.margin);
                m.jnt_solref.extend_from_slice(&joint.solreflimit);
                m.jnt_solimp.extend_from_slice(&joint.solimplimit);
                m.names_jnt.push(joint.name.clone());
                if matches!(joint.kind, JointType::Hinge | JointType::Slide) {
                    m.qpos_spring[qadr] = joint.springref;
                }
                for _ in 0..joint.kind.nv() {
                    m.dof_bodyid.push(i);
                    m.dof_jntid.push(jid);
                    m.dof_parentid.push(parent_dof);
                    m.dof_armature.push(joint.armature);
                    m.dof_damping.push(joint.damping);
                    m.dof_frictionloss.push(joint.frictionloss);
                    m.dof_solref.extend_from_slice(&joint.solreffriction);
                    m.dof_solimp.extend_from_slice(&joint.solimpfriction);
                    parent_dof = vadr as i32;
                    vadr += 1;
                }
                qadr += joint.kind.nq();
            }
            last_dof_of_body[i] = parent_dof;
        }
        m.njnt = m.jnt_type.len();
        m.nq = qadr;
        m.nv = vadr;
        m.dof_invweight0 = vec![0.0; vadr];
        // Standalone free bodies: a free joint and no jointed descendant.
        let mut jointed_below = vec![false; nbody];
        for i in (1..nbody).rev() {
            if jointed_below[i] || m.body_jntnum[i] > 0 {
                jointed_below[m.body_parentid[i]] = true;
            }
        }
        for i in 1..nbody {
            if m.body_jntnum[i] == 1 && m.jnt_type[m.body_jntadr[i] as usize] == JointType::Free && !jointed_below[i] {
                m.free_standalone.push(i);
            }
        }
        Ok(())
    }

    /// Geoms (frames and sizes from the compiled quantities, contact
    /// attributes from the scene) and sites, body by body.
    fn geoms_and_sites(&mut self, scene: &Scene, c: &Compiled) -> Result<()> {
        let m = self;
        for (i, body) in scene.bodies.iter().enumerate() {
            if c.geoms[i].len() != body.geoms.len() {
                return Err(Error::invalid(ctx(scene, &format!("body '{}'", body.name)), "compiled geoms do not match the body's geoms"));
            }
            m.body_geomnum.push(body.geoms.len());
            m.body_geomadr.push(if body.geoms.is_empty() { -1 } else { m.geom_type.len() as i32 });
            for (g, cg) in body.geoms.iter().zip(&c.geoms[i]) {
                m.geom_type.push(g.kind);
                m.geom_bodyid.push(i);
                m.geom_pos.extend_from_slice(&cg.pos);
                m.geom_quat.extend_from_slice(&cg.quat);
                m.geom_size.extend_from_slice(&cg.size);
                m.geom_contype.push(g.contype);
                m.geom_conaffinity.push(g.conaffinity);
                m.geom_condim.push(g.condim);
                m.geom_friction.extend_from_slice(&g.friction);
                m.geom_solref.extend_from_slice(&g.solref);
                m.geom_solimp.extend_from_slice(&g.solimp);
                m.geom_margin.push(g.margin);
                m.geom_gap.push(g.gap);
                m.geom_priority.push(g.priority);
                m.geom_solmix.push(g.solmix);
                m.names_geom.push(g.name.clone());
            }
            for s in &body.sites {
                let (pos, quat, size) = site_frame(s).map_err(|e| Error::invalid(ctx(scene, &format!("site '{}'", s.name)), e))?;
                m.site_bodyid.push(i);
                m.site_type.push(s.kind);
                m.site_size.extend_from_slice(&size);
                m.site_pos.extend_from_slice(&pos);
                m.site_quat.extend_from_slice(&quat);
                m.names_site.push(s.name.clone());
            }
        }
        m.ngeom = m.geom_type.len();
        m.nsite = m.site_bodyid.len();
        m.geom_rbound = vec![0.0; m.ngeom];
        Ok(())
    }

    /// MuJoCo's classic tree-sparse inertia layout: row i has 1 + (number
    /// of ancestor dofs) entries.
    fn tree_sparse_layout(&mut self) {
        let mut adr = 0;
        self.dof_Madr = Vec::with_capacity(self.nv);
        for i in 0..self.nv {
            self.dof_Madr.push(adr);
            let mut depth = 1;
            let mut j = self.dof_parentid[i];
            while j >= 0 {
                depth += 1;
                j = self.dof_parentid[j as usize];
            }
            adr += depth;
        }
        self.nM = adr;
        // Dofs are numbered parents first and a subtree's bodies (so dofs)
        // are consecutive, so each tree is the run of dofs from its top dof.
        self.ntree = 0;
        self.tree_dofadr.clear();
        self.tree_dofnum.clear();
        self.dof_treeid = Vec::with_capacity(self.nv);
        let mut contiguous = true;
        for i in 0..self.nv {
            let p = self.dof_parentid[i];
            let t = if p < 0 {
                self.tree_dofadr.push(i);
                self.tree_dofnum.push(0);
                self.ntree += 1;
                self.ntree - 1
            } else {
                self.dof_treeid[p as usize]
            };
            contiguous &= self.tree_dofadr[t] + self.tree_dofnum[t] == i;
            self.tree_dofnum[t] += 1;
            self.dof_treeid.push(t);
        }
        if !contiguous {
            // Bodies not in depth-first order (possible only for a Scene
            // built by hand): one range over every dof keeps ranges valid.
            self.ntree = usize::from(self.nv > 0);
            self.tree_dofadr = vec![0; self.ntree];
            self.tree_dofnum = vec![self.nv; self.ntree];
            self.dof_treeid = vec![0; self.nv];
        }
    }

    /// The dofs of tree `t`.
    pub fn tree_dofs(&self, t: usize) -> std::ops::Range<usize> {
        self.tree_dofadr[t]..self.tree_dofadr[t] + self.tree_dofnum[t]
    }

    /// Fixed tendons: their joints resolved to ids (hinges and slides).
    fn tendons(&mut self, scene: &Scene) -> Result<()> {
        let m = self;
        m.ntendon = scene.tendons.len();
        for t in &scene.tendons {
            let tctx = || ctx(scene, &format!("tendon '{}'", t.name));
            m.tendon_adr.push(m.wrap_objid.len());
            m.tendon_num.push(t.joints.len());
            if t.joints.is_empty() {
                return Err(Error::invalid(tctx(), "a fixed tendon needs at least one joint"));
            }
            let mut cols = Vec::with_capacity(t.joints.len());
            for w in &t.joints {
                let jid = m.joint_id(&w.joint).ok_or_else(|| Error::invalid(tctx(), format!("joint '{}' does not exist", w.joint)))?;
                if !matches!(m.jnt_type[jid], JointType::Hinge | JointType::Slide) {
                    return Err(Error::invalid(
                        tctx(),
                        format!("joint '{}' is {:?}; fixed tendons take hinges and slides", w.joint, m.jnt_type[jid]),
                    ));
                }
                m.wrap_objid.push(jid);
                m.wrap_prm.push(w.coef);
                cols.push(m.jnt_dofadr[jid]);
            }
            cols.sort_unstable();
            if cols.windows(2).any(|w| w[0] == w[1]) {
                return Err(Error::invalid(tctx(), "a joint is repeated (MuJoCo refuses it too)"));
            }
            m.ten_J_rowadr.push(m.ten_J_colind.len());
            m.ten_J_rownnz.push(cols.len());
            m.ten_J_colind.extend(cols);
            m.tendon_limited.push(t.limited);
            m.tendon_range.extend_from_slice(&t.range);
            m.tendon_margin.push(t.margin);
            m.tendon_stiffness.push(t.stiffness);
            m.tendon_damping.push(t.damping);
            m.tendon_frictionloss.push(t.frictionloss);
            m.tendon_springlength_spec.extend_from_slice(&t.springlength);
            m.tendon_lengthspring.extend_from_slice(&t.springlength);
            m.tendon_solref_lim.extend_from_slice(&t.solreflimit);
            m.tendon_solimp_lim.extend_from_slice(&t.solimplimit);
            m.tendon_solref_fri.extend_from_slice(&t.solreffriction);
            m.tendon_solimp_fri.extend_from_slice(&t.solimpfriction);
            m.names_tendon.push(t.name.clone());
        }
        m.nwrap = m.wrap_objid.len();
        m.nJten = m.ten_J_colind.len();
        m.tendon_length0 = vec![0.0; m.ntendon];
        m.tendon_invweight0 = vec![0.0; m.ntendon];
        Ok(())
    }

    /// Equality constraints: objects resolved to joint (hinge, slide) or tendon ids.
    fn equalities(&mut self, scene: &Scene) -> Result<()> {
        let m = self;
        m.neq = scene.equalities.len();
        for e in &scene.equalities {
            let ectx = || ctx(scene, &format!("equality '{}'", e.name));
            let find = |name: &str| -> Result<usize> {
                let id = match e.kind {
                    EqualityKind::Joint => m.joint_id(name).filter(|&j| matches!(m.jnt_type[j], JointType::Hinge | JointType::Slide)),
                    EqualityKind::Tendon => m.names_tendon.iter().position(|n| n == name),
                };
                id.ok_or_else(|| Error::invalid(ectx(), format!("no hinge, slide or tendon '{name}' of the equality's kind")))
            };
            let id1 = find(&e.obj1)?;
            let id2 = if e.obj2.is_empty() { -1 } else { find(&e.obj2)? as i32 };
            m.eq_type.push(e.kind);
            m.eq_obj1id.push(id1);
            m.eq_obj2id.push(id2);
            m.eq_active0.push(e.active);
            m.eq_solref.extend_from_slice(&e.solref);
            m.eq_solimp.extend_from_slice(&e.solimp);
            let mut data = [0.0; NEQDATA];
            data[..5].copy_from_slice(&e.polycoef);
            // MuJoCo's default weld torquescale, which it stores for every kind.
            data[10] = 1.0;
            m.eq_data.extend_from_slice(&data);
        }
        Ok(())
    }

    /// The dofs of tendon `t`'s `ten_J` row, ascending.
    pub fn tendon_cols(&self, t: usize) -> &[usize] {
        &self.ten_J_colind[self.ten_J_rowadr[t]..self.ten_J_rowadr[t] + self.ten_J_rownnz[t]]
    }

    /// Actuators: joint transmissions (hinges and slides) and tendon transmissions.
    fn actuators(&mut self, scene: &Scene) -> Result<()> {
        let m = self;
        m.nu = scene.actuators.len();
        for a in &scene.actuators {
            let actx = || ctx(scene, &format!("actuator '{}'", a.name));
            match a.trntype {
                TrnType::Joint => {
                    let jid = m.joint_id(&a.joint).ok_or_else(|| Error::invalid(actx(), format!("joint '{}' does not exist", a.joint)))?;
                    if !matches!(m.jnt_type[jid], JointType::Hinge | JointType::Slide) {
                        return Err(Error::invalid(
                            actx(),
                            format!(
                                "transmission on {:?} joint '{}' is not supported by mxt-sim (hinge and slide only)",
                                m.jnt_type[jid], a.joint
                            ),
                        ));
                    }
                    m.actuator_trnid.push(jid);
                    m.actuator_momentnum.push(1);
                }
                TrnType::Tendon => {
                    let tid = m
                        .names_tendon
                        .iter()
                        .position(|n| *n == a.joint)
                        .ok_or_else(|| Error::invalid(actx(), format!("tendon '{}' does not exist", a.joint)))?;
                    m.actuator_trnid.push(tid);
                    m.actuator_momentnum.push(m.ten_J_rownnz[tid]);
                }
            }
            m.actuator_trntype.push(a.trntype);
            m.actuator_gear.extend_from_slice(&a.gear);
            m.actuator_dyntype.push(a.dyntype);
            m.actuator_gaintype.push(a.gaintype);
            m.actuator_biastype.push(a.biastype);
            m.actuator_dynprm.extend_from_slice(&a.dynprm);
            m.actuator_gainprm.extend_from_slice(&a.gainprm);
            m.actuator_biasprm.extend_from_slice(&a.biasprm);
            m.actuator_ctrllimited.push(a.ctrllimited);
            m.actuator_ctrlrange.extend_from_slice(&a.ctrlrange);
            m.actuator_forcelimited.push(a.forcelimited);
            m.actuator_forcerange.extend_from_slice(&a.forcerange);
            m.names_actuator.push(a.name.clone());
        }
        Ok(())
    }

    /// Sensors: objects and reference frames resolved to ids, checked as
    /// MuJoCo's compiler checks them (a scene built by hand may name
    /// anything), addresses in `sensordata` in model order.
    fn sensors(&mut self, scene: &Scene) -> Result<()> {
        let m = self;
        m.nsensor = scene.sensors.len();
        let mut adr = 0;
        for (i, s) in scene.sensors.iter().enumerate() {
            let sctx = || {
                ctx(scene, &if s.name.is_empty() { format!("sensor #{i} <{}>", s.kind.keyword()) } else { format!("sensor '{}'", s.name) })
            };
            let objid = m.sensor_object(s.kind, s.objtype, &s.objname, false).map_err(|e| Error::invalid(sctx(), e))?;
            let refid = if s.reftype == ObjType::Unknown {
                -1
            } else if !s.kind.takes_reference() {
                return Err(Error::invalid(sctx(), format!("<{}> takes no reference frame", s.kind.keyword())));
            } else {
                m.sensor_object(s.kind, s.reftype, &s.refname, true).map_err(|e| Error::invalid(sctx(), e))?
            };
            for (what, v) in [("noise", s.noise), ("cutoff", s.cutoff)] {
                if !(v >= 0.0 && v.is_finite()) {
                    return Err(Error::invalid(sctx(), format!("{what} must be finite and non-negative, got {v}")));
                }
            }
            if s.cutoff > 0.0 && matches!(s.kind.datatype(), SensorDataType::Axis | SensorDataType::Quaternion) {
                return Err(Error::invalid(sctx(), "a cutoff cannot apply to a unit axis or quaternion"));
            }
            m.sensor_type.push(s.kind);
            m.sensor_datatype.push(s.kind.datatype());
            m.sensor_needstage.push(s.kind.stage());
            m.sensor_objtype.push(if s.kind.target() == SensorTarget::None { ObjType::Unknown } else { s.objtype });
            m.sensor_objid.push(objid);
            m.sensor_reftype.push(s.reftype);
            m.sensor_refid.push(refid);
            m.sensor_dim.push(s.kind.dim());
            m.sensor_adr.push(adr);
            m.sensor_cutoff.push(s.cutoff);
            m.sensor_noise.push(s.noise);
            m.names_sensor.push(s.name.clone());
            adr += s.kind.dim();
        }
        m.nsensordata = adr;
        Ok(())
    }

    /// The id of a sensor's object (or reference frame, `reference`) of
    /// `objtype` called `name`, checked against what `kind` takes.
    fn sensor_object(&self, kind: SensorType, objtype: ObjType, name: &str, reference: bool) -> std::result::Result<i32, String> {
        let target = kind.target();
        let frame = matches!(objtype, ObjType::Body | ObjType::XBody | ObjType::Geom | ObjType::Site);
        let fits = match target {
            SensorTarget::Site => objtype == ObjType::Site,
            SensorTarget::Joint => objtype == ObjType::Joint,
            SensorTarget::Tendon => objtype == ObjType::Tendon,
            SensorTarget::Actuator => objtype == ObjType::Actuator,
            SensorTarget::Body => objtype == ObjType::Body,
            SensorTarget::Frame => frame,
            SensorTarget::None => return Ok(-1),
        };
        if !fits || (reference && !frame) {
            return Err(format!(
                "<{}> cannot take a {} as its {}",
                kind.keyword(),
                objtype.keyword(),
                if reference { "reference" } else { "object" }
            ));
        }
        let find = |names: &[String]| names.iter().position(|n| n == name);
        let id = match objtype {
            ObjType::Body | ObjType::XBody => find(&self.names_body),
            ObjType::Geom => find(&self.names_geom),
            ObjType::Site => find(&self.names_site),
            ObjType::Joint => find(&self.names_jnt),
            ObjType::Tendon => find(&self.names_tendon),
            ObjType::Actuator => find(&self.names_actuator),
            ObjType::Unknown => None,
        };
        let id = id.filter(|_| !name.is_empty()).ok_or_else(|| format!("unknown {} '{name}'", objtype.keyword()))?;
        if objtype == ObjType::Joint {
            let t = self.jnt_type[id];
            let ok = match kind {
                SensorType::BallQuat | SensorType::BallAngVel => t == JointType::Ball,
                _ if kind.reads_limit() => t != JointType::Free,
                _ => matches!(t, JointType::Hinge | JointType::Slide),
            };
            if !ok {
                return Err(format!("joint '{name}' is {t:?}, which <{}> does not take", kind.keyword()));
            }
            if kind.reads_limit() && !self.jnt_limited[id] {
                return Err(format!("joint '{name}' is not limited; <{}> reads its limit", kind.keyword()));
            }
        }
        if objtype == ObjType::Tendon && kind.reads_limit() && !self.tendon_limited[id] {
            return Err(format!("tendon '{name}' is not limited; <{}> reads its limit", kind.keyword()));
        }
        Ok(id as i32)
    }

    /// Keyframes as full states: a vector the scene gives must have the
    /// model's size (MuJoCo's rule); one it leaves empty takes the model's
    /// default (`qpos0`, zeros, the mocap bodies' poses), as MuJoCo fills it.
    /// Mocap quaternions are normalized, as MuJoCo's compiler does.
    fn keyframes(&mut self, scene: &Scene) -> Result<()> {
        let m = self;
        m.nkey = scene.keyframes.len();
        let (mut mpos0, mut mquat0) = (Vec::with_capacity(3 * m.nmocap), Vec::with_capacity(4 * m.nmocap));
        for b in 0..m.nbody {
            if m.body_mocapid[b] >= 0 {
                mpos0.extend_from_slice(&m.body_pos[3 * b..3 * b + 3]);
                mquat0.extend_from_slice(&m.body_quat[4 * b..4 * b + 4]);
            }
        }
        let qpos0 = m.qpos0.clone();
        let zeros = |n: usize| vec![0.0; n];
        for (k, key) in scene.keyframes.iter().enumerate() {
            let kctx = || ctx(scene, &if key.name.is_empty() { format!("keyframe #{k}") } else { format!("keyframe '{}'", key.name) });
            if !key.time.is_finite() {
                return Err(Error::invalid(kctx(), format!("time must be finite, got {}", key.time)));
            }
            m.key_time.push(key.time);
            for (what, given, default, dst) in [
                ("qpos", &key.qpos, &qpos0, &mut m.key_qpos),
                ("qvel", &key.qvel, &zeros(m.nv), &mut m.key_qvel),
                ("act", &key.act, &Vec::new(), &mut m.key_act),
                ("ctrl", &key.ctrl, &zeros(m.nu), &mut m.key_ctrl),
                ("mpos", &key.mpos, &mpos0, &mut m.key_mpos),
                ("mquat", &key.mquat, &mquat0, &mut m.key_mquat),
            ] {
                if given.is_empty() {
                    dst.extend_from_slice(default);
                } else if given.len() != default.len() {
                    return Err(Error::invalid(kctx(), format!("{what} has {} numbers, the model needs {}", given.len(), default.len())));
                } else if let Some(x) = given.iter().find(|x| !x.is_finite()) {
                    return Err(Error::invalid(kctx(), format!("{what} holds {x}, not a finite number")));
                } else if what == "mquat" {
                    for q in given.chunks_exact(4) {
                        dst.extend_from_slice(&unit_quat(q).ok_or_else(|| Error::invalid(kctx(), "mquat holds a zero quaternion"))?);
                    }
                } else {
                    let start = dst.len();
                    dst.extend_from_slice(given);
                    if what == "qpos" {
                        // Ball and free joints' quaternions are normalized, as MuJoCo's compiler does.
                        for j in 0..m.njnt {
                            let a = start
                                + m.jnt_qposadr[j]
                                + match m.jnt_type[j] {
                                    JointType::Free => 3,
                                    JointType::Ball => 0,
                                    _ => continue,
                                };
                            let q = unit_quat(&dst[a..a + 4]).ok_or_else(|| {
                                Error::invalid(kctx(), format!("qpos holds a zero quaternion for joint '{}'", m.names_jnt[j]))
                            })?;
                            dst[a..a + 4].copy_from_slice(&q);
                        }
                    }
                }
            }
            m.names_key.push(key.name.clone());
        }
        Ok(())
    }

    /// Explicit `<pair>`s and `<exclude>`s, names resolved to ids.
    fn contact_pairs(&mut self, scene: &Scene) -> Result<()> {
        let refs = crate::collision::SceneRefs::resolve(scene)?;
        if !refs.excludes.is_empty() && self.nbody > 1 << 15 {
            return Err(Error::invalid(
                ctx(scene, "<contact><exclude>"),
                format!("{} bodies do not fit MuJoCo's 16-bit exclude signature", self.nbody),
            ));
        }
        for e in &refs.excludes {
            self.exclude_signature.push(((e[0] as i32) << 16) + e[1] as i32);
        }
        self.nexclude = refs.excludes.len();
        for (p, g) in scene.pairs.iter().zip(&refs.pairs) {
            self.pair_geom1.push(g[0]);
            self.pair_geom2.push(g[1]);
            self.pair_dim.push(p.condim);
            self.pair_friction.extend_from_slice(&p.friction);
            self.pair_solref.extend_from_slice(&p.solref);
            self.pair_solreffriction.extend_from_slice(&p.solreffriction);
            self.pair_solimp.extend_from_slice(&p.solimp);
            self.pair_margin.push(p.margin);
            self.pair_gap.push(p.gap);
        }
        self.npair = scene.pairs.len();
        Ok(())
    }

    /// Recomputes the structural collision table from the model's fields
    /// (`geom_type`, `geom_bodyid`, `geom_contype`/`conaffinity`,
    /// `body_weldid`, `body_parentid`, `pair_geom*`, `exclude_signature`,
    /// the filterparent flag): needed after editing one of those, since the
    /// candidate pairs are fixed between calls. Pairs that need the general
    /// convex collider are an error. Capacities are left as they are.
    pub fn build_collision(&mut self) -> Result<()> {
        let name = self.name.clone();
        let labels = self.names_geom.clone();
        self.build_collision_named(true, &|g| match labels.get(g) {
            Some(n) if !n.is_empty() => format!("{name}: geom '{n}'"),
            _ => format!("{name}: geom #{g}"),
        })
    }

    fn build_collision_named(&mut self, refuse_convex: bool, label: &dyn Fn(usize) -> String) -> Result<()> {
        let movable: Vec<bool> = (0..self.nbody).map(|b| self.body_jntnum[self.body_weldid[b]] > 0).collect();
        let excludes: Vec<[usize; 2]> = self.exclude_signature.iter().map(|&s| [(s >> 16) as usize, (s & 0xffff) as usize]).collect();
        let pairs: Vec<[usize; 2]> = self.pair_geom1.iter().zip(&self.pair_geom2).map(|(&a, &b)| [a, b]).collect();
        let bodies = crate::collision::TableBodies { parentid: &self.body_parentid, weldid: &self.body_weldid, movable: &movable };
        let filterparent = !self.disabled(disable::FILTERPARENT);
        self.collision = crate::collision::CollisionTable::build(&*self, bodies, &excludes, &pairs, filterparent, refuse_convex, label)?;
        Ok(())
    }

    /// Whether the `mjtDisableBit` `bit` is set.
    #[inline]
    pub fn disabled(&self, bit: u32) -> bool {
        self.opt.disableflags & bit != 0
    }

    /// Whether the `mjtEnableBit` `bit` is set.
    #[inline]
    pub fn enabled(&self, bit: u32) -> bool {
        self.opt.enableflags & bit != 0
    }

    /// Total number of non-zeros in the actuator moment matrix.
    pub fn nJmom(&self) -> usize {
        self.actuator_momentnum.iter().sum()
    }

    /// Id of the body called `name`.
    pub fn body_id(&self, name: &str) -> Option<usize> {
        self.names_body.iter().position(|n| n == name)
    }

    /// Id of the joint called `name`.
    pub fn joint_id(&self, name: &str) -> Option<usize> {
        self.names_jnt.iter().position(|n| n == name)
    }

    /// Id of the actuator called `name`.
    pub fn actuator_id(&self, name: &str) -> Option<usize> {
        self.names_actuator.iter().position(|n| n == name)
    }

    /// Whether joint limits, friction loss or contacts may produce
    /// constraint rows under the current flags (see docs/constraints.md).
    pub fn has_constraints(&self) -> bool {
        if self.disabled(disable::CONSTRAINT) {
            return false;
        }
        let equality = !self.disabled(disable::EQUALITY) && self.neq > 0;
        let limits = !self.disabled(disable::LIMIT) && self.jnt_limited.iter().chain(&self.tendon_limited).any(|&l| l);
        let friction =
            !self.disabled(disable::FRICTIONLOSS) && self.dof_frictionloss.iter().chain(&self.tendon_frictionloss).any(|&f| f > 0.0);
        let contacts = !self.disabled(disable::CONTACT)
            && self.ngeom > 1
            && self.geom_contype.iter().zip(&self.geom_conaffinity).any(|(&t, &a)| t != 0 || a != 0);
        equality || limits || friction || contacts
    }
}

impl crate::collision::CollisionGeoms for Model {
    fn ngeom(&self) -> usize {
        self.ngeom
    }
    #[inline]
    fn shape(&self, g: usize) -> crate::collision::GeomShape {
        let s = &self.geom_size[3 * g..3 * g + 3];
        crate::collision::GeomShape { kind: self.geom_type[g], size: [s[0], s[1], s[2]] }
    }
    #[inline]
    fn rbound(&self, g: usize) -> f64 {
        self.geom_rbound[g]
    }
    #[inline]
    fn body(&self, g: usize) -> usize {
        self.geom_bodyid[g]
    }
    #[inline]
    fn contact(&self, g: usize) -> crate::collision::GeomContact {
        let f = &self.geom_friction[3 * g..3 * g + 3];
        let r = &self.geom_solref[2 * g..2 * g + 2];
        let i = &self.geom_solimp[5 * g..5 * g + 5];
        crate::collision::GeomContact {
            contype: self.geom_contype[g],
            conaffinity: self.geom_conaffinity[g],
            condim: self.geom_condim[g],
            priority: self.geom_priority[g],
            friction: [f[0], f[1], f[2]],
            solmix: self.geom_solmix[g],
            solref: [r[0], r[1]],
            solimp: [i[0], i[1], i[2], i[3], i[4]],
            margin: self.geom_margin[g],
            gap: self.geom_gap[g],
        }
    }
    #[inline]
    fn pair_params(&self, p: usize) -> crate::collision::PairParams {
        let f = &self.pair_friction[5 * p..5 * p + 5];
        let r = &self.pair_solref[2 * p..2 * p + 2];
        let rf = &self.pair_solreffriction[2 * p..2 * p + 2];
        let i = &self.pair_solimp[5 * p..5 * p + 5];
        crate::collision::PairParams {
            condim: self.pair_dim[p],
            friction: [f[0], f[1], f[2], f[3], f[4]],
            solref: [r[0], r[1]],
            solreffriction: [rf[0], rf[1]],
            solimp: [i[0], i[1], i[2], i[3], i[4]],
            margin: self.pair_margin[p],
            gap: self.pair_gap[p],
        }
    }
}

/// How a model's contact and constraint capacities and its memory limit
/// are chosen (docs/sim.md, "Capacities"). MuJoCo sizes one arena from
/// `<size memory>` (or `nconmax`/`njmax`); mxt sizes `Data::contact` and
/// `Data::efc` separately:
///
/// - `ncon_max` = `<size nconmax>` when given (>= 0), else
///   `min(exact, max(NCON_FLOOR, NCON_PER_GEOM * ngeom))`, where `exact` is
///   the most contacts the candidate pairs can produce
///   ([`crate::collision::CollisionTable::max_contacts`]);
/// - `nefc_max` = `<size njmax>` when given (>= 0), else
///   `min(exact_rows, fixed + MAX_ROWS_PER_CONTACT * ncon_max,
///   max(fixed, EFC_BYTES / row_bytes))`: the exact worst case
///   ([`crate::constraint::max_rows`]) unless the rows (`row_bytes` each:
///   the row-sparse `efc_J` of `efc_row_cap` slots and the per-row arrays
///   of the rows and the solver) would pass `EFC_BYTES`; `fixed` are the
///   friction-loss and limit rows;
/// - `memory_limit` = `<size memory>` (bytes, suffix K, M, G, T allowed)
///   when given, else `DEFAULT_MEMORY`: `Data::try_new` refuses a `Data`
///   larger than this.
///
/// Small models (every model in the tests) get their exact worst case, so
/// they never overflow; a larger one overflows at run time, counted in
/// `Data::warning_contactfull` / `Data::warning_cnstrfull`.
pub mod capacity {
    /// Contacts every model may hold, whatever its size.
    pub const NCON_FLOOR: usize = 10_000;
    /// Contacts per geom beyond the floor.
    pub const NCON_PER_GEOM: usize = 8;
    /// Most rows one contact takes (condim 6, pyramidal).
    pub const MAX_ROWS_PER_CONTACT: usize = 10;
    /// Budget of the constraint rows under the default rule (256 MiB).
    pub const EFC_BYTES: usize = 256 << 20;
    /// Default most bytes of one `Data` (2 GiB).
    pub const DEFAULT_MEMORY: usize = 2 << 30;

    /// Parses MuJoCo's `<size memory>`: bytes with an optional K, M, G or T
    /// suffix (powers of 1024); "-1" means unset.
    pub fn parse_memory(text: &str) -> Result<Option<usize>, String> {
        let t = text.trim();
        if t == "-1" {
            return Ok(None);
        }
        let (digits, shift) = match t.chars().last() {
            Some('K' | 'k') => (&t[..t.len() - 1], 10),
            Some('M' | 'm') => (&t[..t.len() - 1], 20),
            Some('G' | 'g') => (&t[..t.len() - 1], 30),
            Some('T' | 't') => (&t[..t.len() - 1], 40),
            _ => (t, 0),
        };
        let n: usize = digits.trim().parse().map_err(|_| format!("memory '{text}' is not a byte count (e.g. 64M)"))?;
        n.checked_mul(1usize << shift).map(Some).ok_or_else(|| format!("memory '{text}' is too large"))
    }
}

impl Model {
    /// Sets `ncon_max`, `nefc_max` and `memory_limit` from `<size>` and the
    /// rule of [`capacity`].
    pub fn set_capacities(&mut self, size: &scene::SizeSettings) -> std::result::Result<(), String> {
        use capacity::*;
        let exact_con = self.collision.max_contacts();
        self.ncon_max = match size.nconmax {
            Some(n) if n >= 0 => n as usize,
            _ => exact_con.min(NCON_FLOOR.max(NCON_PER_GEOM.saturating_mul(self.ngeom))),
        };
        // A tendon's rows span its dofs, which may lie on several chains.
        let mut tendon_cols = self.ten_J_rownnz.iter().copied().max().unwrap_or(0);
        for e in 0..self.neq {
            if self.eq_type[e] == EqualityKind::Tendon {
                let nnz = |id: i32| if id >= 0 { self.ten_J_rownnz[id as usize] } else { 0 };
                tendon_cols = tendon_cols.max(nnz(self.eq_obj1id[e] as i32) + nnz(self.eq_obj2id[e]));
            }
        }
        self.efc_row_cap = self.nv.min((2 * self.max_chain_dofs()).max(tendon_cols));
        let exact_rows = crate::constraint::max_rows(self);
        let fixed = crate::constraint::fixed_rows(self);
        self.nefc_max = match size.njmax {
            Some(n) if n >= 0 => n as usize,
            _ => {
                let budget = fixed.max(EFC_BYTES / crate::data::efc_row_bytes(self).max(1));
                exact_rows.min(fixed.saturating_add(MAX_ROWS_PER_CONTACT.saturating_mul(self.ncon_max))).min(budget)
            }
        };
        self.memory_limit = match &size.memory {
            Some(text) => parse_memory(text)?.unwrap_or(DEFAULT_MEMORY),
            None => DEFAULT_MEMORY,
        };
        Ok(())
    }

    /// Column slots of a row of PGS's `M^-1 J'`: the dofs of the two
    /// largest trees (a row's bodies lie in at most two), at most `nv`.
    pub fn efc_minv_cap(&self) -> usize {
        let mut sizes = self.tree_dofnum.clone();
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        self.nv.min(sizes.iter().take(2).sum())
    }

    /// The most dofs on one body's ancestor chain (the dofs that move it).
    pub fn max_chain_dofs(&self) -> usize {
        let mut chain = vec![0usize; self.nbody];
        for b in 1..self.nbody {
            chain[b] = chain[self.body_parentid[b]] + self.body_dofnum[b];
        }
        chain.into_iter().max().unwrap_or(0)
    }

    /// Bytes of one `Data` of this model ([`crate::Data::new`] allocates
    /// this much, within a few hundred bytes of bookkeeping), for reporting
    /// and for [`crate::Data::try_new`]'s check against `memory_limit`.
    pub fn memory_per_world(&self) -> usize {
        crate::data::buffer_bytes(self).iter().map(|(_, b)| b).sum()
    }

    /// Checks what a step cannot refuse itself: options set after the
    /// model was built that mxt-sim does not simulate (the `implicit`
    /// integrator, a non-positive timestep, fluid forces). The batch layer
    /// and tools call it before stepping; [`crate::step`] on such a model
    /// does not substitute anything silently: see [`crate::integrate::integrate`].
    pub fn validate(&self) -> Result<()> {
        let c = |what: &str| format!("model '{}': {what}", self.name);
        if self.opt.integrator == Integrator::Implicit {
            return Err(Error::invalid(
                c("opt.integrator"),
                "integrator 'implicit' is not supported by mxt-sim (use Euler, implicitfast or RK4)",
            ));
        }
        if !(self.opt.timestep > 0.0 && self.opt.timestep.is_finite()) {
            return Err(Error::invalid(c("opt.timestep"), format!("timestep must be positive, got {}", self.opt.timestep)));
        }
        if self.opt.density > 0.0 || self.opt.viscosity > 0.0 {
            return Err(Error::invalid(
                c("opt"),
                format!("fluid forces (density {}, viscosity {}) are not supported by mxt-sim", self.opt.density, self.opt.viscosity),
            ));
        }
        Ok(())
    }
}

/// `q` normalized as MuJoCo's compiler normalizes it; `None` for a zero quaternion.
fn unit_quat(q: &[f64]) -> Option<[f64; 4]> {
    let q = mxt_math::q4(q);
    (q.iter().any(|&x| x != 0.0)).then(|| mxt_math::quat_normalize(q))
}

/// An error context naming the model.
fn ctx(scene: &Scene, what: &str) -> String {
    format!("model '{}': {what}", scene.model)
}

fn options(o: &scene::SimOptions) -> Options {
    let f = &o.flags;
    let mut dis = 0;
    let mut set = |on: bool, bit: u32| {
        if !on {
            dis |= bit;
        }
    };
    set(f.constraint, disable::CONSTRAINT);
    set(f.equality, disable::EQUALITY);
    set(f.frictionloss, disable::FRICTIONLOSS);
    set(f.limit, disable::LIMIT);
    set(f.contact, disable::CONTACT);
    set(f.spring, disable::SPRING);
    set(f.damper, disable::DAMPER);
    set(f.gravity, disable::GRAVITY);
    set(f.clampctrl, disable::CLAMPCTRL);
    set(f.warmstart, disable::WARMSTART);
    set(f.filterparent, disable::FILTERPARENT);
    set(f.actuation, disable::ACTUATION);
    set(f.refsafe, disable::REFSAFE);
    set(f.sensor, disable::SENSOR);
    set(f.midphase, disable::MIDPHASE);
    set(f.eulerdamp, disable::EULERDAMP);
    set(f.autoreset, disable::AUTORESET);
    set(f.nativeccd, disable::NATIVECCD);
    set(f.island, disable::ISLAND);
    set(f.multiccd, disable::MULTICCD);
    let mut en = 0;
    if f.override_ {
        en |= enable::OVERRIDE;
    }
    if f.energy {
        en |= enable::ENERGY;
    }
    if f.fwdinv {
        en |= enable::FWDINV;
    }
    if f.invdiscrete {
        en |= enable::INVDISCRETE;
    }
    Options {
        timestep: o.timestep,
        gravity: o.gravity,
        wind: o.wind,
        magnetic: o.magnetic,
        density: o.density,
        viscosity: o.viscosity,
        impratio: o.impratio,
        tolerance: o.tolerance,
        integrator: o.integrator,
        cone: o.cone,
        solver: o.solver,
        iterations: o.iterations,
        ls_iterations: o.ls_iterations,
        ls_tolerance: o.ls_tolerance,
        noslip_iterations: o.noslip_iterations,
        noslip_tolerance: o.noslip_tolerance,
        o_margin: o.o_margin,
        o_solref: o.o_solref,
        o_solimp: o.o_solimp,
        o_friction: o.o_friction,
        disableflags: dis,
        enableflags: en,
    }
}

/// A site's frame in its body, `fromto` resolved as MuJoCo does (as for geoms).
/// A frame's position, orientation and size.
type PosQuatSize = ([f64; 3], [f64; 4], [f64; 3]);

fn site_frame(s: &scene::Site) -> std::result::Result<PosQuatSize, String> {
    compiled::geom_frame(s.kind, s.size, s.pos, s.quat, s.fromto.as_ref())
}

/// Rejects, with an error naming them, the features the scene uses that
/// mxt-sim does not simulate (rather than silently simulating something else).
fn check_supported(scene: &Scene) -> Result<()> {
    let ctx = |what: String| format!("model '{}': {what}", scene.model);
    let o = &scene.option;
    if o.density > 0.0 || o.viscosity > 0.0 {
        return Err(Error::invalid(
            ctx("<option>".into()),
            format!("fluid forces (density {}, viscosity {}) are not supported by mxt-sim", o.density, o.viscosity),
        ));
    }
    if o.integrator == Integrator::Implicit {
        return Err(Error::invalid(
            ctx("<option integrator>".into()),
            "integrator 'implicit' is not supported by mxt-sim (use Euler, implicitfast or RK4)",
        ));
    }
    if !(o.timestep > 0.0 && o.timestep.is_finite()) {
        return Err(Error::invalid(ctx("<option timestep>".into()), format!("timestep must be positive, got {}", o.timestep)));
    }
    for b in scene.bodies.iter().skip(1) {
        let bctx = || ctx(format!("body '{}'", b.name));
        let nv: usize = b.joints.iter().map(|j| j.kind.nv()).sum();
        if nv > 6 {
            return Err(Error::invalid(bctx(), "more than 6 dofs in one body"));
        }
        for (k, j) in b.joints.iter().enumerate() {
            if j.kind == JointType::Free && (b.parent != 0 || b.joints.len() > 1) {
                return Err(Error::invalid(bctx(), format!("free joint '{}' must be the only joint of a child of the world", j.name)));
            }
            if j.kind == JointType::Ball && b.joints[k + 1..].iter().any(|n| matches!(n.kind, JointType::Ball | JointType::Hinge)) {
                return Err(Error::invalid(bctx(), format!("ball joint '{}' is followed by a rotation", j.name)));
            }
        }
        if b.mocap && (b.parent != 0 || !b.joints.is_empty()) {
            return Err(Error::invalid(bctx(), "a mocap body must be a child of the world without joints"));
        }
    }
    for a in &scene.actuators {
        if a.dyntype != DynType::None {
            return Err(Error::invalid(
                ctx(format!("actuator '{}'", a.name)),
                format!("actuator dynamics (dyntype {:?}) are not supported by mxt-sim yet: dyntype none only", a.dyntype),
            ));
        }
    }
    Ok(())
}

/// One entry of [`Model::FIELDS`] / [`Model::INT_FIELDS`]: a field's MuJoCo
/// name, the size that counts its rows (`"nbody"`, `"ngeom"`, ...; see
/// [`Model::count`]) and the numbers per row, so that
/// `field(name).len() == count(rows) * width`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FieldInfo {
    pub name: &'static str,
    pub rows: &'static str,
    /// Numbers per row: this, times the size `cols` names when there is one.
    pub width: usize,
    /// A size the row width scales with (`key_qpos`: `nkey` rows of `nq`).
    pub cols: Option<&'static str>,
}

impl Model {
    /// The size called `rows` (`nq`, `nv`, `nu`, `nbody`, `njnt`, `ngeom`,
    /// `nsite`, `nmocap`, `npair`, `nexclude`), as [`FieldInfo::rows`] names them.
    pub fn count(&self, rows: &str) -> Option<usize> {
        Some(match rows {
            "nq" => self.nq,
            "nv" => self.nv,
            "ntree" => self.ntree,
            "nu" => self.nu,
            "nbody" => self.nbody,
            "njnt" => self.njnt,
            "ngeom" => self.ngeom,
            "nsite" => self.nsite,
            "nmocap" => self.nmocap,
            "npair" => self.npair,
            "nexclude" => self.nexclude,
            "ntendon" => self.ntendon,
            "nwrap" => self.nwrap,
            "nJten" => self.nJten,
            "neq" => self.neq,
            "nsensor" => self.nsensor,
            "nsensordata" => self.nsensordata,
            "nkey" => self.nkey,
            "na" => 0,
            _ => return None,
        })
    }
}

impl Model {
    /// The number of values of the field `f` describes ([`FieldInfo`]),
    /// `None` when it names a size [`Model::count`] does not know.
    pub fn field_len(&self, f: &FieldInfo) -> Option<usize> {
        let cols = match f.cols {
            Some(c) => self.count(c)?,
            None => 1,
        };
        Some(self.count(f.rows)? * f.width * cols)
    }
}

/// `Some("size")` for a row width that scales with a size, else `None`.
macro_rules! cols {
    () => {
        None
    };
    ($cols:ident) => {
        Some(stringify!($cols))
    };
}

/// One table of the model's `f64` arrays for [`Model::field`],
/// [`Model::field_mut`] and [`Model::FIELDS`] (as `data_fields!` for `Data`).
macro_rules! model_fields {
    ($($name:ident: $rows:ident x $width:literal $(* $cols:ident)?),* $(,)?) => {
        impl Model {
            /// The `f64` arrays [`Model::field`] knows, with their shapes.
            pub const FIELDS: &'static [FieldInfo] = &[$(FieldInfo {
                name: stringify!($name),
                rows: stringify!($rows),
                width: $width,
                cols: cols!($($cols)?),
            }),*];

            /// An `f64` array by its MuJoCo name.
            pub fn field(&self, name: &str) -> Option<&[f64]> {
                match name {
                    $(stringify!($name) => Some(&self.$name),)*
                    _ => None,
                }
            }

            /// An `f64` array by its MuJoCo name, writable (edits take effect
            /// at the next step; see the type's documentation for the
            /// constants that need [`crate::setconst`]).
            pub fn field_mut(&mut self, name: &str) -> Option<&mut [f64]> {
                match name {
                    $(stringify!($name) => Some(&mut self.$name),)*
                    _ => None,
                }
            }
        }
    };
}

model_fields!(
    body_pos: nbody x 3,
    body_quat: nbody x 4,
    body_ipos: nbody x 3,
    body_iquat: nbody x 4,
    body_mass: nbody x 1,
    body_subtreemass: nbody x 1,
    body_inertia: nbody x 3,
    body_invweight0: nbody x 2,
    jnt_pos: njnt x 3,
    jnt_axis: njnt x 3,
    jnt_stiffness: njnt x 1,
    jnt_range: njnt x 2,
    jnt_margin: njnt x 1,
    jnt_solref: njnt x 2,
    jnt_solimp: njnt x 5,
    dof_armature: nv x 1,
    dof_damping: nv x 1,
    dof_frictionloss: nv x 1,
    dof_solref: nv x 2,
    dof_solimp: nv x 5,
    dof_invweight0: nv x 1,
    geom_pos: ngeom x 3,
    geom_quat: ngeom x 4,
    geom_size: ngeom x 3,
    geom_friction: ngeom x 3,
    geom_solref: ngeom x 2,
    geom_solimp: ngeom x 5,
    geom_margin: ngeom x 1,
    geom_gap: ngeom x 1,
    geom_solmix: ngeom x 1,
    geom_rbound: ngeom x 1,
    site_pos: nsite x 3,
    site_quat: nsite x 4,
    actuator_gear: nu x 6,
    actuator_dynprm: nu x 10,
    actuator_gainprm: nu x 10,
    actuator_biasprm: nu x 10,
    actuator_ctrlrange: nu x 2,
    actuator_forcerange: nu x 2,
    qpos0: nq x 1,
    qpos_spring: nq x 1,
    wrap_prm: nwrap x 1,
    eq_solref: neq x 2,
    eq_solimp: neq x 5,
    eq_data: neq x 12,
    tendon_range: ntendon x 2,
    tendon_margin: ntendon x 1,
    tendon_stiffness: ntendon x 1,
    tendon_damping: ntendon x 1,
    tendon_frictionloss: ntendon x 1,
    tendon_lengthspring: ntendon x 2,
    tendon_length0: ntendon x 1,
    tendon_invweight0: ntendon x 1,
    tendon_solref_lim: ntendon x 2,
    tendon_solimp_lim: ntendon x 5,
    tendon_solref_fri: ntendon x 2,
    tendon_solimp_fri: ntendon x 5,
    pair_friction: npair x 5,
    pair_solref: npair x 2,
    pair_solreffriction: npair x 2,
    pair_solimp: npair x 5,
    pair_margin: npair x 1,
    pair_gap: npair x 1,
    site_size: nsite x 3,
    sensor_cutoff: nsensor x 1,
    sensor_noise: nsensor x 1,
    key_time: nkey x 1,
    key_qpos: nkey x 1 * nq,
    key_qvel: nkey x 1 * nv,
    key_act: nkey x 1 * na,
    key_ctrl: nkey x 1 * nu,
    key_mpos: nkey x 3 * nmocap,
    key_mquat: nkey x 4 * nmocap,
);

/// The table of the model's integer arrays ([`Model::INT_FIELDS`],
/// [`Model::int_field`]); their element types differ (`usize`, `i32`,
/// `u32`), so they are read as `i64` copies.
macro_rules! model_int_fields {
    ($($name:ident: $rows:ident x $width:literal),* $(,)?) => {
        impl Model {
            /// The integer arrays [`Model::int_field`] knows, with their shapes.
            pub const INT_FIELDS: &'static [FieldInfo] = &[$(FieldInfo { name: stringify!($name), rows: stringify!($rows), width: $width, cols: None }),*];

            /// An integer array by its MuJoCo name, as `i64`s.
            pub fn int_field(&self, name: &str) -> Option<Vec<i64>> {
                match name {
                    $(stringify!($name) => Some(self.$name.iter().map(|&x| x as i64).collect()),)*
                    _ => None,
                }
            }
        }
    };
}

model_int_fields!(
    body_parentid: nbody x 1,
    body_rootid: nbody x 1,
    body_weldid: nbody x 1,
    body_mocapid: nbody x 1,
    body_jntnum: nbody x 1,
    body_jntadr: nbody x 1,
    body_dofnum: nbody x 1,
    body_dofadr: nbody x 1,
    body_geomnum: nbody x 1,
    body_geomadr: nbody x 1,
    jnt_qposadr: njnt x 1,
    jnt_dofadr: njnt x 1,
    jnt_bodyid: njnt x 1,
    dof_bodyid: nv x 1,
    dof_jntid: nv x 1,
    dof_parentid: nv x 1,
    dof_Madr: nv x 1,
    dof_treeid: nv x 1,
    tree_dofadr: ntree x 1,
    tree_dofnum: ntree x 1,
    geom_bodyid: ngeom x 1,
    geom_contype: ngeom x 1,
    geom_conaffinity: ngeom x 1,
    geom_condim: ngeom x 1,
    geom_priority: ngeom x 1,
    site_bodyid: nsite x 1,
    actuator_trnid: nu x 1,
    tendon_adr: ntendon x 1,
    tendon_num: ntendon x 1,
    wrap_objid: nwrap x 1,
    ten_J_rownnz: ntendon x 1,
    ten_J_rowadr: ntendon x 1,
    ten_J_colind: nJten x 1,
    eq_obj1id: neq x 1,
    eq_obj2id: neq x 1,
    pair_geom1: npair x 1,
    pair_geom2: npair x 1,
    pair_dim: npair x 1,
    exclude_signature: nexclude x 1,
    sensor_type: nsensor x 1,
    sensor_datatype: nsensor x 1,
    sensor_needstage: nsensor x 1,
    sensor_objtype: nsensor x 1,
    sensor_objid: nsensor x 1,
    sensor_reftype: nsensor x 1,
    sensor_refid: nsensor x 1,
    sensor_dim: nsensor x 1,
    sensor_adr: nsensor x 1,
);

#[cfg(test)]
mod tests {
    use super::*;
    use mxt_scene::scene::{Actuator, Body, Geom, Joint};

    fn pendulum() -> Scene {
        let mut s = Scene::new("t");
        let mut b = Body::new("arm", 0);
        b.joints.push(Joint::new("hinge", JointType::Hinge));
        b.geoms.push(Geom::new(GeomType::Capsule, [0.05, 0.2, 0.0]));
        s.push_body(b);
        s
    }

    fn err(s: &Scene) -> String {
        match Model::from_scene(s) {
            Ok(_) => panic!("expected an error"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn layout_of_a_pendulum() {
        let m = Model::from_scene(&pendulum()).expect("model");
        assert_eq!((m.nq, m.nv, m.nbody, m.njnt, m.ngeom, m.nM), (1, 1, 2, 1, 1, 1));
        assert_eq!(m.dof_parentid, vec![-1]);
        assert_eq!(m.body_weldid, vec![0, 1]);
        assert!(m.body_mass[1] > 0.0);
    }

    #[test]
    fn unsupported_features_are_errors_that_name_them() {
        let mut s = pendulum();
        s.option.density = 1.2;
        assert!(err(&s).contains("fluid"), "{}", err(&s));

        let mut s = pendulum();
        s.option.integrator = Integrator::Implicit;
        assert!(err(&s).contains("implicit"));

        let mut s = pendulum();
        let mut a = Actuator::motor("m", "hinge", 1.0);
        a.dyntype = DynType::Filter;
        s.actuators.push(a);
        let e = err(&s);
        assert!(e.contains("'m'") && e.contains("dyntype"), "{e}");

        let mut s = pendulum();
        s.bodies[1].joints[0].kind = JointType::Ball;
        s.actuators.push(Actuator::motor("m", "hinge", 1.0));
        assert!(err(&s).contains("transmission"), "{}", err(&s));

        let mut s = pendulum();
        s.actuators.push(Actuator::motor("m", "nowhere", 1.0));
        assert!(err(&s).contains("'nowhere'"));
    }

    #[test]
    fn mujoco_joint_rules_are_enforced() {
        let mut s = pendulum();
        let mut child = Body::new("child", 1);
        child.joints.push(Joint::new("free", JointType::Free));
        child.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
        s.push_body(child);
        assert!(err(&s).contains("free joint"), "{}", err(&s));

        let mut s = pendulum();
        s.bodies[1].joints.insert(0, Joint::new("ball", JointType::Ball));
        assert!(err(&s).contains("followed by a rotation"), "{}", err(&s));
    }

    #[test]
    fn disable_flags_map_to_mujoco_bits() {
        let mut s = pendulum();
        s.option.flags.contact = false;
        s.option.flags.gravity = false;
        let m = Model::from_scene(&s).expect("model");
        assert_eq!(m.opt.disableflags, disable::CONTACT | disable::GRAVITY);
        assert!(m.disabled(disable::GRAVITY) && !m.disabled(disable::LIMIT));
    }
}
