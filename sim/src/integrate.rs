//! Integrators: semi-implicit `euler` with implicit joint damping (MuJoCo's
//! `mj_Euler`), `implicitfast` (`mj_implicit` with `mjINT_IMPLICITFAST`),
//! `runge_kutta4` (`mj_RungeKutta(m, d, 4)`), position integration on the
//! joint manifolds (`integrate_pos`, `mj_integratePos`), and `step`.

use mxt_scene::scene::{GainType, Integrator, JointType};

use crate::data::Data;
use crate::forces::{effective_ctrl, force_clamped};
use crate::forward::forward;
use crate::inertia::{factor_ld, solve_ld};
use crate::model::{disable, Model, NBIAS, NGAIN};
use crate::spatial::{cross_force, dot6, mul_inert_vec};
use mxt_math::{add, cross, dot, quat_integrate, scale, v3};

/// `qpos <- qpos (+) dt * qvel`: quaternions of ball and free joints rotate by
/// the body-frame angular velocity, everything else adds.
pub fn integrate_pos(m: &Model, qpos: &mut [f64], qvel: &[f64], dt: f64) {
    for j in 0..m.njnt {
        let qa = m.jnt_qposadr[j];
        let da = m.jnt_dofadr[j];
        match m.jnt_type[j] {
            JointType::Free => {
                for k in 0..3 {
                    qpos[qa + k] += dt * qvel[da + k];
                }
                quat_integrate(&mut qpos[qa + 3..qa + 7], v3(&qvel[da + 3..]), dt);
            }
            JointType::Ball => quat_integrate(&mut qpos[qa..qa + 4], v3(&qvel[da..]), dt),
            JointType::Hinge | JointType::Slide => qpos[qa] += dt * qvel[da],
        }
    }
}

/// Advances the state with the given acceleration: `qvel += h qacc`, then
/// positions with the new velocity, then time.
fn advance(m: &Model, d: &mut Data, qacc: Option<&[f64]>) {
    let h = m.opt.timestep;
    let acc = match qacc {
        Some(a) => a,
        None => &d.qacc,
    };
    for i in 0..m.nv {
        d.qvel[i] += h * acc[i];
    }
    integrate_pos(m, &mut d.qpos, &d.qvel, h);
    d.time += h;
}

/// Whether Euler treats joint damping implicitly.
fn euler_damped(m: &Model) -> bool {
    !m.disabled(disable::EULERDAMP) && !m.disabled(disable::DAMPER) && m.dof_damping.iter().any(|&b| b > 0.0)
}

/// Semi-implicit Euler. With joint damping (and `eulerdamp` on) the velocity
/// update solves `(M + h diag(damping)) qacc = qfrc_smooth + qfrc_constraint`.
pub fn euler(m: &Model, d: &mut Data) {
    if !euler_damped(m) {
        advance(m, d, None);
        return;
    }
    let h = m.opt.timestep;
    d.qH.copy_from_slice(&d.qM);
    for i in 0..m.nv {
        d.qH[m.dof_Madr[i]] += h * m.dof_damping[i];
    }
    factor_ld(m, &mut d.qH, &mut d.qHDiagInv);
    let mut x = std::mem::take(&mut d.scratch_nv);
    for i in 0..m.nv {
        x[i] = d.qfrc_smooth[i] + d.qfrc_constraint[i];
    }
    solve_ld(m, &d.qH, &d.qHDiagInv, &mut x);
    advance(m, d, Some(&x));
    d.scratch_nv = x;
}

