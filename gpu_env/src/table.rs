//! The task tables: everything the device needs to observe, reward and end
//! the episodes of one environment, flattened into an integer store (`ti`)
//! and a float store (`tf`), once per distinct environment of a batch.
//!
//! A table starts with a header of [`T_LEN`] integers (`T_*`); the header's
//! entries that end in a store name (`T_COLS`, `T_ROWTAB`, ...) hold where
//! that array starts in `ti` or `tf`. Worlds of the same environment share
//! one table; the world table (`W_*`) says per world which table it uses
//! and where its arrays lie in the physics' data buffer.

use mxt_compiler::mtg::{self, BodyState, Feature, State};
use mxt_compiler::task::{Metric, RewardKind};
use mxt_compiler::{Error, Result};
use mxt_env::EnvTask;

// ---- the header of one environment's table (indices into `ti` from its start) ----
pub const T_NBODY: usize = 0;
pub const T_NQ: usize = 1;
pub const T_NV: usize = 2;
pub const T_NU: usize = 3;
/// Observation rows of this environment (its layout's `row_count`).
pub const T_ROWS: usize = 4;
/// Columns of one frame of a row (the layout's `width`).
pub const T_WIDTH: usize = 5;
pub const T_HISTORY: usize = 6;
pub const T_EPISODE_LENGTH: usize = 7;
/// The dynamic columns of a frame: `T_NCOL` pairs (feature code `F_*`, first column) at `T_COLS`.
pub const T_NCOL: usize = 8;
pub const T_COLS: usize = 9;
/// Per row [`R_STRIDE`] integers (`R_*`) at `T_ROWTAB`; per row its joint range (lo, hi) in `tf` at `T_ROWF`.
pub const T_ROWTAB: usize = 10;
pub const T_ROWF: usize = 11;
/// `rows x width` numbers in `tf`: one frame with the static columns filled, dynamic ones zero.
pub const T_TEMPLATE: usize = 12;
/// `nbody` integers: `body_rootid`.
pub const T_ROOTID: usize = 13;
/// Goal slots of the task: per goal [`G_STRIDE`] integers (`G_*`) at `T_GOALS`, (d_min, d_max) in `tf` at `T_GOALF`.
pub const T_NGOAL: usize = 14;
pub const T_GOALS: usize = 15;
pub const T_GOALF: usize = 16;
/// Reward terms: per term [`RW_STRIDE`] integers (`RW_*`) at `T_REW`, (scale, offset) in `tf` at `T_REWF`.
pub const T_NREW: usize = 17;
pub const T_REW: usize = 18;
pub const T_REWF: usize = 19;
/// `nu` integers: the observation row of each action.
pub const T_ACTION_ROWS: usize = 20;
/// `nu` pairs (lo, hi) in `tf`, and `nu` flags in `ti` (1: the control is clipped to them).
pub const T_CTRLRANGE: usize = 21;
pub const T_CTRLLIMITED: usize = 22;
/// Where the success bonus lies in `tf`.
pub const T_BONUS: usize = 23;
/// The MTG's goal slots (the `goal_rel` columns): per slot [`S_STRIDE`] integers (`S_*`) at `T_SLOTS`.
pub const T_NSLOT: usize = 24;
pub const T_SLOTS: usize = 25;
/// The body of the MTG's root node (the frame of `pos` and `goal_rel`).
pub const T_ROOT: usize = 26;
pub const T_LEN: usize = 27;

// ---- one observation row ----
/// The row's body, its parent node's body (-1 at the root), its joint's
/// qpos and dof addresses (-1 without), how its angle is normalized
/// (`RANGE_*`), and a bit per MTG goal slot that has this row's node as a target.
pub const R_BODY: usize = 0;
pub const R_PARENT: usize = 1;
pub const R_QPOSADR: usize = 2;
pub const R_DOFADR: usize = 3;
pub const R_RANGE: usize = 4;
pub const R_SLOTMASK: usize = 5;
pub const R_STRIDE: usize = 6;
pub const RANGE_NONE: i32 = 0;
pub const RANGE_LIMITED: i32 = 1;
/// A range of zero width: the angle column reads 0.5.
pub const RANGE_FLAT: i32 = 2;

