//! The primal solvers: Newton (Hessian `M + J' D J` plus cone terms, dense
//! Cholesky) and CG (Polak-Ribiere, preconditioned by `M^-1`), sharing the
//! exact line search.

use super::{
    cone_hessian, cone_u, cone_zone, cost_scale, dot, gauss, is_elliptic, save_stat, update_rows, Rows, SolverStat, SolverStats, Workspace,
    Zone,
};
use crate::data::Data;
use crate::efc::{ConstraintState, ConstraintType};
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
    gradient(d, &rows, ws);
    if newton {
        row_patterns(m, &rows, ws);
        hessian(m, d, &rows, ws);
        precondition_newton(m, ws, nv);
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
                hessian(m, d, &rows, ws);
                stat.nupdate = 1;
            }
            precondition_newton(m, ws, nv);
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

/// `mgrad = H^-1 grad` with the factor in `ws.h`.
fn precondition_newton(m: &Model, ws: &mut Workspace, nv: usize) {
    ws.mgrad.copy_from_slice(&ws.grad);
    if ws.h_sparse {
        solve_ld(m, &ws.hs, &ws.hs_dinv, &mut ws.mgrad);
    } else {
        chol_solve(&ws.h, nv, &mut ws.mgrad);
    }
}

/// Builds `H = M + J' D J` (active rows) + `J_c' H_c J_c` (cones in their middle
/// zone) in `ws.h` and factorizes it (lower Cholesky, in place).
fn hessian(m: &Model, d: &Data, rows: &Rows, ws: &mut Workspace) {
    if tree_sparse(rows, ws) {
        hessian_sparse(m, d, rows, ws);
        ws.h_sparse = true;
        return;
    }
    ws.h_sparse = false;
    let nv = m.nv;
    ws.h[..nv * nv].fill(0.0);
    for i in 0..nv {
        let mut adr = m.dof_Madr[i];
        ws.h[i * nv + i] = d.qM[adr];
        let mut j = m.dof_parentid[i];
        while j >= 0 {
            adr += 1;
            ws.h[i * nv + j as usize] = d.qM[adr];
            j = m.dof_parentid[j as usize];
        }
    }
    let efc = rows.efc;
    let mut i = 0;
    while i < rows.nefc {
        if is_elliptic(efc, i) && ws.state[i] == ConstraintState::Cone {
            // Lower triangle of J_c' H_c J_c.
            let dim = cone_weights(rows, i, ws);
            for a in 0..dim {
                let ja = efc.j_row(i + a);
                for r in 0..nv {
                    if ja[r] == 0.0 {
                        continue;
                    }
                    for c in 0..=r {
                        ws.h[r * nv + c] += ja[r] * ws.minv_jt[a * nv + c];
                    }
                }
            }
            i += dim;
            continue;
        }
        if ws.state[i] == ConstraintState::Quadratic {
            let row = efc.j_row(i);
            let mut nnz = 0;
            for (k, &x) in row.iter().enumerate() {
                if x != 0.0 {
                    ws.nz[nnz] = k;
                    nnz += 1;
                }
            }
            let di = efc.efc_D[i];
            for a in 0..nnz {
                let r = ws.nz[a];
                let s = di * row[r];
                for &c in &ws.nz[..=a] {
                    ws.h[r * nv + c] += s * row[c];
                }
            }
        }
        i += 1;
    }
    cholesky(&mut ws.h, nv);
}

/// For the elliptic contact whose rows start at `i`: its cone Hessian `H_c`
/// into `ws.blk` and `W = H_c J_c` (dim x nv, row by row) into `ws.minv_jt`.
/// Returns the cone's dimension.
fn cone_weights(rows: &Rows, i: usize, ws: &mut Workspace) -> usize {
    let (efc, nv) = (rows.efc, rows.nv);
    let (dim, mu, fr) = rows.cone(i);
    cone_hessian(efc, i, dim, mu, &fr, &ws.jar, &mut ws.blk);
    for a in 0..dim {
        for (col, w) in ws.minv_jt[a * nv..(a + 1) * nv].iter_mut().enumerate() {
            let mut s = 0.0;
            for b in 0..dim {
                s += ws.blk[6 * a + b] * efc.efc_J[(i + b) * nv + col];
            }
            *w = s;
        }
    }
    dim
}

