//! `Data`: the dynamic state and every intermediate of a step, as MuJoCo's
//! `mjData`. Every buffer is allocated once in [`Data::new`]; the stages only
//! write into them.

use crate::model::Model;

/// MuJoCo's `mjWarningStat`: how many passes hit a warning and what the
/// last one lost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WarningStat {
    /// Passes (steps, forwards) that hit it since the `Data` was made or reset.
    pub number: usize,
    /// What the last such pass lost (contacts or rows beyond the capacity).
    pub lastinfo: usize,
}

impl WarningStat {
    /// Counts a pass that lost `lost` items (nothing when 0).
    #[inline]
    pub fn record(&mut self, lost: usize) {
        if lost > 0 {
            self.number += 1;
            self.lastinfo = lost;
        }
    }
}

/// Why a `Data` was not made.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DataError {
    /// One `Data` would take more than the model's `memory_limit`.
    #[error(
        "model '{model}': one Data needs {bytes} bytes, over the limit of {limit} bytes (Model::memory_limit, \
         <size memory>); the largest buffer is {field} ({field_bytes} bytes): lower <size njmax>/<size nconmax>, \
         raise <size memory>, or pick a solver that needs less (CG keeps no nv x nv or nefc x nv scratch)"
    )]
    TooLarge { model: String, bytes: usize, limit: usize, field: &'static str, field_bytes: usize },
}

/// Simulation state and stage outputs. Field names and layouts are MuJoCo's.
#[derive(Clone, Debug)]
pub struct Data {
    // State and inputs.
    pub time: f64,
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    /// Actuator activations (none yet: dyntype none only).
    pub act: Vec<f64>,
    pub ctrl: Vec<f64>,
    pub qfrc_applied: Vec<f64>,
    /// Which equality constraints are on (reset from `Model::eq_active0`).
    pub eq_active: Vec<bool>,
    /// Per body: force (3) then torque (3), in world coordinates, applied at the body's centre of mass.
    pub xfrc_applied: Vec<f64>,
    pub mocap_pos: Vec<f64>,
    pub mocap_quat: Vec<f64>,

    // Outputs of the acceleration stages.
    pub qacc: Vec<f64>,
    pub qacc_smooth: Vec<f64>,
    pub qfrc_constraint: Vec<f64>,

    // Position dependent: kinematics.
    pub xpos: Vec<f64>,
    pub xquat: Vec<f64>,
    pub xmat: Vec<f64>,
    pub xipos: Vec<f64>,
    pub ximat: Vec<f64>,
    pub xanchor: Vec<f64>,
    pub xaxis: Vec<f64>,
    pub geom_xpos: Vec<f64>,
    pub geom_xmat: Vec<f64>,
    pub site_xpos: Vec<f64>,
    pub site_xmat: Vec<f64>,

    // Position dependent: com_pos, crb, factor_m, transmission.
    pub subtree_com: Vec<f64>,
    pub cinert: Vec<f64>,
    pub cdof: Vec<f64>,
    pub crb: Vec<f64>,
    /// Inertia in MuJoCo's tree-sparse layout (see `Model::dof_Madr`); [`Data::full_m`] expands it.
    pub qM: Vec<f64>,
    /// L'DL factor of `qM`, same layout: the diagonal holds D, the rest L.
    pub qLD: Vec<f64>,
    pub qLDiagInv: Vec<f64>,
    /// Tendon lengths and their Jacobians (row-sparse in `Model::ten_J_colind`'s layout, as in MuJoCo 4).
    pub ten_length: Vec<f64>,
    pub ten_J: Vec<f64>,
    pub actuator_length: Vec<f64>,
    pub moment_rownnz: Vec<usize>,
    pub moment_rowadr: Vec<usize>,
    pub moment_colind: Vec<usize>,
    pub actuator_moment: Vec<f64>,

    // Velocity dependent.
    pub ten_velocity: Vec<f64>,
    pub actuator_velocity: Vec<f64>,
    pub cvel: Vec<f64>,
    pub cdof_dot: Vec<f64>,
    pub qfrc_bias: Vec<f64>,
    pub qfrc_spring: Vec<f64>,
    pub qfrc_damper: Vec<f64>,
    pub qfrc_passive: Vec<f64>,