/// `qDeriv`: the derivative of passive and actuator forces with respect to
/// `qvel` (no RNE terms), restricted to `qM`'s layout and symmetric.
pub fn deriv_smooth_vel(m: &Model, d: &mut Data) {
    d.qDeriv.fill(0.0);
    if !m.disabled(disable::DAMPER) {
        for i in 0..m.nv {
            d.qDeriv[m.dof_Madr[i]] -= m.dof_damping[i];
        }
        // Tendon dampers: -b J'J, on the pairs that M's sparsity holds.
        for t in 0..m.ntendon {
            let b = m.tendon_damping[t];
            if b == 0.0 {
                continue;
            }
            let (adr, cols) = (m.ten_J_rowadr[t], m.tendon_cols(t));
            for (p, &ip) in cols.iter().enumerate() {
                for (q, &iq) in cols.iter().enumerate().take(p + 1) {
                    if let Some(k) = sparse_index(m, ip, iq) {
                        d.qDeriv[k] -= b * d.ten_J[adr + p] * d.ten_J[adr + q];
                    }
                }
            }
        }
    }
    if m.disabled(disable::ACTUATION) {
        return;
    }
    for a in 0..m.nu {
        let mut dvel = 0.0;
        if m.actuator_biastype[a] == mxt_scene::scene::BiasType::Affine {
            dvel += m.actuator_biasprm[NBIAS * a + 2];
        }
        if m.actuator_gaintype[a] == GainType::Affine {
            dvel += m.actuator_gainprm[NGAIN * a + 2] * effective_ctrl(m, d, a);
        }
        if dvel == 0.0 || force_clamped(m, d, a) {
            continue;
        }
        // moment' * dvel * moment, on the pairs that M's sparsity holds.
        let (adr, n) = (d.moment_rowadr[a], d.moment_rownnz[a]);
        for p in 0..n {
            let (ip, mp) = (d.moment_colind[adr + p], d.actuator_moment[adr + p]);
            for q in 0..n {
                let (iq, mq) = (d.moment_colind[adr + q], d.actuator_moment[adr + q]);
                if iq > ip {
                    continue;
                }
                if let Some(k) = sparse_index(m, ip, iq) {
                    d.qDeriv[k] += mp * dvel * mq;
                }
            }
        }
    }
}

/// Address of entry (i, j), j <= i, in `qM`'s layout, when j is i or an ancestor of i.
fn sparse_index(m: &Model, i: usize, j: usize) -> Option<usize> {
    let mut adr = m.dof_Madr[i];
    let mut k = i as i32;
    while k >= 0 {
        if k as usize == j {
            return Some(adr);
        }
        k = m.dof_parentid[k as usize];
        adr += 1;
    }
    None
}

/// Implicit-in-velocity Euler without the RNE derivatives:
/// `(M - h qDeriv) qacc = qfrc_smooth + qfrc_constraint`, except that the
/// dofs of standalone free bodies get the exact (unsymmetric) derivative of
/// their gyroscopic bias force as MuJoCo does.
pub fn implicitfast(m: &Model, d: &mut Data) {
    let h = m.opt.timestep;
    deriv_smooth_vel(m, d);
    for k in 0..m.nM {
        d.qH[k] = d.qM[k] - h * d.qDeriv[k];
    }
    factor_ld(m, &mut d.qH, &mut d.qHDiagInv);
    let mut x = std::mem::take(&mut d.scratch_nv);
    for i in 0..m.nv {
        x[i] = d.qfrc_smooth[i] + d.qfrc_constraint[i];
    }
    solve_ld(m, &d.qH, &d.qHDiagInv, &mut x);
    for &b in &m.free_standalone {
        free_body_solve(m, d, b, h, &mut x);
    }
    advance(m, d, Some(&x));
    d.scratch_nv = x;
}

/// Re-solves the 6 dofs of standalone free body `b` with the exact velocity
/// derivative of its bias force: `(M_b - h (qDeriv_b - dbias/dqvel)) x_b = f_b`.
fn free_body_solve(m: &Model, d: &Data, b: usize, h: f64, x: &mut [f64]) {
    let da = m.body_dofadr[b] as usize;
    let mut a = [[0.0f64; 6]; 6];
    // M - h qDeriv on the block (the block is a chain: dof da+5 is the leaf).
    for r in 0..6 {
        let i = da + r;
        let mut adr = m.dof_Madr[i];
        a[r][r] = d.qM[adr] - h * d.qDeriv[adr];
        let mut j = m.dof_parentid[i];
        while j >= 0 && (j as usize) >= da {
            adr += 1;
            let c = j as usize - da;
            let v = d.qM[adr] - h * d.qDeriv[adr];
            a[r][c] = v;
            a[c][r] = v;
            j = m.dof_parentid[j as usize];
        }
    }
    // d qfrc_bias / d qvel, column by column.
    let bias_d = free_bias_deriv(m, d, b);
    for r in 0..6 {
        for c in 0..6 {
            a[r][c] += h * bias_d[r][c];
        }
    }
    let mut rhs = [0.0; 6];
    for r in 0..6 {
        rhs[r] = d.qfrc_smooth[da + r] + d.qfrc_constraint[da + r];
    }
    if let Some(sol) = lu_solve6(a, rhs) {
        x[da..da + 6].copy_from_slice(&sol);
    }
}

