//! The integrators on the device, stage for stage with `mxt-sim`'s
//! `integrate.rs`, in f32, one thread per world: [`euler`], semi-implicit
//! Euler with the implicit dof damping of `mj_Euler`. Positions move on the
//! joint manifolds ([`integrate_pos`]).

#![allow(clippy::too_many_arguments, clippy::manual_range_contains)]

use cubecl::prelude::*;

use crate::kernel::{dadr, factor_ld, hv, ld3, quat_integrate, solve_ld};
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
