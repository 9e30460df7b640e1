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

/// The constraint rows. `efc_J` is row-sparse, as MuJoCo's sparse
/// Jacobian: row `i` holds `efc_J_rownnz[i]` non-zeros at
/// `efc_J_rowadr(i) = i * row_cap`, with their columns (ascending) in
/// `efc_J_colind` and values in `efc_J`. A contact row's columns are the
/// dofs that move exactly one of its two bodies (the common ancestors'
/// columns cancel to zero), so a row costs what its chains cost, not `nv`.
#[derive(Clone, Debug)]
pub struct Efc {
    /// Most rows held.
    pub capacity: usize,
    /// Degrees of freedom (the dense width of `efc_J`).
    pub nv: usize,
    /// Column slots per row (the most non-zeros a row can have).
    pub row_cap: usize,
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
    /// Non-zeros of each row.
    pub efc_J_rownnz: Vec<usize>,
    /// Columns of the non-zeros (`row_cap` slots per row, ascending).
    pub efc_J_colind: Vec<usize>,
    /// Values of the non-zeros (`row_cap` slots per row).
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
    /// Empty rows for `nv` dofs, holding up to `capacity` rows of any
    /// sparsity (`row_cap = nv`).
    pub fn with_capacity(capacity: usize, nv: usize) -> Self {
        Self::with_row_cap(capacity, nv, nv)
    }

    /// Empty rows for `nv` dofs, holding up to `capacity` rows of at most
    /// `row_cap` non-zeros each.
    pub fn with_row_cap(capacity: usize, nv: usize, row_cap: usize) -> Self {
        let row_cap = row_cap.min(nv);
        Self {
            capacity,
            nv,
            row_cap,
            nefc: 0,
            ne: 0,
            nf: 0,
            nl: 0,
            overflow: 0,
            efc_type: vec![ConstraintType::Equality; capacity],
            efc_id: vec![0; capacity],
            efc_J_rownnz: vec![0; capacity],
            efc_J_colind: vec![0; capacity * row_cap],
            efc_J: vec![0.0; capacity * row_cap],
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

    /// The buffers [`Efc::with_row_cap`] allocates, by name, in bytes.
    pub fn buffer_bytes(capacity: usize, row_cap: usize) -> Vec<(&'static str, usize)> {
        use std::mem::size_of;
        let per_row = size_of::<ConstraintType>() + 2 * size_of::<usize>() + size_of::<ConstraintState>() + 14 * size_of::<f64>();
        vec![
            ("efc_J (nefc_max x row_cap, row-sparse)", capacity * row_cap * (size_of::<f64>() + size_of::<usize>())),
            ("efc rows", capacity * per_row),
        ]
    }

    /// Forgets every row (keeps the storage).
    pub fn clear(&mut self) {
        self.nefc = 0;
        self.ne = 0;
        self.nf = 0;
        self.nl = 0;
        self.overflow = 0;
    }

    /// MuJoCo's `efc_J_rowadr`: where row `i`'s non-zeros start.
    #[inline]
    pub fn rowadr(&self, i: usize) -> usize {
        i * self.row_cap
    }

    /// Row `i` of the Jacobian: its columns and values.
    #[inline]
    pub fn j_row(&self, i: usize) -> (&[usize], &[f64]) {
        let (a, n) = (i * self.row_cap, self.efc_J_rownnz[i]);
        (&self.efc_J_colind[a..a + n], &self.efc_J[a..a + n])
    }

    /// `J_i x`, over the row's non-zeros in column order.
    #[inline]
    pub fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (cols, vals) = self.j_row(i);
        let mut s = 0.0;
        for (&c, &v) in cols.iter().zip(vals) {
            s += v * x[c];
        }
        s
    }

    /// `out += s J_i'`.
    #[inline]
    pub fn row_add(&self, i: usize, s: f64, out: &mut [f64]) {
        let (cols, vals) = self.j_row(i);
        for (&c, &v) in cols.iter().zip(vals) {
            out[c] += s * v;
        }
    }

    /// Entry `(i, col)` of the Jacobian (0 off the row's non-zeros).
    pub fn j_at(&self, i: usize, col: usize) -> f64 {
        let (cols, vals) = self.j_row(i);
        cols.binary_search(&col).map(|k| vals[k]).unwrap_or(0.0)
    }

    /// Row `i` as a dense vector of `nv` (into `out`).
    pub fn j_dense(&self, i: usize, out: &mut [f64]) {
        out[..self.nv].fill(0.0);
        let (cols, vals) = self.j_row(i);
        for (&c, &v) in cols.iter().zip(vals) {
            out[c] = v;
        }
    }

    /// The whole Jacobian, dense `nefc x nv` row-major (for tests and tools;
    /// allocates).
    pub fn j_dense_all(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.nefc * self.nv];
        for i in 0..self.nefc {
            self.j_dense(i, &mut out[i * self.nv..(i + 1) * self.nv]);
        }
        out
    }

    /// Sets the first `nefc` rows from a dense `nefc x nv` row-major
    /// matrix (MuJoCo's dense `efc_J`), keeping each row's non-zeros; the
    /// rows of one elliptic contact (consecutive `ContactElliptic` rows of
    /// one `efc_id`, so set `efc_type` and `efc_id` first) get the union of
    /// their columns, as the solvers expect of them. Returns `false` (rows
    /// left empty) when a row does not fit `row_cap`.
    pub fn set_rows_dense(&mut self, dense: &[f64]) -> bool {
        let nv = self.nv;
        let mut i = 0;
        while i < self.nefc {
            let mut end = i + 1;
            if self.efc_type[i] == ConstraintType::ContactElliptic {
                while end < self.nefc && self.efc_type[end] == ConstraintType::ContactElliptic && self.efc_id[end] == self.efc_id[i] {
                    end += 1;
                }
            }
            let group = &dense[i * nv..end * nv];
            let cols: Vec<usize> = (0..nv).filter(|&c| (0..end - i).any(|r| group[r * nv + c] != 0.0)).collect();
            if cols.len() > self.row_cap {
                self.efc_J_rownnz[..self.nefc].fill(0);
                return false;
            }
            for r in i..end {
                let vals: Vec<f64> = cols.iter().map(|&c| dense[r * nv + c]).collect();
                self.set_row(r, &cols, &vals);
            }
            i = end;
        }
        true
    }

    /// Sets row `i` to the given columns (ascending) and values.
    pub fn set_row(&mut self, i: usize, cols: &[usize], vals: &[f64]) {
        let a = i * self.row_cap;
        let n = cols.len();
        self.efc_J_colind[a..a + n].copy_from_slice(cols);
        self.efc_J[a..a + n].copy_from_slice(vals);
        self.efc_J_rownnz[i] = n;
    }

    /// The writable slots of row `i` (`row_cap` columns and values); set
    /// `efc_J_rownnz[i]` to the number used.
    pub fn row_slots_mut(&mut self, i: usize) -> (&mut [usize], &mut [f64]) {
        let a = i * self.row_cap;
        (&mut self.efc_J_colind[a..a + self.row_cap], &mut self.efc_J[a..a + self.row_cap])
    }
}
