//! The device layout: the flattened model store and the per-world data slabs.
//!
//! **Model store.** Every distinct model of the batch (distinct `Arc`s) is
//! stored once, its arrays concatenated model after model: the integer
//! arrays (ids, addresses, types, flags) in one `i32` buffer `mi`, the real
//! arrays (poses, inertias, parameters, `qpos0`, options) in one `f32`
//! buffer `mf`. Each model has a header of [`HEADER_LEN`] integers in `mi`:
//! its sizes and flags (`H_NQ` ..), where each of its arrays starts in `mi`
//! or `mf` (`H_BODY_PARENTID` ..), and where each `Data` array starts inside
//! one world's slab (`D_*`, relative offsets). Stages find everything
//! through the header, so models of any shapes sit side by side without
//! padding to the largest one.
//!
//! **Data.** One `f32` buffer `d` holds every world's slab back to back;
//! a slab holds the world's `Data` arrays of [`DATA_FIELDS`] in that order
//! (its model's sizes). The world table gives each world its header, its
//! slab and its control offset. One world's slab is contiguous because one
//! thread steps one world from the first stage to the last.

use mxt_scene::scene::{BiasType, GainType, Integrator, JointType};
use mxt_sim::model::disable;
use mxt_sim::physics::Field;
use mxt_sim::Model;

// Joint, gain and bias codes in `mi`.
pub const JNT_FREE: i32 = 0;
pub const JNT_BALL: i32 = 1;
pub const JNT_SLIDE: i32 = 2;
pub const JNT_HINGE: i32 = 3;
pub const GAIN_FIXED: i32 = 0;
pub const GAIN_AFFINE: i32 = 1;
pub const BIAS_NONE: i32 = 0;
pub const BIAS_AFFINE: i32 = 1;
// Integrator codes (`H_INTEGRATOR`); `implicit` is refused.
pub const INT_EULER: i32 = 0;
pub const INT_IMPLICITFAST: i32 = 1;
pub const INT_RK4: i32 = 2;

// Field codes of instability records.
pub const FIELD_QPOS: u32 = 0;
pub const FIELD_QVEL: u32 = 1;
pub const FIELD_QACC: u32 = 2;

pub const DISABLE_SPRING: i32 = disable::SPRING as i32;
pub const DISABLE_DAMPER: i32 = disable::DAMPER as i32;
pub const DISABLE_GRAVITY: i32 = disable::GRAVITY as i32;
pub const DISABLE_CLAMPCTRL: i32 = disable::CLAMPCTRL as i32;
pub const DISABLE_ACTUATION: i32 = disable::ACTUATION as i32;
pub const DISABLE_CONSTRAINT: i32 = disable::CONSTRAINT as i32;
pub const DISABLE_FRICTIONLOSS: i32 = disable::FRICTIONLOSS as i32;
pub const DISABLE_LIMIT: i32 = disable::LIMIT as i32;
pub const DISABLE_CONTACT: i32 = disable::CONTACT as i32;
pub const DISABLE_WARMSTART: i32 = disable::WARMSTART as i32;
pub const DISABLE_REFSAFE: i32 = disable::REFSAFE as i32;

/// `mjMINVAL` (1e-15) in f32.
pub const MINVAL_F32: f32 = 1e-15;
/// `mjMAXVAL` (1e10) in f32.
pub const MAX_VAL_F32: f32 = 1e10;
pub const PI_F32: f32 = std::f32::consts::PI;

// ---- header: sizes and flags ----
pub const H_NQ: usize = 0;
pub const H_NV: usize = 1;
pub const H_NU: usize = 2;
pub const H_NBODY: usize = 3;
pub const H_NJNT: usize = 4;
pub const H_NM: usize = 5;
pub const H_NMOCAP: usize = 6;
pub const H_DISABLE: usize = 7;
/// 1 when Euler treats dof damping implicitly (`euler_damped`).
pub const H_EULERDAMP: usize = 8;
/// 1 when a bad state resets the world (autoreset not disabled).
pub const H_AUTORESET: usize = 9;

