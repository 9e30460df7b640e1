//! The device code: actions into controls, and after the physics, each
//! world's observation frame, reward terms, goal distances and episode
//! flags, one GPU thread per world. Each function mirrors its CPU twin in
//! `mxt-env` (`EnvTask::ctrl_of`, `finish_step`, `refresh_bodies`, `term`,
//! `goal_distance`) and `mxt_compiler::mtg::Mtg::observe`, in f32.

#![allow(clippy::too_many_arguments)]

use cubecl::prelude::*;
use mxt_gpu::collide::dot3;
use mxt_gpu::kernel::{cross3, ld3, ld4, mul_quat, norm3, scale3, sub3, v3, Q4, V3};
use mxt_gpu::layout::PI_F32;

use crate::table::*;

/// `mxt_compiler::mtg::VEL_CLIP` in f32.
const VEL_CLIP_F32: f32 = mxt_compiler::mtg::VEL_CLIP as f32;
const GOAL_COLS: usize = 2 * mxt_compiler::mtg::GOAL_SLOTS;

/// Control steps: every world observes its new state into the newest frame.
pub const MODE_STEP: u32 = 0;
/// After a reset: the listed worlds observe their first state into every frame.
pub const MODE_RESET: u32 = 1;

#[cube]
fn tv(ti: &Array<i32>, h: usize, k: usize) -> usize {
    ti[h + k] as usize
}

#[cube]
fn clampf(x: f32, lo: f32, hi: f32) -> f32 {
    let mut r = x;
    if x < lo {
        r = lo;
    }
    if x > hi {
        r = hi;
    }
    r
}

/// `mj_objectVelocity(mjOBJ_BODY, flg_local = 0)`'s linear part: `cvel`
/// is about the subtree com of the body's tree root; moved to its `xipos`.
#[cube]
fn linvel(ti: &Array<i32>, d: &Array<f32>, h: usize, o_xipos: usize, o_cvel: usize, o_sub: usize, b: usize) -> V3 {
    let root = ti[tv(ti, h, T_ROOTID) + b] as usize;
    let off = sub3(ld3(d, o_xipos + 3 * b), ld3(d, o_sub + 3 * root));
    let ang = ld3(d, o_cvel + 6 * b);
    sub3(ld3(d, o_cvel + 6 * b + 3), cross3(off, ang))
}

/// Axis times angle of a rotation, the angle in [0, pi] (`mtg::exp_map`).
#[cube]
fn exp_map(q: Q4) -> V3 {
    let n = f32::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
    let mut s = 1.0f32;
    if n > 0.0 {
        s = 1.0 / n;
    }
    if q.w * s < 0.0 {
        s = -s;
    }
    let w = q.w * s;
    let axis = v3(q.x * s, q.y * s, q.z * s);
    let sn = norm3(axis);
    let mut r = v3(0.0, 0.0, 0.0);
    if sn >= 1e-12 {
        r = scale3(axis, 2.0 * f32::atan2(sn, w) / sn);
    }
    r
}

#[cube]
fn xy_dist(a: V3, b: V3) -> f32 {
    let dx = a.x - b.x;
    let dy = a.y - b.y;
    f32::sqrt(dx * dx + dy * dy)
}

/// The distance of goal `g` (its metric, nearest target).
#[cube]
fn goal_distance(ti: &Array<i32>, d: &Array<f32>, h: usize, o_xipos: usize, g: usize) -> f32 {
    let at = tv(ti, h, T_GOALS) + G_STRIDE * g;
    let goal = ld3(d, o_xipos + 3 * (ti[at + G_BODY] as usize));
    let metric = ti[at + G_METRIC];
    let n = ti[at + G_NTARGET] as usize;
    let first = ti[at + G_TARGETS] as usize;
    let mut best = 3.0e38f32;
    for k in 0..n {
        let p = ld3(d, o_xipos + 3 * (ti[first + k] as usize));
        let mut dist = f32::abs(p.z - goal.z);
        if metric == METRIC_XY {
            dist = xy_dist(p, goal);
        }
        if dist < best {
            best = dist;
        }
    }
    best
}

