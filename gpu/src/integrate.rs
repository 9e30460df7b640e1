//! The integrators on the device, stage for stage with `mxt-sim`'s
//! `integrate.rs`, in f32, one thread per world:
//!
//! - [`euler`]: semi-implicit Euler with the implicit dof damping of
//!   `mj_Euler`;
//! - [`implicitfast`]: `mj_implicit` with `mjINT_IMPLICITFAST`: `qDeriv`
//!   from dof damping and the actuators' velocity gains and biases (no RNE
//!   terms), `(M - h qDeriv) a = qfrc_smooth + qfrc_constraint`, and the
//!   CPU's exact solve of each standalone free body's 6 dofs with the
//!   velocity derivative of its gyroscopic bias;
//! - RK4 (`mj_RungeKutta(m, d, 4)`), split at its `forward` calls, since
//!   each one is a sequence of launches (pre, solve, post): [`rk_begin`]
//!   after the step's first `forward` saves the start and sets stage 1's
//!   state; after each stage's `forward`, [`rk_stage_end`] keeps the
//!   stage's velocity and acceleration and sets the next stage's state, or
//!   after the third combines them and advances.
//!
//! Positions move on the joint manifolds ([`integrate_pos`]).

#![allow(clippy::too_many_arguments, clippy::manual_range_contains)]

use cubecl::prelude::*;

use crate::kernel::{
    add3, add6, cross3, cross_force, dadr, disabled, dot6, factor_ld, hv, ld3, ld6, mul_inert_vec, quat_integrate, scale3, solve_ld, v3, V6,
};
use crate::layout::*;

/// `integrate_pos` with the velocity at `d[o_v..]` over `dt`.
#[cube]
pub fn integrate_pos(mi: &Array<i32>, d: &mut Array<f32>, h: usize, o_qpos: usize, o_v: usize, dt: f32) {
    let njnt = hv(mi, h, H_NJNT);
    let a_jtype = hv(mi, h, H_JNT_TYPE);
    let a_jqadr = hv(mi, h, H_JNT_QPOSADR);
    let a_jdofadr = hv(mi, h, H_JNT_DOFADR);
    for j in 0..njnt {
        let qa = o_qpos + mi[a_jqadr + j] as usize;
        let da = o_v + mi[a_jdofadr + j] as usize;
        let t = mi[a_jtype + j];
        if t == JNT_FREE {
            for k in 0..3usize {
                d[qa + k] += dt * d[da + k];
            }
            let w = ld3(d, da + 3);
            quat_integrate(d, qa + 3, w, dt);
        } else if t == JNT_BALL {
            let w = ld3(d, da);
            quat_integrate(d, qa, w, dt);
        } else {
            d[qa] += dt * d[da];
        }
    }
}

/// The CPU's `advance`: `qvel += h a` with `a` at `d[o_acc..]`, positions
/// with the new velocity, time.
#[cube]
fn advance(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize, o_acc: usize) {
    let nv = hv(mi, h, H_NV);
    let dt = mf[hv(mi, h, H_OPT)];
    let o_qvel = dadr(mi, h, b, D_QVEL);
    for i in 0..nv {
        d[o_qvel + i] += dt * d[o_acc + i];
    }
    integrate_pos(mi, d, h, dadr(mi, h, b, D_QPOS), o_qvel, dt);
    let o_t = dadr(mi, h, b, D_TIME);
    d[o_t] += dt;
}

/// Semi-implicit Euler (`euler`): with dof damping (and eulerdamp and damper
/// on) the velocity update solves `(M + h diag(damping)) a = qfrc_smooth +
/// qfrc_constraint` (factor in `qH`), else `a = qacc`; then [`advance`].
#[cube]
pub fn euler(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nv = hv(mi, h, H_NV);
    let nm = hv(mi, h, H_NM);
    let dt = mf[hv(mi, h, H_OPT)];
    let o_acc = dadr(mi, h, b, D_SCRATCH);
    if mi[h + H_EULERDAMP] != 0 {
        let o_qm = dadr(mi, h, b, D_QM);
        let o_qh = dadr(mi, h, b, D_QH);
        let o_hinv = dadr(mi, h, b, D_QHDIAGINV);
        let a_madr = hv(mi, h, H_DOF_MADR);
        let f_damp = hv(mi, h, H_DOF_DAMPING);
        for k in 0..nm {
            d[o_qh + k] = d[o_qm + k];
        }
        for i in 0..nv {
            let at = o_qh + mi[a_madr + i] as usize;
            d[at] += dt * mf[f_damp + i];
        }
        factor_ld(mi, d, h, o_qh, o_hinv);
        let o_sm = dadr(mi, h, b, D_QFRC_SMOOTH);
        let o_qc = dadr(mi, h, b, D_QFRC_CONSTRAINT);
        for i in 0..nv {
            d[o_acc + i] = d[o_sm + i] + d[o_qc + i];
        }
        solve_ld(mi, d, h, o_qh, o_hinv, o_acc);
    } else {
        let o_qacc = dadr(mi, h, b, D_QACC);
        for i in 0..nv {
            d[o_acc + i] = d[o_qacc + i];
        }
    }
    advance(mi, mf, d, h, b, o_acc);
}

