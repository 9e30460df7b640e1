//! Observation configs of MxT-Bench (facts 7.2) as column layouts.
//!
//! A config is a set of feature flags; the columns always appear in the
//! original's canonical order ([`Feature::ALL`]), each only when its flag is on.

use serde::{Deserialize, Serialize};

/// One per-row feature block (facts 7.2; docs/mtg.md defines each in MuJoCo terms).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Feature {
    /// AMORPHEUS limb-type one-hot (4).
    Id,
    /// Position relative to the node's parent (3).
    Rp,
    /// Position relative to the root (3).
    Pos,
    /// Linear velocity, clipped to [-10, 10] (3).
    Vel,
    /// Angular velocity (3).
    Ang,
    /// Exp-map of the rotation relative to the parent (3).
    Rr,
    /// Exp-map of the world rotation (3).
    Rot,
    /// Normalised joint position (1).
    Angle,
    /// Normalised joint range (2).
    Range,
    /// Joint velocity (1).
    Jv,
    /// Geometry size (3).
    Shape,
    /// Compiled body mass, clipped to [0, 100] (1).
    Mass,
    /// Compiled principal inertia, clipped to [0, 10] (3).
    Inertia,
    /// Actuator gear x 0.01 (1).
    Gear,
    /// One-hot of the row's dof within its node (3).
    DofIndex,
    /// v2 goal indicators: a (1, 1) pair per goal slot the row's node is in (6).
    GoalOnehot,
    /// v1 goal features: per goal slot the goal position relative to the root (6).
    GoalRel,
}

impl Feature {
    /// Every feature in column order.
    pub const ALL: [Feature; 17] = [
        Feature::Id,
        Feature::Rp,
        Feature::Pos,
        Feature::Vel,
        Feature::Ang,
        Feature::Rr,
        Feature::Rot,
        Feature::Angle,
        Feature::Range,
        Feature::Jv,
        Feature::Shape,
        Feature::Mass,
        Feature::Inertia,
        Feature::Gear,
        Feature::DofIndex,
        Feature::GoalOnehot,
        Feature::GoalRel,
    ];

    /// Number of columns.
    pub fn width(self) -> usize {
        match self {
            Feature::Id => 4,
            Feature::Rp | Feature::Pos | Feature::Vel | Feature::Ang | Feature::Rr | Feature::Rot => 3,
            Feature::Angle | Feature::Jv | Feature::Mass | Feature::Gear => 1,
            Feature::Range => 2,
            Feature::Shape | Feature::Inertia | Feature::DofIndex => 3,
            Feature::GoalOnehot | Feature::GoalRel => 6,
        }
    }
}

/// How goals enter an observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalEncoding {
    /// No goal columns; goal nodes stay rows (`amorpheus`, `base_m`).
    None,
    /// MTG v1: goal rows dropped, goal positions merged into target rows.
    V1,
    /// MTG v2: goal rows kept, indicator columns on every row.
    V2,
}

/// One observation config of the original.
#[derive(Clone, Copy, Debug)]
pub struct Config {
    pub name: &'static str,
    pub goal: GoalEncoding,
    /// The optional features on top of the base block.
    pub extra: &'static [Feature],
}

/// The base block (15 columns): pos, vel, ang, rot, angle, range.
pub const BASE: [Feature; 6] = [Feature::Pos, Feature::Vel, Feature::Ang, Feature::Rot, Feature::Angle, Feature::Range];
/// The morphology block `m` (11 columns).
pub const M: [Feature; 5] = [Feature::Shape, Feature::Mass, Feature::Inertia, Feature::Gear, Feature::DofIndex];

const M_EXTRA: &[Feature] = &M;
const JV_RP_RR_M: &[Feature] =
    &[Feature::Jv, Feature::Rp, Feature::Rr, Feature::Shape, Feature::Mass, Feature::Inertia, Feature::Gear, Feature::DofIndex];

macro_rules! mtg_configs {
    ($($v:ident, $prefix:literal);*) => {
        [
            Config { name: "amorpheus", goal: GoalEncoding::None, extra: &[Feature::Id] },
            Config { name: "base_m", goal: GoalEncoding::None, extra: M_EXTRA },
            $(
                Config { name: concat!($prefix, "_base"), goal: GoalEncoding::$v, extra: &[] },
                Config { name: concat!($prefix, "_base_id"), goal: GoalEncoding::$v, extra: &[Feature::Id] },
                Config { name: concat!($prefix, "_base_rp"), goal: GoalEncoding::$v, extra: &[Feature::Rp] },
                Config { name: concat!($prefix, "_base_rr"), goal: GoalEncoding::$v, extra: &[Feature::Rr] },
                Config { name: concat!($prefix, "_base_rp_rr"), goal: GoalEncoding::$v, extra: &[Feature::Rp, Feature::Rr] },
                Config { name: concat!($prefix, "_base_jv_rp_rr"), goal: GoalEncoding::$v, extra: &[Feature::Jv, Feature::Rp, Feature::Rr] },
                Config { name: concat!($prefix, "_base_m"), goal: GoalEncoding::$v, extra: M_EXTRA },
                Config { name: concat!($prefix, "_base_jv_rp_rr_m"), goal: GoalEncoding::$v, extra: JV_RP_RR_M },
            )*
        ]
    };
}

/// Every observation config of the original (facts 7.2), in this order.
pub static CONFIGS: [Config; 18] = mtg_configs!(V1, "mtg_v1"; V2, "mtg_v2");

impl Config {
    /// The config's features in column order.
    pub fn features(&self) -> Vec<Feature> {
        let goal = match self.goal {
            GoalEncoding::None => None,
            GoalEncoding::V1 => Some(Feature::GoalRel),
            GoalEncoding::V2 => Some(Feature::GoalOnehot),
        };
        Feature::ALL.into_iter().filter(|f| BASE.contains(f) || self.extra.contains(f) || Some(*f) == goal).collect()
    }

    /// Columns per row (the original's F).
    pub fn width(&self) -> usize {
        self.features().iter().map(|f| f.width()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widths_match_the_original_configs() {
        let expect = [
            ("amorpheus", 19),
            ("base_m", 26),
            ("mtg_v1_base", 21),
            ("mtg_v2_base_id", 25),
            ("mtg_v1_base_rp", 24),
            ("mtg_v2_base_rr", 24),
            ("mtg_v1_base_rp_rr", 27),
            ("mtg_v2_base_jv_rp_rr", 28),
            ("mtg_v2_base_m", 32),
            ("mtg_v1_base_jv_rp_rr_m", 39),
        ];
        for (name, width) in expect {
            let c = CONFIGS.iter().find(|c| c.name == name).unwrap();
            assert_eq!(c.width(), width, "{name}");
        }
        assert_eq!(M.iter().map(|f| f.width()).sum::<usize>(), 11);
        assert_eq!(BASE.iter().map(|f| f.width()).sum::<usize>(), 15);
    }

    #[test]
    fn rr_sits_before_rot_and_jv_after_range() {
        let c = CONFIGS.iter().find(|c| c.name == "mtg_v2_base_jv_rp_rr").unwrap();
        use Feature::*;
        assert_eq!(c.features(), vec![Rp, Pos, Vel, Ang, Rr, Rot, Angle, Range, Jv, GoalOnehot]);
    }
}
