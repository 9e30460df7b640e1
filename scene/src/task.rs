//! Tasks: goals, their distributions, reward terms and success thresholds,
//! as in MxT-Bench (facts section 6; the paper's appendix tables for d_max).
//!
//! A task refers to scene bodies by name, so the same task description works
//! for procedural agents and imported unimals.

use serde::{Deserialize, Serialize};

/// The task of one environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Task {
    /// Task family: `reach`, `reach_hard`, `touch`, `push`, `reach_handsup`,
    /// `reach_hard_handsup`, `reach2_handsup`, `reach_handsup2`.
    pub family: String,
    /// The agent's root body (its subtree is the agent).
    pub root: String,
    /// Goals in slot order (the MTG's goal slots 0, 1, 2).
    pub goals: Vec<Goal>,
    /// Objects whose start position is sampled at reset (touch ball, push box),
    /// in sampling order; goals may refer to them (a push target's sector).
    pub objects: Vec<ObjectInit>,
    /// Reward terms, summed.
    pub reward: Vec<RewardTerm>,
    /// Bonus added to the reward on the step the episode succeeds.
    pub success_bonus: f64,
    /// Episode length in control steps.
    pub episode_length: u32,
    /// Physics steps per control step.
    pub frame_skip: u32,
}

/// One goal slot: a goal body, the agent bodies that must reach it, and the
/// thresholds of the paper's normalized final distance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// The goal body in the scene (a mocap marker, or a free object such as the touch ball).
    pub body: String,
    /// The bodies whose distance to the goal is measured (nearest of them counts).
    pub targets: Vec<String>,
    /// How the distance is measured.
    pub metric: Metric,
    /// Where the goal is placed at reset. `None` for goals that are objects
    /// placed through `Task::objects`.
    pub sampler: Option<Sampler>,
    /// Success threshold (the paper's d_min): the goal is reached below it.
    pub d_min: f64,
    /// The paper's normalizer d_max (the average initial distance).
    pub d_max: f64,
}

/// Distance measure between targets and goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Planar distance, nearest target.
    Xy,
    /// Height difference |z_target - z_goal|.
    Z,
}

/// A free object whose position is drawn at reset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectInit {
    pub body: String,
    pub sampler: Sampler,
}

/// Goal and object position distributions (facts 6.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Sampler {
    /// Uniform over the area of an annulus around the origin, at height `z`.
    Annulus { r_min: f64, r_max: f64, z: f64 },
    /// Annulus sector centred on the bearing of body `reference`:
    /// phi = 2*pi*U[t_min, t_max] + atan2(ref.y, ref.x).
    Sector { r_min: f64, r_max: f64, t_min: f64, t_max: f64, reference: String, z: f64 },
    /// (0, 0, z) with z uniform in [z_min, z_max].
    UniformZ { z_min: f64, z_max: f64 },
}

/// One reward term (facts 6.2); reward = sum of (raw + offset) * scale.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardTerm {
    pub kind: RewardKind,
    /// First operand: body names (nearest takes the minimum over them).
    pub a: Vec<String>,
    /// Second operand: one body name.
    pub b: String,
    pub scale: f64,
    pub offset: f64,
}

/// Reward term kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardKind {
    /// -min_k |a_k,xy - b,xy|.
    Nearest,
    /// -|a - b| in the plane.
    DistanceXy,
    /// -|a_z - b_z|.
    DistanceZ,
    /// velocity of a . unit(b - a), 3-D.
    Moving,
    /// 1 / (1e-6 + |a,xy - b,xy|).
    Fraction,
}