// ---- implicitfast ------------------------------------------------------------

/// Actuator `i`'s control as the force law sees it (`effective_ctrl`).
#[cube]
fn effective_ctrl(mi: &Array<i32>, mf: &Array<f32>, d: &Array<f32>, h: usize, b: usize, i: usize) -> f32 {
    let mut c = d[dadr(mi, h, b, D_CTRL) + i];
    if !disabled(mi, h, DISABLE_CLAMPCTRL) && mi[hv(mi, h, H_ACT_CTRLLIMITED) + i] != 0 {
        let f_cr = hv(mi, h, H_ACT_CTRLRANGE);
        let lo = mf[f_cr + 2 * i];
        let hi = mf[f_cr + 2 * i + 1];
        if c < lo {
            c = lo;
        }
        if c > hi {
            c = hi;
        }
    }
    c
}

/// Whether actuator `i`'s force is held at a force limit (`force_clamped`):
/// its velocity derivative is then zero.
#[cube]
fn force_clamped(mi: &Array<i32>, mf: &Array<f32>, d: &Array<f32>, h: usize, b: usize, i: usize, c: f32) -> bool {
    let mut clamped = false;
    if mi[hv(mi, h, H_ACT_FORCELIMITED) + i] != 0 {
        let f_gp = hv(mi, h, H_ACT_GAINPRM);
        let f_bp = hv(mi, h, H_ACT_BIASPRM);
        let len = d[dadr(mi, h, b, D_ACT_LENGTH) + i];
        let vel = d[dadr(mi, h, b, D_ACT_VELOCITY) + i];
        let mut gain = mf[f_gp + 3 * i];
        if mi[hv(mi, h, H_ACT_GAINTYPE) + i] == GAIN_AFFINE {
            gain = mf[f_gp + 3 * i] + mf[f_gp + 3 * i + 1] * len + mf[f_gp + 3 * i + 2] * vel;
        }
        let mut bias = 0.0f32;
        if mi[hv(mi, h, H_ACT_BIASTYPE) + i] == BIAS_AFFINE {
            bias = mf[f_bp + 3 * i] + mf[f_bp + 3 * i + 1] * len + mf[f_bp + 3 * i + 2] * vel;
        }
        let f = gain * c + bias;
        let f_fr = hv(mi, h, H_ACT_FORCERANGE);
        clamped = f < mf[f_fr + 2 * i] || f > mf[f_fr + 2 * i + 1];
    }
    clamped
}

/// `deriv_smooth_vel`: `qDeriv`, the derivative of the passive and actuator
/// forces with respect to `qvel` (no RNE terms), in `qM`'s layout. Every
/// actuator drives one hinge or slide dof (the others are refused), so its
/// `moment' dvel moment` is one diagonal entry.
#[cube]
fn deriv_smooth_vel(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nv = hv(mi, h, H_NV);
    let nm = hv(mi, h, H_NM);
    let nu = hv(mi, h, H_NU);
    let o_qd = dadr(mi, h, b, D_QDERIV);
    let a_madr = hv(mi, h, H_DOF_MADR);
    for k in 0..nm {
        d[o_qd + k] = 0.0;
    }
    if !disabled(mi, h, DISABLE_DAMPER) {
        let f_damp = hv(mi, h, H_DOF_DAMPING);
        for i in 0..nv {
            let at = o_qd + mi[a_madr + i] as usize;
            d[at] -= mf[f_damp + i];
        }
    }
    if !disabled(mi, h, DISABLE_ACTUATION) {
        let a_trn = hv(mi, h, H_ACT_TRNID);
        let a_jdofadr = hv(mi, h, H_JNT_DOFADR);
        let a_gt = hv(mi, h, H_ACT_GAINTYPE);
        let a_bt = hv(mi, h, H_ACT_BIASTYPE);
        let f_gear = hv(mi, h, H_ACT_GEAR);
        let f_gp = hv(mi, h, H_ACT_GAINPRM);
        let f_bp = hv(mi, h, H_ACT_BIASPRM);
        for a in 0..nu {
            let mut dvel = 0.0f32;
            if mi[a_bt + a] == BIAS_AFFINE {
                dvel += mf[f_bp + 3 * a + 2];
            }
            let c = effective_ctrl(mi, mf, d, h, b, a);
            if mi[a_gt + a] == GAIN_AFFINE {
                dvel += mf[f_gp + 3 * a + 2] * c;
            }
            if dvel != 0.0 && !force_clamped(mi, mf, d, h, b, a, c) {
                let dof = mi[a_jdofadr + mi[a_trn + a] as usize] as usize;
                let g = mf[f_gear + a];
                let at = o_qd + mi[a_madr + dof] as usize;
                d[at] += g * dvel * g;
            }
        }
    }
}

