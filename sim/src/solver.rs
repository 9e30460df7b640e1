//! Constraint solvers, as MuJoCo's `mj_fwdConstraint`: Newton (the default),
//! CG and PGS.
//!
//! Newton and CG minimize MuJoCo's primal cost over `qacc`,
//!
//! `0.5 (qacc - qacc_smooth)' M (qacc - qacc_smooth) + s(J qacc - aref)`,
//!
//! where `s` sums one convex term per row (or per elliptic cone): quadratic
//! `0.5 D jar^2` for equalities, for one-sided rows (limits, frictionless and
//! pyramidal contacts) when `jar < 0`, for friction loss inside `|jar| < R f`
//! (linear outside), and the three zones of the elliptic cone. Both use an
//! exact line search (1-D Newton on the piecewise-smooth cost along the search
//! direction). PGS solves the dual, `min 0.5 f'(J M^-1 J' + R) f + f'(J qacc_smooth - aref)`
//! with `f` in the friction box / non-negative / in the friction cone, by
//! projected Gauss-Seidel. See `docs/solver.md`.
//!
//! Nothing here allocates once the [`Workspace`] in `Data` is sized (at
//! `Data::new`, from `Model::nefc_max`).

mod newton;
mod pgs;

use crate::collision::Contact;
use crate::data::Data;
use crate::efc::{ConstraintState, ConstraintType, Efc};
use crate::inertia::mul_m;
use crate::model::{disable, Model};
use mxt_math::MINVAL;
use mxt_scene::scene::Solver;

/// Iterations whose statistics are kept (MuJoCo's `mjNSOLVER`).
pub const NSOLVER: usize = 200;

/// Statistics of one solver iteration (MuJoCo's `mjSolverStat`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolverStat {
    /// Cost reduction of the iteration, scaled by `1 / (meaninertia * max(1, nv))`.
    pub improvement: f64,
    /// Norm of the cost gradient after the iteration, same scale (0 for PGS).
    pub gradient: f64,
    /// Directional derivative at the start of the line search, per unit of search norm.
    pub lineslope: f64,
    /// Rows that make force after the iteration.
    pub nactive: usize,
    /// Rows whose state changed in the iteration.
    pub nchange: usize,
    /// Cost evaluations of the line search.
    pub neval: usize,
    /// Hessian factorizations (Newton) in the iteration.
    pub nupdate: usize,
}

/// What the last solve did: per-iteration statistics and costs.
#[derive(Clone, Debug)]
pub struct SolverStats {
    /// Statistics of the first `min(niter, NSOLVER)` iterations (the rest of the buffer is stale).
    pub stat: Vec<SolverStat>,
    /// Iterations run (same as `Data::solver_niter`).
    pub niter: usize,
    /// Primal cost (Newton, CG) or dual cost (PGS) at the start.
    pub start_cost: f64,
    /// Primal cost (Newton, CG) or dual cost (PGS) at the end.
    pub cost: f64,
    /// Whether the solve started from `qacc_warmstart` (else from `qacc_smooth` / zero force).
    pub warmstarted: bool,
    /// Newton: the dofs of the dense Hessian block of the last
    /// factorization (the trees that active rows couple; 0 when every
    /// active row lay on one ancestor chain and the tree-sparse factor
    /// served all dofs).
    pub dense_dofs: usize,
    /// Newton: whether a factorization of this solve left the coupling
    /// rows out of the Hessian because their block would pass
    /// [`DENSE_MAX_DOFS`].
    pub partial_hessian: bool,
}

impl Default for SolverStats {
    /// Empty (allocates nothing, so `std::mem::take` on it in a step is free).
    fn default() -> Self {
        Self { stat: Vec::new(), niter: 0, start_cost: 0.0, cost: 0.0, warmstarted: false, dense_dofs: 0, partial_hessian: false }
    }
}

