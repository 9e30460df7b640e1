//! The primal solvers: Newton (Hessian `M + J' D J` plus cone terms, dense
//! Cholesky) and CG (Polak-Ribiere, preconditioned by `M^-1`), sharing the
//! exact line search.

use super::{
    cone_hessian, cone_u, cone_zone, cost_scale, dot, gauss, is_elliptic, save_stat, update_rows, Rows, SolverStat, SolverStats, Workspace,
    Zone,
};
use crate::data::Data;
use crate::efc::{ConstraintState, ConstraintType, Efc};
use crate::inertia::{factor_ld, mul_m, solve_ld, solve_m};
use crate::model::Model;
use mxt_math::MINVAL;

/// Runs Newton (`newton`) or CG from the better of `qacc_warmstart` (when
/// `warm`) and `qacc_smooth`; leaves forces and states in `ws`.
pub(super) fn solve_primal(m: &Model, d: &Data, ws: &mut Workspace, stats: &mut SolverStats, qacc: &mut [f64], warm: bool, newton: bool) {
    let rows = Rows::new(d);
    let nv = m.nv;
    let scale = cost_scale(m);
    let tol = m.opt.tolerance;

    // Start: the warm start when it is no worse than qacc_smooth (whose Gauss term is 0).
    qacc.copy_from_slice(&d.qacc_smooth);
    let cost_smooth = point(m, d, &rows, ws, qacc);
    let mut cost = cost_smooth;
    stats.warmstarted = false;
    if warm {
        qacc.copy_from_slice(&d.qacc_warmstart);
        let cost_warm = point(m, d, &rows, ws, qacc);
        if cost_warm > cost_smooth {
            qacc.copy_from_slice(&d.qacc_smooth);
            cost = point(m, d, &rows, ws, qacc);
        } else {
            cost = cost_warm;
            stats.warmstarted = true;
        }
    }
    stats.start_cost = cost;
    stats.dense_dofs = 0;
    stats.partial_hessian = false;
    gradient(d, &rows, ws);
    if newton {
        row_patterns(m, &rows, ws);
        hessian(m, d, &rows, ws, stats);
        precondition_newton(m, ws);
    } else {
        ws.mgrad.copy_from_slice(&ws.grad);
        solve_m(m, d, &mut ws.mgrad);
    }
    for k in 0..nv {
        ws.search[k] = -ws.mgrad[k];
    }

    let mut iter = 0;
    while iter < m.opt.iterations as usize {
        let (alpha, neval, slope) = linesearch(m, d, &rows, ws, scale);
        if alpha == 0.0 {
            break;
        }
        for k in 0..nv {
            qacc[k] += alpha * ws.search[k];
            ws.ma[k] += alpha * ws.mv[k];
        }
        for i in 0..rows.nefc {
            ws.jar[i] += alpha * ws.jv[i];
        }
        ws.state_prev[..rows.nefc].copy_from_slice(&ws.state[..rows.nefc]);
        let old = cost;
        cost = gauss(d, qacc, &ws.ma) + update_rows(&rows, &ws.jar, &mut ws.force, &mut ws.state);
        if !newton {
            ws.grad_prev.copy_from_slice(&ws.grad);
            ws.mgrad_prev.copy_from_slice(&ws.mgrad);
        }
        gradient(d, &rows, ws);
        iter += 1;
        let nchange = (0..rows.nefc).filter(|&i| ws.state[i] != ws.state_prev[i]).count();
        let nactive = (0..rows.nefc).filter(|&i| ws.state[i] != ConstraintState::Satisfied).count();
        let improvement = scale * (old - cost);
        let gradnorm = scale * dot(&ws.grad, &ws.grad).sqrt();
        let mut stat = SolverStat { improvement, gradient: gradnorm, lineslope: slope, nactive, nchange, neval, nupdate: 0 };
        if improvement < tol || gradnorm < tol {
            save_stat(stats, iter - 1, stat);
            break;
        }
        if newton {
            // The Hessian depends on the states, and on the iterate for cone rows.
            let cones = (0..rows.nefc).any(|i| ws.state[i] == ConstraintState::Cone);
            if nchange > 0 || cones {
                hessian(m, d, &rows, ws, stats);
                stat.nupdate = 1;
            }
            precondition_newton(m, ws);
            for k in 0..nv {
                ws.search[k] = -ws.mgrad[k];
            }
        } else {
            ws.mgrad.copy_from_slice(&ws.grad);
            solve_m(m, d, &mut ws.mgrad);
            let mut num = 0.0;
            for k in 0..nv {
                num += ws.grad[k] * (ws.mgrad[k] - ws.mgrad_prev[k]);
            }
            let den = dot(&ws.grad_prev, &ws.mgrad_prev);
            let beta = if den.abs() < MINVAL { 0.0 } else { (num / den).max(0.0) };
            for k in 0..nv {
                ws.search[k] = -ws.mgrad[k] + beta * ws.search[k];
            }
        }
        save_stat(stats, iter - 1, stat);
    }
    stats.niter = iter;
    stats.cost = cost;
}