/// Implicit-in-velocity Euler without the RNE derivatives (`implicitfast`):
/// `(M - h qDeriv) a = qfrc_smooth + qfrc_constraint` (factor in `qH`),
/// the standalone free bodies' dofs re-solved with their exact bias
/// derivative ([`free_body_solve`]), then [`advance`].
#[cube]
pub fn implicitfast(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nv = hv(mi, h, H_NV);
    let nm = hv(mi, h, H_NM);
    let dt = mf[hv(mi, h, H_OPT)];
    let o_qm = dadr(mi, h, b, D_QM);
    let o_qd = dadr(mi, h, b, D_QDERIV);
    let o_qh = dadr(mi, h, b, D_QH);
    let o_hinv = dadr(mi, h, b, D_QHDIAGINV);
    let o_x = dadr(mi, h, b, D_SCRATCH);
    let o_sm = dadr(mi, h, b, D_QFRC_SMOOTH);
    let o_qc = dadr(mi, h, b, D_QFRC_CONSTRAINT);
    deriv_smooth_vel(mi, mf, d, h, b);
    for k in 0..nm {
        d[o_qh + k] = d[o_qm + k] - dt * d[o_qd + k];
    }
    factor_ld(mi, d, h, o_qh, o_hinv);
    for i in 0..nv {
        d[o_x + i] = d[o_sm + i] + d[o_qc + i];
    }
    solve_ld(mi, d, h, o_qh, o_hinv, o_x);
    let nfree = hv(mi, h, H_NFREE);
    let a_free = hv(mi, h, H_FREE_STANDALONE);
    for f in 0..nfree {
        free_body_solve(mi, d, h, b, mi[a_free + f] as usize, dt, o_x);
    }
    advance(mi, mf, d, h, b, o_x);
}

/// Re-solves the 6 dofs of standalone free body `body` (`free_body_solve`):
/// `(M_b - h qDeriv_b + h dbias/dqvel) x_b = f_b` by LU with partial
/// pivoting in the slab's `free_block` (6 x 6, then the right-hand side);
/// `x` keeps the tree solve's values when the block is singular.
#[cube]
fn free_body_solve(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize, body: usize, dt: f32, o_x: usize) {
    let o_a = dadr(mi, h, b, D_FREE_BLOCK);
    let o_r = o_a + 36;
    let o_qm = dadr(mi, h, b, D_QM);
    let o_qd = dadr(mi, h, b, D_QDERIV);
    let a_madr = hv(mi, h, H_DOF_MADR);
    let a_dparent = hv(mi, h, H_DOF_PARENTID);
    let da = mi[hv(mi, h, H_BODY_DOFADR) + body] as usize;
    for k in 0..36usize {
        d[o_a + k] = 0.0;
    }
    // M - h qDeriv on the block, symmetric (the block is a chain: dof da+5 is the leaf).
    for r in 0..6usize {
        let i = da + r;
        let mut adr = mi[a_madr + i] as usize;
        d[o_a + 7 * r] = d[o_qm + adr] - dt * d[o_qd + adr];
        let mut j = mi[a_dparent + i];
        while j >= da as i32 {
            adr += 1;
            let c = j as usize - da;
            let v = d[o_qm + adr] - dt * d[o_qd + adr];
            d[o_a + 6 * r + c] = v;
            d[o_a + 6 * c + r] = v;
            j = mi[a_dparent + j as usize];
        }
    }
    free_bias_deriv(mi, d, h, b, body, da, dt, o_a);
    let o_sm = dadr(mi, h, b, D_QFRC_SMOOTH);
    let o_qc = dadr(mi, h, b, D_QFRC_CONSTRAINT);
    for r in 0..6usize {
        d[o_r + r] = d[o_sm + da + r] + d[o_qc + da + r];
    }
    if lu_solve6(d, o_a, o_r) {
        for r in 0..6usize {
            d[o_x + da + r] = d[o_r + r];
        }
    }
}