    // Control dependent.
    pub actuator_force: Vec<f64>,
    pub qfrc_actuator: Vec<f64>,
    pub qfrc_smooth: Vec<f64>,

    // Integrators.
    /// L'DL factor of the modified inertia (M + h D) of Euler and implicitfast, `qM`'s layout.
    pub qH: Vec<f64>,
    pub qHDiagInv: Vec<f64>,
    /// d(qfrc_passive + qfrc_actuator)/d qvel restricted to `qM`'s layout (symmetric part).
    pub qDeriv: Vec<f64>,

    /// Contacts of the last collision pass (capacity `Model::ncon_max`).
    pub contact: crate::collision::Contacts,
    /// Constraint rows and forces of the last step (capacity `Model::nefc_max`).
    pub efc: crate::efc::Efc,
    /// Accelerations the solver starts from (the last step's `qacc`).
    pub qacc_warmstart: Vec<f64>,
    /// Iterations the last constraint solve took.
    pub solver_niter: usize,
    /// Per-iteration statistics and costs of the last constraint solve.
    pub solver_stats: crate::solver::SolverStats,
    /// A copy of `Model::stat_meaninertia` made by [`Data::new`], kept for
    /// readers of the former field; the solvers read the model's.
    pub stat_meaninertia: f64,
    /// MuJoCo's `mjWARN_CONTACTFULL`: passes whose contacts did not all fit
    /// `Model::ncon_max` (the dropped ones make no force).
    pub warning_contactfull: WarningStat,
    /// MuJoCo's `mjWARN_CNSTRFULL`: passes whose constraint rows did not
    /// all fit `Model::nefc_max`.
    pub warning_cnstrfull: WarningStat,
    /// Steps not integrated because `opt.integrator` is one mxt-sim does
    /// not implement (`implicit`; see [`crate::integrate::integrate`]).
    pub warning_badintegrator: WarningStat,

    // Sensors (docs/sim.md, "Sensors").
    /// Every sensor's values, sensor `i` at `Model::sensor_adr[i] .. + sensor_dim[i]`.
    pub sensordata: Vec<f64>,
    /// Per body: linear velocity of its subtree's centre of mass (`mj_subtreeVel`, 3 per body).
    pub subtree_linvel: Vec<f64>,
    /// Per body: angular momentum of its subtree about the subtree's centre of mass (3 per body).
    pub subtree_angmom: Vec<f64>,
    /// Com-based body accelerations with gravity as the world's (`mj_rnePostConstraint`, 6 per body).
    pub cacc: Vec<f64>,
    /// Com-based interaction force of each body with its parent (6 per body).
    pub cfrc_int: Vec<f64>,
    /// Com-based external force on each body: applied wrenches and contacts (6 per body).
    pub cfrc_ext: Vec<f64>,

    // Scratch (not part of MuJoCo's public data, kept here so no stage allocates).
    /// `rne`'s body accelerations and forces (MuJoCo keeps them local to `mj_rne`).
    pub(crate) rne_cacc: Vec<f64>,
    pub(crate) cfrc_body: Vec<f64>,
    pub(crate) scratch_nv: Vec<f64>,
    pub(crate) rk_qpos: Vec<f64>,
    pub(crate) rk_qvel: Vec<f64>,
    /// Stage velocities (4 x nv) and accelerations (4 x nv) of RK4.
    pub(crate) rk_vel: Vec<f64>,
    pub(crate) rk_acc: Vec<f64>,
    pub(crate) rk_dvel: Vec<f64>,
    pub(crate) rk_dacc: Vec<f64>,
    /// Contact Jacobian difference of the constraint stage (6 x
    /// `Model::efc_row_cap`), its columns and their signs.
    pub(crate) cons_jac: Vec<f64>,
    pub(crate) cons_cols: Vec<usize>,
    pub(crate) cons_sign: Vec<f64>,
    /// Scratch of the constraint solvers.
    pub(crate) solver_ws: crate::solver::Workspace,
}