/// The exact derivative of a standalone free body's bias force with respect
/// to its 6 velocities. The bias is `J' (I (Jdot qvel + a_g) + V x* I V)` with
/// `V = J qvel` and `Jdot qvel = [0, v x w]` (v: linear, w: world angular velocity).
fn free_bias_deriv(m: &Model, d: &Data, b: usize) -> [[f64; 6]; 6] {
    let da = m.body_dofadr[b] as usize;
    let inert = &d.crb[10 * b..10 * b + 10];
    let vel = &d.cvel[6 * b..6 * b + 6];
    let iv = mul_inert_vec(inert, vel);
    let v_lin = v3(&d.qvel[da..]);
    let w = v3(vel);
    let mut out = [[0.0; 6]; 6];
    for c in 0..6 {
        let dv = &d.cdof[6 * (da + c)..6 * (da + c) + 6];
        // d(Jdot qvel): [0, dv_lin x w + v x dw], dv_lin the change of the linear qvel.
        let dlin = if c < 3 {
            let mut e = [0.0; 3];
            e[c] = 1.0;
            e
        } else {
            [0.0; 3]
        };
        let t = add(cross(dlin, w), cross(v_lin, v3(dv)));
        let dacc = [0.0, 0.0, 0.0, t[0], t[1], t[2]];
        let f1 = mul_inert_vec(inert, &dacc);
        let f2 = cross_force(dv, &iv);
        let idv = mul_inert_vec(inert, dv);
        let f3 = cross_force(vel, &idv);
        let f = [
            f1[0] + f2[0] + f3[0],
            f1[1] + f2[1] + f3[1],
            f1[2] + f2[2] + f3[2],
            f1[3] + f2[3] + f3[3],
            f1[4] + f2[4] + f3[4],
            f1[5] + f2[5] + f3[5],
        ];
        for r in 0..6 {
            out[r][c] = dot6(&d.cdof[6 * (da + r)..6 * (da + r) + 6], &f);
        }
    }
    out
}

/// Solves a 6x6 system by LU with partial pivoting; `None` when singular.
fn lu_solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    for k in 0..6 {
        let mut p = k;
        for r in k + 1..6 {
            if a[r][k].abs() > a[p][k].abs() {
                p = r;
            }
        }
        if a[p][k] == 0.0 {
            return None;
        }
        a.swap(k, p);
        b.swap(k, p);
        for r in k + 1..6 {
            let f = a[r][k] / a[k][k];
            for c in k..6 {
                a[r][c] -= f * a[k][c];
            }
            b[r] -= f * b[k];
        }
    }
    for k in (0..6).rev() {
        let mut s = b[k];
        for c in k + 1..6 {
            s -= a[k][c] * b[c];
        }
        b[k] = s / a[k][k];
    }
    Some(b)
}

/// Classic 4-stage Runge-Kutta on (qpos, qvel), positions combined on the
/// joint manifolds. Expects `forward` to have run at the current state.
pub fn runge_kutta4(m: &Model, d: &mut Data) {
    const A: [[f64; 3]; 3] = [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0]];
    const B: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];
    let h = m.opt.timestep;
    let nv = m.nv;
    let time0 = d.time;
    d.rk_qpos.copy_from_slice(&d.qpos);
    d.rk_qvel.copy_from_slice(&d.qvel);
    d.rk_vel[0..nv].copy_from_slice(&d.qvel);
    d.rk_acc[0..nv].copy_from_slice(&d.qacc);
    for i in 1..4 {
        // Stage increments.
        for k in 0..nv {
            let (mut dv, mut da) = (0.0, 0.0);
            for j in 0..i {
                dv += A[i - 1][j] * d.rk_vel[j * nv + k];
                da += A[i - 1][j] * d.rk_acc[j * nv + k];
            }
            d.rk_dvel[k] = dv;
            d.rk_dacc[k] = da;
        }
        d.qpos.copy_from_slice(&d.rk_qpos);
        integrate_pos(m, &mut d.qpos, &d.rk_dvel, h);
        for k in 0..nv {
            d.qvel[k] = d.rk_qvel[k] + h * d.rk_dacc[k];
        }
        d.time = time0 + [0.5, 0.5, 1.0][i - 1] * h;
        // Sensors keep the step start's values (MuJoCo skips them here too).
        crate::forward::forward_skip_sensor(m, d, true);
        d.rk_vel[i * nv..(i + 1) * nv].copy_from_slice(&d.qvel);
        d.rk_acc[i * nv..(i + 1) * nv].copy_from_slice(&d.qacc);
        rkmk_correct(m, &d.rk_dvel, &mut d.rk_vel[i * nv..(i + 1) * nv], h);
    }
    for k in 0..nv {
        let (mut dv, mut da) = (0.0, 0.0);
        for j in 0..4 {
            dv += B[j] * d.rk_vel[j * nv + k];
            da += B[j] * d.rk_acc[j * nv + k];
        }
        d.rk_dvel[k] = dv;
        d.rk_dacc[k] = da;
    }
    d.qpos.copy_from_slice(&d.rk_qpos);
    d.qvel.copy_from_slice(&d.rk_qvel);
    d.time = time0;
    let dacc = std::mem::take(&mut d.rk_dacc);
    for i in 0..nv {
        d.qvel[i] += h * dacc[i];
    }
    integrate_pos(m, &mut d.qpos, &d.rk_dvel, h);
    d.time += h;
    d.rk_dacc = dacc;
}

