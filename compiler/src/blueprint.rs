//! Procedural morphology blueprints (data in `assets/blueprints/`) and their
//! expansion into an [`crate::agent::Agent`].

use serde::{Deserialize, Serialize};

/// Procedural morphology families.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    Ant,
    Claw,
    Centipede,
    Worm,
}

/// Centipede leg side: `Left` is +y (the original code's side 4, `$ Body 4_j`),
/// `Right` is -y (side 5, `$ Body 5_j`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Left,
    Right,
}

/// A missing part (the `_b...` variants).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Missing {
    /// Ant or claw leg `leg` loses its distal segment and the joint to it.
    Shin { leg: u32 },
    /// Centipede torso `torso` loses the distal segment of its `side` leg.
    CentipedeShin { side: Side, torso: u32 },
    /// Centipede torso `torso` loses its whole `side` leg.
    CentipedeLeg { side: Side, torso: u32 },
}

/// Everything that selects one procedural morphology.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MorphSpec {
    pub family: Family,
    /// Legs (ant, claw) or bodies (centipede, worm).
    pub n: u32,
    pub missing: Vec<Missing>,
    /// Absolute leg masses, taken cyclically (`_mass_a_b_c`).
    pub mass: Option<Vec<f64>>,
    /// Leg scale factors, taken cyclically (`_size_a_b_c`).
    pub size: Option<Vec<f64>>,
}