impl Data {
    /// Allocates every buffer and sets the state to the model's reference
    /// pose (qpos0, zero velocity and controls, mocap bodies at their model pose).
    /// It does not check the size: [`Data::try_new`] does, for models that
    /// may be large ([`Model::memory_per_world`]).
    pub fn new(m: &Model) -> Data {
        Data::with_capacities(m, m.ncon_max, m.nefc_max)
    }

    /// As [`Data::new`], refusing (instead of trying to allocate) a `Data`
    /// larger than `Model::memory_limit`, with an error that names the
    /// largest buffer.
    pub fn try_new(m: &Model) -> Result<Data, DataError> {
        let parts = buffer_bytes(m);
        let bytes: usize = parts.iter().map(|(_, b)| b).sum();
        if bytes > m.memory_limit {
            let (field, field_bytes) = parts.iter().copied().max_by_key(|(_, b)| *b).unwrap_or(("none", 0));
            return Err(DataError::TooLarge { model: m.name.clone(), bytes, limit: m.memory_limit, field, field_bytes });
        }
        Ok(Data::new(m))
    }

    /// A `Data` without room for contacts or rows (for the position passes
    /// of [`crate::setconst`]).
    pub(crate) fn scratch(m: &Model) -> Data {
        Data::with_capacities(m, 0, 0)
    }

    fn with_capacities(m: &Model, ncon: usize, nefc: usize) -> Data {
        let (nq, nv, nu, nb, nj, ng, ns) = (m.nq, m.nv, m.nu, m.nbody, m.njnt, m.ngeom, m.nsite);
        let mut moment_rowadr = Vec::with_capacity(nu);
        let mut adr = 0;
        for i in 0..nu {
            moment_rowadr.push(adr);
            adr += m.actuator_momentnum[i];
        }
        let njmom = adr;
        let mut d = Data {
            time: 0.0,
            qpos: m.qpos0.clone(),
            qvel: vec![0.0; nv],
            act: Vec::new(),
            ctrl: vec![0.0; nu],
            qfrc_applied: vec![0.0; nv],
            eq_active: m.eq_active0.clone(),
            xfrc_applied: vec![0.0; 6 * nb],
            mocap_pos: vec![0.0; 3 * m.nmocap],
            mocap_quat: vec![0.0; 4 * m.nmocap],
            qacc: vec![0.0; nv],
            qacc_smooth: vec![0.0; nv],
            qfrc_constraint: vec![0.0; nv],
            xpos: vec![0.0; 3 * nb],
            xquat: vec![0.0; 4 * nb],
            xmat: vec![0.0; 9 * nb],
            xipos: vec![0.0; 3 * nb],
            ximat: vec![0.0; 9 * nb],
            xanchor: vec![0.0; 3 * nj],
            xaxis: vec![0.0; 3 * nj],
            geom_xpos: vec![0.0; 3 * ng],
            geom_xmat: vec![0.0; 9 * ng],
            site_xpos: vec![0.0; 3 * ns],
            site_xmat: vec![0.0; 9 * ns],
            subtree_com: vec![0.0; 3 * nb],
            cinert: vec![0.0; 10 * nb],
            cdof: vec![0.0; 6 * nv],
            crb: vec![0.0; 10 * nb],
            qM: vec![0.0; m.nM],
            qLD: vec![0.0; m.nM],
            qLDiagInv: vec![0.0; nv],
            ten_length: vec![0.0; m.ntendon],
            ten_J: vec![0.0; m.nJten],
            ten_velocity: vec![0.0; m.ntendon],
            actuator_length: vec![0.0; nu],
            moment_rownnz: m.actuator_momentnum.clone(),
            moment_rowadr,
            moment_colind: vec![0; njmom],
            actuator_moment: vec![0.0; njmom],
            actuator_velocity: vec![0.0; nu],
            cvel: vec![0.0; 6 * nb],
            cdof_dot: vec![0.0; 6 * nv],
            qfrc_bias: vec![0.0; nv],
            qfrc_spring: vec![0.0; nv],
            qfrc_damper: vec![0.0; nv],
            qfrc_passive: vec![0.0; nv],
            actuator_force: vec![0.0; nu],
            qfrc_actuator: vec![0.0; nv],
            qfrc_smooth: vec![0.0; nv],
            qH: vec![0.0; m.nM],
            qHDiagInv: vec![0.0; nv],
            qDeriv: vec![0.0; m.nM],
            contact: crate::collision::Contacts::with_capacity(ncon),
            efc: crate::efc::Efc::with_row_cap(nefc, nv, m.efc_row_cap),
            qacc_warmstart: vec![0.0; nv],
            solver_niter: 0,
            solver_stats: crate::solver::SolverStats::new(),
            stat_meaninertia: m.stat_meaninertia,
            warning_contactfull: WarningStat::default(),
            warning_cnstrfull: WarningStat::default(),
            warning_badintegrator: WarningStat::default(),
            sensordata: vec![0.0; m.nsensordata],
            subtree_linvel: vec![0.0; 3 * nb],
            subtree_angmom: vec![0.0; 3 * nb],
            cacc: vec![0.0; 6 * nb],
            cfrc_int: vec![0.0; 6 * nb],
            cfrc_ext: vec![0.0; 6 * nb],
            rne_cacc: vec![0.0; 6 * nb],
            cfrc_body: vec![0.0; 6 * nb],
            scratch_nv: vec![0.0; nv],
            rk_qpos: vec![0.0; nq],
            rk_qvel: vec![0.0; nv],
            rk_vel: vec![0.0; 4 * nv],
            rk_acc: vec![0.0; 4 * nv],
            rk_dvel: vec![0.0; nv],
            rk_dacc: vec![0.0; nv],
            cons_jac: vec![0.0; 6 * m.efc_row_cap],
            cons_cols: vec![0; m.efc_row_cap],
            cons_sign: vec![0.0; m.efc_row_cap],
            solver_ws: crate::solver::Workspace::for_solver(nefc, nv, (m.efc_row_cap, m.efc_minv_cap()), m.nM, m.opt.solver),
        };
        d.solver_ws.limit_dense(m.memory_limit.saturating_sub(m.memory_per_world()));
        d.reset(m);
        d
    }