impl SolverStats {
    /// Room for the statistics of `NSOLVER` iterations (what `Data::new` holds).
    pub fn new() -> Self {
        Self { stat: vec![SolverStat::default(); NSOLVER], ..Self::default() }
    }
}

/// Scratch buffers of the solvers, sized for `nefc` rows and `nv` dofs.
#[derive(Clone, Debug)]
pub struct Workspace {
    nefc: usize,
    nv: usize,
    /// J qacc - aref.
    jar: Vec<f64>,
    /// J search.
    jv: Vec<f64>,
    /// Row forces / states of the current iterate.
    force: Vec<f64>,
    state: Vec<ConstraintState>,
    state_prev: Vec<ConstraintState>,
    /// M qacc, M search, gradient, preconditioned gradient, search, J' force, previous CG vectors.
    ma: Vec<f64>,
    mv: Vec<f64>,
    grad: Vec<f64>,
    mgrad: Vec<f64>,
    search: Vec<f64>,
    qfrc: Vec<f64>,
    grad_prev: Vec<f64>,
    mgrad_prev: Vec<f64>,
    qacc: Vec<f64>,
    /// Dense block of the Hessian over the dofs of the trees that active
    /// rows couple (`nb x nb`, row-major lower) and its Cholesky factor.
    /// Preallocated for `nv x nv` when that is at most
    /// [`DENSE_PREALLOC_BYTES`]; else grown when a larger block is first
    /// needed, up to [`DENSE_MAX_DOFS`].
    h: Vec<f64>,
    /// Size of the dense block of the last factorization (0: none), and
    /// the largest allowed (see [`DENSE_MAX_DOFS`]).
    nb: usize,
    nb_max: usize,
    /// The dofs of the dense block (ascending) and each dof's position in
    /// it (`usize::MAX` when outside).
    blk_dofs: Vec<usize>,
    blk_pos: Vec<usize>,
    /// Per dof: the top dof of its tree (the ancestor without a parent),
    /// and per top dof whether its tree is in the dense block.
    dof_top: Vec<usize>,
    tree_coupled: Vec<bool>,
    /// The Hessian in `qM`'s tree-sparse layout and its LDL' factor (nM),
    /// and the inverse diagonal (nv); it serves every dof outside the block.
    hs: Vec<f64>,
    hs_dinv: Vec<f64>,
    /// Per row: whether its columns lie on one ancestor chain; set once per solve.
    pat_chain: Vec<bool>,
    /// A gathered vector of the dense block (nv).
    tmp: Vec<f64>,
    /// One elliptic cone's `H_c J_c` (6 x row_cap).
    cone_w: Vec<f64>,
    /// A row's columns split into two chains (positions) and a part's dofs (row_cap each).
    part: Vec<usize>,
    part_dofs: Vec<usize>,
    row_cap: usize,
    /// PGS: `M^-1 J'` row by row: row `i` is non-zero only on the trees of
    /// its bodies, the dof ranges `minv_rng[i]` (`[lo1, hi1, lo2, hi2]`),
    /// whose values follow each other at `i * minv_cap`; then the row
    /// diagonals of A and dual vectors.
    minv_jt: Vec<f64>,
    minv_rng: Vec<[usize; 4]>,
    minv_cap: usize,
    adiag: Vec<f64>,
    b: Vec<f64>,
    /// A small dense block (cones, 6 x 6) and a vector of 6.
    blk: [f64; 36],
    v6: [f64; 6],
}

/// Newton's dense Hessian of `nv x nv` is allocated with the `Data` when it
/// takes at most this (8 MiB, nv <= 1024); larger ones only when a step
/// couples trees.
pub const DENSE_PREALLOC_BYTES: usize = 8 << 20;
/// Most dofs of the dense Hessian block Newton factorizes (its Cholesky
/// costs `n^3 / 3` per factorization: about a second at 2048). The block
/// must also fit the model's `memory_limit` beside the `Data`. Beyond
/// either, the coupling rows' curvature is left out of the Hessian: the
/// search direction stays a descent direction and the line search exact,
/// so the solve converges to the same minimum in more iterations, and
/// [`SolverStats::partial_hessian`] says so.
pub const DENSE_MAX_DOFS: usize = 2048;

