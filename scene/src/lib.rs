//! mxt-scene: the plain data that sits between the compiler and the simulator.
//!
//! - [`scene`]: the IR (bodies, joints, geoms, actuators, options), MJCF after
//!   defaults and orientation forms are resolved.
//! - [`task`]: goals, samplers, reward terms, thresholds.
//! - [`compiled`]: MuJoCo's compiled quantities (body inertia, qpos0) computed
//!   from the IR as MuJoCo's compiler does.
//! - [`error`]: the one error type; every variant names where the problem is.
//!
//! It has its own crate so that the physics crate depends on the IR without
//! pulling in the readers and writers (XML, TOML, JSON) of `mxt-compiler`.

pub mod compiled;
pub mod error;
pub mod scene;
pub mod task;

pub use error::{Error, Result};