    /// Returns to the reference pose: qpos0, zero velocity, controls, applied
    /// forces and time; mocap bodies at their model pose.
    pub fn reset(&mut self, m: &Model) {
        self.time = 0.0;
        self.qpos.copy_from_slice(&m.qpos0);
        self.qvel.fill(0.0);
        self.act.fill(0.0);
        self.ctrl.fill(0.0);
        self.qfrc_applied.fill(0.0);
        self.eq_active.copy_from_slice(&m.eq_active0);
        self.xfrc_applied.fill(0.0);
        self.qacc.fill(0.0);
        // mj_resetData clears every stage output, sensordata included.
        self.sensordata.fill(0.0);
        self.warning_contactfull = WarningStat::default();
        self.warning_cnstrfull = WarningStat::default();
        self.warning_badintegrator = WarningStat::default();
        for b in 0..m.nbody {
            let id = m.body_mocapid[b];
            if id >= 0 {
                let id = id as usize;
                self.mocap_pos[3 * id..3 * id + 3].copy_from_slice(&m.body_pos[3 * b..3 * b + 3]);
                self.mocap_quat[4 * id..4 * id + 4].copy_from_slice(&m.body_quat[4 * b..4 * b + 4]);
            }
        }
    }

    /// The inertia `qM` as a dense row-major nv x nv matrix (MuJoCo's `mj_fullM`).
    pub fn full_m(&self, m: &Model) -> Vec<f64> {
        full_from_sparse(m, &self.qM)
    }

    /// The actuator moment matrix as a dense row-major nu x nv matrix.
    pub fn moment_dense(&self, m: &Model) -> Vec<f64> {
        let mut out = vec![0.0; m.nu * m.nv];
        for i in 0..m.nu {
            for k in 0..self.moment_rownnz[i] {
                let a = self.moment_rowadr[i] + k;
                out[i * m.nv + self.moment_colind[a]] = self.actuator_moment[a];
            }
        }
        out
    }
}