impl Default for Workspace {
    /// Empty (allocates nothing, so `std::mem::take` on it is free).
    fn default() -> Self {
        Workspace::new(0, 0, 0, 0)
    }
}

/// Sizes of a [`Workspace`]'s large buffers for a solver: Newton keeps a
/// dense nv x nv Hessian when small (see [`DENSE_PREALLOC_BYTES`]) and one
/// cone's `H J'` (6 x row_cap); PGS keeps `M^-1 J'` (nefc x minv_cap: a
/// row's values live on the trees of its two bodies); CG none.
fn dense_sizes(nefc: usize, nv: usize, (row_cap, minv_cap): (usize, usize), solver: Solver) -> (usize, usize, usize) {
    match solver {
        Solver::Newton => {
            let h = if nv * nv * 8 <= DENSE_PREALLOC_BYTES { nv * nv } else { 0 };
            (h, 6 * row_cap, 0)
        }
        Solver::PGS => (0, 0, nefc * minv_cap),
        Solver::CG => (0, 0, 0),
    }
}

impl Workspace {
    /// Buffers for `nefc` rows of `row_cap` columns, `nv` dofs and `nm`
    /// entries of `qM`, for any solver (`M^-1 J'` rows of `nv`).
    pub fn new(nefc: usize, nv: usize, row_cap: usize, nm: usize) -> Self {
        let (h, w, _) = dense_sizes(nefc, nv, (row_cap, nv), Solver::Newton);
        Self::with_sizes(nefc, nv, (row_cap, nv), nm, (h, w, nefc * nv))
    }

    /// The buffers [`Workspace::for_solver`] allocates, by name, in bytes.
    /// `caps` are the column slots of a row of `efc_J` and of `M^-1 J'`
    /// (`Model::efc_row_cap`, `Model::efc_minv_cap`).
    pub fn buffer_bytes(nefc: usize, nv: usize, caps: (usize, usize), nm: usize, solver: Solver) -> Vec<(&'static str, usize)> {
        use std::mem::size_of;
        let row_cap = caps.0;
        let (h, w, minv_jt) = dense_sizes(nefc, nv, caps, solver);
        let f = size_of::<f64>();
        vec![
            ("solver_ws.h (Newton's dense Hessian, preallocated when small)", h * f),
            ("solver_ws.minv_jt (PGS, nefc_max x efc_minv_cap)", minv_jt * f + nefc * 4 * size_of::<usize>() * usize::from(minv_jt > 0)),
            (
                "solver_ws rows and vectors",
                nefc * (5 * f + 2 * size_of::<ConstraintState>() + 1)
                    + nv * (12 * f + 3 * size_of::<usize>() + 1)
                    + nm * f
                    + w * f
                    + 2 * row_cap * size_of::<usize>(),
            ),
        ]
    }

    /// Buffers for `nefc` rows, `nv` dofs and `nm` entries of `qM`, with
    /// the large scratch only `solver` needs (see `dense_sizes`); a later
    /// solve with another solver grows them once.
    pub fn for_solver(nefc: usize, nv: usize, caps: (usize, usize), nm: usize, solver: Solver) -> Self {
        Self::with_sizes(nefc, nv, caps, nm, dense_sizes(nefc, nv, caps, solver))
    }

