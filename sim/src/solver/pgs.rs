//! PGS: projected Gauss-Seidel on the dual,
//! `min_f 0.5 f' (J M^-1 J' + R) f + f' (J qacc_smooth - aref)`,
//! with friction loss in its box, one-sided rows non-negative and elliptic
//! cones in `{f0 >= |f_j / friction_j|}`. `v = M^-1 J' f` is kept up to date
//! so a row update costs what its bodies' trees cost and no nefc x nefc matrix is formed.

use super::{cost_scale, is_elliptic, save_stat, update_rows, Rows, SolverStat, SolverStats, Workspace};
use crate::data::Data;
use crate::efc::{ConstraintState, ConstraintType};
use crate::inertia::solve_ld_range;
use crate::model::Model;
use mxt_math::MINVAL;

pub(super) fn solve_dual(m: &Model, d: &Data, ws: &mut Workspace, stats: &mut SolverStats, qacc: &mut [f64], warm: bool) {
    let rows = Rows::new(d);
    let (n, nv) = (rows.nefc, m.nv);
    let efc = rows.efc;
    let scale = cost_scale(m);

    // M^-1 J_i' is non-zero only on the trees of row i's two bodies (M is
    // block-diagonal by tree): solved there, in the dense scratch `tmp`.
    let cap = ws.minv_cap;
    let x = &mut ws.tmp;
    x[..nv].fill(0.0);
    for i in 0..n {
        let (cols, vals) = efc.j_row(i);
        let rng = match (cols.first(), cols.last()) {
            (Some(&a), Some(&b)) => {
                let (ta, tb) = (m.tree_dofs(m.dof_treeid[a]), m.tree_dofs(m.dof_treeid[b]));
                if ta == tb {
                    [ta.start, ta.end, tb.end, tb.end]
                } else {
                    [ta.start, ta.end, tb.start, tb.end]
                }
            }
            _ => [0; 4],
        };
        for (&c, &v) in cols.iter().zip(vals) {
            x[c] = v;
        }
        solve_ld_range(m, &d.qLD, &d.qLDiagInv, x, rng[0]..rng[1]);
        solve_ld_range(m, &d.qLD, &d.qLDiagInv, x, rng[2]..rng[3]);
        ws.adiag[i] = efc.row_dot(i, x) + efc.efc_R[i];
        let dst = &mut ws.minv_jt[i * cap..(i + 1) * cap];
        let n1 = rng[1] - rng[0];
        dst[..n1].copy_from_slice(&x[rng[0]..rng[1]]);
        dst[n1..n1 + rng[3] - rng[2]].copy_from_slice(&x[rng[2]..rng[3]]);
        x[rng[0]..rng[1]].fill(0.0);
        x[rng[2]..rng[3]].fill(0.0);
        ws.minv_rng[i] = rng;
    }
    rows.mul_j(&d.qacc_smooth, &mut ws.b);
    for i in 0..n {
        ws.b[i] -= efc.efc_aref[i];
    }

    // Warm start: the forces the primal update gives at qacc_warmstart, kept
    // when their dual cost beats zero force (whose cost is 0).
    ws.force[..n].fill(0.0);
    stats.warmstarted = false;
    let mut cost = 0.0;
    if warm {
        rows.mul_j(&d.qacc_warmstart, &mut ws.jar);
        for i in 0..n {
            ws.jar[i] -= efc.efc_aref[i];
        }
        update_rows(&rows, &ws.jar, &mut ws.force, &mut ws.state);
        velocity(ws, n, nv);
        let c = dual_cost(&rows, ws);
        if c < 0.0 {
            cost = c;
            stats.warmstarted = true;
        } else {
            ws.force[..n].fill(0.0);
        }
    }
    velocity(ws, n, nv);
    stats.start_cost = cost;

    let tol = m.opt.tolerance;
    let mut iter = 0;
    while iter < m.opt.iterations as usize {
        let mut i = 0;
        while i < n {
            if is_elliptic(efc, i) {
                let dim = rows.cone(i).0;
                cone_block(&rows, ws, i, dim);
                i += dim;
                continue;
            }
            let r = residual(&rows, ws, i);
            let f = ws.force[i];
            let mut fnew = f - r / ws.adiag[i];
            match efc.efc_type[i] {
                ConstraintType::Equality => {}
                ConstraintType::FrictionDof | ConstraintType::FrictionTendon => {
                    let fl = efc.efc_frictionloss[i];
                    fnew = fnew.clamp(-fl, fl);
                }
                _ => fnew = fnew.max(0.0),
            }
            apply(ws, i, fnew - f);
            i += 1;
        }
        let old = cost;
        cost = dual_cost(&rows, ws);
        iter += 1;
        let improvement = scale * (old - cost);
        let nactive = (0..n).filter(|&i| ws.force[i] != 0.0).count();
        save_stat(stats, iter - 1, SolverStat { improvement, nactive, ..SolverStat::default() });
        if improvement < tol {
            break;
        }
    }
    stats.niter = iter;
    stats.cost = cost;

    for k in 0..nv {
        qacc[k] = d.qacc_smooth[k] + ws.qacc[k];
    }
    dual_states(&rows, ws);
}

