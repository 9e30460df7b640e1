//! Stage-by-stage comparison with a reference simulator (MuJoCo), used by the
//! parity tests and `mxt parity`. The reference is reached through the
//! [`Reference`] trait, so this crate needs no Python: the caller supplies a
//! client (the tests' oracle, the CLI's).
//!
//! Each stage is judged on the reference's own inputs: the reference runs
//! `mj_forward`, then before each mxt stage the fields it reads are copied
//! from the reference, so an error shows in the stage that makes it rather
//! than in every stage after it. A last "forward" row set compares mxt's whole
//! pipeline run from the state alone.

use std::collections::BTreeMap;

use crate::data::Data;
use crate::model::Model;
use crate::rng::Rng;
use mxt_compiler::scene::JointType;

/// A model loaded in the reference simulator, with its own data.
pub trait Reference {
    /// Sets `qpos`, `qvel` and `ctrl`.
    fn set_state(&mut self, qpos: &[f64], qvel: &[f64], ctrl: &[f64]) -> Result<(), String>;
    /// Sets `qfrc_applied` (nv) and `xfrc_applied` (nbody x 6).
    fn set_applied(&mut self, qfrc_applied: &[f64], xfrc_applied: &[f64]) -> Result<(), String>;
    /// Calls `mj_<function>(m, d)` `n` times (`mj_forward`, `mj_step`).
    fn call(&mut self, function: &str, n: usize) -> Result<(), String>;
    /// `mjData` fields by name, flattened row-major.
    fn data(&mut self, names: &[&str]) -> Result<BTreeMap<String, Vec<f64>>, String>;
    /// The dense inertia (`mj_fullM`), row-major nv x nv.
    fn full_m(&mut self) -> Result<Vec<f64>, String>;
    /// `mjModel` fields by name, flattened row-major (integers as floats).
    fn model(&mut self, names: &[&str]) -> Result<BTreeMap<String, Vec<f64>>, String>;
}

