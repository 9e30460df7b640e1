//! The MuJoCo oracle itself: every request kind on a small hand-written
//! model whose answers follow from the XML by hand (masses, inertias,
//! free fall, pendulum inertia, resting contacts).

mod common;

use common::Oracle;
use serde_json::json;

/// A free box (2 kg, explicit diagonal inertia) 1 m above a plane, and a
/// hinged pendulum: a 0.5 kg point-like bob 0.4 m below a hinge about y.
const XML: &str = r#"
<mujoco model="smoke">
  <option timestep="0.004"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="box" pos="0 0 1">
      <freejoint name="box_free"/>
      <inertial pos="0 0 0" mass="2" diaginertia="0.1 0.2 0.3"/>
      <geom name="box_geom" type="box" size="0.1 0.1 0.1" mass="0"/>
    </body>
    <body name="pivot" pos="2 0 1.5">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0"/>
      <body name="bob" pos="0 0 -0.4">
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
        <geom name="bob_geom" type="sphere" size="0.05" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m" joint="hinge" gear="1"/>
  </actuator>
</mujoco>
"#;

const BOX_RESTING: &str = r#"
<mujoco>
  <worldbody>
    <geom type="plane" size="5 5 0.1"/>
    <body pos="0 0 0.099">
      <freejoint/>
      <geom type="box" size="0.1 0.1 0.1" mass="1"/>
    </body>
  </worldbody>
</mujoco>
"#;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn oracle_runs_pinned_mujoco_and_lists_functions() {
    let mut o = Oracle::start();
    assert_eq!(o.version(), common::oracle::MUJOCO_VERSION);
    let functions = o.functions();
    for f in ["mj_forward", "mj_step", "mj_kinematics", "mj_comPos", "mj_crb", "mj_rne", "mj_collision", "mj_makeConstraint"] {
        assert!(functions.iter().any(|g| g == f), "{f} missing from {functions:?}");
    }
}

#[test]
fn oracle_load_reports_sizes_and_names() {
    let mut o = Oracle::start();
    let m = o.load_xml(XML);
    // free joint 7 + hinge 1 positions; 6 + 1 dofs; world, box, pivot, bob.
    assert_eq!((m.nq, m.nv, m.nu, m.nbody, m.ngeom, m.njnt), (8, 7, 1, 4, 3, 2));
    assert_eq!(o.names(m, "body"), ["world", "box", "pivot", "bob"]);
    assert_eq!(o.names(m, "joint"), ["box_free", "hinge"]);
    assert_eq!(o.name2id(m, "geom", "bob_geom"), Some(2));
    assert_eq!(o.name2id(m, "body", "no_such_body"), None);
}

#[test]
fn oracle_model_fields_follow_the_xml() {
    let mut o = Oracle::start();
    let m = o.load_xml(XML);
    let f = o.model_fields(m, &["body_mass", "body_inertia", "opt.timestep", "opt.gravity", "jnt_type"]);
    assert_eq!(f["body_mass"].data, [0.0, 2.0, 0.0, 0.5]);
    assert_eq!(f["body_inertia"].shape, [4, 3]);
    assert_eq!(f["body_inertia"].row(1), [0.1, 0.2, 0.3]);
    assert_eq!(f["opt.timestep"].scalar(), 0.004);
    assert!(f["opt.timestep"].shape.is_empty());
    assert_eq!(f["opt.gravity"].data, [0.0, 0.0, -9.81]);
    // mjJNT_FREE = 0, mjJNT_HINGE = 3.
    assert_eq!(f["jnt_type"].data, [0.0, 3.0]);
}

#[test]
fn oracle_forward_free_fall_and_pendulum() {
    let mut o = Oracle::start();
    let m = o.load_xml(XML);
    // Pendulum horizontal (hinge at 90 degrees): gravity torque m g l about y.
    let mut qpos = vec![0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2];
    o.set_state(m, &qpos, &[], &[0.0]);
    o.call(m, "mj_forward", 1);
    let d = o.data_fields(m, &["qacc", "xpos", "qpos"]);
    assert!(close(d["qacc"].data[2], -9.81, 1e-9), "free fall qacc {:?}", d["qacc"].data);
    assert!(d["qacc"].data[..2].iter().chain(&d["qacc"].data[3..6]).all(|a| a.abs() < 1e-9));
    // Rotating +90 deg about y takes the bob from -z to -x.
    assert!(close(d["xpos"].row(3)[0], 2.0 - 0.4, 1e-9), "bob xpos {:?}", d["xpos"].row(3));
    let i_hinge = 0.001 + 0.5 * 0.4 * 0.4;
    let torque = 0.5 * 9.81 * 0.4;
    assert!(close(d["qacc"].data[6].abs(), torque / i_hinge, 1e-9), "pendulum qacc {}", d["qacc"].data[6]);

    // Dense mass matrix: box block diag(m, m, m, I); pendulum I + m l^2.
    let full = o.full_m(m);
    assert_eq!(full.shape, [7, 7]);
    let diag: Vec<f64> = (0..7).map(|i| full.at(i, i)).collect();
    for (got, want) in diag.iter().zip([2.0, 2.0, 2.0, 0.1, 0.2, 0.3, i_hinge]) {
        assert!(close(*got, want, 1e-12), "diag(M) {diag:?}");
    }
    assert!(close(full.at(0, 6), 0.0, 1e-12));

    // Bias without the inertial term is gravity only at rest.
    let bias = o.rne(m, false);
    assert!(close(bias[2], 2.0 * 9.81, 1e-12), "rne {bias:?}");
    assert!(close(bias[6].abs(), torque, 1e-12), "rne {bias:?}");

    // The motor adds its torque to the pendulum only.
    qpos[7] = 0.0;
    o.set_state(m, &qpos, &[], &[0.3]);
    o.call(m, "mj_forward", 1);
    let qacc = o.data_field(m, "qacc");
    assert!(close(qacc.data[6], 0.3 / i_hinge, 1e-9), "motor qacc {:?}", qacc.data);
}