/// The buffers [`Data::new`] allocates for `m`, by name, in bytes: every
/// array of the state and of the stages, the contact list, the constraint
/// rows and the solver's scratch (sized for `m.opt.solver`).
pub fn buffer_bytes(m: &Model) -> Vec<(&'static str, usize)> {
    use std::mem::size_of;
    let f = size_of::<f64>();
    let (nq, nv, nu, nb, nj, ng, ns) = (m.nq, m.nv, m.nu, m.nbody, m.njnt, m.ngeom, m.nsite);
    let njmom: usize = m.actuator_momentnum.iter().sum();
    // Counts of f64 per dimension, as allocated in `with_capacities`.
    let per_nv = 18 + 2 * 6 + 2 * 4;
    // (The last five: subtree_linvel, subtree_angmom, cacc, cfrc_int, cfrc_ext.)
    let per_body = 6 + 3 + 4 + 9 + 3 + 9 + 3 + 10 + 10 + 6 + 6 + 6 + 3 + 3 + 6 + 6 + 6;
    let small = f
        * (2 * nq
            + per_nv * nv
            + per_body * nb
            + 6 * nj
            + 12 * ng
            + 12 * ns
            + 7 * m.nmocap
            + 4 * m.nM
            + 4 * nu
            + njmom
            + 2 * m.ntendon
            + m.nJten
            + m.nsensordata)
        + size_of::<usize>() * (2 * nu + njmom);
    let mut out = vec![
        ("state and stage arrays", small),
        ("solver_stats", crate::solver::NSOLVER * size_of::<crate::solver::SolverStat>()),
        ("contact (ncon_max contacts)", m.ncon_max * size_of::<crate::collision::Contact>()),
    ];
    out.push(("contact Jacobian scratch (6 x efc_row_cap)", m.efc_row_cap * (7 * f + size_of::<usize>())));
    out.extend(crate::efc::Efc::buffer_bytes(m.nefc_max, m.efc_row_cap));
    out.extend(crate::solver::Workspace::buffer_bytes(m.nefc_max, nv, (m.efc_row_cap, m.efc_minv_cap()), m.nM, m.opt.solver));
    out
}

/// Bytes one constraint row adds to a `Data` of `m` (its row-sparse
/// `efc_J`, the row arrays and the solver's per-row scratch), which the
/// default row capacity rule divides its budget by.
pub fn efc_row_bytes(m: &Model) -> usize {
    let total = |v: Vec<(&'static str, usize)>| v.iter().map(|(_, b)| b).sum::<usize>();
    let ws = |n: usize| total(crate::solver::Workspace::buffer_bytes(n, m.nv, (m.efc_row_cap, m.efc_minv_cap()), m.nM, m.opt.solver));
    total(crate::efc::Efc::buffer_bytes(1, m.efc_row_cap)) + ws(1) - ws(0)
}

/// Expands a symmetric matrix in `qM`'s tree-sparse layout to dense row-major nv x nv.
pub fn full_from_sparse(m: &Model, sparse: &[f64]) -> Vec<f64> {
    let nv = m.nv;
    let mut out = vec![0.0; nv * nv];
    for i in 0..nv {
        let mut adr = m.dof_Madr[i];
        out[i * nv + i] = sparse[adr];
        let mut j = m.dof_parentid[i];
        while j >= 0 {
            adr += 1;
            let j_ = j as usize;
            out[i * nv + j_] = sparse[adr];
            out[j_ * nv + i] = sparse[adr];
            j = m.dof_parentid[j_];
        }
    }
    out
}

/// One name table for [`Data::field`], [`Data::field_mut`] and [`Data::FIELD_NAMES`].
macro_rules! data_fields {
    ($($name:ident),* $(,)?) => {
        impl Data {
            /// The names of the `f64` fields that [`Data::field`] knows.
            pub const FIELD_NAMES: &'static [&'static str] = &[$(stringify!($name)),*];

            /// A field by its MuJoCo name (the `f64` arrays of this struct).
            pub fn field(&self, name: &str) -> Option<&[f64]> {
                match name {
                    $(stringify!($name) => Some(&self.$name),)*
                    _ => None,
                }
            }

            /// A field by its MuJoCo name, writable (to start a stage from
            /// another simulator's intermediate results).
            pub fn field_mut(&mut self, name: &str) -> Option<&mut [f64]> {
                match name {
                    $(stringify!($name) => Some(&mut self.$name),)*
                    _ => None,
                }
            }
        }
    };
}