/// Compares the static model: topology, addresses, compiled inertias,
/// frames, joint and actuator parameters. Ids compare as numbers (an
/// index mismatch is a large error).
pub fn compare_model(m: &Model, r: &mut dyn Reference) -> Result<Vec<Row>, String> {
    let ints = |v: &[usize]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let ints32 = |v: &[i32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let jnt_type: Vec<f64> = m
        .jnt_type
        .iter()
        .map(|t| match t {
            JointType::Free => 0.0,
            JointType::Ball => 1.0,
            JointType::Slide => 2.0,
            JointType::Hinge => 3.0,
        })
        .collect();
    // actuator_trnid is (nu x 2); the second id is unused for joints (-1).
    let trnid: Vec<f64> = m.actuator_trnid.iter().flat_map(|&j| [j as f64, -1.0]).collect();
    let bools = |v: &[bool]| v.iter().map(|&b| b as u8 as f64).collect::<Vec<f64>>();
    let ours: Vec<(&'static str, Vec<f64>)> = vec![
        ("body_parentid", ints(&m.body_parentid)),
        ("body_rootid", ints(&m.body_rootid)),
        ("body_weldid", ints(&m.body_weldid)),
        ("body_mocapid", ints32(&m.body_mocapid)),
        ("body_jntnum", ints(&m.body_jntnum)),
        ("body_jntadr", ints32(&m.body_jntadr)),
        ("body_dofnum", ints(&m.body_dofnum)),
        ("body_dofadr", ints32(&m.body_dofadr)),
        ("body_pos", m.body_pos.clone()),
        ("body_quat", m.body_quat.clone()),
        ("body_ipos", m.body_ipos.clone()),
        ("body_inertia_tensor", inertia_tensors(&m.body_iquat, &m.body_inertia)),
        ("body_mass", m.body_mass.clone()),
        ("body_subtreemass", m.body_subtreemass.clone()),
        ("body_inertia", m.body_inertia.clone()),
        ("jnt_type", jnt_type),
        ("jnt_qposadr", ints(&m.jnt_qposadr)),
        ("jnt_dofadr", ints(&m.jnt_dofadr)),
        ("jnt_bodyid", ints(&m.jnt_bodyid)),
        ("jnt_pos", m.jnt_pos.clone()),
        ("jnt_axis", m.jnt_axis.clone()),
        ("jnt_stiffness", m.jnt_stiffness.clone()),
        ("jnt_range", m.jnt_range.clone()),
        ("jnt_limited", bools(&m.jnt_limited)),
        ("dof_bodyid", ints(&m.dof_bodyid)),
        ("dof_jntid", ints(&m.dof_jntid)),
        ("dof_parentid", ints32(&m.dof_parentid)),
        ("dof_armature", m.dof_armature.clone()),
        ("dof_damping", m.dof_damping.clone()),
        ("dof_frictionloss", m.dof_frictionloss.clone()),
        ("geom_bodyid", ints(&m.geom_bodyid)),
        ("geom_pos", m.geom_pos.clone()),
        ("geom_quat", m.geom_quat.clone()),
        ("geom_size", m.geom_size.clone()),
        ("site_bodyid", ints(&m.site_bodyid)),
        ("site_pos", m.site_pos.clone()),
        ("site_quat", m.site_quat.clone()),
        ("actuator_trnid", trnid),
        ("actuator_gear", m.actuator_gear.clone()),
        ("actuator_gainprm", m.actuator_gainprm.clone()),
        ("actuator_biasprm", m.actuator_biasprm.clone()),
        ("actuator_ctrlrange", m.actuator_ctrlrange.clone()),
        ("actuator_forcerange", m.actuator_forcerange.clone()),
        ("qpos0", m.qpos0.clone()),
        ("qpos_spring", m.qpos_spring.clone()),
    ];
    let mut names: Vec<&str> = ours.iter().map(|(n, _)| *n).filter(|n| *n != "body_inertia_tensor").collect();
    names.push("body_iquat");
    let mut theirs = r.model(&names)?;
    // With equal principal moments the principal frame is arbitrary, so the
    // inertial frame is judged by the inertia tensor it gives.
    let (iq, inertia) = (theirs.get("body_iquat").cloned().unwrap_or_default(), theirs.get("body_inertia").cloned().unwrap_or_default());
    theirs.insert("body_inertia_tensor".into(), inertia_tensors(&iq, &inertia));
    let mut rows = Vec::new();
    for (name, mine) in &ours {
        let t = theirs.get(*name).ok_or_else(|| format!("reference did not return model field '{name}'"))?;
        rows.push(Row { stage: "model", field: name, max_rel_err: rel_err(mine, t) });
    }
    Ok(rows)
}

/// One comparison: the largest error over a field, relative to the field's
/// largest magnitude (see [`rel_err`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub stage: &'static str,
    pub field: &'static str,
    pub max_rel_err: f64,
}

/// Relative error of `a` against the reference `b`: `max|a - b| / max|b|`,
/// with the denominator floored at `1e-12` so that fields which are exactly
/// zero in the reference are judged absolutely. Length mismatch or a
/// non-finite difference gives infinity.
pub fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    let mut num: f64 = 0.0;
    let mut den: f64 = 0.0;
    for (x, y) in a.iter().zip(b) {
        let e = (x - y).abs();
        if !e.is_finite() {
            if x == y {
                continue;
            }
            return f64::INFINITY;
        }
        num = num.max(e);
        den = den.max(y.abs());
    }
    num / den.max(1e-12)
}

/// A state to compare from.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub ctrl: Vec<f64>,
    pub qfrc_applied: Vec<f64>,
    /// Per body: force, torque (world frame, at the body's centre of mass).
    pub xfrc_applied: Vec<f64>,
}

