//! mxt-compiler: the scene IR and everything derived from it.
//!
//! - [`scene`]: the IR (bodies, joints, geoms, actuators, options).
//! - [`task`]: goals, samplers, reward terms, thresholds.
//! - [`agent`]: an agent fragment with its roles.
//! - [`blueprint`]: procedural morphologies (ant, claw, centipede, worm) from `assets/`.
//! - [`catalogue`]: the environment names and divisions of MxT-Bench.
//! - [`compose`]: agent + task + scene objects -> environment scene.
//! - [`mjcf`]: MJCF reader and writer.
//! - [`compiled`]: MuJoCo's compiled quantities (body inertia, qpos0) computed here.
//! - [`urdf`], [`mtg`]: the other emitted artefacts.

pub mod agent;
pub mod assets;
pub mod atomic;
pub mod blueprint;
pub mod catalogue;
pub mod compose;
pub mod mjcf;
pub mod mtg;
pub mod urdf;

// The IR lives in mxt-scene (the simulator depends on it without the readers
// and writers); it is re-exported so `mxt_compiler::scene::...` keeps working.
pub use mxt_scene::{compiled, error, scene, task};
pub use mxt_scene::{Error, Result};
