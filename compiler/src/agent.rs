//! An agent: a scene fragment (world + the agent's bodies and actuators)
//! together with the roles tasks need (root, end effectors). Procedural
//! blueprints (`crate::blueprint`) and imported unimals (crate `mxt-unimal`)
//! both produce an `Agent`; `crate::compose` turns an agent and a task into an
//! environment scene.

use serde::{Deserialize, Serialize};

use crate::scene::Scene;

/// An agent ready to be composed into an environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agent {
    /// World body plus the agent's bodies (root at index 1), its actuators,
    /// excludes and any options the agent's source asked for.
    pub scene: Scene,
    /// Name of the root body (`torso`, `torso_0`, `torso/0`).
    pub root: String,
    /// End effectors in limb order; `limb` is the limb index the task
    /// families refer to (ant leg i, centipede side/torso, unimal end-effector rank).
    pub feet: Vec<Foot>,
    /// Contact friction the agent's environments use (1.0 procedural, 0.6 unimal).
    pub friction: f64,
}

/// One end effector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Foot {
    pub limb: u32,
    pub body: String,
}
