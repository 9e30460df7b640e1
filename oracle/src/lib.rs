//! mxt-oracle: MuJoCo as the reference, for the tests and `mxt parity`.
//!
//! - [`client`]: the one client of the oracle server (`oracle/python/server.py`,
//!   a Python process running the pinned `mujoco`, speaking JSON lines);
//! - [`parity`]: stage-by-stage comparison of mxt-sim with a reference,
//!   judged on the reference's own inputs;
//! - [`table`]: the stage table of `mxt parity` (worst error per stage and field);
//! - [`randgen`]: random MJCF models for parity tests.

// MuJoCo names (qM, efc_J) are kept on purpose.
#![allow(non_snake_case, clippy::needless_range_loop)]

pub mod client;
pub mod parity;
pub mod randgen;
pub mod table;

/// The oracle server (`oracle/python/server.py`): MJCF in, MuJoCo's fields out.
pub const SERVER_PY: &str = include_str!("../python/server.py");
/// MuJoCo's side of `mxt bench step` (`oracle/python/bench_step.py`).
pub const BENCH_STEP_PY: &str = include_str!("../python/bench_step.py");
/// MuJoCo's side of `mxt bench compile` (`oracle/python/bench_compile.py`).
pub const BENCH_COMPILE_PY: &str = include_str!("../python/bench_compile.py");