/// Sets `ma`, `jar`, forces and states at `qacc`; returns the primal cost.
fn point(m: &Model, d: &Data, rows: &Rows, ws: &mut Workspace, qacc: &[f64]) -> f64 {
    mul_m(m, d, qacc, &mut ws.ma);
    rows.mul_j(qacc, &mut ws.jar);
    for i in 0..rows.nefc {
        ws.jar[i] -= rows.efc.efc_aref[i];
    }
    gauss(d, qacc, &ws.ma) + update_rows(rows, &ws.jar, &mut ws.force, &mut ws.state)
}

/// `grad = M qacc - qfrc_smooth - J' force`.
fn gradient(d: &Data, rows: &Rows, ws: &mut Workspace) {
    rows.mul_jt(&ws.force, &mut ws.qfrc);
    for k in 0..rows.nv {
        ws.grad[k] = ws.ma[k] - d.qfrc_smooth[k] - ws.qfrc[k];
    }
}

/// `mgrad = H^-1 grad`: the tree-sparse factor for every dof, then the
/// dense block's factor for the dofs of the coupled trees.
fn precondition_newton(m: &Model, ws: &mut Workspace) {
    ws.mgrad.copy_from_slice(&ws.grad);
    solve_ld(m, &ws.hs, &ws.hs_dinv, &mut ws.mgrad);
    let nb = ws.nb;
    if nb > 0 {
        for p in 0..nb {
            ws.tmp[p] = ws.grad[ws.blk_dofs[p]];
        }
        chol_solve(&ws.h, nb, &mut ws.tmp[..nb]);
        for p in 0..nb {
            ws.mgrad[ws.blk_dofs[p]] = ws.tmp[p];
        }
    }
}

/// Whether row `i` enters the Hessian (quadratic, or a cone in its middle zone).
#[inline]
fn active(ws: &Workspace, i: usize) -> bool {
    matches!(ws.state[i], ConstraintState::Quadratic | ConstraintState::Cone)
}