#[test]
fn oracle_steps_options_and_flags() {
    let mut o = Oracle::start();
    let m = o.load_xml(XML);
    o.call(m, "mj_step", 25);
    assert!(close(o.data_field(m, "time").scalar(), 25.0 * 0.004, 1e-12));
    o.reset(m, None);
    assert_eq!(o.data_field(m, "time").scalar(), 0.0);

    o.set_option(m, "timestep", &[0.01]);
    assert_eq!(o.model_field(m, "opt.timestep").scalar(), 0.01);
    o.set_flags(m, &["gravity"], &[]);
    o.call(m, "mj_forward", 1);
    assert!(o.data_field(m, "qacc").data.iter().all(|a| a.abs() < 1e-12), "gravity off must give zero qacc");

    let f = o.call_then(m, "mj_step", 3, json!({}), &["time", "qvel"]);
    assert!(close(f["time"].scalar(), 0.03, 1e-12));
    assert!(f["qvel"].all_finite());
}

#[test]
fn oracle_contacts_and_constraint_rows() {
    let mut o = Oracle::start();
    let m = o.load_xml(BOX_RESTING);
    o.call(m, "mj_forward", 1);
    let contacts = o.contacts(m);
    // A box 1 mm into the plane touches it at its 4 lower corners.
    assert_eq!(contacts.len(), 4);
    for c in &contacts {
        assert_eq!((c.geom1, c.geom2, c.body1, c.body2), (0, 1, 0, 1));
        assert!(close(c.dist, -0.001, 1e-9), "dist {}", c.dist);
        assert_eq!(&c.frame[..3], &[0.0, 0.0, 1.0]);
        assert!(close(c.pos[0].abs(), 0.1, 1e-12) && close(c.pos[1].abs(), 0.1, 1e-12), "pos {:?}", c.pos);
        assert_eq!(c.dim, 3);
        assert!(c.force[0] > 0.0, "normal force {:?}", c.force);
    }
    let efc = o.efc(m);
    // Pyramidal cone: 2 (condim - 1) = 4 rows per contact.
    assert_eq!((efc.nefc, efc.ne, efc.nf, efc.nl, efc.nv), (16, 0, 0, 0, 6));
    assert_eq!(efc.j.len(), 16 * 6);
    assert_eq!(efc.get("efc_force").len(), 16);
    // Each pyramid edge pushes along +z on the free body's z dof.
    for row in 0..16 {
        assert!(efc.j_at(row, 2) > 0.0, "J[{row}] = {:?}", &efc.j[row * 6..row * 6 + 6]);
    }
    // Newton on the z dof (mass 1): qacc_z = -g + (J^T f)_z.
    let fz: f64 = (0..16).map(|r| efc.j_at(r, 2) * efc.get("efc_force")[r]).sum();
    let qacc = o.data_field(m, "qacc");
    assert!(fz > 0.0, "contacts must push up, J^T f z = {fz}");
    assert!(close(qacc.data[2], -9.81 + fz, 1e-9), "qacc_z {} vs -g + {fz}", qacc.data[2]);
}

#[test]
fn oracle_errors_are_responses_and_the_process_survives() {
    let mut o = Oracle::start();
    let err = o.try_load_xml("<mujoco><worldbody><geom type='nosuchtype'/></worldbody></mujoco>").unwrap_err();
    assert!(err.contains("nosuchtype"), "{err}");
    let m = o.load_xml(XML);
    let err = o.request(json!({"cmd": "call", "handle": m.handle, "fn": "mj_saveLastXML"})).unwrap_err();
    assert!(err.contains("not allowed"), "{err}");
    let err = o.request(json!({"cmd": "set", "handle": m.handle, "fields": {"qpos": [1.0, 2.0]}})).unwrap_err();
    assert!(err.contains("8 elements"), "{err}");
    let err = o.request(json!({"cmd": "set", "handle": m.handle, "fields": {"body_mass": [1.0]}})).unwrap_err();
    assert!(err.contains("not settable"), "{err}");
    let err = o.request(json!({"cmd": "data", "handle": 999, "fields": ["qpos"]})).unwrap_err();
    assert!(err.contains("unknown model handle"), "{err}");
    let err = o.request(json!({"cmd": "model", "handle": m.handle, "fields": ["no_such_field"]})).unwrap_err();
    assert!(err.contains("no_such_field"), "{err}");
    let err = o.request(json!({"cmd": "set_option", "handle": m.handle, "disable": ["bogus"]})).unwrap_err();
    assert!(err.contains("unknown flag"), "{err}");
    let err = o.request(json!({"cmd": "nope"})).unwrap_err();
    assert!(err.contains("unknown cmd"), "{err}");
    // Still serving.
    assert_eq!(o.model_field(m, "body_mass").data[1], 2.0);
    o.free(m);
    assert!(o.request(json!({"cmd": "data", "handle": m.handle, "fields": ["qpos"]})).is_err());
}

#[test]
fn oracle_round_trips_non_finite_values() {
    let mut o = Oracle::start();
    let m = o.load_xml(XML);
    let qvel = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0, 0.0, 1.5];
    o.set_data(m, &[("qvel", &qvel)]);
    let got = o.data_field(m, "qvel").data;
    assert!(got[0].is_nan());
    assert_eq!(&got[1..], &qvel[1..]);
    assert!(!o.data_field(m, "qvel").all_finite());
}