/// Runge-Kutta-Munthe-Kaas: a stage's body-frame angular velocity `w`, taken
/// at the rotation `exp(theta)` with `theta = h * dvel`, becomes the rate of
/// `theta` through the inverse right Jacobian of SO(3).
fn rkmk_correct(m: &Model, dvel: &[f64], stage_vel: &mut [f64], h: f64) {
    for j in 0..m.njnt {
        let da = match m.jnt_type[j] {
            JointType::Free => m.jnt_dofadr[j] + 3,
            JointType::Ball => m.jnt_dofadr[j],
            _ => continue,
        };
        let th = scale(v3(&dvel[da..]), h);
        let w = v3(&stage_vel[da..]);
        let t2 = dot(th, th);
        if t2 == 0.0 {
            continue;
        }
        let t = t2.sqrt();
        let c2 = if t < 1e-4 { 1.0 / 12.0 + t2 / 720.0 } else { 1.0 / t2 - (1.0 + t.cos()) / (2.0 * t * t.sin()) };
        let tw = cross(th, w);
        let ttw = cross(th, tw);
        for k in 0..3 {
            stage_vel[da + k] = w[k] + RKMK_SIGN * 0.5 * tw[k] + c2 * ttw[k];
        }
    }
}

/// Sign of the first-order RKMK term for body-frame angular velocities.
const RKMK_SIGN: f64 = 1.0;

/// One step: `forward`, then the model's integrator (MuJoCo's `mj_step`).
pub fn step(m: &Model, d: &mut Data) {
    forward(m, d);
    finish_step(m, d);
}

/// The end of a step whose `forward` is done: the next solve's warm start
/// from this step's accelerations, then the integrator (MuJoCo keeps the
/// warm start in `mj_advance`). Shared by [`step`] and the checked batch step.
pub fn finish_step(m: &Model, d: &mut Data) {
    d.qacc_warmstart.copy_from_slice(&d.qacc);
    integrate(m, d);
}

/// Runs the model's integrator on a state whose `forward` is done.
///
/// MuJoCo's `implicit` integrator (full derivatives of the bias forces) is
/// not implemented. A model is refused with it when built, and
/// [`Model::validate`] refuses it after `m.opt.integrator` was set by hand;
/// if a model that was not validated gets here with it, the state is not
/// advanced (time included) and `d.warning_badintegrator` counts the step,
/// rather than integrating with another scheme silently. [`try_step`]
/// validates first and returns the error.
pub fn integrate(m: &Model, d: &mut Data) {
    match m.opt.integrator {
        Integrator::Euler => euler(m, d),
        Integrator::ImplicitFast => implicitfast(m, d),
        Integrator::RK4 => runge_kutta4(m, d),
        Integrator::Implicit => d.warning_badintegrator.record(1),
    }
}

/// [`Model::validate`], then [`step`]: the error instead of a step the
/// model's options do not allow.
pub fn try_step(m: &Model, d: &mut Data) -> mxt_scene::Result<()> {
    m.validate()?;
    step(m, d);
    Ok(())
}
