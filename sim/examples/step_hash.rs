//! Bit-identity fingerprint of compilation and stepping: for a few catalogue
//! environments, hashes the compiled Scene, the MJCF/URDF/MTG text, the Model
//! and 200 steps of qpos/qvel/xquat under seeded random controls, plus an
//! inline MJCF that exercises every orientation form of the reader. A change
//! meant to leave arithmetic untouched (e.g. moving vector math between
//! crates) must leave every line of the output unchanged.
//! `cargo run --release -p mxt-sim --example step_hash`.

use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};

const ENVS: [&str; 7] =
    ["ant_reach_4", "centipede_touch_4", "claw_reach_4", "worm_touch_4", "ant_push_4", "ant_reach_hard_4", "worm_push_4"];

/// Orientation forms (quat, axisangle, euler, xyaxes, zaxis, fromto) and a
/// full inertia, with contacts among capsules, boxes, spheres and a plane.
const MJCF: &str = r#"<mujoco model="orientations">
  <compiler angle="degree" eulerseq="xyz"/>
  <option timestep="0.005"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="a" pos="0 0 1" euler="10 20 30">
      <freejoint/>
      <geom type="box" size="0.2 0.1 0.05" xyaxes="1 0.2 0 -0.1 1 0.3"/>
      <geom type="capsule" fromto="0 0 0 0.3 0.2 -0.1" size="0.04"/>
      <body name="b" pos="0.3 0 0" axisangle="0.2 1 0.1 40">
        <joint name="j1" type="hinge" axis="0 1 1"/>
        <geom type="capsule" size="0.05 0.2" zaxis="1 0.5 0.2"/>
        <body name="c" pos="0 0 -0.3" quat="0.7 0.1 0.7 0.1">
          <joint name="j2" type="ball"/>
          <inertial pos="0 0 0.1" mass="0.3" fullinertia="0.01 0.02 0.015 0.001 -0.002 0.0005"/>
          <geom type="sphere" size="0.07"/>
        </body>
      </body>
    </body>
    <body name="d" pos="0.5 0.5 0.5">
      <freejoint/>
      <geom type="box" size="0.1 0.1 0.1" euler="45 0 10"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1" gear="5"/>
  </actuator>
</mujoco>"#;

struct Fnv(u64);
impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

fn hash_str(s: &str) -> u64 {
    let mut h = Fnv::new();
    h.bytes(s.as_bytes());
    h.0
}

fn run(name: &str, scene: &mxt_compiler::scene::Scene) -> Result<(), Box<dyn std::error::Error>> {
    let scene_h = hash_str(&format!("{scene:?}"));
    let mjcf_h = hash_str(&mxt_compiler::mjcf::write_mjcf(scene));
    let urdf_h = mxt_compiler::urdf::write_urdf(scene).map(|s| hash_str(&s)).unwrap_or(0);
    let mtg_h = mxt_compiler::mtg::build_mtg(scene).map(|g| hash_str(&format!("{g:?}"))).unwrap_or(0);
    let m = Model::from_scene(scene)?;
    let model_h = hash_str(&format!("{m:?}"));
    let mut d = Data::new(&m);
    let mut rng = Rng::new(7);
    let mut h = Fnv::new();
    let mut bad = 0;
    for _ in 0..200 {
        for c in d.ctrl.iter_mut() {
            *c = rng.range(-1.0, 1.0);
        }
        bad += usize::from(mxt_sim::step_checked(&m, &mut d).is_err());
        h.f64s(&d.qpos);
        h.f64s(&d.qvel);
    }
    h.f64s(&d.xquat);
    h.f64s(&d.xpos);
    h.f64s(&d.qacc);
    println!(
        "{name:20} scene {scene_h:016x} mjcf {mjcf_h:016x} urdf {urdf_h:016x} mtg {mtg_h:016x} model {model_h:016x} traj {:016x} ncon {} bad {bad}",
        h.0, d.contact.len()
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for env in ENVS {
        run(env, &mxt_compiler::compose::compile_env(env)?)?;
    }
    run("inline_mjcf", &mxt_compiler::mjcf::read_mjcf_str(MJCF, "inline.xml")?)?;
    Ok(())
}