/// Whether every active row (and every cone in its middle zone) touches only
/// dofs on one ancestor chain. Then `J' D J` has the sparsity of `qM` (a
/// contact of a body with the world, a joint limit, friction loss) and the
/// Hessian factorizes with `qM`'s tree-sparse LDL' instead of a dense
/// Cholesky. A contact between two trees couples them and needs the dense one.
fn tree_sparse(rows: &Rows, ws: &Workspace) -> bool {
    (0..rows.nefc).all(|i| !matches!(ws.state[i], ConstraintState::Quadratic | ConstraintState::Cone) || ws.pat_chain[i])
}

/// Fills the per-row patterns of the workspace (rows of an elliptic contact
/// share the union of their columns).
fn row_patterns(m: &Model, rows: &Rows, ws: &mut Workspace) {
    let (efc, nv) = (rows.efc, rows.nv);
    let mut i = 0;
    while i < rows.nefc {
        let n = if is_elliptic(efc, i) { rows.cone(i).0 } else { 1 };
        let pat = &mut ws.pat[i * nv..(i + 1) * nv];
        let mut nnz = 0;
        for k in 0..nv {
            if (i..i + n).any(|r| efc.efc_J[r * nv + k] != 0.0) {
                pat[nnz] = k;
                nnz += 1;
            }
        }
        let chain = is_chain(m, &pat[..nnz]);
        for r in i..i + n {
            if r > i {
                ws.pat.copy_within(i * nv..i * nv + nnz, r * nv);
            }
            ws.pat_len[r] = nnz;
            ws.pat_chain[r] = chain;
        }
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

/// Calls `add(r, c, adr)` for every pair `c <= r` of the chain `nz`, with
/// `adr` the address of (r, c) in `qM`'s layout.
fn chain_pairs(m: &Model, nz: &[usize], mut add: impl FnMut(usize, usize, usize)) {
    for a in (0..nz.len()).rev() {
        let r = nz[a];
        let mut adr = m.dof_Madr[r];
        add(r, r, adr);
        let mut p = m.dof_parentid[r];
        let mut b = a;
        while b > 0 && p >= 0 {
            adr += 1;
            if p as usize == nz[b - 1] {
                add(r, nz[b - 1], adr);
                b -= 1;
            }
            p = m.dof_parentid[p as usize];
        }
    }
}

/// [`hessian`] in `qM`'s layout, factorized by [`factor_ld`] (rows on ancestor chains only).
fn hessian_sparse(m: &Model, d: &Data, rows: &Rows, ws: &mut Workspace) {
    let nv = m.nv;
    if ws.hs.len() != m.nM {
        // Only a Data built for another model gets here.
        ws.hs = vec![0.0; m.nM];
    }
    ws.hs.copy_from_slice(&d.qM[..m.nM]);
    let efc = rows.efc;
    let mut i = 0;
    while i < rows.nefc {
        if is_elliptic(efc, i) && ws.state[i] == ConstraintState::Cone {
            let dim = cone_weights(rows, i, ws);
            let pat = &ws.pat[i * nv..i * nv + ws.pat_len[i]];
            let (hs, w) = (&mut ws.hs, &ws.minv_jt);
            chain_pairs(m, pat, |r, c, adr| {
                for a in 0..dim {
                    hs[adr] += efc.efc_J[(i + a) * nv + r] * w[a * nv + c];
                }
            });
            i += dim;
            continue;
        }
        if ws.state[i] == ConstraintState::Quadratic {
            let pat = &ws.pat[i * nv..i * nv + ws.pat_len[i]];
            let (row, di, hs) = (efc.j_row(i), efc.efc_D[i], &mut ws.hs);
            chain_pairs(m, pat, |r, c, adr| hs[adr] += di * row[r] * row[c]);
        }
        i += 1;
    }
    factor_ld(m, &mut ws.hs, &mut ws.hs_dinv);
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