// ---- one goal of the task ----
pub const G_BODY: usize = 0;
pub const G_METRIC: usize = 1;
pub const G_NTARGET: usize = 2;
/// Where its target bodies start in `ti`.
pub const G_TARGETS: usize = 3;
pub const G_STRIDE: usize = 4;
pub const METRIC_XY: i32 = 0;
pub const METRIC_Z: i32 = 1;

// ---- one reward term ----
pub const RW_KIND: usize = 0;
pub const RW_B: usize = 1;
pub const RW_NA: usize = 2;
/// Where its `a` bodies start in `ti`.
pub const RW_A: usize = 3;
pub const RW_STRIDE: usize = 4;
pub const REW_NEAREST: i32 = 0;
pub const REW_DISTANCE_XY: i32 = 1;
pub const REW_DISTANCE_Z: i32 = 2;
pub const REW_MOVING: i32 = 3;
pub const REW_FRACTION: i32 = 4;

// ---- one MTG goal slot ----
pub const S_SLOT: usize = 0;
pub const S_GOAL: usize = 1;
pub const S_METRIC: usize = 2;
pub const S_STRIDE: usize = 3;

// ---- the dynamic features of a frame (static ones come from the template) ----
pub const F_RP: i32 = 1;
pub const F_POS: i32 = 2;
pub const F_VEL: i32 = 3;
pub const F_ANG: i32 = 4;
pub const F_RR: i32 = 5;
pub const F_ROT: i32 = 6;
pub const F_ANGLE: i32 = 7;
pub const F_JV: i32 = 8;
pub const F_GOAL_REL: i32 = 9;

/// Goals per task the per-world record has room for.
pub const MAX_GOALS: usize = 4;

/// The feature code of a column, `None` for the state-independent ones.
fn feature_code(f: Feature) -> Option<i32> {
    Some(match f {
        Feature::Rp => F_RP,
        Feature::Pos => F_POS,
        Feature::Vel => F_VEL,
        Feature::Ang => F_ANG,
        Feature::Rr => F_RR,
        Feature::Rot => F_ROT,
        Feature::Angle => F_ANGLE,
        Feature::Jv => F_JV,
        Feature::GoalRel => F_GOAL_REL,
        Feature::Id
        | Feature::Range
        | Feature::Shape
        | Feature::Mass
        | Feature::Inertia
        | Feature::Gear
        | Feature::DofIndex
        | Feature::GoalOnehot => return None,
    })
}

/// The two stores the tables of a batch live in.
#[derive(Default)]
pub struct Tables {
    pub ti: Vec<i32>,
    pub tf: Vec<f32>,
}

fn idx(v: usize) -> i32 {
    // Table sizes are bounded by the models' sizes, far below i32::MAX.
    v as i32
}

fn opt(v: Option<usize>) -> i32 {
    v.map_or(-1, idx)
}

