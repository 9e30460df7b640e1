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

use mxt_compiler::scene::{EqualityKind, JointType};
use mxt_sim::rng::Rng;
use mxt_sim::Data;
use mxt_sim::Model;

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
    /// The contacts of the reference's last forward (for [`compare_constraints`]).
    fn contacts(&mut self) -> Result<Vec<RefContact>, String> {
        Err("this reference does not report contacts".into())
    }
    /// The constraint rows of the reference's last forward (for [`compare_constraints`]).
    fn efc(&mut self) -> Result<RefEfc, String> {
        Err("this reference does not report constraint rows".into())
    }
}

/// One contact of the reference (MuJoCo's `mjContact` fields compared).
#[derive(Clone, Debug, PartialEq)]
pub struct RefContact {
    pub geom: [usize; 2],
    pub dist: f64,
    pub pos: [f64; 3],
    pub frame: [f64; 9],
    /// First row, `None` when the contact has none.
    pub efc_address: Option<usize>,
}

/// The reference's constraint rows.
#[derive(Clone, Debug, PartialEq)]
pub struct RefEfc {
    /// MuJoCo's `mjtConstraint` code per row.
    pub efc_type: Vec<i32>,
    pub efc_id: Vec<usize>,
    /// Dense `nefc x nv`, row-major.
    pub efc_J: Vec<f64>,
    pub efc_pos: Vec<f64>,
    pub efc_R: Vec<f64>,
    pub efc_D: Vec<f64>,
    pub efc_aref: Vec<f64>,
    /// The solver's forces (empty from a reference that does not report them).
    pub efc_force: Vec<f64>,
}

/// Contacts and constraint rows of mxt (`fwd_position`, `fwd_velocity`
/// from `state`) against the reference's after `mj_forward`. Contacts are
/// matched by geom pair (then order within the pair), rows by type and id
/// (contact rows through their contact). Rows: stage `collision` (count,
/// dist, pos, frame) and `constraint` (rows count, efc_J, efc_pos, efc_R,
/// efc_D, efc_aref); a count mismatch is an infinite error.
pub fn compare_constraints(m: &Model, d: &mut Data, r: &mut dyn Reference, state: &State) -> Result<Vec<Row>, String> {
    state.send(r)?;
    r.call("mj_forward", 1)?;
    let theirs = r.contacts()?;
    let efc = r.efc()?;
    state.apply(d);
    mxt_sim::fwd_position(m, d);
    mxt_sim::fwd_velocity(m, d);
    let ours = d.contact.as_slice();
    let nv = m.nv;
    let mut rows = Vec::new();
    let (matched, same_count) = match_contacts(d, &theirs);
    rows.push(Row { stage: "collision", field: "contacts per pair", max_rel_err: if same_count { 0.0 } else { f64::INFINITY } });
    let (mut ed, mut ep, mut ef) = (0.0f64, 0.0f64, 0.0f64);
    for (c, k) in theirs.iter().zip(&matched) {
        let Some(k) = *k else { continue };
        let o = &ours[k];
        ed = ed.max((o.dist - c.dist).abs());
        ep = (0..3).fold(ep, |e, i| e.max((o.pos[i] - c.pos[i]).abs()));
        ef = (0..9).fold(ef, |e, i| e.max((o.frame[i] - c.frame[i]).abs()));
    }
    rows.push(Row { stage: "collision", field: "dist", max_rel_err: ed });
    rows.push(Row { stage: "collision", field: "pos", max_rel_err: ep });
    rows.push(Row { stage: "collision", field: "frame", max_rel_err: ef });

    let (pairs, ok) = match_rows(d, &efc, &theirs, &matched)?;
    rows.push(Row { stage: "constraint", field: "rows", max_rel_err: if ok { 0.0 } else { f64::INFINITY } });
    let gather = |f: &dyn Fn(usize, usize) -> (f64, f64)| {
        let (a, b): (Vec<f64>, Vec<f64>) = pairs.iter().map(|&(i, j)| f(i, j)).unzip();
        rel_err(&a, &b)
    };
    let e = &d.efc;
    let their_j = &efc.efc_J;
    let ej = {
        let (a, b): (Vec<f64>, Vec<f64>) =
            pairs.iter().flat_map(|&(i, j)| (0..nv).map(move |k| (e.j_at(j, k), their_j[i * nv + k]))).unzip();
        rel_err(&a, &b)
    };
    rows.push(Row { stage: "constraint", field: "efc_J", max_rel_err: ej });
    rows.push(Row { stage: "constraint", field: "efc_pos", max_rel_err: gather(&|i, j| (e.efc_pos[j], efc.efc_pos[i])) });
    rows.push(Row { stage: "constraint", field: "efc_R", max_rel_err: gather(&|i, j| (e.efc_R[j], efc.efc_R[i])) });
    rows.push(Row { stage: "constraint", field: "efc_D", max_rel_err: gather(&|i, j| (e.efc_D[j], efc.efc_D[i])) });
    rows.push(Row { stage: "constraint", field: "efc_aref", max_rel_err: gather(&|i, j| (e.efc_aref[j], efc.efc_aref[i])) });
    Ok(rows)
}