/// Builds and factorizes `H = M + J' D J` (active rows) + `J_c' H_c J_c`
/// (cones in their middle zone). A row whose columns lie on one ancestor
/// chain (a body against the world, a limit, friction loss) adds to `H`
/// only where `qM` has entries, so those rows go into `qM`'s tree-sparse
/// layout, factorized by the same LDL' as `qM` (`ws.hs`). A row between two
/// trees (or two branches of one) couples them: the trees it touches form
/// one dense block (`ws.h`, Cholesky) holding their `M` and every active
/// row on them; the tree-sparse factor still serves the other dofs. A
/// block over `ws.nb_max` is not formed: each coupling row then adds only
/// its two chains' own terms to the tree-sparse factor (block Jacobi over
/// the chains), and the search direction is an inexact Newton step.
fn hessian(m: &Model, d: &Data, rows: &Rows, ws: &mut Workspace, stats: &mut SolverStats) {
    ws.nb = 0;
    if (0..rows.nefc).all(|i| !active(ws, i) || ws.pat_chain[i]) {
        hessian_sparse(m, d, rows, ws, false);
        return;
    }
    let nv = m.nv;
    for j in 0..nv {
        let p = m.dof_parentid[j];
        ws.dof_top[j] = if p < 0 { j } else { ws.dof_top[p as usize] };
    }
    ws.tree_coupled.fill(false);
    let efc = rows.efc;
    for i in 0..rows.nefc {
        if active(ws, i) && !ws.pat_chain[i] {
            for &c in efc.j_row(i).0 {
                ws.tree_coupled[ws.dof_top[c]] = true;
            }
        }
    }
    let mut nb = 0;
    for j in 0..nv {
        if ws.tree_coupled[ws.dof_top[j]] {
            ws.blk_pos[j] = nb;
            ws.blk_dofs[nb] = j;
            nb += 1;
        } else {
            ws.blk_pos[j] = usize::MAX;
        }
    }
    if nb > ws.nb_max {
        // Inexact Newton: the coupling rows' cross-tree curvature is left out.
        stats.partial_hessian = true;
        hessian_sparse(m, d, rows, ws, true);
        return;
    }
    hessian_sparse(m, d, rows, ws, false);
    if ws.h.len() < nb * nb {
        ws.h.resize(nb * nb, 0.0);
    }
    ws.nb = nb;
    stats.dense_dofs = nb;
    let (h, pos) = (&mut ws.h[..nb * nb], &ws.blk_pos);
    h.fill(0.0);
    for p in 0..nb {
        let i = ws.blk_dofs[p];
        let mut adr = m.dof_Madr[i];
        h[p * nb + p] = d.qM[adr];
        let mut j = m.dof_parentid[i];
        while j >= 0 {
            adr += 1;
            h[p * nb + pos[j as usize]] = d.qM[adr];
            j = m.dof_parentid[j as usize];
        }
    }
    let mut i = 0;
    while i < rows.nefc {
        let in_block = efc.efc_J_rownnz[i] > 0 && ws.blk_pos[efc.j_row(i).0[0]] != usize::MAX;
        if is_elliptic(efc, i) && ws.state[i] == ConstraintState::Cone {
            let dim = rows.cone(i).0;
            if in_block {
                // Lower triangle of J_c' H_c J_c.
                cone_weights(rows, i, ws);
                let (cols, _) = efc.j_row(i);
                let n = cols.len();
                for a in 0..dim {
                    let va = efc.j_row(i + a).1;
                    for pr in 0..n {
                        if va[pr] == 0.0 {
                            continue;
                        }
                        let r = ws.blk_pos[cols[pr]];
                        for pc in 0..=pr {
                            ws.h[r * nb + ws.blk_pos[cols[pc]]] += va[pr] * ws.cone_w[a * ws.row_cap + pc];
                        }
                    }
                }
            }
            i += dim;
            continue;
        }
        if in_block && ws.state[i] == ConstraintState::Quadratic {
            let (cols, vals) = efc.j_row(i);
            let di = efc.efc_D[i];
            for a in 0..cols.len() {
                if vals[a] == 0.0 {
                    continue;
                }
                let r = ws.blk_pos[cols[a]];
                let s = di * vals[a];
                for b in 0..=a {
                    if vals[b] != 0.0 {
                        ws.h[r * nb + ws.blk_pos[cols[b]]] += s * vals[b];
                    }
                }
            }
        }
        i += 1;
    }
    cholesky(&mut ws.h[..nb * nb], nb);
}

