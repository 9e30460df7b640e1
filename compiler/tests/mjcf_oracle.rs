//! MuJoCo is the oracle: our re-emitted MJCF must compile to the same model
//! as the original, and our own `compiled::compile` must equal MuJoCo's
//! inertias and qpos0.

mod common_mjcf;

use std::path::PathBuf;

use common_mjcf::{assert_close, oracle, scratch, suite_models, unimal_fixtures, Fields};
use mxt_compiler::compiled::{self, Compiled};
use mxt_compiler::mjcf::{read_mjcf_file, read_mjcf_str, write_mjcf};
use mxt_compiler::scene::Scene;

/// Fields the original and the re-emitted model must share (1e-6).
const SAME_MODEL: [&str; 22] = [
    "body_parentid",
    "body_mass",
    "body_pos",
    "body_quat",
    "body_ipos",
    "body_iquat",
    "body_inertia",
    "jnt_type",
    "jnt_axis",
    "jnt_pos",
    "jnt_range",
    "jnt_stiffness",
    "dof_damping",
    "dof_armature",
    "geom_type",
    "geom_size",
    "geom_friction",
    "actuator_gear",
    "actuator_ctrlrange",
    "qpos0",
    "nexclude",
    "exclude_signature",
];

/// Every field the oracle prints (re-emission must keep them all; 1e-6).
fn all_fields(f: &Fields) -> Vec<String> {
    let mut v: Vec<String> = f.keys().cloned().collect();
    v.sort();
    v
}

fn flat<const N: usize>(rows: impl Iterator<Item = [f64; N]>) -> Vec<f64> {
    rows.flat_map(|r| r.into_iter()).collect()
}

/// Our compiled quantities against MuJoCo's (1e-9).
fn check_compiled(what: &str, c: &Compiled, m: &Fields) {
    let tol = 1e-9;
    assert_close(what, "body_mass", &c.bodies.iter().map(|b| b.mass).collect::<Vec<_>>(), &m["body_mass"], tol);
    assert_close(what, "body_ipos", &flat(c.bodies.iter().map(|b| b.ipos)), &m["body_ipos"], tol);
    assert_close(what, "body_iquat", &flat(c.bodies.iter().map(|b| b.iquat)), &m["body_iquat"], tol);
    assert_close(what, "body_inertia", &flat(c.bodies.iter().map(|b| b.inertia)), &m["body_inertia"], tol);
    assert_close(what, "qpos0", &c.qpos0, &m["qpos0"], tol);
    let geoms: Vec<_> = c.geoms.iter().flatten().collect();
    assert_close(what, "geom_pos", &flat(geoms.iter().map(|g| g.pos)), &m["geom_pos"], tol);
    assert_close(what, "geom_quat", &flat(geoms.iter().map(|g| g.quat)), &m["geom_quat"], tol);
    assert_close(what, "geom_size", &flat(geoms.iter().map(|g| g.size)), &m["geom_size"], tol);
}