// ---- header: integer arrays (offsets in `mi`) ----
pub const H_BODY_PARENTID: usize = 10;
pub const H_BODY_ROOTID: usize = 11;
pub const H_BODY_MOCAPID: usize = 12;
pub const H_BODY_JNTNUM: usize = 13;
pub const H_BODY_JNTADR: usize = 14;
pub const H_BODY_DOFNUM: usize = 15;
pub const H_BODY_DOFADR: usize = 16;
pub const H_JNT_TYPE: usize = 17;
pub const H_JNT_QPOSADR: usize = 18;
pub const H_JNT_DOFADR: usize = 19;
pub const H_DOF_BODYID: usize = 20;
pub const H_DOF_JNTID: usize = 21;
pub const H_DOF_PARENTID: usize = 22;
pub const H_DOF_MADR: usize = 23;
pub const H_ACT_TRNID: usize = 24;
pub const H_ACT_GAINTYPE: usize = 25;
pub const H_ACT_BIASTYPE: usize = 26;
pub const H_ACT_CTRLLIMITED: usize = 27;
pub const H_ACT_FORCELIMITED: usize = 28;

// ---- header: real arrays (offsets in `mf`) ----
pub const H_BODY_POS: usize = 29;
pub const H_BODY_QUAT: usize = 30;
pub const H_BODY_IPOS: usize = 31;
pub const H_BODY_IQUAT: usize = 32;
pub const H_BODY_MASS: usize = 33;
pub const H_BODY_SUBTREEMASS: usize = 34;
pub const H_BODY_INERTIA: usize = 35;
pub const H_JNT_POS: usize = 36;
pub const H_JNT_AXIS: usize = 37;
pub const H_JNT_STIFFNESS: usize = 38;
pub const H_DOF_ARMATURE: usize = 39;
pub const H_DOF_DAMPING: usize = 40;
/// `actuator_gear[6 i]` only (joint transmissions use the first number).
pub const H_ACT_GEAR: usize = 41;
/// `actuator_gainprm[0..3]` per actuator (the ones the gain types read).
pub const H_ACT_GAINPRM: usize = 42;
/// `actuator_biasprm[0..3]` per actuator.
pub const H_ACT_BIASPRM: usize = 43;
pub const H_ACT_CTRLRANGE: usize = 44;
pub const H_ACT_FORCERANGE: usize = 45;
pub const H_QPOS0: usize = 46;
pub const H_QPOS_SPRING: usize = 47;
/// `[timestep, gravity x, y, z]`.
pub const H_OPT: usize = 48;
/// `ngeom`.
pub const H_NGEOM: usize = 49;
/// Contact capacity of a world (`Model::ncon_max`).
pub const H_NCONMAX: usize = 50;
/// Constraint-row capacity of a world (`Model::nefc_max`).
pub const H_NEFCMAX: usize = 51;
/// Offset in `mi` of the model's collision block (`collide::C_*`,
/// relative to it): geoms, candidate pairs and their mixed parameters.
pub const H_COL: usize = 52;
/// Offset in `mi` of the model's constraint block (`constraint::K_*`,
/// relative to it): limits, friction loss, solver options.
pub const H_CON: usize = 53;
/// `INT_*` code of the model's integrator.
pub const H_INTEGRATOR: usize = 54;
/// Number of standalone free bodies (`Model::free_standalone`), whose
/// gyroscopic forces implicitfast treats implicitly.
pub const H_NFREE: usize = 55;
/// Their body ids (offset in `mi`).
pub const H_FREE_STANDALONE: usize = 56;