data_fields!(
    qpos,
    qvel,
    act,
    ctrl,
    qfrc_applied,
    xfrc_applied,
    mocap_pos,
    mocap_quat,
    qacc,
    qacc_smooth,
    qfrc_constraint,
    xpos,
    xquat,
    xmat,
    xipos,
    ximat,
    xanchor,
    xaxis,
    geom_xpos,
    geom_xmat,
    site_xpos,
    site_xmat,
    subtree_com,
    cinert,
    cdof,
    crb,
    qM,
    qLD,
    qLDiagInv,
    ten_length,
    ten_J,
    ten_velocity,
    actuator_length,
    actuator_moment,
    actuator_velocity,
    cvel,
    cdof_dot,
    qfrc_bias,
    qfrc_spring,
    qfrc_damper,
    qfrc_passive,
    actuator_force,
    qfrc_actuator,
    qfrc_smooth,
    qH,
    qHDiagInv,
    qDeriv,
    sensordata,
    subtree_linvel,
    subtree_angmom,
    cacc,
    cfrc_int,
    cfrc_ext,
);

impl Data {
    /// Sets `qM` from a dense row-major nv x nv matrix (its lower tree-sparse part).
    pub fn set_full_m(&mut self, m: &Model, dense: &[f64]) {
        let nv = m.nv;
        for i in 0..nv {
            let mut adr = m.dof_Madr[i];
            self.qM[adr] = dense[i * nv + i];
            let mut j = m.dof_parentid[i];
            while j >= 0 {
                adr += 1;
                self.qM[adr] = dense[i * nv + j as usize];
                j = m.dof_parentid[j as usize];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mxt_scene::scene::{Body, Geom, GeomType, Joint, JointType, Scene};

    fn model() -> Model {
        let mut s = Scene::new("t");
        let mut b = Body::new("ball", 0);
        b.pos = [0.0, 0.0, 2.0];
        b.joints.push(Joint::new("free", JointType::Free));
        b.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
        s.push_body(b);
        let mut mocap = Body::new("target", 0);
        mocap.mocap = true;
        mocap.pos = [1.0, 2.0, 3.0];
        mocap.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
        s.push_body(mocap);
        Model::from_scene(&s).expect("model")
    }

    #[test]
    fn new_data_is_at_the_reference_pose() {
        let m = model();
        let d = Data::new(&m);
        assert_eq!(d.qpos, vec![0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(d.mocap_pos, vec![1.0, 2.0, 3.0]);
        assert_eq!(d.mocap_quat, vec![1.0, 0.0, 0.0, 0.0]);
        assert_eq!(d.qM.len(), m.nM);
    }

    #[test]
    fn every_field_name_resolves_both_ways() {
        let m = model();
        let mut d = Data::new(&m);
        for name in Data::FIELD_NAMES {
            let n = d.field(name).expect("known").len();
            assert_eq!(d.field_mut(name).expect("known").len(), n, "{name}");
        }
        assert!(d.field("no_such_field").is_none());
    }

    #[test]
    fn a_free_body_falls_with_gravity() {
        let m = model();
        let mut d = Data::new(&m);
        crate::forward(&m, &mut d);
        assert!((d.qacc[2] + 9.81).abs() < 1e-12, "{:?}", d.qacc);
        assert!(d.qacc.iter().enumerate().all(|(i, a)| i == 2 || a.abs() < 1e-12));
        let dense = d.full_m(&m);
        let mut back = Data::new(&m);
        back.set_full_m(&m, &dense);
        assert_eq!(back.qM, d.qM);
    }
}
