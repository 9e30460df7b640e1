//! The joint-space inertia: composite rigid bodies (`crb`, MuJoCo's
//! `mj_crb`/`mj_makeM`), its L'DL factorization in the tree-sparse layout
//! (`factor_m`, `mj_factorM`) and solves with it (`solve_m`, `mj_solveM`).
//!
//! The layout is MuJoCo's classic one: row i of the lower triangle holds
//! M(i,i), M(i,p(i)), M(i,p(p(i))), ... where p is `dof_parentid`, starting at
//! `dof_Madr[i]`. Because a dof's ancestors are its only non-zero columns, the
//! factorization has no fill-in.

use crate::data::Data;
use crate::model::Model;
use crate::spatial::{dot6, mul_inert_vec};
use mxt_math::MINVAL;

/// Composite inertias (`crb`) and the inertia matrix `qM`, armature included.
pub fn crb(m: &Model, d: &mut Data) {
    d.crb.copy_from_slice(&d.cinert);
    for i in (1..m.nbody).rev() {
        let p = m.body_parentid[i];
        // Trees do not share an origin, so nothing accumulates into the world.
        if p > 0 {
            for k in 0..10 {
                d.crb[10 * p + k] += d.crb[10 * i + k];
            }
        }
    }
    for i in 0..m.nv {
        let b = m.dof_bodyid[i];
        let cdof_i = &d.cdof[6 * i..6 * i + 6];
        let buf = mul_inert_vec(&d.crb[10 * b..10 * b + 10], cdof_i);
        let mut adr = m.dof_Madr[i];
        d.qM[adr] = dot6(cdof_i, &buf) + m.dof_armature[i];
        let mut j = m.dof_parentid[i];
        while j >= 0 {
            adr += 1;
            let j_ = j as usize;
            d.qM[adr] = dot6(&d.cdof[6 * j_..6 * j_ + 6], &buf);
            j = m.dof_parentid[j_];
        }
    }
}

/// Factorizes `qM` into `qLD` and `qLDiagInv`.
pub fn factor_m(m: &Model, d: &mut Data) {
    d.qLD.copy_from_slice(&d.qM);
    factor_ld(m, &mut d.qLD, &mut d.qLDiagInv);
}

/// In-place L'DL factorization of a symmetric matrix in `qM`'s layout.
/// Non-positive pivots are clamped to `MINVAL` as MuJoCo does.
pub fn factor_ld(m: &Model, ld: &mut [f64], diag_inv: &mut [f64]) {
    let nv = m.nv;
    for k in (0..nv).rev() {
        let kk = m.dof_Madr[k];
        if ld[kk] < MINVAL {
            ld[kk] = MINVAL;
        }
        // Rows of k's ancestors lie before row k: split so both can be borrowed.
        let (before, row_k) = ld.split_at_mut(kk);
        let dkk = row_k[0];
        let mut off = 1;
        let mut i = m.dof_parentid[k];
        while i >= 0 {
            let i_ = i as usize;
            let tmp = row_k[off] / dkk;
            // M(i,j) -= M(k,j) M(k,i) / M(k,k) for j = i and i's ancestors,
            // which are exactly row k's entries from (k,i) on.
            let cnt = row_len(m, i_);
            let ia = m.dof_Madr[i_];
            for (a, b) in before[ia..ia + cnt].iter_mut().zip(&row_k[off..off + cnt]) {
                *a -= tmp * b;
            }
            row_k[off] = tmp;
            i = m.dof_parentid[i_];
            off += 1;
        }
    }
    for i in 0..nv {
        diag_inv[i] = 1.0 / ld[m.dof_Madr[i]];
    }
}

/// Number of stored entries of row `i` (the dof and its ancestors).
#[inline]
fn row_len(m: &Model, i: usize) -> usize {
    if i + 1 < m.nv {
        m.dof_Madr[i + 1] - m.dof_Madr[i]
    } else {
        m.nM - m.dof_Madr[i]
    }
}

/// `x = M^-1 x` with the factor in `qLD`.
pub fn solve_m(m: &Model, d: &Data, x: &mut [f64]) {
    solve_ld(m, &d.qLD, &d.qLDiagInv, x);
}

/// `x = (L'DL)^-1 x` for a factor from [`factor_ld`].
pub fn solve_ld(m: &Model, ld: &[f64], diag_inv: &[f64], x: &mut [f64]) {
    solve_ld_range(m, ld, diag_inv, x, 0..m.nv);
}

/// [`solve_ld`] on the dofs `dofs` alone, which must be closed under
/// `dof_parentid` (e.g. the dofs of whole kinematic trees): for an `x` that
/// is zero outside `dofs`, the result inside `dofs` is bit for bit that of
/// the full solve (whose result outside is zero for a positive definite
/// factor), and `x` outside is left untouched. Its cost is that of the
/// range's rows instead of all nv.
pub(crate) fn solve_ld_range(m: &Model, ld: &[f64], diag_inv: &[f64], x: &mut [f64], dofs: std::ops::Range<usize>) {
    // x <- L'^-1 x
    for i in dofs.clone().rev() {
        let xi = x[i];
        if xi == 0.0 {
            continue;
        }
        let mut adr = m.dof_Madr[i] + 1;
        let mut j = m.dof_parentid[i];
        while j >= 0 {
            x[j as usize] -= ld[adr] * xi;
            adr += 1;
            j = m.dof_parentid[j as usize];
        }
    }
    // x <- D^-1 x
    for i in dofs.clone() {
        x[i] *= diag_inv[i];
    }
    // x <- L^-1 x
    for i in dofs {
        let mut adr = m.dof_Madr[i] + 1;
        let mut j = m.dof_parentid[i];
        let mut s = 0.0;
        while j >= 0 {
            s += ld[adr] * x[j as usize];
            adr += 1;
            j = m.dof_parentid[j as usize];
        }
        x[i] -= s;
    }
}

/// `res = M vec` with `qM` in its tree-sparse layout (MuJoCo's `mj_mulM`).
pub fn mul_m(m: &Model, d: &Data, vec: &[f64], res: &mut [f64]) {
    mul_sym(m, &d.qM, vec, res);
}

/// `res = A vec` for a symmetric `A` in `qM`'s layout.
pub fn mul_sym(m: &Model, a: &[f64], vec: &[f64], res: &mut [f64]) {
    for i in 0..m.nv {
        res[i] = a[m.dof_Madr[i]] * vec[i];
    }
    for i in 0..m.nv {
        let mut adr = m.dof_Madr[i] + 1;
        let mut j = m.dof_parentid[i];
        while j >= 0 {
            let j_ = j as usize;
            res[i] += a[adr] * vec[j_];
            res[j_] += a[adr] * vec[i];
            adr += 1;
            j = m.dof_parentid[j_];
        }
    }
}