    fn with_sizes(nefc: usize, nv: usize, (row_cap, minv_cap): (usize, usize), nm: usize, (h, w, minv_jt): (usize, usize, usize)) -> Self {
        Self {
            nefc,
            nv,
            jar: vec![0.0; nefc],
            jv: vec![0.0; nefc],
            force: vec![0.0; nefc],
            state: vec![ConstraintState::Satisfied; nefc],
            state_prev: vec![ConstraintState::Satisfied; nefc],
            ma: vec![0.0; nv],
            mv: vec![0.0; nv],
            grad: vec![0.0; nv],
            mgrad: vec![0.0; nv],
            search: vec![0.0; nv],
            qfrc: vec![0.0; nv],
            grad_prev: vec![0.0; nv],
            mgrad_prev: vec![0.0; nv],
            qacc: vec![0.0; nv],
            h: vec![0.0; h],
            nb: 0,
            nb_max: DENSE_MAX_DOFS,
            blk_dofs: vec![0; nv],
            blk_pos: vec![usize::MAX; nv],
            dof_top: vec![0; nv],
            tree_coupled: vec![false; nv],
            hs: vec![0.0; nm],
            hs_dinv: vec![0.0; nv],
            pat_chain: vec![false; nefc],
            tmp: vec![0.0; nv],
            cone_w: vec![0.0; w],
            part: vec![0; row_cap],
            part_dofs: vec![0; row_cap],
            row_cap,
            minv_jt: vec![0.0; minv_jt],
            minv_rng: vec![[0; 4]; if minv_jt > 0 { nefc } else { 0 }],
            minv_cap,
            adiag: vec![0.0; nefc],
            b: vec![0.0; nefc],
            blk: [0.0; 36],
            v6: [0.0; 6],
        }
    }

    /// Limits the dense Hessian block to [`DENSE_MAX_DOFS`] and to what
    /// `spare_bytes` (the memory limit less the `Data`) holds.
    pub fn limit_dense(&mut self, spare_bytes: usize) {
        let fit = ((spare_bytes / std::mem::size_of::<f64>()) as f64).sqrt() as usize;
        self.nb_max = DENSE_MAX_DOFS.min(fit);
    }

    /// Grows the buffers when the rows' capacity exceeds them or `solver`
    /// needs scratch they lack (only when a caller replaced `Data::efc`
    /// with a larger one or changed `opt.solver` after making the `Data`;
    /// never in a normal step). Scratch an earlier solver needed is kept,
    /// so switching back does not grow them again.
    fn ensure(&mut self, nefc: usize, nv: usize, row_cap: usize, solver: Solver) {
        let n = nefc.max(self.nefc);
        let rc = row_cap.max(self.row_cap);
        let same = nv == self.nv;
        // M^-1 J' rows keep the width they were made with (the model's trees).
        let caps = (rc, if same && self.minv_cap > 0 { self.minv_cap } else { nv });
        let (h, w, minv_jt) = dense_sizes(n, nv, caps, solver);
        if nefc > self.nefc
            || !same
            || row_cap > self.row_cap
            || self.h.len() < h
            || self.cone_w.len() < w
            || self.minv_jt.len() < minv_jt
            || self.minv_rng.len() < if minv_jt > 0 { n } else { 0 }
        {
            let (nh, nw, _) = dense_sizes(n, nv, caps, Solver::Newton);
            let (_, _, pm) = dense_sizes(n, nv, caps, Solver::PGS);
            let keep = |had: usize, need: usize, full: usize| if had > 0 && same { full.max(need).max(had) } else { need };
            let sizes = (keep(self.h.len(), h, nh), keep(self.cone_w.len(), w, nw), keep(self.minv_jt.len(), minv_jt, pm));
            let nb_max = self.nb_max;
            *self = Workspace::with_sizes(n, nv, caps, self.hs.len(), sizes);
            self.nb_max = nb_max;
        }
    }
}

/// The rows and cone parameters the solvers read.
pub(crate) struct Rows<'a> {
    pub efc: &'a Efc,
    pub contacts: &'a [Contact],
    pub nefc: usize,
    pub nv: usize,
}