impl State {
    /// Scales velocities, controls and applied forces (gentler trajectories).
    pub fn scale_inputs(&mut self, vel: f64, inputs: f64) {
        self.qvel.iter_mut().for_each(|v| *v *= vel);
        for x in self.ctrl.iter_mut().chain(&mut self.qfrc_applied).chain(&mut self.xfrc_applied) {
            *x *= inputs;
        }
    }

    /// Puts the state into `d`.
    pub fn apply(&self, d: &mut Data) {
        d.qpos.copy_from_slice(&self.qpos);
        d.qvel.copy_from_slice(&self.qvel);
        d.ctrl.copy_from_slice(&self.ctrl);
        d.qfrc_applied.copy_from_slice(&self.qfrc_applied);
        d.xfrc_applied.copy_from_slice(&self.xfrc_applied);
    }

    fn send(&self, r: &mut dyn Reference) -> Result<(), String> {
        r.set_state(&self.qpos, &self.qvel, &self.ctrl)?;
        r.set_applied(&self.qfrc_applied, &self.xfrc_applied)
    }
}

/// A random state: hinge and slide positions around their reference,
/// normalized random quaternions for balls and free joints, free positions
/// near their start, normal velocities, controls drawn from 1.2 times the
/// control range (so clamping is exercised) or normal when unlimited, and
/// random applied joint forces and body wrenches.
pub fn random_state(m: &Model, rng: &mut Rng) -> State {
    let mut qpos = m.qpos0.clone();
    for j in 0..m.njnt {
        let a = m.jnt_qposadr[j];
        match m.jnt_type[j] {
            JointType::Free => {
                for k in 0..3 {
                    qpos[a + k] += 0.3 * rng.normal();
                }
                qpos[a + 3..a + 7].copy_from_slice(&rng.quat());
            }
            JointType::Ball => qpos[a..a + 4].copy_from_slice(&rng.quat()),
            JointType::Hinge => qpos[a] += rng.range(-1.5, 1.5),
            JointType::Slide => qpos[a] += rng.range(-0.3, 0.3),
        }
    }
    let qvel = (0..m.nv).map(|_| rng.normal()).collect();
    let ctrl = (0..m.nu)
        .map(|i| {
            if m.actuator_ctrllimited[i] {
                let (lo, hi) = (m.actuator_ctrlrange[2 * i], m.actuator_ctrlrange[2 * i + 1]);
                let mid = 0.5 * (lo + hi);
                let half = 0.6 * (hi - lo);
                rng.range(mid - half, mid + half)
            } else {
                rng.normal()
            }
        })
        .collect();
    let qfrc_applied = (0..m.nv).map(|_| 0.5 * rng.normal()).collect();
    let mut xfrc_applied = vec![0.0; 6 * m.nbody];
    for x in xfrc_applied.iter_mut().skip(6) {
        *x = 0.5 * rng.normal();
    }
    State { qpos, qvel, ctrl, qfrc_applied, xfrc_applied }
}

/// The reference fields the comparison reads.
const REF_FIELDS: &[&str] = &[
    "xpos",
    "xquat",
    "xmat",
    "xipos",
    "ximat",
    "xanchor",
    "xaxis",
    "geom_xpos",
    "geom_xmat",
    "site_xpos",
    "site_xmat",
    "subtree_com",
    "cinert",
    "cdof",
    "actuator_length",
    "moment_rownnz",
    "moment_rowadr",
    "moment_colind",
    "actuator_moment",
    "actuator_velocity",
    "cvel",
    "cdof_dot",
    "qfrc_spring",
    "qfrc_damper",
    "qfrc_passive",
    "qfrc_bias",
    "actuator_force",
    "qfrc_actuator",
    "qfrc_smooth",
    "qacc_smooth",
    "qacc",
];