// ---- header: Data arrays (offsets inside a world's slab) ----
pub const D_FIRST: usize = 57;
pub const D_TIME: usize = D_FIRST;
pub const D_QPOS: usize = D_FIRST + 1;
pub const D_QVEL: usize = D_FIRST + 2;
pub const D_QACC: usize = D_FIRST + 3;
pub const D_CTRL: usize = D_FIRST + 4;
pub const D_QFRC_APPLIED: usize = D_FIRST + 5;
pub const D_MOCAP_POS: usize = D_FIRST + 6;
pub const D_MOCAP_QUAT: usize = D_FIRST + 7;
pub const D_XPOS: usize = D_FIRST + 8;
pub const D_XQUAT: usize = D_FIRST + 9;
pub const D_XIPOS: usize = D_FIRST + 10;
pub const D_CVEL: usize = D_FIRST + 11;
pub const D_SUBTREE_COM: usize = D_FIRST + 12;
pub const D_XMAT: usize = D_FIRST + 13;
pub const D_XIMAT: usize = D_FIRST + 14;
pub const D_XANCHOR: usize = D_FIRST + 15;
pub const D_XAXIS: usize = D_FIRST + 16;
pub const D_CINERT: usize = D_FIRST + 17;
pub const D_CDOF: usize = D_FIRST + 18;
pub const D_CRB: usize = D_FIRST + 19;
pub const D_QM: usize = D_FIRST + 20;
pub const D_QLD: usize = D_FIRST + 21;
pub const D_QLDIAGINV: usize = D_FIRST + 22;
pub const D_ACT_LENGTH: usize = D_FIRST + 23;
pub const D_ACT_VELOCITY: usize = D_FIRST + 24;
pub const D_ACT_FORCE: usize = D_FIRST + 25;
pub const D_CDOF_DOT: usize = D_FIRST + 26;
pub const D_CACC: usize = D_FIRST + 27;
pub const D_CFRC_BODY: usize = D_FIRST + 28;
pub const D_QFRC_BIAS: usize = D_FIRST + 29;
pub const D_QFRC_PASSIVE: usize = D_FIRST + 30;
pub const D_QFRC_ACTUATOR: usize = D_FIRST + 31;
pub const D_QFRC_SMOOTH: usize = D_FIRST + 32;
pub const D_QACC_SMOOTH: usize = D_FIRST + 33;
pub const D_QH: usize = D_FIRST + 34;
pub const D_QHDIAGINV: usize = D_FIRST + 35;
/// `nv` numbers of scratch (Euler's acceleration).
pub const D_SCRATCH: usize = D_FIRST + 36;
/// Geom frames: `3 ngeom`, `9 ngeom`.
pub const D_GEOM_XPOS: usize = D_FIRST + 37;
pub const D_GEOM_XMAT: usize = D_FIRST + 38;
/// `[ncon, contacts dropped for want of capacity]` (whole numbers as f32).
pub const D_NCON: usize = D_FIRST + 39;
/// `ncon_max` contact records of [`CON_STRIDE`] numbers (`CON_*`).
pub const D_CONTACT: usize = D_FIRST + 40;
/// Constraint rows: `efc_J` dense (`nefc_max x nv`), then per row
/// [`EFC_STRIDE`] numbers (`E_*`).
pub const D_EFC_J: usize = D_FIRST + 41;
pub const D_EFC: usize = D_FIRST + 42;
/// `N_*`: row count, solver counters and costs.
pub const D_NEFC: usize = D_FIRST + 43;
pub const D_QACC_WARMSTART: usize = D_FIRST + 44;
pub const D_QFRC_CONSTRAINT: usize = D_FIRST + 45;
/// The solver's vectors (`S_*` times nv) and its dense Hessian (nv x nv).
pub const D_SOLVER: usize = D_FIRST + 46;
/// A contact's point Jacobian difference (6 x nv).
pub const D_CONS_JAC: usize = D_FIRST + 47;
/// implicitfast's `qDeriv` (`nM`, `qM`'s layout; empty under other integrators).
pub const D_QDERIV: usize = D_FIRST + 48;
/// implicitfast's dense system of one standalone free body: the 6 x 6
/// matrix row-major, then the right-hand side (empty without such bodies
/// or under other integrators).
pub const D_FREE_BLOCK: usize = D_FIRST + 49;
/// RK4's state during a step ([`rk_len`]; empty under other integrators).
pub const D_RK: usize = D_FIRST + 50;
/// Number of `Data` arrays in a slab.
pub const NDATA: usize = 51;