/// `v = M^-1 J' f` from scratch (into `ws.qacc`).
fn velocity(ws: &mut Workspace, n: usize, nv: usize) {
    ws.qacc[..nv].fill(0.0);
    for i in 0..n {
        let f = ws.force[i];
        if f != 0.0 {
            add_minv(ws, i, f);
        }
    }
}

/// `ws.qacc += s (M^-1 J')_i` over the row's two dof ranges.
#[inline]
fn add_minv(ws: &mut Workspace, i: usize, s: f64) {
    let r = ws.minv_rng[i];
    let vals = &ws.minv_jt[i * ws.minv_cap..];
    let n1 = r[1] - r[0];
    for (v, x) in ws.qacc[r[0]..r[1]].iter_mut().zip(&vals[..n1]) {
        *v += s * x;
    }
    for (v, x) in ws.qacc[r[2]..r[3]].iter_mut().zip(&vals[n1..n1 + r[3] - r[2]]) {
        *v += s * x;
    }
}

/// `J_a (M^-1 J')_b'`: row `a` of the Jacobian against row `b` of `M^-1 J'`.
#[inline]
fn j_minv(efc: &crate::efc::Efc, ws: &Workspace, a: usize, b: usize) -> f64 {
    let r = ws.minv_rng[b];
    let vals = &ws.minv_jt[b * ws.minv_cap..];
    let n1 = r[1] - r[0];
    let (cols, jv) = efc.j_row(a);
    let mut s = 0.0;
    for (&c, &v) in cols.iter().zip(jv) {
        let x = if (r[0]..r[1]).contains(&c) {
            vals[c - r[0]]
        } else if (r[2]..r[3]).contains(&c) {
            vals[n1 + c - r[2]]
        } else {
            0.0
        };
        s += v * x;
    }
    s
}

/// Row `i` of the dual gradient `A f + b` (A = J M^-1 J' + R).
#[inline]
fn residual(rows: &Rows, ws: &Workspace, i: usize) -> f64 {
    rows.efc.row_dot(i, &ws.qacc) + rows.efc.efc_R[i] * ws.force[i] + ws.b[i]
}

/// Changes `f_i` by `delta`, keeping `v` consistent.
#[inline]
fn apply(ws: &mut Workspace, i: usize, delta: f64) {
    if delta != 0.0 {
        ws.force[i] += delta;
        add_minv(ws, i, delta);
    }
}

/// `0.5 f' A f + f' b`.
fn dual_cost(rows: &Rows, ws: &Workspace) -> f64 {
    let mut c = 0.0;
    for i in 0..rows.nefc {
        let f = ws.force[i];
        if f != 0.0 {
            c += f * (0.5 * (rows.efc.row_dot(i, &ws.qacc) + rows.efc.efc_R[i] * f) + ws.b[i]);
        }
    }
    c
}