/// Runs every stage on `state` in mxt and in the
/// reference and returns one row per (stage, field).
pub fn compare_stages(m: &Model, d: &mut Data, r: &mut dyn Reference, state: &State) -> Result<Vec<Row>, String> {
    state.send(r)?;
    r.call("mj_forward", 1)?;
    let f = r.data(REF_FIELDS)?;
    let full_m = r.full_m()?;
    let get = |name: &str| -> Result<&Vec<f64>, String> { f.get(name).ok_or_else(|| format!("reference did not return '{name}'")) };
    let mut rows = Vec::new();
    let set = |d: &mut Data, name: &str, src: &[f64]| -> Result<(), String> {
        let dst = d.field_mut(name).ok_or_else(|| format!("mxt has no field '{name}'"))?;
        if dst.len() != src.len() {
            return Err(format!("field '{name}': mxt has {} numbers, the reference {}", dst.len(), src.len()));
        }
        dst.copy_from_slice(src);
        Ok(())
    };
    macro_rules! cmp {
        ($stage:expr, [$($field:expr),*]) => {
            $(
                let mine = d.field($field).ok_or_else(|| format!("mxt has no field '{}'", $field))?;
                rows.push(Row { stage: $stage, field: $field, max_rel_err: rel_err(mine, get($field)?) });
            )*
        };
    }

    state.apply(d);

    crate::kinematics(m, d);
    cmp!("kinematics", ["xpos", "xquat", "xmat", "xipos", "xanchor", "xaxis", "geom_xpos", "geom_xmat", "site_xpos", "site_xmat"]);
    // ximat is judged by the world inertia tensor (see `compare_model`).
    rows.push(Row {
        stage: "kinematics",
        field: "ximat (inertia)",
        max_rel_err: rel_err(&inertia_tensors(&d.ximat, &m.body_inertia), &inertia_tensors(get("ximat")?, &m.body_inertia)),
    });
    for name in ["xpos", "xquat", "xmat", "xipos", "ximat", "xanchor", "xaxis"] {
        set(d, name, get(name)?)?;
    }

    crate::com_pos(m, d);
    cmp!("com_pos", ["subtree_com", "cinert", "cdof"]);
    for name in ["subtree_com", "cinert", "cdof"] {
        set(d, name, get(name)?)?;
    }

    crate::crb(m, d);
    rows.push(Row { stage: "crb", field: "qM", max_rel_err: rel_err(&d.full_m(m), &full_m) });
    d.set_full_m(m, &full_m);

    crate::factor_m(m, d);
    // The factor is judged by what it is for: M^-1 qfrc_smooth = qacc_smooth.
    let mut x = get("qfrc_smooth")?.clone();
    crate::solve_m(m, d, &mut x);
    rows.push(Row { stage: "factor_m", field: "qLD solve", max_rel_err: rel_err(&x, get("qacc_smooth")?) });

    crate::transmission(m, d);
    cmp!("transmission", ["actuator_length"]);
    rows.push(Row { stage: "transmission", field: "actuator_moment", max_rel_err: rel_err(&d.moment_dense(m), &ref_moment_dense(m, &f)?) });

    crate::forces::actuator_velocity(m, d);
    cmp!("fwd_velocity", ["actuator_velocity"]);
    crate::com_vel(m, d);
    cmp!("com_vel", ["cvel", "cdof_dot"]);
    for name in ["cvel", "cdof_dot"] {
        set(d, name, get(name)?)?;
    }

    crate::passive(m, d);
    cmp!("passive", ["qfrc_spring", "qfrc_damper", "qfrc_passive"]);

    crate::rne(m, d);
    cmp!("rne", ["qfrc_bias"]);

    set(d, "actuator_length", get("actuator_length")?)?;
    set(d, "actuator_velocity", get("actuator_velocity")?)?;
    crate::actuation(m, d);
    cmp!("actuation", ["actuator_force", "qfrc_actuator"]);

    for name in ["qfrc_passive", "qfrc_bias", "qfrc_actuator"] {
        set(d, name, get(name)?)?;
    }
    crate::fwd_acceleration(m, d);
    cmp!("fwd_acceleration", ["qfrc_smooth", "qacc_smooth"]);
    crate::fwd_constraint(m, d);
    cmp!("fwd_constraint", ["qacc"]);

    // The whole pipeline from the state alone.
    state.apply(d);
    crate::forward(m, d);
    cmp!(
        "forward",
        [
            "xpos",
            "xquat",
            "xipos",
            "xanchor",
            "xaxis",
            "geom_xpos",
            "subtree_com",
            "cinert",
            "cdof",
            "cvel",
            "cdof_dot",
            "qfrc_bias",
            "qfrc_passive",
            "qfrc_actuator",
            "qacc_smooth",
            "qacc"
        ]
    );
    rows.push(Row { stage: "forward", field: "qM", max_rel_err: rel_err(&d.full_m(m), &full_m) });
    Ok(rows)
}