/// Contact `i` of the reference -> ours, by geom pair and then order within
/// the pair (MuJoCo's order); and whether every pair has as many contacts
/// in both.
fn match_contacts(d: &Data, theirs: &[RefContact]) -> (Vec<Option<usize>>, bool) {
    let ours = d.contact.as_slice();
    let mut matched = Vec::with_capacity(theirs.len());
    let mut count: BTreeMap<[usize; 2], (usize, usize)> = BTreeMap::new();
    for c in ours {
        count.entry(c.geom).or_default().0 += 1;
    }
    for c in theirs {
        let e = count.entry(c.geom).or_default();
        matched.push(ours.iter().enumerate().filter(|(_, x)| x.geom == c.geom).map(|(i, _)| i).nth(e.1));
        e.1 += 1;
    }
    (matched, count.values().all(|(a, b)| a == b))
}

/// Constraint row pairs (reference, ours): rows by type and id (then order),
/// contact rows through their contact (`matched`, from [`match_contacts`]);
/// and whether every row of both sides has its pair.
fn match_rows(d: &Data, efc: &RefEfc, theirs: &[RefContact], matched: &[Option<usize>]) -> Result<(Vec<(usize, usize)>, bool), String> {
    use mxt_sim::efc::ConstraintType;
    let ours = d.contact.as_slice();
    let nefc = efc.efc_type.len();
    let mut pairs = Vec::new();
    let mut ok = true;
    let mut seen: BTreeMap<(i32, usize), usize> = BTreeMap::new();
    for i in 0..nefc {
        let t = ConstraintType::from_code(efc.efc_type[i]).ok_or_else(|| format!("reference row type {}", efc.efc_type[i]))?;
        if t.is_contact() {
            continue;
        }
        let n = seen.entry((t.code(), efc.efc_id[i])).or_default();
        match (0..d.efc.nefc).filter(|&j| d.efc.efc_type[j] == t && d.efc.efc_id[j] == efc.efc_id[i]).nth(*n) {
            Some(j) => pairs.push((i, j)),
            None => ok = false,
        }
        *n += 1;
    }
    for (ci, c) in theirs.iter().enumerate() {
        let (Some(a), Some(k)) = (c.efc_address, matched[ci]) else { continue };
        let b = ours[k].efc_address;
        if b == usize::MAX {
            ok = false;
            continue;
        }
        let n = (a..nefc)
            .take_while(|&i| efc.efc_id[i] == ci && ConstraintType::from_code(efc.efc_type[i]).is_some_and(|t| t.is_contact()))
            .count();
        for j in 0..n {
            pairs.push((a + j, b + j));
        }
    }
    ok &= pairs.len() == d.efc.nefc && pairs.len() == nefc;
    Ok((pairs, ok))
}

