//! mxt-sim: MuJoCo-compatible dynamics.
//!
//! A [`Model`] (static, MuJoCo's `mjModel` layout) is built from a scene;
//! a [`Data`] (MuJoCo's `mjData`) holds the state and every intermediate.
//! The step is a pipeline of stages, each a plain function of
//! `(&Model, &mut Data)` named after MuJoCo's:
//!
//! - position: [`kinematics`], [`com_pos`], [`tendon`], [`crb`], [`factor_m`], [`transmission`];
//! - velocity: [`tendon_velocity`], [`com_vel`], [`passive`], [`rne`];
//! - [`actuation`], [`fwd_acceleration`], [`fwd_constraint`];
//! - sensors: [`sensor_pos`], [`sensor_vel`], [`sensor_acc`] (with
//!   [`subtree_vel`] and [`rne_post_constraint`]) into `Data::sensordata`;
//! - [`forward`] runs them all; [`step`] = forward + the integrator
//!   ([`euler`], [`implicitfast`], [`runge_kutta4`]).
//!
//! No stage allocates. Contacts, joint limits and friction loss are
//! assembled by [`constraint`] (see `docs/constraints.md`) and solved by
//! [`solver`]. See `docs/sim.md`.

// MuJoCo names (qM, qLD, dof_Madr) and index loops that mirror its array
// formulas are kept on purpose.
#![allow(non_snake_case, clippy::needless_range_loop)]

pub mod collision;
pub mod constraint;
pub mod data;
pub mod efc;
pub mod forces;
pub mod forward;
pub mod inertia;
pub mod integrate;
pub mod kinematics;
pub mod model;
pub mod physics;
pub mod rng;
pub mod sensor;
pub mod setconst;
pub mod solver;
pub mod spatial;
pub mod tendon;
pub mod velocity;

pub use data::{Data, DataError, WarningStat};
pub use forces::{actuation, passive, transmission};
pub use forward::{forward, forward_skip_sensor, fwd_acceleration, fwd_actuation, fwd_constraint, fwd_position, fwd_velocity};
pub use inertia::{crb, factor_m, mul_m, solve_m};
pub use integrate::{euler, implicitfast, integrate_pos, runge_kutta4, step, try_step};
pub use kinematics::{com_pos, kinematics};
pub use model::Model;
pub use physics::{reset_data, reset_data_keyframe, step_checked, CpuPhysics, Field, Instability, Layout, Physics, PhysicsError};
pub use sensor::{rne_post_constraint, sensor_acc, sensor_pos, sensor_vel, subtree_vel};
pub use setconst::setconst;
pub use tendon::{tendon, tendon_velocity};
pub use velocity::{com_vel, rne};