/// Adds `h` times the exact derivative of standalone free body `body`'s
/// bias force with respect to its 6 velocities to the block at `d[o_a..]`
/// (`free_bias_deriv`): the bias is `J' (I (Jdot qvel + a_g) + V x* I V)`
/// with `V = J qvel` and `Jdot qvel = [0, v x w]`.
#[cube]
fn free_bias_deriv(mi: &Array<i32>, d: &mut Array<f32>, h: usize, b: usize, body: usize, da: usize, dt: f32, o_a: usize) {
    let o_inert = dadr(mi, h, b, D_CRB) + 10 * body;
    let o_cdof = dadr(mi, h, b, D_CDOF);
    let vel = ld6(d, dadr(mi, h, b, D_CVEL) + 6 * body);
    let iv = mul_inert_vec(d, o_inert, vel);
    let v_lin = ld3(d, dadr(mi, h, b, D_QVEL) + da);
    let w = v3(vel.a0, vel.a1, vel.a2);
    for c in 0..6usize {
        let dv = ld6(d, o_cdof + 6 * (da + c));
        // d(Jdot qvel) = [0, dv_lin x w + v x dw], dv_lin the unit change of the linear qvel.
        let mut dlin = v3(0.0, 0.0, 0.0);
        if c == 0 {
            dlin = v3(1.0, 0.0, 0.0);
        } else if c == 1 {
            dlin = v3(0.0, 1.0, 0.0);
        } else if c == 2 {
            dlin = v3(0.0, 0.0, 1.0);
        }
        let t = add3(cross3(dlin, w), cross3(v_lin, v3(dv.a0, dv.a1, dv.a2)));
        let dacc = V6 { a0: 0.0, a1: 0.0, a2: 0.0, l0: t.x, l1: t.y, l2: t.z };
        let f1 = mul_inert_vec(d, o_inert, dacc);
        let f2 = cross_force(dv, iv);
        let idv = mul_inert_vec(d, o_inert, dv);
        let f3 = cross_force(vel, idv);
        let f = add6(add6(f1, f2), f3);
        for r in 0..6usize {
            let out = dot6(ld6(d, o_cdof + 6 * (da + r)), f);
            d[o_a + 6 * r + c] += dt * out;
        }
    }
}

/// Solves the 6 x 6 system at `d[o_a..]` (row-major) with right-hand side
/// `d[o_r..]` in place by LU with partial pivoting (`lu_solve6`); false
/// (and `d[o_r..]` not the solution) when a pivot is exactly zero.
#[cube]
fn lu_solve6(d: &mut Array<f32>, o_a: usize, o_r: usize) -> bool {
    let mut ok = true;
    for k in 0..6usize {
        if ok {
            let mut p = k;
            for r in k + 1..6 {
                if f32::abs(d[o_a + 6 * r + k]) > f32::abs(d[o_a + 6 * p + k]) {
                    p = r;
                }
            }
            if d[o_a + 6 * p + k] == 0.0 {
                ok = false;
            } else {
                if p != k {
                    for c in 0..6usize {
                        let t = d[o_a + 6 * k + c];
                        d[o_a + 6 * k + c] = d[o_a + 6 * p + c];
                        d[o_a + 6 * p + c] = t;
                    }
                    let t = d[o_r + k];
                    d[o_r + k] = d[o_r + p];
                    d[o_r + p] = t;
                }
                for r in k + 1..6 {
                    let f = d[o_a + 6 * r + k] / d[o_a + 6 * k + k];
                    for c in k..6 {
                        d[o_a + 6 * r + c] -= f * d[o_a + 6 * k + c];
                    }
                    d[o_r + r] -= f * d[o_r + k];
                }
            }
        }
    }
    if ok {
        let mut k = 6usize;
        while k > 0 {
            k -= 1;
            let mut s = d[o_r + k];
            for c in k + 1..6 {
                s -= d[o_a + 6 * k + c] * d[o_r + c];
            }
            d[o_r + k] = s / d[o_a + 6 * k + k];
        }
    }
    ok
}