/// Reward term `t` at the current state, `(raw + offset) * scale` (`EnvTask::term`).
#[cube]
fn reward_term(ti: &Array<i32>, tf: &Array<f32>, d: &Array<f32>, h: usize, o_xipos: usize, o_cvel: usize, o_sub: usize, t: usize) -> f32 {
    let at = tv(ti, h, T_REW) + RW_STRIDE * t;
    let kind = ti[at + RW_KIND];
    let b = ld3(d, o_xipos + 3 * (ti[at + RW_B] as usize));
    let na = ti[at + RW_NA] as usize;
    let first = ti[at + RW_A] as usize;
    let a0 = ti[first] as usize;
    let pa = ld3(d, o_xipos + 3 * a0);
    let mut raw = 0.0f32;
    if kind == REW_NEAREST {
        let mut best = 3.0e38f32;
        for k in 0..na {
            let dist = xy_dist(ld3(d, o_xipos + 3 * (ti[first + k] as usize)), b);
            if dist < best {
                best = dist;
            }
        }
        raw = -best;
    } else if kind == REW_DISTANCE_XY {
        raw = -xy_dist(pa, b);
    } else if kind == REW_DISTANCE_Z {
        raw = -f32::abs(pa.z - b.z);
    } else if kind == REW_MOVING {
        let dir = sub3(b, pa);
        let n = norm3(dir) + 1e-6;
        raw = dot3(linvel(ti, d, h, o_xipos, o_cvel, o_sub, a0), scale3(dir, 1.0 / n));
    } else if kind == REW_FRACTION {
        raw = 1.0 / (1e-6 + xy_dist(pa, b));
    }
    let f = tv(ti, h, T_REWF) + 2 * t;
    (raw + tf[f + 1]) * tf[f]
}

#[cube]
fn put3(obs: &mut Array<f32>, at: usize, v: V3) {
    obs[at] = v.x;
    obs[at + 1] = v.y;
    obs[at + 2] = v.z;
}

/// The dynamic columns of every row into the newest frame at `o_obs`
/// (rows `row_width` apart); the static columns are left as they are.
#[cube]
fn observe(ti: &Array<i32>, tf: &Array<f32>, wt: &Array<u32>, d: &Array<f32>, obs: &mut Array<f32>, h: usize, w: usize, o_obs: usize) {
    let o_qpos = wt[W_STRIDE * w + W_QPOS] as usize;
    let o_qvel = wt[W_STRIDE * w + W_QVEL] as usize;
    let o_xipos = wt[W_STRIDE * w + W_XIPOS] as usize;
    let o_xquat = wt[W_STRIDE * w + W_XQUAT] as usize;
    let o_cvel = wt[W_STRIDE * w + W_CVEL] as usize;
    let o_sub = wt[W_STRIDE * w + W_SUBTREE_COM] as usize;
    let rows = tv(ti, h, T_ROWS);
    let row_width = tv(ti, h, T_WIDTH) * tv(ti, h, T_HISTORY);
    let ncol = tv(ti, h, T_NCOL);
    let a_cols = tv(ti, h, T_COLS);
    let a_slots = tv(ti, h, T_SLOTS);
    let nslot = tv(ti, h, T_NSLOT);
    let root = ld3(d, o_xipos + 3 * tv(ti, h, T_ROOT));
    for r in 0..rows {
        let rt = tv(ti, h, T_ROWTAB) + R_STRIDE * r;
        let b = ti[rt + R_BODY] as usize;
        let parent = ti[rt + R_PARENT];
        let xb = ld3(d, o_xipos + 3 * b);
        let qb = ld4(d, o_xquat + 4 * b);
        let base = o_obs + r * row_width;
        for c in 0..ncol {
            let code = ti[a_cols + 2 * c];
            let at = base + ti[a_cols + 2 * c + 1] as usize;
            if code == F_RP {
                let mut v = v3(0.0, 0.0, 0.0);
                if parent >= 0 {
                    v = sub3(xb, ld3(d, o_xipos + 3 * (parent as usize)));
                }
                put3(obs, at, v);
            } else if code == F_POS {
                put3(obs, at, sub3(xb, root));
            } else if code == F_VEL {
                let v = linvel(ti, d, h, o_xipos, o_cvel, o_sub, b);
                put3(
                    obs,
                    at,
                    v3(
                        clampf(v.x, -VEL_CLIP_F32, VEL_CLIP_F32),
                        clampf(v.y, -VEL_CLIP_F32, VEL_CLIP_F32),
                        clampf(v.z, -VEL_CLIP_F32, VEL_CLIP_F32),
                    ),
                );
            } else if code == F_ANG {
                put3(obs, at, ld3(d, o_cvel + 6 * b));
            } else if code == F_RR {
                let mut q = qb;
                if parent >= 0 {
                    let qp = ld4(d, o_xquat + 4 * (parent as usize));
                    q = mul_quat(qb, Q4 { w: qp.w, x: -qp.x, y: -qp.y, z: -qp.z });
                }
                put3(obs, at, exp_map(q));
            } else if code == F_ROT {
                put3(obs, at, exp_map(qb));
            } else if code == F_ANGLE {
                let qa = ti[rt + R_QPOSADR];
                let kind = ti[rt + R_RANGE];
                let mut v = 0.0f32;
                if qa >= 0 {
                    let q = d[o_qpos + qa as usize];
                    if kind == RANGE_LIMITED {
                        let lo = tf[tv(ti, h, T_ROWF) + 2 * r];
                        let hi = tf[tv(ti, h, T_ROWF) + 2 * r + 1];
                        v = (q - lo) / (hi - lo);
                    } else if kind == RANGE_FLAT {
                        v = 0.5;
                    } else {
                        // rem_euclid(q + pi, 2 pi) / (2 pi)
                        let x = (q + PI_F32) / (2.0 * PI_F32);
                        v = x - f32::floor(x);
                    }
                }
                obs[at] = v;
            } else if code == F_JV {
                let da = ti[rt + R_DOFADR];
                let mut v = 0.0f32;
                if da >= 0 {
                    v = d[o_qvel + da as usize];
                }
                obs[at] = v;
            } else if code == F_GOAL_REL {
                for k in 0..GOAL_COLS {
                    obs[at + k] = 0.0;
                }
                let mask = ti[rt + R_SLOTMASK] as u32;
                for s in 0..nslot {
                    if (mask >> (s as u32)) & 1 == 1 {
                        let sa = a_slots + S_STRIDE * s;
                        let slot = ti[sa + S_SLOT] as usize;
                        let g = sub3(ld3(d, o_xipos + 3 * (ti[sa + S_GOAL] as usize)), root);
                        if ti[sa + S_METRIC] == METRIC_XY {
                            obs[at + 2 * slot] = g.x;
                            obs[at + 2 * slot + 1] = g.y;
                        } else {
                            obs[at + 2 * slot] = g.z;
                            obs[at + 2 * slot + 1] = 0.0;
                        }
                    }
                }
            }
        }
    }
}