/// For the elliptic contact whose rows start at `i`: its cone Hessian `H_c`
/// into `ws.blk` and `W = H_c J_c` over the contact's columns (dim x
/// row_cap, row by row) into `ws.cone_w`. Returns the cone's dimension.
fn cone_weights(rows: &Rows, i: usize, ws: &mut Workspace) -> usize {
    let efc = rows.efc;
    let (dim, mu, fr) = rows.cone(i);
    cone_hessian(efc, i, dim, mu, &fr, &ws.jar, &mut ws.blk);
    let n = efc.efc_J_rownnz[i];
    let rc = ws.row_cap;
    for a in 0..dim {
        for p in 0..n {
            let mut s = 0.0;
            for b in 0..dim {
                s += ws.blk[6 * a + b] * efc.j_row(i + b).1[p];
            }
            ws.cone_w[a * rc + p] = s;
        }
    }
    dim
}

/// Sets, per row, whether its columns lie on one ancestor chain (the rows
/// of an elliptic contact share their columns).
fn row_patterns(m: &Model, rows: &Rows, ws: &mut Workspace) {
    let efc = rows.efc;
    let mut i = 0;
    while i < rows.nefc {
        let n = if is_elliptic(efc, i) { rows.cone(i).0 } else { 1 };
        let chain = is_chain(m, efc.j_row(i).0);
        ws.pat_chain[i..i + n].fill(chain);
        i += n;
    }
}

/// Whether each dof of the ascending list is an ancestor of the next.
fn is_chain(m: &Model, nz: &[usize]) -> bool {
    nz.windows(2).all(|w| {
        let mut p = m.dof_parentid[w[1]];
        while p > w[0] as i32 {
            p = m.dof_parentid[p as usize];
        }
        p == w[0] as i32
    })
}

/// Calls `add(a, b, adr)` for every pair of positions `b <= a` of the
/// chain `nz` (ascending dofs), with `adr` the address of
/// `(nz[a], nz[b])` in `qM`'s layout.
fn chain_pairs(m: &Model, nz: &[usize], mut add: impl FnMut(usize, usize, usize)) {
    for a in (0..nz.len()).rev() {
        let r = nz[a];
        let mut adr = m.dof_Madr[r];
        add(a, a, adr);
        let mut p = m.dof_parentid[r];
        let mut b = a;
        while b > 0 && p >= 0 {
            adr += 1;
            if p as usize == nz[b - 1] {
                add(a, b - 1, adr);
                b -= 1;
            }
            p = m.dof_parentid[p as usize];
        }
    }
}

/// `M` plus the active rows on one ancestor chain, in `qM`'s layout,
/// factorized by [`factor_ld`] into `ws.hs`. Rows between trees are left to
/// the dense block of [`hessian`]; with `split`, each adds its two chains'
/// own terms instead (dropping the cross-chain ones).
fn hessian_sparse(m: &Model, d: &Data, rows: &Rows, ws: &mut Workspace, split: bool) {
    if ws.hs.len() != m.nM {
        // Only a Data built for another model gets here.
        ws.hs = vec![0.0; m.nM];
    }
    ws.hs.copy_from_slice(&d.qM[..m.nM]);
    let efc = rows.efc;
    let mut i = 0;
    while i < rows.nefc {
        // A middle-zone cone's rows go in together; any other row alone
        // when quadratic (an elliptic contact's rows in its bottom zone too).
        let cone = is_elliptic(efc, i) && ws.state[i] == ConstraintState::Cone;
        let dim = if cone { rows.cone(i).0 } else { 1 };
        let take = cone || ws.state[i] == ConstraintState::Quadratic;
        if take && (ws.pat_chain[i] || split) {
            if cone {
                cone_weights(rows, i, ws);
            }
            let cols = efc.j_row(i).0;
            let (hs, w, rc) = (&mut ws.hs, &ws.cone_w, ws.row_cap);
            if ws.pat_chain[i] {
                add_chain(m, efc, i, dim, cone, cols, None, hs, w, rc);
            } else {
                let n = chain_parts(m, cols, &mut ws.part, &mut ws.part_dofs);
                for part in [&ws.part[..n], &ws.part[n..cols.len()]] {
                    for (k, &p) in part.iter().enumerate() {
                        ws.part_dofs[k] = cols[p];
                    }
                    add_chain(m, efc, i, dim, cone, &ws.part_dofs[..part.len()], Some(part), hs, w, rc);
                }
            }
        }
        i += dim;
    }
    factor_ld(m, &mut ws.hs, &mut ws.hs_dinv);
}