/// Reads each file, re-emits it, and compares MuJoCo's compilation of both,
/// and ours with MuJoCo's.
fn check_files(test: &str, files: &[PathBuf]) {
    let dir = scratch(test);
    let mut emitted = Vec::new();
    let mut scenes: Vec<Scene> = Vec::new();
    for (k, f) in files.iter().enumerate() {
        let scene = read_mjcf_file(f).unwrap_or_else(|e| panic!("{e}"));
        let out = dir.join(format!("{k}.xml"));
        std::fs::write(&out, write_mjcf(&scene)).unwrap();
        emitted.push(out);
        scenes.push(scene);
    }
    let mut all = files.to_vec();
    all.extend(emitted.iter().cloned());
    let fields = oracle(&all);
    let (orig, re) = fields.split_at(files.len());
    for (k, f) in files.iter().enumerate() {
        let what = f.display().to_string();
        for name in SAME_MODEL {
            assert!(orig[k].contains_key(name), "oracle lacks {name}");
        }
        for name in all_fields(&orig[k]) {
            assert_close(&what, &name, &re[k][&name], &orig[k][&name], 1e-6);
        }
        let c = compiled::compile(&scenes[k]).unwrap_or_else(|e| panic!("{what}: {e}"));
        check_compiled(&what, &c, &orig[k]);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn unimal_fixtures_reemit_to_the_same_model_and_compile_like_mujoco() {
    check_files("unimals", &unimal_fixtures());
}

#[test]
fn dm_control_suite_models_reemit_to_the_same_model_and_compile_like_mujoco() {
    check_files("suite", &suite_models());
}

/// Hand-written model exercising defaults, every orientation form, degrees,
/// eulerseq, fromto, explicit and full inertials, actuator shortcuts and contacts.
const KITCHEN_SINK: &str = r#"
<mujoco model="sink">
  <compiler angle="degree" eulerseq="zXy" boundmass="0.01" boundinertia="1e-5"/>
  <option timestep="0.004" gravity="0 0 -9" integrator="implicitfast" cone="elliptic" iterations="30">
    <flag contact="disable" energy="enable"/>
  </option>
  <size njmax="100" nconmax="50"/>
  <default>
    <joint damping="0.5" armature="0.01"/>
    <geom type="capsule" size="0.05" friction="0.8" density="500" solimp="0.8 0.9"/>
    <motor ctrlrange="-1 1" gear="50"/>
    <default class="stiff">
      <joint stiffness="5" range="-30 60" type="hinge" springref="10"/>
      <geom type="box" size="0.1 0.05 0.02" euler="0 0 30"/>
      <position kp="20" kv="2" ctrlrange="-0.5 0.5"/>
      <default class="child">
        <geom friction="0.3 0.01"/>
        <site type="box" size="0.02 0.03 0.04" zaxis="1 1 0"/>
      </default>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <site name="origin" pos="0 0 0.1"/>
    <body name="torso" pos="0 0 1" euler="10 20 30" childclass="stiff">
      <freejoint name="root"/>
      <geom name="t0" pos="0.1 0 0"/>
      <geom name="t1" type="sphere" size="0.08" pos="-0.1 0.02 0.03" mass="2"/>
      <geom name="t2" type="ellipsoid" size="0.1 0.07 0.04" axisangle="1 1 0 45" class="child"/>
      <body name="arm" pos="0.2 0 0" xyaxes="0 1 0 -1 0 0">
        <joint name="shoulder" axis="0 1 1" ref="5"/>
        <joint name="twist" type="slide" axis="1 0 0" range="-0.1 0.2" class="main"/>
        <geom name="upper" type="cylinder" fromto="0 0 0 0.3 0.1 0" size="0.04" class="main"/>
        <geom name="box" type="box" fromto="0.3 0.1 0 0.3 0.1 -0.2" size="0.03" class="main"/>
        <site name="tip" class="child" pos="0.3 0.1 0"/>
        <body name="hand" pos="0.3 0.1 0" quat="1 0.2 0 0">
          <joint name="wrist" type="ball" range="0 45" class="main"/>
          <inertial pos="0.01 0 0" mass="0.3" fullinertia="0.002 0.003 0.004 0.0005 0 0.0001"/>
          <geom name="palm" type="sphere" size="0.03" class="main"/>
        </body>
        <body name="finger" pos="0 0 0.1" zaxis="0 0 -1">
          <joint name="knuckle" axis="1 0 0" class="child" limited="false"/>
          <inertial pos="0 0 0.02" quat="0.9 0 0.1 0" mass="0.1" diaginertia="0.001 0.002 0.0025"/>
        </body>
      </body>
    </body>
    <body name="marker" pos="1 1 0.5" mocap="true">
      <geom type="sphere" size="0.05" contype="0" conaffinity="0" group="7"/>
    </body>
  </worldbody>
  <contact>
    <exclude body1="torso" body2="arm"/>
    <pair geom1="floor" geom2="palm" friction="0.5 0.5" condim="4"/>
  </contact>
  <actuator>
    <motor name="m0" joint="shoulder"/>
    <position name="p0" joint="knuckle" class="stiff"/>
    <position name="p1" joint="twist" kp="7" timeconst="0.05"/>
    <velocity name="v0" joint="shoulder" kv="3"/>
    <general name="g0" joint="twist" gainprm="2 0 1" biastype="affine" biasprm="0 1 -1" dyntype="filter" dynprm="0.1" forcerange="-5 5"/>
  </actuator>
</mujoco>
"#;

#[test]
fn kitchen_sink_model_reemits_to_the_same_model() {
    let dir = scratch("sink");
    let orig = dir.join("sink.xml");
    std::fs::write(&orig, KITCHEN_SINK).unwrap();
    let scene = read_mjcf_str(KITCHEN_SINK, &orig.to_string_lossy()).unwrap_or_else(|e| panic!("{e}"));
    let re = dir.join("re.xml");
    std::fs::write(&re, write_mjcf(&scene)).unwrap();
    let f = oracle(&[orig.clone(), re]);
    for name in all_fields(&f[0]) {
        assert_close("kitchen sink", &name, &f[1][&name], &f[0][&name], 1e-6);
    }
    check_compiled("kitchen sink", &compiled::compile(&scene).unwrap(), &f[0]);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn random_scenes_load_in_mujoco_and_compile_like_it() {
    let dir = scratch("random");
    let scenes: Vec<Scene> = (0..60).map(common_mjcf::random::random_scene).collect();
    let files: Vec<PathBuf> = scenes
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let p = dir.join(format!("{k}.xml"));
            std::fs::write(&p, write_mjcf(s)).unwrap();
            p
        })
        .collect();
    let fields = oracle(&files);
    for (k, s) in scenes.iter().enumerate() {
        let what = format!("random scene {k}");
        let c = compiled::compile(s).unwrap_or_else(|e| panic!("{what}: {e}"));
        check_compiled(&what, &c, &fields[k]);
        assert_close(&what, "nexclude", &fields[k]["nexclude"], &[s.excludes.len() as f64], 0.0);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// `<frame>`s (nested, in the world and in bodies, with childclass, every
/// orientation form, degrees) holding bodies, joints, geoms (with and
/// without fromto) and sites: mxt folds each frame into what it holds, and
/// MuJoCo must compile the flattened model to the same one.
const FRAMES: &str = r#"
<mujoco model="frames">
  <compiler angle="degree"/>
  <default>
    <default class="red"><geom rgba="1 0 0 1" size="0.3" density="700"/><joint damping="0.2"/></default>
  </default>
  <worldbody>
    <frame name="f0" pos="1 0 0" euler="0 0 90" childclass="red">
      <geom type="sphere"/>
      <site name="s0" pos="0 0.2 0"/>
      <frame pos="0 1 0" axisangle="1 0 0 180">
        <body name="b" pos="0.5 0 0" euler="10 20 30">
          <joint name="h" axis="1 0 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 1" size="0.1"/>
          <frame pos="0.1 0.2 0.3" xyaxes="0 1 0 -1 0 0">
            <joint name="s" type="slide" axis="0 0 1" pos="0 0.1 0"/>
            <geom type="box" size="0.1 0.2 0.05" pos="0.1 0 0" quat="0.9 0.1 0.2 0.3"/>
            <geom type="cylinder" fromto="0 0 0 0.3 0.1 0" size="0.05"/>
            <site name="s1" type="capsule" fromto="0 0 0 0 0.2 0" size="0.01"/>
            <body name="c" pos="0 0 0.4" zaxis="1 1 0"><joint name="h2" axis="0 1 0"/><geom type="ellipsoid" size="0.1 0.2 0.3"/></body>
          </frame>
        </body>
      </frame>
    </frame>
  </worldbody>
</mujoco>
"#;

#[test]
fn frames_fold_into_what_they_hold_like_mujoco() {
    let dir = scratch("frames");
    let orig = dir.join("frames.xml");
    std::fs::write(&orig, FRAMES).unwrap();
    let scene = read_mjcf_str(FRAMES, &orig.to_string_lossy()).unwrap_or_else(|e| panic!("{e}"));
    assert!(!write_mjcf(&scene).contains("<frame"), "frames are folded away");
    let re = dir.join("re.xml");
    std::fs::write(&re, write_mjcf(&scene)).unwrap();
    let f = oracle(&[orig.clone(), re]);
    for name in all_fields(&f[0]) {
        assert_close("frames", &name, &f[1][&name], &f[0][&name], 1e-9);
    }
    check_compiled("frames", &compiled::compile(&scene).unwrap(), &f[0]);
    std::fs::remove_dir_all(dir).unwrap();
}