impl<'a> Rows<'a> {
    fn new(d: &'a Data) -> Self {
        Rows { efc: &d.efc, contacts: d.contact.as_slice(), nefc: d.efc.nefc, nv: d.efc.nv }
    }

    /// Cone parameters (dim, mu, friction) of the elliptic contact that owns row `i`.
    fn cone(&self, i: usize) -> (usize, f64, [f64; 5]) {
        let c = &self.contacts[self.efc.efc_id[i]];
        (c.dim as usize, c.mu, c.friction)
    }

    /// `out = J x`.
    fn mul_j(&self, x: &[f64], out: &mut [f64]) {
        for (i, o) in out[..self.nefc].iter_mut().enumerate() {
            *o = self.efc.row_dot(i, x);
        }
    }

    /// `out = J' f`.
    fn mul_jt(&self, f: &[f64], out: &mut [f64]) {
        out[..self.nv].fill(0.0);
        for i in 0..self.nefc {
            let fi = f[i];
            if fi != 0.0 {
                self.efc.row_add(i, fi, out);
            }
        }
    }
}

/// Whether row `i` starts an elliptic cone (whose `dim` rows are handled together).
#[inline]
fn is_elliptic(efc: &Efc, i: usize) -> bool {
    efc.efc_type[i] == ConstraintType::ContactElliptic
}

/// MuJoCo's constraint update: forces, states and the constraint cost `s(jar)`.
pub(crate) fn update_rows(rows: &Rows, jar: &[f64], force: &mut [f64], state: &mut [ConstraintState]) -> f64 {
    let efc = rows.efc;
    let mut cost = 0.0;
    let mut i = 0;
    while i < rows.nefc {
        let (d, r) = (efc.efc_D[i], efc.efc_R[i]);
        let x = jar[i];
        match efc.efc_type[i] {
            ConstraintType::Equality => {
                force[i] = -d * x;
                state[i] = ConstraintState::Quadratic;
                cost += 0.5 * d * x * x;
            }
            ConstraintType::FrictionDof | ConstraintType::FrictionTendon => {
                let f = efc.efc_frictionloss[i];
                if x <= -r * f {
                    force[i] = f;
                    state[i] = ConstraintState::LinearNeg;
                    cost += -f * x - 0.5 * r * f * f;
                } else if x >= r * f {
                    force[i] = -f;
                    state[i] = ConstraintState::LinearPos;
                    cost += f * x - 0.5 * r * f * f;
                } else {
                    force[i] = -d * x;
                    state[i] = ConstraintState::Quadratic;
                    cost += 0.5 * d * x * x;
                }
            }
            ConstraintType::ContactElliptic => {
                let (dim, mu, fr) = rows.cone(i);
                cost += cone_update(efc, i, dim, mu, &fr, jar, force, state);
                i += dim;
                continue;
            }
            _ => {
                if x < 0.0 {
                    force[i] = -d * x;
                    state[i] = ConstraintState::Quadratic;
                    cost += 0.5 * d * x * x;
                } else {
                    force[i] = 0.0;
                    state[i] = ConstraintState::Satisfied;
                }
            }
        }
        i += 1;
    }
    cost
}

/// The cone's `U = (mu jar0, friction_j jar_j)`, its normal part `N` and tangent norm `T`.
#[inline]
fn cone_u(dim: usize, mu: f64, fr: &[f64; 5], jar: &[f64], u: &mut [f64; 6]) -> (f64, f64) {
    u[0] = jar[0] * mu;
    let mut t2 = 0.0;
    for j in 1..dim {
        u[j] = jar[j] * fr[j - 1];
        t2 += u[j] * u[j];
    }
    (u[0], t2.sqrt())
}

/// Which part of the elliptic cone `(N, T)` lies in.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Zone {
    Top,
    Bottom,
    Middle,
}