/// Adds row `i`'s terms (quadratic: `D J' J`; a middle-zone cone of `dim`
/// rows: `J_c' W` with `W` in `w`) over the chain `dofs` to `hs`; `pos`
/// maps the chain's entries to positions in the row (`None`: the row's own
/// columns).
#[allow(clippy::too_many_arguments)]
fn add_chain(
    m: &Model,
    efc: &Efc,
    i: usize,
    dim: usize,
    cone: bool,
    dofs: &[usize],
    pos: Option<&[usize]>,
    hs: &mut [f64],
    w: &[f64],
    rc: usize,
) {
    // The quadratic row on its own columns is the hot case (agents on a
    // floor): its values and D are read once, outside the pair loop.
    match (cone, pos) {
        (false, None) => {
            let (vals, di) = (efc.j_row(i).1, efc.efc_D[i]);
            chain_pairs(m, dofs, |a, b, adr| hs[adr] += di * vals[a] * vals[b]);
        }
        (false, Some(p)) => {
            let (vals, di) = (efc.j_row(i).1, efc.efc_D[i]);
            chain_pairs(m, dofs, |a, b, adr| hs[adr] += di * vals[p[a]] * vals[p[b]]);
        }
        (true, _) => {
            let at = |k: usize| pos.map_or(k, |p| p[k]);
            chain_pairs(m, dofs, |a, b, adr| {
                let (pa, pb) = (at(a), at(b));
                for r in 0..dim {
                    hs[adr] += efc.j_row(i + r).1[pa] * w[r * rc + pb];
                }
            });
        }
    }
}

/// Splits the ascending columns `cols` of a row into the chain of its
/// deepest column and the rest (a chain too, for any row between two
/// bodies): their positions, each ascending, go to `part[..n]` and
/// `part[n..]`; `flag` is scratch. Returns `n`. A row on one chain comes
/// back whole in the first part.
fn chain_parts(m: &Model, cols: &[usize], part: &mut [usize], flag: &mut [usize]) -> usize {
    let len = cols.len();
    if len == 0 {
        return 0;
    }
    // Walk up from the deepest column; ancestors have smaller indices.
    let mut next = cols[len - 1] as i32;
    for k in (0..len).rev() {
        let c = cols[k] as i32;
        while next > c {
            next = m.dof_parentid[next as usize];
        }
        flag[k] = usize::from(next == c);
    }
    let n = flag[..len].iter().sum::<usize>();
    let (mut a, mut b) = (0, n);
    for k in 0..len {
        if flag[k] == 1 {
            part[a] = k;
            a += 1;
        } else {
            part[b] = k;
            b += 1;
        }
    }
    n
}

/// In-place lower Cholesky of a row-major symmetric matrix (lower triangle read).
/// Pivots below `MINVAL` are clamped (the Hessian is positive definite; this
/// guards only round-off).
pub(crate) fn cholesky(h: &mut [f64], n: usize) {
    for j in 0..n {
        // Rows j and below, so row j can be read while later rows are written.
        let (upper, lower) = h[..n * n].split_at_mut((j + 1) * n);
        let row_j = &mut upper[j * n..(j + 1) * n];
        let pivot = (row_j[j] - dot_lanes(&row_j[..j], &row_j[..j])).max(MINVAL).sqrt();
        row_j[j] = pivot;
        let row_j = &row_j[..j];
        for row_i in lower.chunks_exact_mut(n) {
            row_i[j] = (row_i[j] - dot_lanes(&row_i[..j], row_j)) / pivot;
        }
    }
}