/// Per world: the actions of its rows (`act`, `rows` values per world) into
/// `ctrl`, clipped to `ctrlrange`; a world with a non-finite action keeps its
/// controls and reports the first bad action's index + 1 in `bad`.
#[cube(launch)]
pub fn act_kernel(
    ti: &Array<i32>,
    tf: &Array<f32>,
    wt: &Array<u32>,
    act: &Array<f32>,
    d: &mut Array<f32>,
    bad: &mut Array<u32>,
    nworld: u32,
    rows: u32,
) {
    let w = ABSOLUTE_POS;
    if w < nworld as usize {
        let h = wt[W_STRIDE * w + W_TABLE] as usize;
        let o_ctrl = wt[W_STRIDE * w + W_CTRL] as usize;
        let nu = tv(ti, h, T_NU);
        let a_rows = tv(ti, h, T_ACTION_ROWS);
        let a_lim = tv(ti, h, T_CTRLLIMITED);
        let f_range = tv(ti, h, T_CTRLRANGE);
        let first = w * rows as usize;
        let mut found = 0u32;
        for i in 0..nu {
            let a = act[first + ti[a_rows + i] as usize];
            if found == 0 && (f32::is_nan(a) || f32::abs(a) > f32::MAX) {
                found = i as u32 + 1;
            }
        }
        bad[w] = found;
        if found == 0 {
            for i in 0..nu {
                let mut a = act[first + ti[a_rows + i] as usize];
                if ti[a_lim + i] == 1 {
                    a = clampf(a, tf[f_range + 2 * i], tf[f_range + 2 * i + 1]);
                }
                d[o_ctrl + i] = a;
            }
        }
    }
}