/// Per value of `sensordata`: whether mxt and the reference define it alike.
/// Not those of a frame sensor that reads the orientation of a body's
/// inertial frame (`objtype` body for `framequat` and the axes, `reftype`
/// body for any) where mxt's `body_iquat` is another rotation than the
/// reference's: that happens only where two principal moments are equal
/// (`compare_model` checks the inertia tensor they give), which leaves the
/// principal axes arbitrary (docs/mjcf.md, "Compiled quantities").
pub fn sensor_mask(m: &Model, r: &mut dyn Reference) -> Result<Vec<bool>, String> {
    use mxt_compiler::scene::{ObjType, SensorType};
    let theirs = r.model(&["body_iquat"])?.remove("body_iquat").ok_or("reference did not return 'body_iquat'")?;
    let same_frame = |b: usize| {
        let (a, t) = (&m.body_iquat[4 * b..4 * b + 4], theirs.get(4 * b..4 * b + 4).unwrap_or(&[]));
        // q and -q are the same rotation.
        t.len() == 4 && [1.0, -1.0].iter().any(|s| (0..4).all(|k| (a[k] - s * t[k]).abs() <= 1e-9))
    };
    let mut mask = vec![true; m.nsensordata];
    for i in 0..m.nsensor {
        let oriented =
            matches!(m.sensor_type[i], SensorType::FrameQuat | SensorType::FrameXAxis | SensorType::FrameYAxis | SensorType::FrameZAxis);
        let arbitrary = (oriented && m.sensor_objtype[i] == ObjType::Body && !same_frame(m.sensor_objid[i].max(0) as usize))
            || (m.sensor_reftype[i] == ObjType::Body && !same_frame(m.sensor_refid[i].max(0) as usize));
        if arbitrary {
            mask[m.sensor_adr[i]..m.sensor_adr[i] + m.sensor_dim[i]].fill(false);
        }
    }
    Ok(mask)
}

/// Sensor values' error: [`rel_err`] with the denominator floored at
/// `1e-6` instead of `1e-12`, so that a sensor reading pure rounding noise in
/// both simulators (a torque of 1e-17 where the forces balance) is judged
/// absolutely (1e-9 of it is 1e-15) rather than against that noise.
pub fn sensor_err(a: &[f64], b: &[f64]) -> f64 {
    err_floor(a, b, 1e-6)
}

/// [`rel_err`] with the denominator floored at `floor`.
fn err_floor(a: &[f64], b: &[f64], floor: f64) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    rel_err(a, b) * scale.max(1e-12) / scale.max(floor)
}

/// The reference's sensor-side fields after `mj_forward`.
const SENSOR_FIELDS: &[&str] = &["time", "sensordata", "qacc", "subtree_linvel", "subtree_angmom", "cacc", "cfrc_int", "cfrc_ext"];

