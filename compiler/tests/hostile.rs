//! Hostile input: whatever the bytes, the MJCF reader (and what runs on what
//! it returns) gives `Ok` or an error with a message, never a panic, a stack
//! overflow or an unbounded allocation. Inputs are generated here; the seeds
//! are the catalogue's compiled MJCF and the unimal fixtures (read in place).

use mxt_compiler::catalogue::{Catalogue, Morphology};
use mxt_compiler::{compose, mjcf};

/// A small model that uses most of what the reader supports.
const SMALL: &str = r#"<mujoco model="small">
  <compiler angle="degree" eulerseq="xyz" autolimits="true" inertiafromgeom="auto"/>
  <option timestep="0.005" gravity="0 0 -9.81" integrator="RK4" cone="elliptic" impratio="2">
    <flag contact="enable" gravity="enable"/>
  </option>
  <size njmax="100" nconmax="50" nstack="1000"/>
  <default>
    <joint damping="0.5" armature="0.01" limited="true" range="-30 30"/>
    <geom friction="0.8 0.1 0.01" density="900" rgba="1 0 0 1"/>
    <default class="leg">
      <geom type="capsule" size="0.05"/>
      <joint axis="0 1 0" stiffness="1" springref="5"/>
      <default class="shin">
        <geom size="0.04" margin="0.01" gap="0.005" solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2"/>
      </default>
    </default>
    <motor ctrlrange="-1 1" gear="50"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1" conaffinity="1" condim="3"/>
    <site name="target" pos="1 0 0.1" size="0.05"/>
    <body name="torso" pos="0 0 0.75" euler="0 0 10">
      <freejoint name="root"/>
      <geom name="torso_geom" type="sphere" size="0.25" mass="5"/>
      <body name="thigh" childclass="leg" pos="0.2 0 0" axisangle="0 0 1 30">
        <joint name="hip" type="hinge" pos="0 0 0"/>
        <geom name="thigh_geom" fromto="0 0 0 0.4 0 0"/>
        <body name="shin" pos="0.4 0 0" xyaxes="1 0 0 0 1 0">
          <joint name="knee" class="shin" type="hinge" range="-60 0"/>
          <geom name="shin_geom" class="shin" fromto="0 0 0 0 0 -0.4"/>
          <site name="foot" pos="0 0 -0.4" size="0.02"/>
        </body>
      </body>
      <body name="arm" pos="-0.2 0 0" zaxis="0 1 1">
        <joint name="shoulder" type="ball" range="0 45"/>
        <joint name="slider" type="slide" axis="1 0 0" range="-0.1 0.1"/>
        <inertial pos="0 0 0" mass="1" fullinertia="0.1 0.2 0.3 0.01 0.02 0.03"/>
        <geom name="arm_geom" type="box" size="0.1 0.05 0.05"/>
      </body>
    </body>
    <body name="ball" pos="2 0 0.2" quat="1 0 0 0">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
      <geom name="ball_geom" type="ellipsoid" size="0.1 0.1 0.2"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip_motor" joint="hip"/>
    <position name="knee_pos" joint="knee" kp="10" ctrlrange="-1 0"/>
    <velocity name="slide_vel" joint="slider" kv="2"/>
    <general name="gen" joint="hip" gainprm="3" biasprm="0 -1 -0.1" biastype="affine" dyntype="filter" dynprm="0.1"/>
  </actuator>
  <contact>
    <exclude body1="thigh" body2="shin"/>
    <pair geom1="floor" geom2="ball_geom" condim="4" friction="1 1 0.01 0.001 0.001"/>
  </contact>
</mujoco>
"#;

/// Catalogue environments whose compiled MJCF seed the mutations: one per
/// (family, task kind) seen first, at most `max`.
fn catalogue_seeds(max: usize) -> Vec<(String, String)> {
    let catalogue = Catalogue::load().expect("catalogue loads");
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    for entry in catalogue.entries() {
        if !matches!(entry.spec.morphology, Morphology::Procedural(_)) {
            continue;
        }
        let name = entry.name().to_string();
        // Family and task: the name without its trailing size number.
        let key: String = name.trim_end_matches(|c: char| c.is_ascii_digit() || c == '_').to_string();
        if !seen.insert(key) {
            continue;
        }
        let scene = compose::compile_env_in(&catalogue, &name).expect("catalogue env compiles");
        out.push((name, mjcf::write_mjcf(&scene)));
        if out.len() == max {
            break;
        }
    }
    out
}

/// Writes the libFuzzer seed corpus (`fuzz/corpus/read_mjcf/`): the small
/// model above, the malformed-file corpus and catalogue MJCF. Run by hand:
/// `cargo test -p mxt-compiler --test hostile -- --ignored write_fuzz_seeds`.
#[test]
#[ignore]
fn write_fuzz_seeds() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = root.join("fuzz/corpus/read_mjcf");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("seed-small.xml"), SMALL).unwrap();
    for e in std::fs::read_dir(root.join("compiler/tests/malformed")).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        std::fs::copy(&p, dir.join(format!("seed-malformed-{name}"))).unwrap();
    }
    for (name, xml) in catalogue_seeds(usize::MAX) {
        println!("{name}: {} bytes", xml.len());
        std::fs::write(dir.join(format!("seed-{name}.xml")), xml).unwrap();
    }
}