// ---- RK4 -------------------------------------------------------------------

/// Where RK4's arrays start in the slab (`layout::rk_len` gives the order).
#[derive(CubeType, Clone, Copy)]
struct Rk {
    time0: usize,
    qpos: usize,
    qvel: usize,
    vel: usize,
    acc: usize,
    dvel: usize,
    dacc: usize,
}

#[cube]
fn rk_offsets(mi: &Array<i32>, h: usize, b: usize) -> Rk {
    let nq = hv(mi, h, H_NQ);
    let nv = hv(mi, h, H_NV);
    let time0 = dadr(mi, h, b, D_RK);
    let qpos = time0 + 1;
    let qvel = qpos + nq;
    let vel = qvel + nv;
    let acc = vel + 4 * nv;
    let dvel = acc + 4 * nv;
    let dacc = dvel + nv;
    Rk { time0, qpos, qvel, vel, acc, dvel, dacc }
}

/// Butcher's `A[i - 1][j]` for stage `i` (1..3): one non-zero per row,
/// just below the diagonal (0.5, 0.5, 1).
#[cube]
fn rk_a(i: usize, j: usize) -> f32 {
    let mut a = 0.0f32;
    if j + 1 == i {
        a = 0.5;
        if i == 3 {
            a = 1.0;
        }
    }
    a
}

/// Sets stage `i`'s state (1..3): the increments `rk_dvel`, `rk_dacc` from
/// the earlier stages, `qpos = rk_qpos (+) h rk_dvel`, `qvel = rk_qvel +
/// h rk_dacc`, the stage's time.
#[cube]
fn rk_stage_state(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize, i: usize) {
    let nq = hv(mi, h, H_NQ);
    let nv = hv(mi, h, H_NV);
    let dt = mf[hv(mi, h, H_OPT)];
    let s = rk_offsets(mi, h, b);
    let o_qpos = dadr(mi, h, b, D_QPOS);
    let o_qvel = dadr(mi, h, b, D_QVEL);
    for k in 0..nv {
        let mut dv = 0.0f32;
        let mut da = 0.0f32;
        for j in 0..i {
            let a = rk_a(i, j);
            dv += a * d[s.vel + j * nv + k];
            da += a * d[s.acc + j * nv + k];
        }
        d[s.dvel + k] = dv;
        d[s.dacc + k] = da;
    }
    for q in 0..nq {
        d[o_qpos + q] = d[s.qpos + q];
    }
    integrate_pos(mi, d, h, o_qpos, s.dvel, dt);
    for k in 0..nv {
        d[o_qvel + k] = d[s.qvel + k] + dt * d[s.dacc + k];
    }
    let mut c = 0.5f32;
    if i == 3 {
        c = 1.0;
    }
    d[dadr(mi, h, b, D_TIME)] = d[s.time0] + c * dt;
}

/// RK4's start, after the step's first `forward`: saves the state and
/// time, stage 0's velocity and acceleration, and sets stage 1's state.
#[cube]
pub fn rk_begin(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let nq = hv(mi, h, H_NQ);
    let nv = hv(mi, h, H_NV);
    let s = rk_offsets(mi, h, b);
    let o_qpos = dadr(mi, h, b, D_QPOS);
    let o_qvel = dadr(mi, h, b, D_QVEL);
    let o_qacc = dadr(mi, h, b, D_QACC);
    d[s.time0] = d[dadr(mi, h, b, D_TIME)];
    for q in 0..nq {
        d[s.qpos + q] = d[o_qpos + q];
    }
    for k in 0..nv {
        d[s.qvel + k] = d[o_qvel + k];
        d[s.vel + k] = d[o_qvel + k];
        d[s.acc + k] = d[o_qacc + k];
    }
    rk_stage_state(mi, mf, d, h, b, 1);
}

