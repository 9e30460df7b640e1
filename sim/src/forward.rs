//! The forward dynamics pipeline, in MuJoCo's order and under its names:
//! `fwd_position` (kinematics, com_pos, tendon, crb, factor_m, transmission),
//! `fwd_velocity` (tendon velocities, actuator velocities, com_vel, passive, rne),
//! `fwd_actuation`, `fwd_acceleration` (qacc_smooth = M^-1 qfrc_smooth) and
//! `fwd_constraint`.
//!
//! Constraints: `fwd_position` ends with collision detection and the
//! constraint rows (`constraint::fwd_collision`, `constraint::make_constraint`),
//! `fwd_velocity` with their reference accelerations
//! (`constraint::reference_constraint`), and `fwd_constraint` solves them
//! (`solver::solve`) when there are any. `forward` runs the sensor stages
//! (`crate::sensor`) where MuJoCo's `mj_forward` does.

use crate::constraint::{fwd_collision, make_constraint, reference_constraint};
use crate::data::Data;
use crate::forces::{actuation, actuator_velocity, passive, transmission, xfrc_accumulate};
use crate::inertia::{crb, factor_m, solve_m};
use crate::kinematics::{com_pos, kinematics};
use crate::model::Model;
use crate::sensor::{sensor_acc, sensor_pos, sensor_vel};
use crate::tendon::{tendon, tendon_velocity};
use crate::velocity::{com_vel, rne};

/// Position-dependent stages.
pub fn fwd_position(m: &Model, d: &mut Data) {
    kinematics(m, d);
    com_pos(m, d);
    tendon(m, d);
    crb(m, d);
    factor_m(m, d);
    fwd_collision(m, d);
    make_constraint(m, d);
    transmission(m, d);
}

/// Velocity-dependent stages.
pub fn fwd_velocity(m: &Model, d: &mut Data) {
    tendon_velocity(m, d);
    actuator_velocity(m, d);
    com_vel(m, d);
    passive(m, d);
    rne(m, d);
    reference_constraint(m, d);
}

/// Control-dependent stage: actuator forces and `qfrc_actuator`.
pub fn fwd_actuation(m: &Model, d: &mut Data) {
    actuation(m, d);
}

/// `qfrc_smooth = qfrc_passive - qfrc_bias + qfrc_applied + qfrc_actuator + J' xfrc_applied`
/// and `qacc_smooth = M^-1 qfrc_smooth`.
pub fn fwd_acceleration(m: &Model, d: &mut Data) {
    for i in 0..m.nv {
        d.qfrc_smooth[i] = d.qfrc_passive[i] - d.qfrc_bias[i] + d.qfrc_applied[i] + d.qfrc_actuator[i];
    }
    let mut qfrc = std::mem::take(&mut d.qfrc_smooth);
    xfrc_accumulate(m, d, &mut qfrc);
    d.qfrc_smooth = qfrc;
    d.qacc_smooth.copy_from_slice(&d.qfrc_smooth);
    let mut x = std::mem::take(&mut d.qacc_smooth);
    solve_m(m, d, &mut x);
    d.qacc_smooth = x;
}

/// Constraint stage (MuJoCo's `mj_fwdConstraint`): the solver when rows
/// exist, else `qacc = qacc_smooth` and `qfrc_constraint = 0`.
pub fn fwd_constraint(m: &Model, d: &mut Data) {
    if d.efc.nefc > 0 {
        crate::solver::solve(m, d);
    } else {
        d.qfrc_constraint.fill(0.0);
        d.qacc.copy_from_slice(&d.qacc_smooth);
        d.solver_niter = 0;
    }
}

/// The whole forward dynamics (MuJoCo's `mj_forward`), with each sensor
/// stage after the stages it reads (`sensor_pos` after `fwd_position`,
/// `sensor_vel` after `fwd_velocity`, `sensor_acc` after `fwd_constraint`).
pub fn forward(m: &Model, d: &mut Data) {
    forward_skip_sensor(m, d, false);
}

/// `forward`, leaving the sensors alone when `skip_sensor` (MuJoCo's
/// `mj_forwardSkip`): RK4's inner stages use it, so `sensordata` keeps the
/// values of the step's start, as in MuJoCo.
pub fn forward_skip_sensor(m: &Model, d: &mut Data, skip_sensor: bool) {
    fwd_position(m, d);
    if !skip_sensor {
        sensor_pos(m, d);
    }
    fwd_velocity(m, d);
    if !skip_sensor {
        sensor_vel(m, d);
    }
    fwd_actuation(m, d);
    fwd_acceleration(m, d);
    fwd_constraint(m, d);
    if !skip_sensor {
        sensor_acc(m, d);
    }
}