impl Tables {
    /// Appends the table of `env`; returns where its header starts in `ti`.
    pub fn push(&mut self, env: &EnvTask) -> Result<usize> {
        let ctx = || format!("environment '{}' on the device", env.name());
        let m = env.model();
        let g = env.mtg();
        let layout = g.layout(&env.config().obs)?;
        let goals = env.goal_ids();
        if goals.len() > MAX_GOALS {
            return Err(Error::invalid(ctx(), format!("{} goals; the device runtime keeps at most {MAX_GOALS}", goals.len())));
        }
        let body_of = |node: usize| -> Result<usize> {
            g.nodes[node].body_id.ok_or_else(|| Error::invalid(ctx(), format!("MTG node {node} has no body")))
        };
        let h = self.ti.len();
        self.ti.resize(h + T_LEN, 0);
        let set = |ti: &mut Vec<i32>, k: usize, v: i32| ti[h + k] = v;
        for (k, v) in [
            (T_NBODY, m.nbody),
            (T_NQ, m.nq),
            (T_NV, m.nv),
            (T_NU, m.nu),
            (T_ROWS, layout.row_count),
            (T_WIDTH, layout.width),
            (T_HISTORY, env.config().history),
            (T_EPISODE_LENGTH, env.episode_length() as usize),
            (T_ROOT, body_of(0)?),
        ] {
            set(&mut self.ti, k, idx(v));
        }

        // The static columns: the MTG's own observation of a resting state
        // (every dynamic column is overwritten on the device).
        let rest = BodyState { xipos: [0.0; 3], xquat: [1.0, 0.0, 0.0, 0.0], linvel: [0.0; 3], angvel: [0.0; 3] };
        let bodies = vec![rest; m.nbody];
        let qvel = vec![0.0; m.nv];
        let frame = g.observe(&layout.config, &State { bodies: &bodies, qpos: &m.qpos0, qvel: &qvel })?;
        set(&mut self.ti, T_TEMPLATE, idx(self.tf.len()));
        self.tf.extend(frame.iter().map(|&x| x as f32));

        let cols: Vec<(i32, usize)> = layout.columns.iter().filter_map(|c| feature_code(c.feature).map(|f| (f, c.start))).collect();
        set(&mut self.ti, T_NCOL, idx(cols.len()));
        let at = self.ti.len();
        set(&mut self.ti, T_COLS, idx(at));
        for (f, start) in cols {
            self.ti.extend([f, idx(start)]);
        }

        let slots = &g.goals;
        if slots.iter().any(|s| s.slot >= mtg::GOAL_SLOTS) || slots.len() > 31 {
            return Err(Error::invalid(ctx(), "an MTG goal slot beyond the layout's goal columns"));
        }
        set(&mut self.ti, T_NSLOT, idx(slots.len()));
        let at = self.ti.len();
        set(&mut self.ti, T_SLOTS, idx(at));
        for s in slots {
            let metric = match s.metric {
                Metric::Xy => METRIC_XY,
                Metric::Z => METRIC_Z,
            };
            self.ti.extend([idx(s.slot), idx(body_of(s.goal)?), metric]);
        }

        let at = self.ti.len();
        set(&mut self.ti, T_ROWTAB, idx(at));
        set(&mut self.ti, T_ROWF, idx(self.tf.len()));
        for &r in &layout.rows {
            let row = &g.rows[r];
            let node = &g.nodes[row.node];
            let parent = node.parent.map(body_of).transpose()?;
            let (kind, lo, hi) = match row.range {
                Some([lo, hi]) if hi > lo => (RANGE_LIMITED, lo, hi),
                Some([lo, hi]) => (RANGE_FLAT, lo, hi),
                None => (RANGE_NONE, 0.0, 0.0),
            };
            let mask = slots.iter().enumerate().filter(|(_, s)| s.targets.contains(&row.node)).fold(0i32, |m, (i, _)| m | (1 << i));
            self.ti.extend([idx(body_of(row.node)?), opt(parent), opt(row.qpos_adr), opt(row.dof_adr), kind, mask]);
            self.tf.extend([lo as f32, hi as f32]);
        }

        let at = self.ti.len();
        set(&mut self.ti, T_ROOTID, idx(at));
        self.ti.extend(m.body_rootid.iter().map(|&r| idx(r)));

        set(&mut self.ti, T_NGOAL, idx(goals.len()));
        let at = self.ti.len();
        set(&mut self.ti, T_GOALS, idx(at));
        set(&mut self.ti, T_GOALF, idx(self.tf.len()));
        self.ti.resize(at + G_STRIDE * goals.len(), 0);
        for (i, goal) in goals.iter().enumerate() {
            let metric = match goal.metric {
                Metric::Xy => METRIC_XY,
                Metric::Z => METRIC_Z,
            };
            let targets = idx(self.ti.len());
            self.ti[at + G_STRIDE * i..at + G_STRIDE * (i + 1)].copy_from_slice(&[
                idx(goal.body),
                metric,
                idx(goal.targets.len()),
                targets,
            ]);
            self.ti.extend(goal.targets.iter().map(|&t| idx(t)));
            self.tf.extend([goal.d_min as f32, goal.d_max as f32]);
        }

        let terms = env.reward_ids();
        set(&mut self.ti, T_NREW, idx(terms.len()));
        let at = self.ti.len();
        set(&mut self.ti, T_REW, idx(at));
        set(&mut self.ti, T_REWF, idx(self.tf.len()));
        self.ti.resize(at + RW_STRIDE * terms.len(), 0);
        for (i, t) in terms.iter().enumerate() {
            let kind = match t.kind {
                RewardKind::Nearest => REW_NEAREST,
                RewardKind::DistanceXy => REW_DISTANCE_XY,
                RewardKind::DistanceZ => REW_DISTANCE_Z,
                RewardKind::Moving => REW_MOVING,
                RewardKind::Fraction => REW_FRACTION,
            };
            let a = idx(self.ti.len());
            self.ti[at + RW_STRIDE * i..at + RW_STRIDE * (i + 1)].copy_from_slice(&[kind, idx(t.b), idx(t.a.len()), a]);
            self.ti.extend(t.a.iter().map(|&b| idx(b)));
            self.tf.extend([t.scale as f32, t.offset as f32]);
        }

        let at = self.ti.len();
        set(&mut self.ti, T_ACTION_ROWS, idx(at));
        self.ti.extend(env.action_rows().iter().map(|&r| idx(r)));
        let at = self.ti.len();
        set(&mut self.ti, T_CTRLLIMITED, idx(at));
        self.ti.extend(env.ctrl_range().iter().map(|r| i32::from(r.is_some())));
        set(&mut self.ti, T_CTRLRANGE, idx(self.tf.len()));
        for r in env.ctrl_range() {
            let [lo, hi] = r.unwrap_or([0.0, 0.0]);
            self.tf.extend([lo as f32, hi as f32]);
        }
        set(&mut self.ti, T_BONUS, idx(self.tf.len()));
        self.tf.push(env.task().success_bonus as f32);
        Ok(h)
    }
}