/// Length of [`D_FREE_BLOCK`] when used.
pub const FREE_BLOCK_LEN: usize = 42;

/// RK4's arrays inside [`D_RK`], in this order: the step's start time
/// (1), `rk_qpos` (nq), `rk_qvel` (nv), the stage velocities `rk_vel` and
/// accelerations `rk_acc` (4 nv each), the combined increments `rk_dvel`
/// and `rk_dacc` (nv each), as the CPU's `Data::rk_*`.
pub fn rk_len(nq: usize, nv: usize) -> usize {
    1 + nq + 11 * nv
}

// ---- one constraint row in a slab's `efc` array (MuJoCo's `efc_*`) ----
pub const E_TYPE: usize = 0;
pub const E_ID: usize = 1;
pub const E_POS: usize = 2;
pub const E_MARGIN: usize = 3;
pub const E_FRICTIONLOSS: usize = 4;
/// `efc_KBIP`: stiffness, damping, impedance, its derivative.
pub const E_K: usize = 5;
pub const E_B: usize = 6;
pub const E_IMP: usize = 7;
pub const E_IMPP: usize = 8;
pub const E_DIAGAPPROX: usize = 9;
pub const E_R: usize = 10;
pub const E_D: usize = 11;
pub const E_VEL: usize = 12;
pub const E_AREF: usize = 13;
pub const E_FORCE: usize = 14;
/// `mjtConstraintState` code.
pub const E_STATE: usize = 15;
/// The solver's `J qacc - aref`, `J search` and the previous state.
pub const E_JAR: usize = 16;
pub const E_JV: usize = 17;
pub const E_STATE_PREV: usize = 18;
/// Elliptic contact rows: the friction of the regularized cone (`contact.mu`).
pub const E_MU: usize = 19;
pub const EFC_STRIDE: usize = 20;

// ---- the `nefc` array ----
pub const N_NEFC: usize = 0;
/// Rows that did not fit `nefc_max` (MuJoCo's `mjWARN_CNSTRFULL`).
pub const N_OVERFLOW: usize = 1;
pub const N_NITER: usize = 2;
pub const N_COST: usize = 3;
pub const N_START_COST: usize = 4;
/// 1 once the solve of this step has converged or run out of iterations.
pub const N_DONE: usize = 5;
pub const N_WARMSTARTED: usize = 6;
pub const NEFC_LEN: usize = 7;

// ---- the solver's vectors, in units of nv inside `solver` ----
pub const S_MA: usize = 0;
pub const S_MV: usize = 1;
pub const S_GRAD: usize = 2;
pub const S_MGRAD: usize = 3;
pub const S_SEARCH: usize = 4;
pub const S_QFRC: usize = 5;
pub const S_GRAD_PREV: usize = 6;
pub const S_MGRAD_PREV: usize = 7;
/// The dense Hessian (and its Cholesky factor) follows the vectors, then
/// [`CONE_SCRATCH`] numbers for one elliptic cone (its `U`, the line
/// search's point, its 6 x 6 Hessian).
pub const S_H: usize = 8;
pub const CONE_SCRATCH: usize = 48;

// ---- one contact record (`mjContact`) in a slab's `contact` array ----
pub const CON_DIST: usize = 0;
pub const CON_POS: usize = 1;
/// Rows: normal (from geom 1 to geom 2), then the two tangents.
pub const CON_FRAME: usize = 4;
pub const CON_INCLUDEMARGIN: usize = 13;
pub const CON_FRICTION: usize = 14;
pub const CON_SOLREF: usize = 19;
pub const CON_SOLREFFRICTION: usize = 21;
pub const CON_SOLIMP: usize = 23;
pub const CON_DIM: usize = 28;
pub const CON_GEOM1: usize = 29;
pub const CON_GEOM2: usize = 30;
/// 1 when the contact lies in the gap (`dist > includemargin`), else 0.
pub const CON_EXCLUDE: usize = 31;
pub const CON_STRIDE: usize = 32;
/// Integers in one model header.
pub const HEADER_LEN: usize = D_FIRST + NDATA;