/// Per body, the inertia tensor `R diag(inertia) R'` of the principal frame
/// `R` (given as quaternions, 4 per body, or as matrices, 9 per body).
fn inertia_tensors(frames: &[f64], inertia: &[f64]) -> Vec<f64> {
    let n = inertia.len() / 3;
    let per = frames.len().checked_div(n).unwrap_or(0);
    let mut out = Vec::with_capacity(9 * n);
    for b in 0..n {
        let mut r = [0.0; 9];
        match per {
            4 => crate::spatial::quat2mat(&frames[4 * b..4 * b + 4], &mut r),
            9 => r.copy_from_slice(&frames[9 * b..9 * b + 9]),
            _ => return vec![f64::NAN; 9 * n],
        }
        let i = &inertia[3 * b..3 * b + 3];
        for row in 0..3 {
            for col in 0..3 {
                out.push((0..3).map(|k| r[3 * row + k] * i[k] * r[3 * col + k]).sum());
            }
        }
    }
    out
}

/// The reference's sparse actuator moments made dense (nu x nv).
fn ref_moment_dense(m: &Model, f: &BTreeMap<String, Vec<f64>>) -> Result<Vec<f64>, String> {
    let get = |name: &str| f.get(name).ok_or_else(|| format!("reference did not return '{name}'"));
    let (nnz, adr, col, val) = (get("moment_rownnz")?, get("moment_rowadr")?, get("moment_colind")?, get("actuator_moment")?);
    let mut out = vec![0.0; m.nu * m.nv];
    for i in 0..m.nu.min(nnz.len()) {
        for k in 0..nnz[i] as usize {
            let a = adr[i] as usize + k;
            let (Some(&c), Some(&v)) = (col.get(a), val.get(a)) else {
                return Err(format!("reference actuator_moment row {i} is out of range"));
            };
            if let Some(slot) = out.get_mut(i * m.nv + c as usize) {
                *slot = v;
            }
        }
    }
    Ok(out)
}

/// Steps mxt and the reference from the same state and returns the largest
/// relative error of qpos and qvel over checkpoints every `every` steps.
pub fn compare_trajectory(
    m: &Model,
    d: &mut Data,
    r: &mut dyn Reference,
    state: &State,
    steps: usize,
    every: usize,
) -> Result<(f64, f64), String> {
    state.send(r)?;
    d.reset(m);
    state.apply(d);
    let (mut ep, mut ev) = (0.0f64, 0.0f64);
    let mut done = 0;
    while done < steps {
        let n = every.min(steps - done);
        r.call("mj_step", n)?;
        for _ in 0..n {
            crate::step(m, d);
        }
        done += n;
        let f = r.data(&["qpos", "qvel"])?;
        let (rq, rv) = (f.get("qpos").ok_or("no qpos")?, f.get("qvel").ok_or("no qvel")?);
        ep = ep.max(rel_err(&d.qpos, rq));
        ev = ev.max(rel_err(&d.qvel, rv));
    }
    Ok((ep, ev))
}