// ---- the world table: per world [`W_STRIDE`] numbers ----
/// Where the world's environment table starts in `ti`.
pub const W_TABLE: usize = 0;
/// Where the world's arrays start in the physics' data buffer.
pub const W_QPOS: usize = 1;
pub const W_QVEL: usize = 2;
pub const W_XIPOS: usize = 3;
pub const W_XQUAT: usize = 4;
pub const W_CVEL: usize = 5;
pub const W_SUBTREE_COM: usize = 6;
pub const W_CTRL: usize = 7;
/// Where the world's observation starts in the batch's observation buffer.
pub const W_OBS: usize = 8;
pub const W_STRIDE: usize = 9;

// ---- the per-world record of the last control step (f32, `O_*`) ----
pub const O_REWARD: usize = 0;
pub const O_TERMINATED: usize = 1;
pub const O_TRUNCATED: usize = 2;
pub const O_SUCCESS: usize = 3;
/// The paper's normalized distance at the state last observed.
pub const O_NORMALIZED: usize = 4;
/// Control steps of the episode so far, and its return.
pub const O_STEPS: usize = 5;
pub const O_RETURN: usize = 6;
/// 1 when the step's physics diverged.
pub const O_DIVERGED: usize = 7;
/// Per goal its distance at the state last observed ([`MAX_GOALS`] numbers).
pub const O_DIST: usize = 8;
pub const O_STRIDE: usize = O_DIST + MAX_GOALS;