/// After the physics (`MODE_STEP`, every world) or a reset (`MODE_RESET`,
/// the `n` worlds of `list`): observe, then (steps only) the reward, success
/// and episode flags into the world's record `out` (`O_*`). A world flagged
/// in `div` diverged: it ends truncated with no reward and keeps the
/// observation and distances of its last good step, as on the CPU.
#[cube(launch)]
pub fn task_kernel(
    ti: &Array<i32>,
    tf: &Array<f32>,
    wt: &Array<u32>,
    d: &Array<f32>,
    obs: &mut Array<f32>,
    out: &mut Array<f32>,
    div: &Array<u32>,
    list: &Array<u32>,
    n: u32,
    mode: u32,
) {
    let k = ABSOLUTE_POS;
    if k < n as usize {
        let mut w = k;
        if mode == MODE_RESET {
            w = list[k] as usize;
        }
        let h = wt[W_STRIDE * w + W_TABLE] as usize;
        let o_obs = wt[W_STRIDE * w + W_OBS] as usize;
        let o = O_STRIDE * w;
        let width = tv(ti, h, T_WIDTH);
        let hist = tv(ti, h, T_HISTORY);
        let rows = tv(ti, h, T_ROWS);
        let row_width = width * hist;
        if mode == MODE_STEP && div[w] != 0 {
            out[o + O_REWARD] = 0.0;
            out[o + O_TERMINATED] = 0.0;
            out[o + O_TRUNCATED] = 1.0;
            out[o + O_SUCCESS] = 0.0;
            out[o + O_DIVERGED] = 1.0;
        } else {
            if mode == MODE_RESET {
                // The static columns, then the first state in every frame.
                let tpl = tv(ti, h, T_TEMPLATE);
                for r in 0..rows {
                    for c in 0..width {
                        obs[o_obs + r * row_width + c] = tf[tpl + r * width + c];
                    }
                }
            } else {
                // Older frames move back one slot.
                for r in 0..rows {
                    let base = o_obs + r * row_width;
                    let mut f = hist - 1;
                    while f > 0 {
                        for c in 0..width {
                            obs[base + f * width + c] = obs[base + (f - 1) * width + c];
                        }
                        f -= 1;
                    }
                }
            }
            observe(ti, tf, wt, d, obs, h, w, o_obs);
            if mode == MODE_RESET {
                for r in 0..rows {
                    let base = o_obs + r * row_width;
                    for f in 1..hist {
                        for c in 0..width {
                            obs[base + f * width + c] = obs[base + c];
                        }
                    }
                }
            }

            let o_xipos = wt[W_STRIDE * w + W_XIPOS] as usize;
            let o_cvel = wt[W_STRIDE * w + W_CVEL] as usize;
            let o_sub = wt[W_STRIDE * w + W_SUBTREE_COM] as usize;
            let ngoal = tv(ti, h, T_NGOAL);
            let f_goal = tv(ti, h, T_GOALF);
            let mut success = true;
            let mut normalized = 0.0f32;
            for g in 0..ngoal {
                let dist = goal_distance(ti, d, h, o_xipos, g);
                let d_min = tf[f_goal + 2 * g];
                let d_max = tf[f_goal + 2 * g + 1];
                // A NaN distance is no success, as on the CPU.
                let below = dist < d_min;
                if !below {
                    success = false;
                }
                normalized += (dist - d_min) / (d_max - d_min);
                out[o + O_DIST + g] = dist;
            }
            out[o + O_NORMALIZED] = normalized;
            if mode == MODE_RESET {
                out[o + O_REWARD] = 0.0;
                out[o + O_TERMINATED] = 0.0;
                out[o + O_TRUNCATED] = 0.0;
                out[o + O_SUCCESS] = 0.0;
                out[o + O_STEPS] = 0.0;
                out[o + O_RETURN] = 0.0;
                out[o + O_DIVERGED] = 0.0;
            } else {
                let steps = out[o + O_STEPS] + 1.0;
                let mut reward = 0.0f32;
                for t in 0..tv(ti, h, T_NREW) {
                    reward += reward_term(ti, tf, d, h, o_xipos, o_cvel, o_sub, t);
                }
                let mut s = 0.0f32;
                if success {
                    reward += tf[tv(ti, h, T_BONUS)];
                    s = 1.0;
                }
                let mut truncated = 0.0f32;
                if !success && steps >= tv(ti, h, T_EPISODE_LENGTH) as f32 {
                    truncated = 1.0;
                }
                out[o + O_REWARD] = reward;
                out[o + O_TERMINATED] = s;
                out[o + O_TRUNCATED] = truncated;
                out[o + O_SUCCESS] = s;
                out[o + O_STEPS] = steps;
                out[o + O_RETURN] = out[o + O_RETURN] + reward;
                out[o + O_DIVERGED] = 0.0;
            }
        }
    }
}