/// The `Data` arrays of a world's slab, in order: MuJoCo name and length
/// for model `m`.
pub fn data_fields(m: &Model) -> [(&'static str, usize); NDATA] {
    let (nq, nv, nu, nb, nj, nm, nmo) = (m.nq, m.nv, m.nu, m.nbody, m.njnt, m.nM, m.nmocap);
    // The integrators' arrays only where the model's integrator uses them.
    let implicitfast = m.opt.integrator == Integrator::ImplicitFast;
    [
        ("time", 1),
        ("qpos", nq),
        ("qvel", nv),
        ("qacc", nv),
        ("ctrl", nu),
        ("qfrc_applied", nv),
        ("mocap_pos", 3 * nmo),
        ("mocap_quat", 4 * nmo),
        ("xpos", 3 * nb),
        ("xquat", 4 * nb),
        ("xipos", 3 * nb),
        ("cvel", 6 * nb),
        ("subtree_com", 3 * nb),
        ("xmat", 9 * nb),
        ("ximat", 9 * nb),
        ("xanchor", 3 * nj),
        ("xaxis", 3 * nj),
        ("cinert", 10 * nb),
        ("cdof", 6 * nv),
        ("crb", 10 * nb),
        ("qM", nm),
        ("qLD", nm),
        ("qLDiagInv", nv),
        ("actuator_length", nu),
        ("actuator_velocity", nu),
        ("actuator_force", nu),
        ("cdof_dot", 6 * nv),
        ("cacc", 6 * nb),
        ("cfrc_body", 6 * nb),
        ("qfrc_bias", nv),
        ("qfrc_passive", nv),
        ("qfrc_actuator", nv),
        ("qfrc_smooth", nv),
        ("qacc_smooth", nv),
        ("qH", nm),
        ("qHDiagInv", nv),
        ("scratch", nv),
        ("geom_xpos", 3 * m.ngeom),
        ("geom_xmat", 9 * m.ngeom),
        ("ncon", 2),
        ("contact", CON_STRIDE * m.ncon_max),
        ("efc_J", m.nefc_max * nv),
        ("efc", EFC_STRIDE * m.nefc_max),
        ("nefc", NEFC_LEN),
        ("qacc_warmstart", nv),
        ("qfrc_constraint", nv),
        ("solver", S_H * nv + nv * nv + CONE_SCRATCH),
        ("cons_jac", 6 * nv),
        ("qDeriv", if implicitfast { nm } else { 0 }),
        ("free_block", if implicitfast && !m.free_standalone.is_empty() { FREE_BLOCK_LEN } else { 0 }),
        ("rk", if m.opt.integrator == Integrator::RK4 { rk_len(nq, nv) } else { 0 }),
    ]
}

/// The `INT_*` code of `m`'s integrator; `None` for one the device does not have.
pub fn integrator_code(m: &Model) -> Option<i32> {
    match m.opt.integrator {
        Integrator::Euler => Some(INT_EULER),
        Integrator::ImplicitFast => Some(INT_IMPLICITFAST),
        Integrator::RK4 => Some(INT_RK4),
        Integrator::Implicit => None,
    }
}

/// Index of a [`Field`]'s array in [`data_fields`].
pub fn data_index(f: Field) -> usize {
    (match f {
        Field::Time => D_TIME,
        Field::Qpos => D_QPOS,
        Field::Qvel => D_QVEL,
        Field::Qacc => D_QACC,
        Field::Ctrl => D_CTRL,
        Field::QfrcApplied => D_QFRC_APPLIED,
        Field::MocapPos => D_MOCAP_POS,
        Field::MocapQuat => D_MOCAP_QUAT,
        Field::Xpos => D_XPOS,
        Field::Xquat => D_XQUAT,
        Field::Xipos => D_XIPOS,
        Field::Cvel => D_CVEL,
        Field::SubtreeCom => D_SUBTREE_COM,
    }) - D_FIRST
}

/// One model's place in the store.
#[derive(Clone, Debug)]
pub struct ModelSlot {
    /// Offset of the header in `mi`.
    pub header: usize,
    /// Offsets of the `Data` arrays inside a slab (one per [`data_fields`] entry).
    pub data_offsets: [usize; NDATA],
    /// Length of one world's slab.
    pub slab_len: usize,
}

/// The flattened model store being built.
#[derive(Default, Debug)]
pub struct Store {
    pub mi: Vec<i32>,
    pub mf: Vec<f32>,
}

impl Store {
    pub(crate) fn ints(&mut self, v: impl IntoIterator<Item = i32>) -> i32 {
        let at = self.mi.len();
        self.mi.extend(v);
        at as i32
    }

    pub(crate) fn reals(&mut self, v: impl IntoIterator<Item = f64>) -> i32 {
        let at = self.mf.len();
        self.mf.extend(v.into_iter().map(|x| x as f32));
        at as i32
    }

    /// Appends model `m` (already checked to be supported) and returns its slot.
    pub fn push(&mut self, m: &Model) -> ModelSlot {
        let header = self.mi.len();
        self.mi.resize(header + HEADER_LEN, 0);
        let mut hd = [0i32; HEADER_LEN];
        let damped = !m.disabled(disable::EULERDAMP) && !m.disabled(disable::DAMPER) && m.dof_damping.iter().any(|&b| b > 0.0);
        hd[H_NQ] = m.nq as i32;
        hd[H_NV] = m.nv as i32;
        hd[H_NU] = m.nu as i32;
        hd[H_NBODY] = m.nbody as i32;
        hd[H_NJNT] = m.njnt as i32;
        hd[H_NM] = m.nM as i32;
        hd[H_NMOCAP] = m.nmocap as i32;
        hd[H_DISABLE] = m.opt.disableflags as i32;
        hd[H_EULERDAMP] = damped as i32;
        hd[H_AUTORESET] = !m.disabled(disable::AUTORESET) as i32;
        let u = |v: &[usize]| v.iter().map(|&x| x as i32).collect::<Vec<_>>();
        hd[H_BODY_PARENTID] = self.ints(u(&m.body_parentid));
        hd[H_BODY_ROOTID] = self.ints(u(&m.body_rootid));
        hd[H_BODY_MOCAPID] = self.ints(m.body_mocapid.iter().copied());
        hd[H_BODY_JNTNUM] = self.ints(u(&m.body_jntnum));
        hd[H_BODY_JNTADR] = self.ints(m.body_jntadr.iter().copied());
        hd[H_BODY_DOFNUM] = self.ints(u(&m.body_dofnum));
        hd[H_BODY_DOFADR] = self.ints(m.body_dofadr.iter().copied());
        hd[H_JNT_TYPE] = self.ints(m.jnt_type.iter().map(|t| match t {
            JointType::Free => JNT_FREE,
            JointType::Ball => JNT_BALL,
            JointType::Slide => JNT_SLIDE,
            JointType::Hinge => JNT_HINGE,
        }));
        hd[H_JNT_QPOSADR] = self.ints(u(&m.jnt_qposadr));
        hd[H_JNT_DOFADR] = self.ints(u(&m.jnt_dofadr));
        hd[H_DOF_BODYID] = self.ints(u(&m.dof_bodyid));
        hd[H_DOF_JNTID] = self.ints(u(&m.dof_jntid));
        hd[H_DOF_PARENTID] = self.ints(m.dof_parentid.iter().copied());
        hd[H_DOF_MADR] = self.ints(u(&m.dof_Madr));
        hd[H_ACT_TRNID] = self.ints(u(&m.actuator_trnid));
        hd[H_ACT_GAINTYPE] = self.ints(m.actuator_gaintype.iter().map(|g| match g {
            GainType::Fixed => GAIN_FIXED,
            GainType::Affine => GAIN_AFFINE,
        }));
        hd[H_ACT_BIASTYPE] = self.ints(m.actuator_biastype.iter().map(|g| match g {
            BiasType::None => BIAS_NONE,
            BiasType::Affine => BIAS_AFFINE,
        }));
        hd[H_ACT_CTRLLIMITED] = self.ints(m.actuator_ctrllimited.iter().map(|&b| b as i32));
        hd[H_ACT_FORCELIMITED] = self.ints(m.actuator_forcelimited.iter().map(|&b| b as i32));

        let ngain = m.actuator_gainprm.len() / m.nu.max(1);
        let nbias = m.actuator_biasprm.len() / m.nu.max(1);
        hd[H_BODY_POS] = self.reals(m.body_pos.iter().copied());
        hd[H_BODY_QUAT] = self.reals(m.body_quat.iter().copied());
        hd[H_BODY_IPOS] = self.reals(m.body_ipos.iter().copied());
        hd[H_BODY_IQUAT] = self.reals(m.body_iquat.iter().copied());
        hd[H_BODY_MASS] = self.reals(m.body_mass.iter().copied());
        hd[H_BODY_SUBTREEMASS] = self.reals(m.body_subtreemass.iter().copied());
        hd[H_BODY_INERTIA] = self.reals(m.body_inertia.iter().copied());
        hd[H_JNT_POS] = self.reals(m.jnt_pos.iter().copied());
        hd[H_JNT_AXIS] = self.reals(m.jnt_axis.iter().copied());
        hd[H_JNT_STIFFNESS] = self.reals(m.jnt_stiffness.iter().copied());
        hd[H_DOF_ARMATURE] = self.reals(m.dof_armature.iter().copied());
        hd[H_DOF_DAMPING] = self.reals(m.dof_damping.iter().copied());
        hd[H_ACT_GEAR] = self.reals((0..m.nu).map(|i| m.actuator_gear[6 * i]));
        hd[H_ACT_GAINPRM] = self.reals((0..m.nu).flat_map(|i| m.actuator_gainprm[ngain * i..ngain * i + 3].to_vec()));
        hd[H_ACT_BIASPRM] = self.reals((0..m.nu).flat_map(|i| m.actuator_biasprm[nbias * i..nbias * i + 3].to_vec()));
        hd[H_ACT_CTRLRANGE] = self.reals(m.actuator_ctrlrange.iter().copied());
        hd[H_ACT_FORCERANGE] = self.reals(m.actuator_forcerange.iter().copied());
        hd[H_QPOS0] = self.reals(m.qpos0.iter().copied());
        hd[H_QPOS_SPRING] = self.reals(m.qpos_spring.iter().copied());
        hd[H_OPT] = self.reals([m.opt.timestep, m.opt.gravity[0], m.opt.gravity[1], m.opt.gravity[2]]);
        hd[H_NGEOM] = m.ngeom as i32;
        hd[H_NCONMAX] = m.ncon_max as i32;
        hd[H_NEFCMAX] = m.nefc_max as i32;
        hd[H_COL] = crate::collide::push_block(self, m);
        hd[H_CON] = crate::constraint::push_block(self, m);
        // `unsupported` refused the integrators without a code.
        hd[H_INTEGRATOR] = integrator_code(m).unwrap_or(INT_EULER);
        hd[H_NFREE] = m.free_standalone.len() as i32;
        hd[H_FREE_STANDALONE] = self.ints(u(&m.free_standalone));

        let mut data_offsets = [0usize; NDATA];
        let mut at = 0;
        for (k, (_, len)) in data_fields(m).iter().enumerate() {
            data_offsets[k] = at;
            hd[D_FIRST + k] = at as i32;
            at += len;
        }
        self.mi[header..header + HEADER_LEN].copy_from_slice(&hd);
        ModelSlot { header, data_offsets, slab_len: at }
    }
}