/// Sensors against the reference after `mj_forward` on `state`, one row
/// per sensor type (stage `sensors`, the type's keyword as the field):
///
/// - position and velocity sensors from mxt's own `forward`;
/// - acceleration sensors recomputed (`sensor_acc`) after the reference's
///   `qacc` and constraint forces (rows matched as [`compare_constraints`]
///   matches them) replace mxt's, so that each is judged on the
///   reference's inputs rather than on the solver's tolerance;
/// - `subtree_vel` (`subtree_linvel`, `subtree_angmom`) and
///   `rne_post_constraint` (`cacc`, `cfrc_int`, `cfrc_ext`) against the
///   reference's `mj_subtreeVel` and `mj_rnePostConstraint` on the same inputs;
/// - without constraint rows, also the whole `sensordata` of mxt's `forward`
///   (stage `forward`).
///
/// Values that [`sensor_mask`] leaves out (orientations of an inertial
/// frame that is arbitrary) are not compared; errors are [`sensor_err`],
/// those of `cfrc_int` and of force and torque sensors relative to the
/// largest of their values and of `cfrc_ext` (they are differences of
/// forces that may cancel). mxt's `time` is set to the reference's.
///
/// A constraint row or contact count that differs is an infinite error in
/// row `constraint rows` (the acceleration rows are then left out).
pub fn compare_sensors(m: &Model, d: &mut Data, r: &mut dyn Reference, state: &State) -> Result<Vec<Row>, String> {
    use mxt_compiler::scene::SensorType;
    state.send(r)?;
    r.call("mj_forward", 1)?;
    let sensordata = r.data(&["sensordata"])?.remove("sensordata").ok_or("reference did not return 'sensordata'")?;
    // (Neither call changes sensordata or the state.)
    r.call("mj_subtreeVel", 1)?;
    r.call("mj_rnePostConstraint", 1)?;
    let f = r.data(SENSOR_FIELDS)?;
    let get = |name: &str| -> Result<&Vec<f64>, String> { f.get(name).ok_or_else(|| format!("reference did not return '{name}'")) };
    let constrained = m.has_constraints();
    let (efc, theirs) = if constrained { (Some(r.efc()?), r.contacts()?) } else { (None, Vec::new()) };

    let mask = sensor_mask(m, r)?;
    // Interaction forces are sums that cancel (a body resting on contacts
    // receives none from its parent): they are judged against the largest
    // external force too, so that the rounding left of a cancellation is
    // not compared with itself.
    let force_floor = get("cfrc_ext")?.iter().fold(1e-6f64, |m, x| m.max(x.abs()));
    let masked = |v: &[f64]| v.iter().zip(&mask).filter(|(_, &k)| k).map(|(x, _)| *x).collect::<Vec<f64>>();

    state.apply(d);
    // The reference's clock (a state from its rollout has run for a while).
    d.time = get("time")?.first().copied().unwrap_or(0.0);
    mxt_sim::forward(m, d);
    let mut rows = Vec::new();
    let by_type = |d: &Data, stage: mxt_compiler::scene::SensorStage, rows: &mut Vec<Row>| {
        for kind in SensorType::ALL {
            if kind.stage() != stage {
                continue;
            }
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for i in (0..m.nsensor).filter(|&i| m.sensor_type[i] == kind && mask[m.sensor_adr[i]]) {
                let span = m.sensor_adr[i]..m.sensor_adr[i] + m.sensor_dim[i];
                a.extend_from_slice(&d.sensordata[span.clone()]);
                b.extend_from_slice(sensordata.get(span).unwrap_or(&[]));
            }
            if !a.is_empty() {
                let floor = if matches!(kind, SensorType::Force | SensorType::Torque) { force_floor } else { 1e-6 };
                rows.push(Row { stage: "sensors", field: kind.keyword(), max_rel_err: err_floor(&a, &b, floor) });
            }
        }
    };
    let nefc_ref = efc.as_ref().map_or(0, |e| e.efc_type.len());
    if nefc_ref == 0 && d.efc.nefc == 0 {
        let (a, b) = (masked(&d.sensordata), if sensordata.len() == mask.len() { masked(&sensordata) } else { sensordata.clone() });
        rows.push(Row { stage: "forward", field: "sensordata", max_rel_err: sensor_err(&a, &b) });
    }
    by_type(d, mxt_compiler::scene::SensorStage::Pos, &mut rows);
    by_type(d, mxt_compiler::scene::SensorStage::Vel, &mut rows);

    mxt_sim::subtree_vel(m, d);
    for name in ["subtree_linvel", "subtree_angmom"] {
        let mine = d.field(name).ok_or_else(|| format!("mxt has no field '{name}'"))?;
        rows.push(Row { stage: "subtree_vel", field: name, max_rel_err: rel_err(mine, get(name)?) });
    }

    // The acceleration stage from the reference's accelerations and forces.
    d.qacc.copy_from_slice(get("qacc")?);
    if let Some(efc) = &efc {
        let (matched, same) = match_contacts(d, &theirs);
        let (pairs, ok) = match_rows(d, efc, &theirs, &matched)?;
        if !(ok && same) || efc.efc_force.len() != nefc_ref {
            rows.push(Row { stage: "sensors", field: "constraint rows", max_rel_err: f64::INFINITY });
            return Ok(rows);
        }
        for (i, j) in pairs {
            d.efc.efc_force[j] = efc.efc_force[i];
        }
    }
    mxt_sim::rne_post_constraint(m, d);
    for name in ["cacc", "cfrc_int", "cfrc_ext"] {
        let mine = d.field(name).ok_or_else(|| format!("mxt has no field '{name}'"))?;
        let err = if name == "cfrc_int" { err_floor(mine, get(name)?, force_floor) } else { rel_err(mine, get(name)?) };
        rows.push(Row { stage: "rne_post_constraint", field: name, max_rel_err: err });
    }
    mxt_sim::sensor_acc(m, d);
    by_type(d, mxt_compiler::scene::SensorStage::Acc, &mut rows);
    Ok(rows)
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
        ("tendon_adr", ints(&m.tendon_adr)),
        ("tendon_num", ints(&m.tendon_num)),
        ("wrap_objid", ints(&m.wrap_objid)),
        ("wrap_prm", m.wrap_prm.clone()),
        ("tendon_limited", bools(&m.tendon_limited)),
        ("tendon_range", m.tendon_range.clone()),
        ("tendon_margin", m.tendon_margin.clone()),
        ("tendon_stiffness", m.tendon_stiffness.clone()),
        ("tendon_damping", m.tendon_damping.clone()),
        ("tendon_frictionloss", m.tendon_frictionloss.clone()),
        ("tendon_lengthspring", m.tendon_lengthspring.clone()),
        ("tendon_length0", m.tendon_length0.clone()),
        ("tendon_invweight0", m.tendon_invweight0.clone()),
        ("tendon_solref_lim", m.tendon_solref_lim.clone()),
        ("tendon_solimp_lim", m.tendon_solimp_lim.clone()),
        ("tendon_solref_fri", m.tendon_solref_fri.clone()),
        ("tendon_solimp_fri", m.tendon_solimp_fri.clone()),
        (
            "eq_type",
            m.eq_type
                .iter()
                .map(|t| match t {
                    EqualityKind::Joint => 2.0,
                    EqualityKind::Tendon => 3.0,
                })
                .collect(),
        ),
        ("eq_obj1id", ints(&m.eq_obj1id)),
        ("eq_obj2id", ints32(&m.eq_obj2id)),
        ("eq_active0", bools(&m.eq_active0)),
        ("eq_solref", m.eq_solref.clone()),
        ("eq_solimp", m.eq_solimp.clone()),
        ("eq_data", m.eq_data.clone()),
        ("site_type", m.site_type.iter().map(|&t| mxt_sim::collision::narrow::type_rank(t) as f64).collect()),
        ("site_size", m.site_size.clone()),
    ];
    // The sensor and keyframe fields, by the model's own tables (so a field
    // added there is compared here).
    let mut ours = ours;
    for f in Model::INT_FIELDS.iter().filter(|f| f.name.starts_with("sensor_")) {
        if let Some(v) = m.int_field(f.name) {
            ours.push((f.name, v.iter().map(|&x| x as f64).collect()));
        }
    }
    for f in Model::FIELDS.iter().filter(|f| f.name.starts_with("sensor_") || f.name.starts_with("key_")) {
        if let Some(v) = m.field(f.name) {
            ours.push((f.name, v.to_vec()));
        }
    }
    ours.push(("nsensordata", vec![m.nsensordata as f64]));
    ours.push(("nkey", vec![m.nkey as f64]));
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
    "ten_length",
    "ten_J",
    "ten_velocity",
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

    mxt_sim::kinematics(m, d);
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

    mxt_sim::com_pos(m, d);
    cmp!("com_pos", ["subtree_com", "cinert", "cdof"]);
    for name in ["subtree_com", "cinert", "cdof"] {
        set(d, name, get(name)?)?;
    }

    mxt_sim::tendon(m, d);
    cmp!("tendon", ["ten_length", "ten_J"]);
    for name in ["ten_length", "ten_J"] {
        set(d, name, get(name)?)?;
    }

    mxt_sim::crb(m, d);
    rows.push(Row { stage: "crb", field: "qM", max_rel_err: rel_err(&d.full_m(m), &full_m) });
    d.set_full_m(m, &full_m);

    mxt_sim::factor_m(m, d);
    // The factor is judged by what it is for: M^-1 qfrc_smooth = qacc_smooth.
    let mut x = get("qfrc_smooth")?.clone();
    mxt_sim::solve_m(m, d, &mut x);
    rows.push(Row { stage: "factor_m", field: "qLD solve", max_rel_err: rel_err(&x, get("qacc_smooth")?) });

    mxt_sim::transmission(m, d);
    cmp!("transmission", ["actuator_length"]);
    rows.push(Row { stage: "transmission", field: "actuator_moment", max_rel_err: rel_err(&d.moment_dense(m), &ref_moment_dense(m, &f)?) });

    mxt_sim::tendon_velocity(m, d);
    cmp!("fwd_velocity", ["ten_velocity"]);
    set(d, "ten_velocity", get("ten_velocity")?)?;
    mxt_sim::forces::actuator_velocity(m, d);
    cmp!("fwd_velocity", ["actuator_velocity"]);
    mxt_sim::com_vel(m, d);
    cmp!("com_vel", ["cvel", "cdof_dot"]);
    for name in ["cvel", "cdof_dot"] {
        set(d, name, get(name)?)?;
    }

    mxt_sim::passive(m, d);
    cmp!("passive", ["qfrc_spring", "qfrc_damper", "qfrc_passive"]);

    mxt_sim::rne(m, d);
    cmp!("rne", ["qfrc_bias"]);

    set(d, "actuator_length", get("actuator_length")?)?;
    set(d, "actuator_velocity", get("actuator_velocity")?)?;
    mxt_sim::actuation(m, d);
    cmp!("actuation", ["actuator_force", "qfrc_actuator"]);

    for name in ["qfrc_passive", "qfrc_bias", "qfrc_actuator"] {
        set(d, name, get(name)?)?;
    }
    mxt_sim::fwd_acceleration(m, d);
    cmp!("fwd_acceleration", ["qfrc_smooth", "qacc_smooth"]);
    // The rows of this state (the stages above are run one by one).
    mxt_sim::constraint::fwd_collision(m, d);
    mxt_sim::constraint::make_constraint(m, d);
    mxt_sim::constraint::reference_constraint(m, d);
    mxt_sim::fwd_constraint(m, d);
    cmp!("fwd_constraint", ["qacc"]);

    // The whole pipeline from the state alone.
    state.apply(d);
    mxt_sim::forward(m, d);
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
            "ten_length",
            "ten_velocity",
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
        let r = match per {
            4 => mxt_math::quat2mat(mxt_math::q4(&frames[4 * b..])),
            9 => mxt_math::m9(&frames[9 * b..]),
            _ => return vec![f64::NAN; 9 * n],
        };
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
            mxt_sim::step(m, d);
        }
        done += n;
        let f = r.data(&["qpos", "qvel"])?;
        let (rq, rv) = (f.get("qpos").ok_or("no qpos")?, f.get("qvel").ok_or("no qvel")?);
        ep = ep.max(rel_err(&d.qpos, rq));
        ev = ev.max(rel_err(&d.qvel, rv));
    }
    Ok((ep, ev))
}