/// After stage `i`'s `forward` (1..3): its velocity and acceleration, the
/// velocity corrected for the rotation it was taken at ([`rkmk_correct`]),
/// then stage `i + 1`'s state, or after the third stage the weighted
/// increments (Butcher's `b`: 1/6, 1/3, 1/3, 1/6) applied to the saved
/// state and time.
#[cube]
pub fn rk_stage_end(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize, i: usize) {
    let nq = hv(mi, h, H_NQ);
    let nv = hv(mi, h, H_NV);
    let dt = mf[hv(mi, h, H_OPT)];
    let s = rk_offsets(mi, h, b);
    let o_qpos = dadr(mi, h, b, D_QPOS);
    let o_qvel = dadr(mi, h, b, D_QVEL);
    let o_qacc = dadr(mi, h, b, D_QACC);
    for k in 0..nv {
        d[s.vel + i * nv + k] = d[o_qvel + k];
        d[s.acc + i * nv + k] = d[o_qacc + k];
    }
    rkmk_correct(mi, d, h, s.dvel, s.vel + i * nv, dt);
    if i < 3 {
        rk_stage_state(mi, mf, d, h, b, i + 1);
    } else {
        for k in 0..nv {
            let mut dv = 0.0f32;
            let mut da = 0.0f32;
            for j in 0..4usize {
                // 1/6 and 1/3, rounded to f32.
                let mut w = 0.33333334f32;
                if j == 0 || j == 3 {
                    w = 0.16666667;
                }
                dv += w * d[s.vel + j * nv + k];
                da += w * d[s.acc + j * nv + k];
            }
            d[s.dvel + k] = dv;
            d[s.dacc + k] = da;
        }
        for q in 0..nq {
            d[o_qpos + q] = d[s.qpos + q];
        }
        for k in 0..nv {
            d[o_qvel + k] = d[s.qvel + k];
        }
        let o_t = dadr(mi, h, b, D_TIME);
        d[o_t] = d[s.time0];
        for k in 0..nv {
            d[o_qvel + k] += dt * d[s.dacc + k];
        }
        integrate_pos(mi, d, h, o_qpos, s.dvel, dt);
        d[o_t] += dt;
    }
}

/// Runge-Kutta-Munthe-Kaas (`rkmk_correct`): a stage's body-frame angular
/// velocity `w` of a ball or free joint, taken at the rotation
/// `exp(theta)` with `theta = h dvel`, becomes the rate of `theta` through
/// the inverse right Jacobian of SO(3): `w + theta x w / 2 + c2 theta x
/// (theta x w)`. (Below `theta = 1e-4` `c2` is its series, as on the CPU;
/// above it, f32 cancellation in `c2` is of order `eps / theta^2`, which
/// the factor `theta^2` of its term brings back to rounding of `w`.)
#[cube]
fn rkmk_correct(mi: &Array<i32>, d: &mut Array<f32>, h: usize, o_dvel: usize, o_sv: usize, dt: f32) {
    let njnt = hv(mi, h, H_NJNT);
    let a_jtype = hv(mi, h, H_JNT_TYPE);
    let a_jdofadr = hv(mi, h, H_JNT_DOFADR);
    for j in 0..njnt {
        let t = mi[a_jtype + j];
        if t == JNT_FREE || t == JNT_BALL {
            let mut da = mi[a_jdofadr + j] as usize;
            if t == JNT_FREE {
                da += 3;
            }
            let th = scale3(ld3(d, o_dvel + da), dt);
            let w = ld3(d, o_sv + da);
            let t2 = th.x * th.x + th.y * th.y + th.z * th.z;
            if t2 != 0.0 {
                let tt = f32::sqrt(t2);
                let mut c2 = 0.083333336f32 + t2 / 720.0;
                if tt >= 1e-4 {
                    c2 = 1.0 / t2 - (1.0 + f32::cos(tt)) / (2.0 * tt * f32::sin(tt));
                }
                let tw = cross3(th, w);
                let ttw = cross3(th, tw);
                d[o_sv + da] = w.x + 0.5 * tw.x + c2 * ttw.x;
                d[o_sv + da + 1] = w.y + 0.5 * tw.y + c2 * ttw.y;
                d[o_sv + da + 2] = w.z + 0.5 * tw.z + c2 * ttw.z;
            }
        }
    }
}

/// Runs the model's integrator on a state whose `forward` is done: Euler
/// or implicitfast to the end of the step; RK4's first part ([`rk_begin`]),
/// whose stages the `MODE_RK*` passes run.
#[cube]
pub fn integrate(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let code = mi[h + H_INTEGRATOR];
    if code == INT_IMPLICITFAST {
        implicitfast(mi, mf, d, h, b);
    } else if code == INT_RK4 {
        rk_begin(mi, mf, d, h, b);
    } else {
        euler(mi, mf, d, h, b);
    }
}
