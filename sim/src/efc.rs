//! The constraint rows of one step (MuJoCo's `efc_*` arrays), shared by the
//! constraint assembly stage (which fills them) and the solvers (which read
//! them and write forces).
//!
//! Rows are stored in MuJoCo's order: equality, friction loss, limits, then
//! contacts. The capacity is fixed when the model is built, so filling the
//! rows never allocates; a step that needs more rows reports it through
//! [`Efc::overflow`] instead of silently dropping them.

/// Constraint row type, in MuJoCo's `mjtConstraint` order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConstraintType {
    Equality,
    FrictionDof,
    FrictionTendon,
    LimitJoint,
    LimitTendon,
    ContactFrictionless,
    ContactPyramidal,
    ContactElliptic,
}

impl ConstraintType {
    /// MuJoCo's integer code (`mjCNSTR_*`), for comparison with the oracle.
    pub fn code(self) -> i32 {
        self as i32
    }

    /// The type for MuJoCo's integer code.
    pub fn from_code(code: i32) -> Option<Self> {
        use ConstraintType::*;
        Some(match code {
            0 => Equality,
            1 => FrictionDof,
            2 => FrictionTendon,
            3 => LimitJoint,
            4 => LimitTendon,
            5 => ContactFrictionless,
            6 => ContactPyramidal,
            7 => ContactElliptic,
            _ => return None,
        })
    }

    /// Whether the row belongs to a contact.
    pub fn is_contact(self) -> bool {
        matches!(self, ConstraintType::ContactFrictionless | ConstraintType::ContactPyramidal | ConstraintType::ContactElliptic)
    }
}

/// Row state after the solve, in MuJoCo's `mjtConstraintState` order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConstraintState {
    Satisfied,
    Quadratic,
    LinearNeg,
    LinearPos,
    Cone,
}

impl ConstraintState {
    /// MuJoCo's integer code (`mjCNSTRSTATE_*`).
    pub fn code(self) -> i32 {
        self as i32
    }
}

/// The constraint rows. `efc_J` is dense, row-major `nefc x nv`.
#[derive(Clone, Debug)]
pub struct Efc {
    /// Most rows held.
    pub capacity: usize,
    /// Degrees of freedom (row length of `efc_J`).
    pub nv: usize,
    /// Rows in use.
    pub nefc: usize,
    /// Equality rows (first `ne` rows).
    pub ne: usize,
    /// Friction-loss rows (next `nf`).
    pub nf: usize,
    /// Limit rows (next `nl`); contact rows follow.
    pub nl: usize,
    /// Rows the last assembly needed beyond the capacity (0 when all fit).
    pub overflow: usize,
    pub efc_type: Vec<ConstraintType>,
    /// Joint, dof or contact id the row belongs to.
    pub efc_id: Vec<usize>,
    pub efc_J: Vec<f64>,
    pub efc_pos: Vec<f64>,
    pub efc_margin: Vec<f64>,
    pub efc_frictionloss: Vec<f64>,
    pub efc_diagApprox: Vec<f64>,
    /// Stiffness, damping, impedance, impedance derivative (4 per row).
    pub efc_KBIP: Vec<f64>,
    pub efc_D: Vec<f64>,
    pub efc_R: Vec<f64>,
    pub efc_vel: Vec<f64>,
    pub efc_aref: Vec<f64>,
    pub efc_force: Vec<f64>,
    pub efc_state: Vec<ConstraintState>,
}

impl Efc {
    /// Empty rows for `nv` dofs, holding up to `capacity` rows.
    pub fn with_capacity(capacity: usize, nv: usize) -> Self {
        Self {
            capacity,
            nv,
            nefc: 0,
            ne: 0,
            nf: 0,
            nl: 0,
            overflow: 0,
            efc_type: vec![ConstraintType::Equality; capacity],
            efc_id: vec![0; capacity],
            efc_J: vec![0.0; capacity * nv],
            efc_pos: vec![0.0; capacity],
            efc_margin: vec![0.0; capacity],
            efc_frictionloss: vec![0.0; capacity],
            efc_diagApprox: vec![0.0; capacity],
            efc_KBIP: vec![0.0; 4 * capacity],
            efc_D: vec![0.0; capacity],
            efc_R: vec![0.0; capacity],
            efc_vel: vec![0.0; capacity],
            efc_aref: vec![0.0; capacity],
            efc_force: vec![0.0; capacity],
            efc_state: vec![ConstraintState::Satisfied; capacity],
        }
    }

    /// The buffers [`Efc::with_capacity`] allocates, by name, in bytes.
    pub fn buffer_bytes(capacity: usize, nv: usize) -> Vec<(&'static str, usize)> {
        use std::mem::size_of;
        let per_row = size_of::<ConstraintType>() + size_of::<usize>() + size_of::<ConstraintState>() + 14 * size_of::<f64>();
        vec![("efc_J (nefc_max x nv, dense)", capacity * nv * size_of::<f64>()), ("efc rows", capacity * per_row)]
    }

    /// Forgets every row (keeps the storage).
    pub fn clear(&mut self) {
        self.nefc = 0;
        self.ne = 0;
        self.nf = 0;
        self.nl = 0;
        self.overflow = 0;
    }

    /// Row `i` of the Jacobian.
    pub fn j_row(&self, i: usize) -> &[f64] {
        &self.efc_J[i * self.nv..(i + 1) * self.nv]
    }

    /// Row `i` of the Jacobian, writable.
    pub fn j_row_mut(&mut self, i: usize) -> &mut [f64] {
        let nv = self.nv;
        &mut self.efc_J[i * nv..(i + 1) * nv]
    }
}