#[inline]
fn cone_zone(mu: f64, n: f64, t: f64) -> Zone {
    if n >= mu * t || (t <= 0.0 && n >= 0.0) {
        Zone::Top
    } else if mu * n + t <= 0.0 || (t <= 0.0 && n < 0.0) {
        Zone::Bottom
    } else {
        Zone::Middle
    }
}

/// Elliptic cone rows `i..i+dim`: forces, states and cost.
#[allow(clippy::too_many_arguments)]
fn cone_update(
    efc: &Efc,
    i: usize,
    dim: usize,
    mu: f64,
    fr: &[f64; 5],
    jar: &[f64],
    force: &mut [f64],
    state: &mut [ConstraintState],
) -> f64 {
    let mut u = [0.0; 6];
    let (n, t) = cone_u(dim, mu, fr, &jar[i..i + dim], &mut u);
    match cone_zone(mu, n, t) {
        Zone::Top => {
            for j in 0..dim {
                force[i + j] = 0.0;
                state[i + j] = ConstraintState::Satisfied;
            }
            0.0
        }
        Zone::Bottom => {
            let mut cost = 0.0;
            for j in 0..dim {
                let (d, x) = (efc.efc_D[i + j], jar[i + j]);
                force[i + j] = -d * x;
                state[i + j] = ConstraintState::Quadratic;
                cost += 0.5 * d * x * x;
            }
            cost
        }
        Zone::Middle => {
            let dm = efc.efc_D[i] / (mu * mu * (1.0 + mu * mu));
            let nmt = n - mu * t;
            force[i] = -dm * nmt * mu;
            for j in 1..dim {
                force[i + j] = dm * nmt * mu * u[j] / t * fr[j - 1];
            }
            for j in 0..dim {
                state[i + j] = ConstraintState::Cone;
            }
            0.5 * dm * nmt * nmt
        }
    }
}

/// The dim x dim Hessian of a middle-zone cone's cost in `jar` (into `h`, row-major, stride 6).
pub(crate) fn cone_hessian(efc: &Efc, i: usize, dim: usize, mu: f64, fr: &[f64; 5], jar: &[f64], h: &mut [f64; 36]) {
    let mut u = [0.0; 6];
    let (n, t) = cone_u(dim, mu, fr, &jar[i..i + dim], &mut u);
    let dm = efc.efc_D[i] / (mu * mu * (1.0 + mu * mu));
    // Hessian in U = S jar with S = diag(mu, friction): d^2/dU^2 of 0.5 Dm (U0 - mu |Ut|)^2.
    let scale = |j: usize| if j == 0 { mu } else { fr[j - 1] };
    h[0] = dm;
    for j in 1..dim {
        let v = -dm * mu * u[j] / t;
        h[j] = v;
        h[6 * j] = v;
    }
    for a in 1..dim {
        for b in 1..dim {
            let ua = u[a] / t;
            let ub = u[b] / t;
            let ident = if a == b { 1.0 } else { 0.0 };
            h[6 * a + b] = dm * (mu * mu * ident - mu * n / t * (ident - ua * ub));
        }
    }
    for a in 0..dim {
        for b in 0..dim {
            h[6 * a + b] *= scale(a) * scale(b);
        }
    }
}

#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `1 / (meaninertia * max(1, nv))`: MuJoCo's scale of improvement and gradient.
fn cost_scale(m: &Model) -> f64 {
    1.0 / (m.stat_meaninertia.max(MINVAL) * (m.nv.max(1) as f64))
}

/// The Gauss term `0.5 (qacc - qacc_smooth)' (M qacc - qfrc_smooth)` given `ma = M qacc`.
#[inline]
fn gauss(d: &Data, qacc: &[f64], ma: &[f64]) -> f64 {
    let mut g = 0.0;
    for k in 0..qacc.len() {
        g += (ma[k] - d.qfrc_smooth[k]) * (qacc[k] - d.qacc_smooth[k]);
    }
    0.5 * g
}