/// One elliptic contact, as one block: `min 0.5 f'A f + c'f` over the cone,
/// in `y = (f0, f_j / friction_j)` where the cone is the Lorentz cone
/// `y0 >= |y_t|`, by accelerated projected gradient (the normal and friction
/// forces are coupled through the cone, so they are not updated separately).
fn cone_block(rows: &Rows, ws: &mut Workspace, i: usize, dim: usize) {
    let efc = rows.efc;
    let (_, _, fr) = rows.cone(i);
    let sc = |j: usize| if j == 0 { 1.0 } else { fr[j - 1] };
    for a in 0..dim {
        for b in 0..dim {
            let mut s = j_minv(efc, ws, i + a, i + b);
            if a == b {
                s += efc.efc_R[i + a];
            }
            ws.blk[6 * a + b] = s;
        }
    }
    for a in 0..dim {
        let mut c = residual(rows, ws, i + a);
        for b in 0..dim {
            c -= ws.blk[6 * a + b] * ws.force[i + b];
        }
        ws.v6[a] = c * sc(a);
    }
    let mut lip = 0.0f64;
    for a in 0..dim {
        let mut row = 0.0;
        for b in 0..dim {
            ws.blk[6 * a + b] *= sc(a) * sc(b);
            row += ws.blk[6 * a + b].abs();
        }
        lip = lip.max(row);
    }
    if lip <= 0.0 {
        return;
    }
    let mut y = [0.0; 6];
    for a in 0..dim {
        y[a] = ws.force[i + a] / sc(a);
    }
    lorentz_project(&mut y, dim);
    let (b, g) = (&ws.blk, &ws.v6);
    let mut z = y;
    let mut t = 1.0f64;
    let scale = y.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    for _ in 0..500 {
        let mut ynew = [0.0; 6];
        for a in 0..dim {
            let mut grad = g[a];
            for c in 0..dim {
                grad += b[6 * a + c] * z[c];
            }
            ynew[a] = z[a] - grad / lip;
        }
        lorentz_project(&mut ynew, dim);
        // Restart the momentum when it points uphill (O'Donoghue-Candes).
        let uphill: f64 = (0..dim).map(|a| (z[a] - ynew[a]) * (ynew[a] - y[a])).sum();
        if uphill > 0.0 {
            t = 1.0;
        }
        let tnew = 0.5 * (1.0 + (1.0 + 4.0 * t * t).sqrt());
        let mut change = 0.0f64;
        for a in 0..dim {
            change = change.max((ynew[a] - y[a]).abs());
            z[a] = ynew[a] + (t - 1.0) / tnew * (ynew[a] - y[a]);
        }
        y = ynew;
        t = tnew;
        if change <= 1e-13 * scale.max(y.iter().fold(MINVAL, |a, x| a.max(x.abs()))) {
            break;
        }
    }
    for a in 0..dim {
        let delta = y[a] * sc(a) - ws.force[i + a];
        apply(ws, i + a, delta);
    }
}

/// Euclidean projection onto the Lorentz cone `y0 >= |y[1..dim]|`.
fn lorentz_project(y: &mut [f64; 6], dim: usize) {
    let nt = y[1..dim].iter().map(|x| x * x).sum::<f64>().sqrt();
    if nt <= y[0] {
        return;
    }
    if nt <= -y[0] {
        y[..dim].fill(0.0);
        return;
    }
    let s = 0.5 * (y[0] + nt);
    y[0] = s;
    for x in &mut y[1..dim] {
        *x *= s / nt;
    }
}

/// Row states from the dual forces: at a bound, inside, or free.
fn dual_states(rows: &Rows, ws: &mut Workspace) {
    let efc = rows.efc;
    let mut i = 0;
    while i < rows.nefc {
        let f = ws.force[i];
        match efc.efc_type[i] {
            ConstraintType::Equality => ws.state[i] = ConstraintState::Quadratic,
            ConstraintType::FrictionDof | ConstraintType::FrictionTendon => {
                let fl = efc.efc_frictionloss[i];
                ws.state[i] = if f >= fl {
                    ConstraintState::LinearNeg
                } else if f <= -fl {
                    ConstraintState::LinearPos
                } else {
                    ConstraintState::Quadratic
                };
            }
            ConstraintType::ContactElliptic => {
                let (dim, _, fr) = rows.cone(i);
                let t = (1..dim).map(|j| (ws.force[i + j] / fr[j - 1]).powi(2)).sum::<f64>().sqrt();
                let s = if f <= 0.0 {
                    ConstraintState::Satisfied
                } else if t >= f * (1.0 - 1e-10) {
                    ConstraintState::Cone
                } else {
                    ConstraintState::Quadratic
                };
                for j in 0..dim {
                    ws.state[i + j] = s;
                }
                i += dim;
                continue;
            }
            _ => ws.state[i] = if f > 0.0 { ConstraintState::Quadratic } else { ConstraintState::Satisfied },
        }
        i += 1;
    }
}