/// `x = (L L')^-1 x` for a factor from [`cholesky`].
pub(crate) fn chol_solve(l: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let row = &l[i * n..i * n + i];
        x[i] = (x[i] - dot_lanes(row, &x[..i])) / l[i * n + i];
    }
    // L' x = y by rows of L: once x[i] is final, subtract its column from the rest.
    for i in (0..n).rev() {
        let row = &l[i * n..i * n + i];
        let xi = x[i] / l[i * n + i];
        x[i] = xi;
        for (xk, lik) in x[..i].iter_mut().zip(row) {
            *xk -= lik * xi;
        }
    }
}

/// A dot product in four independent lanes (vectorizable; the order of the
/// additions differs from a plain loop only by rounding).
#[inline]
fn dot_lanes(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// A point of the line search: step, cost change, first and second derivatives.
#[derive(Clone, Copy)]
struct LsPoint {
    alpha: f64,
    cost: f64,
    d1: f64,
    d2: f64,
}

/// Exact line search along `ws.search`: 1-D Newton on the cost, safeguarded
/// by bracketing, until the derivative is below
/// `tolerance * ls_tolerance * |search| / scale` or `ls_iterations` evaluations.
/// Sets `ws.mv = M search`, `ws.jv = J search`; returns (step, evaluations, slope at 0 per unit search).
fn linesearch(m: &Model, d: &Data, rows: &Rows, ws: &mut Workspace, scale: f64) -> (f64, usize, f64) {
    let nv = m.nv;
    let snorm = dot(&ws.search, &ws.search).sqrt();
    if snorm < MINVAL {
        return (0.0, 0, 0.0);
    }
    mul_m(m, d, &ws.search, &mut ws.mv);
    rows.mul_j(&ws.search, &mut ws.jv);
    let mut c1 = 0.0;
    for k in 0..nv {
        c1 += ws.search[k] * (ws.ma[k] - d.qfrc_smooth[k]);
    }
    let c2 = dot(&ws.search, &ws.mv);
    let gtol = m.opt.tolerance * m.opt.ls_tolerance * snorm / scale;
    let eval = |alpha: f64| -> LsPoint {
        let [c, g1, g2] = ls_rows(rows, &ws.jar, &ws.jv, alpha);
        LsPoint { alpha, cost: alpha * c1 + 0.5 * alpha * alpha * c2 + c, d1: c1 + alpha * c2 + g1, d2: c2 + g2 }
    };
    let p0 = eval(0.0);
    let slope = p0.d1 / snorm;
    if p0.d1 >= -gtol {
        return (0.0, 1, slope);
    }
    let mut neval = 1;
    let mut lo = p0;
    let mut hi: Option<LsPoint> = None;
    let mut best = p0;
    let mut alpha = newton_step(&p0);
    let maxeval = (m.opt.ls_iterations as usize).max(1);
    while neval <= maxeval {
        let p = eval(alpha);
        neval += 1;
        if p.cost < best.cost {
            best = p;
        }
        if p.d1.abs() < gtol {
            return (p.alpha, neval, slope);
        }
        if p.d1 < 0.0 {
            lo = p;
        } else {
            hi = Some(p);
        }
        alpha = match hi {
            None => newton_step(&lo),
            Some(h) => {
                // Newton from the nearer-to-minimum side if it stays inside the
                // bracket, else the secant of the derivative (inside by construction).
                let a_lo = newton_step(&lo);
                let a_hi = newton_step(&h);
                let inside = |a: f64| a > lo.alpha && a < h.alpha;
                let secant = lo.alpha - lo.d1 * (h.alpha - lo.alpha) / (h.d1 - lo.d1);
                let cand = if inside(a_lo) && inside(a_hi) {
                    if lo.d1.abs() < h.d1.abs() {
                        a_lo
                    } else {
                        a_hi
                    }
                } else if inside(a_lo) {
                    a_lo
                } else if inside(a_hi) {
                    a_hi
                } else {
                    secant
                };
                if inside(cand) {
                    cand
                } else {
                    0.5 * (lo.alpha + h.alpha)
                }
            }
        };
        if hi.is_some_and(|h| h.alpha - lo.alpha <= MINVAL * (1.0 + lo.alpha.abs())) {
            break;
        }
    }
    (if best.alpha > 0.0 { best.alpha } else { 0.0 }, neval, slope)
}

#[inline]
fn newton_step(p: &LsPoint) -> f64 {
    p.alpha - p.d1 / p.d2.max(MINVAL)
}

/// A quadratic row `0.5 D x^2` at `x`, moving at `v` along the line.
#[inline]
fn quad(d: f64, x: f64, v: f64, c: &mut f64, g1: &mut f64, g2: &mut f64) {
    *c += 0.5 * d * x * x;
    *g1 += d * x * v;
    *g2 += d * v * v;
}

/// Constraint cost and its first two derivatives along `jar + alpha jv`.
fn ls_rows(rows: &Rows, jar: &[f64], jv: &[f64], alpha: f64) -> [f64; 3] {
    let efc = rows.efc;
    let (mut c, mut g1, mut g2) = (0.0, 0.0, 0.0);
    let mut i = 0;
    while i < rows.nefc {
        let (d, v) = (efc.efc_D[i], jv[i]);
        let x = jar[i] + alpha * v;
        match efc.efc_type[i] {
            ConstraintType::Equality => quad(d, x, v, &mut c, &mut g1, &mut g2),
            ConstraintType::FrictionDof | ConstraintType::FrictionTendon => {
                let (f, r) = (efc.efc_frictionloss[i], efc.efc_R[i]);
                if x <= -r * f {
                    c += -f * x - 0.5 * r * f * f;
                    g1 += -f * v;
                } else if x >= r * f {
                    c += f * x - 0.5 * r * f * f;
                    g1 += f * v;
                } else {
                    quad(d, x, v, &mut c, &mut g1, &mut g2);
                }
            }
            ConstraintType::ContactElliptic => {
                let (dim, mu, fr) = rows.cone(i);
                let mut xs = [0.0; 6];
                for j in 0..dim {
                    xs[j] = jar[i + j] + alpha * jv[i + j];
                }
                let mut u = [0.0; 6];
                let (n, t) = cone_u(dim, mu, &fr, &xs, &mut u);
                match cone_zone(mu, n, t) {
                    Zone::Top => {}
                    Zone::Bottom => {
                        for j in 0..dim {
                            quad(efc.efc_D[i + j], xs[j], jv[i + j], &mut c, &mut g1, &mut g2);
                        }
                    }
                    Zone::Middle => {
                        let dm = efc.efc_D[i] / (mu * mu * (1.0 + mu * mu));
                        let nv = mu * jv[i];
                        let (mut uv, mut vv) = (0.0, 0.0);
                        for j in 1..dim {
                            let vt = fr[j - 1] * jv[i + j];
                            uv += u[j] * vt;
                            vv += vt * vt;
                        }
                        let t1 = uv / t;
                        let t2 = (vv - t1 * t1).max(0.0) / t;
                        let nmt = n - mu * t;
                        let s = nv - mu * t1;
                        c += 0.5 * dm * nmt * nmt;
                        g1 += dm * nmt * s;
                        g2 += dm * (s * s - nmt * mu * t2);
                    }
                }
                i += dim;
                continue;
            }
            _ => {
                if x < 0.0 {
                    quad(d, x, v, &mut c, &mut g1, &mut g2);
                }
            }
        }
        i += 1;
    }
    [c, g1, g2]
}