/// Primal cost, forces and states at an acceleration (see [`evaluate`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// Gauss term plus constraint cost.
    pub cost: f64,
    /// The Gauss term alone.
    pub gauss: f64,
    pub force: Vec<f64>,
    pub state: Vec<ConstraintState>,
}

/// MuJoCo's primal cost at `qacc` for the rows in `d.efc`: Gauss term
/// `0.5 (qacc - qacc_smooth)' M (qacc - qacc_smooth)` plus the constraint cost.
/// Allocates (a test and benchmark helper, not a stage).
pub fn constraint_cost(m: &Model, d: &Data, qacc: &[f64]) -> f64 {
    evaluate(m, d, qacc).cost
}

/// The primal cost at `qacc` with the row forces and states it implies
/// (MuJoCo's `mj_constraintUpdate`). Allocates.
pub fn evaluate(m: &Model, d: &Data, qacc: &[f64]) -> Evaluation {
    let rows = Rows::new(d);
    let n = rows.nefc;
    let mut ma = vec![0.0; m.nv];
    mul_m(m, d, qacc, &mut ma);
    let mut jar = vec![0.0; n];
    rows.mul_j(qacc, &mut jar);
    for i in 0..n {
        jar[i] -= d.efc.efc_aref[i];
    }
    let mut force = vec![0.0; n];
    let mut state = vec![ConstraintState::Satisfied; n];
    let g = gauss(d, qacc, &ma);
    let c = update_rows(&rows, &jar, &mut force, &mut state);
    Evaluation { cost: g + c, gauss: g, force, state }
}

/// Solves for `qacc` and the constraint forces of the rows in `d.efc` with
/// `m.opt.solver`; writes `qacc`, `efc_force`, `efc_state`,
/// `qfrc_constraint`, `solver_niter` and `solver_stats`. With no rows,
/// `qacc = qacc_smooth`.
pub fn solve(m: &Model, d: &mut Data) {
    let nv = m.nv;
    let nefc = d.efc.nefc;
    d.solver_niter = 0;
    d.solver_stats.niter = 0;
    d.solver_stats.warmstarted = false;
    if nefc == 0 || nv == 0 {
        d.qfrc_constraint.fill(0.0);
        d.qacc.copy_from_slice(&d.qacc_smooth);
        d.solver_stats.start_cost = 0.0;
        d.solver_stats.cost = 0.0;
        return;
    }
    let mut ws = std::mem::take(&mut d.solver_ws);
    ws.ensure(d.efc.capacity.max(nefc), nv, d.efc.row_cap, m.opt.solver);
    let mut stats = std::mem::take(&mut d.solver_stats);
    let warm = !m.disabled(disable::WARMSTART);
    let mut qacc = std::mem::take(&mut d.qacc);
    match m.opt.solver {
        Solver::Newton | Solver::CG => {
            let newton = m.opt.solver == Solver::Newton;
            newton::solve_primal(m, d, &mut ws, &mut stats, &mut qacc, warm, newton);
        }
        Solver::PGS => pgs::solve_dual(m, d, &mut ws, &mut stats, &mut qacc, warm),
    }
    d.qacc = qacc;
    // Outputs: forces, states, J' force.
    let n = nefc;
    d.efc.efc_force[..n].copy_from_slice(&ws.force[..n]);
    d.efc.efc_state[..n].copy_from_slice(&ws.state[..n]);
    {
        let rows = Rows::new(d);
        rows.mul_jt(&ws.force, &mut ws.qfrc);
    }
    d.qfrc_constraint.copy_from_slice(&ws.qfrc[..nv]);
    d.solver_niter = stats.niter;
    d.solver_stats = stats;
    d.solver_ws = ws;
}

/// Records iteration `iter`'s statistics when it fits in the buffer.
fn save_stat(stats: &mut SolverStats, iter: usize, s: SolverStat) {
    if iter < stats.stat.len() {
        stats.stat[iter] = s;
    }
}

#[cfg(test)]
mod tests;
