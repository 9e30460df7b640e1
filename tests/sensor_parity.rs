//! Sensors and keyframes against MuJoCo 4.0.1.
//!
//! - A hand-written model with every sensor type mxt simulates (every frame
//!   object kind, reference frames, cutoffs, touch zones of every shape),
//!   with constraints off, with limits only and with contacts, read from
//!   its text and from mxt's re-emitted MJCF: model fields and, on random
//!   states, every sensor type stage by stage (`compare_sensors`: the
//!   acceleration stage from MuJoCo's `qacc` and constraint forces),
//!   `subtree_vel` and `rne_post_constraint`, at 1e-9.
//! - Random models (`mxt_oracle::randgen` with sensors and keyframes): 120
//!   smooth ones and 60 with contacts, limits and friction loss.
//! - The dm_control models with sensors, contacts on where mxt collides
//!   every pair, at states of MuJoCo rollouts.
//! - Keyframes: reset to each key in both simulators, step, compare the
//!   state and `sensordata` along the way.
//!
//! Sensor values are judged by `parity::sensor_err` (relative, absolute
//! below 1e-6) and leave out what `parity::sensor_mask` says mxt and MuJoCo
//! define differently (orientations of an arbitrary inertial frame).

mod common;

use common::{Oracle, Worst};
use mxt_compiler::mjcf::{read_mjcf_str, write_mjcf};
use mxt_oracle::parity::{compare_model, compare_sensors, random_state, rel_err};
use mxt_oracle::randgen::{random_contact_mjcf_opts, random_mjcf_with, GenOptions};
use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};

/// Stage tolerance: relative error per sensor type and field.
const STAGE_TOL: f64 = 1e-9;
/// Trajectory tolerance (qpos, qvel, sensordata after each stretch of steps).
const TRAJ_TOL: f64 = 1e-6;

type OracleRef<'a> = mxt_oracle::client::Loaded<'a>;

/// Every sensor type, on a floating torso with a hinge, slide and ball
/// chain, a limited fixed tendon and three kinds of actuator.
const HAND: &str = r#"
<mujoco model="sensors">
  <compiler angle="radian"/>
  <option timestep="0.002" magnetic="0.2 -0.4 0.5" gravity="0.3 -0.2 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <site name="world_site" pos="0.3 0.2 0.1" euler="0.1 0.2 0.3"/>
    <body name="target" mocap="true" pos="1 1 1" quat="1 0.2 0 0">
      <geom type="sphere" size="0.05" contype="0" conaffinity="0"/>
    </body>
    <body name="torso" pos="0 0 0.45" euler="0.1 0 0.2">
      <freejoint name="root"/>
      <geom name="torso_geom" type="box" size="0.2 0.1 0.05"/>
      <site name="imu" pos="0.05 0.02 0.01" euler="0.3 0.1 -0.2"/>
      <site name="belly" type="box" size="0.21 0.11 0.06"/>
      <body name="upper" pos="0.2 0 0">
        <joint name="hip" type="hinge" axis="0 1 0" range="-1 1" damping="0.1"/>
        <joint name="slide" type="slide" axis="1 0 0" range="-0.1 0.1"/>
        <geom name="thigh" type="capsule" fromto="0 0 0 0.3 0 -0.2" size="0.04"/>
        <site name="knee_zone" type="capsule" fromto="0 0 0 0.3 0 -0.2" size="0.05"/>
        <body name="lower" pos="0.3 0 -0.2">
          <joint name="ball" type="ball" range="0 0.8"/>
          <geom name="shin" type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03"/>
          <site name="foot" pos="0 0 -0.3" type="sphere" size="0.05"/>
          <site name="foot_e" pos="0 0 -0.3" type="ellipsoid" size="0.05 0.04 0.06"/>
          <site name="shin_c" pos="0 0 -0.15" type="cylinder" size="0.05 0.17" quat="1 0.1 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="tendon" range="-0.5 0.5">
      <joint joint="hip" coef="1"/>
      <joint joint="slide" coef="-2"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="hip_motor" joint="hip" gear="2"/>
    <position name="slide_pos" joint="slide" kp="5"/>
    <motor name="tendon_motor" tendon="tendon" gear="0.5"/>
    <motor name="tendon_motor2" tendon="tendon"/>
  </actuator>
  <sensor>
    <touch name="t_belly" site="belly"/>
    <touch site="knee_zone" cutoff="50"/>
    <touch site="foot"/>
    <touch site="foot_e"/>
    <touch site="shin_c"/>
    <accelerometer site="imu"/>
    <accelerometer site="foot" cutoff="3"/>
    <velocimeter site="imu"/>
    <gyro site="imu" noise="0.01"/>
    <force site="knee_zone"/>
    <torque site="knee_zone"/>
    <force site="imu"/>
    <torque site="foot" cutoff="0.5"/>
    <magnetometer site="imu"/>
    <jointpos joint="hip"/>
    <jointpos joint="slide" cutoff="0.05"/>
    <jointvel joint="slide"/>
    <tendonpos tendon="tendon"/>
    <tendonvel tendon="tendon"/>
    <actuatorpos actuator="hip_motor"/>
    <actuatorpos actuator="tendon_motor"/>
    <actuatorvel actuator="slide_pos"/>
    <actuatorfrc actuator="slide_pos"/>
    <actuatorfrc actuator="tendon_motor"/>
    <jointactuatorfrc joint="hip"/>
    <jointactuatorfrc joint="slide"/>
    <tendonactuatorfrc tendon="tendon"/>
    <ballquat joint="ball"/>
    <ballangvel joint="ball"/>
    <jointlimitpos joint="hip"/>
    <jointlimitvel joint="hip"/>
    <jointlimitfrc joint="hip"/>
    <jointlimitpos joint="ball"/>
    <jointlimitfrc joint="ball"/>
    <tendonlimitpos tendon="tendon"/>
    <tendonlimitvel tendon="tendon"/>
    <tendonlimitfrc tendon="tendon"/>
    <framepos objtype="body" objname="lower"/>
    <framepos objtype="xbody" objname="lower" reftype="site" refname="imu"/>
    <framepos objtype="geom" objname="thigh" reftype="body" refname="torso"/>
    <framepos objtype="site" objname="foot" reftype="xbody" refname="target"/>
    <framequat objtype="body" objname="torso"/>
    <framequat objtype="geom" objname="shin" reftype="geom" refname="thigh"/>
    <framequat objtype="site" objname="imu" reftype="xbody" refname="lower"/>
    <framexaxis objtype="site" objname="imu"/>
    <frameyaxis objtype="body" objname="upper" reftype="site" refname="world_site"/>
    <framezaxis objtype="xbody" objname="lower" reftype="body" refname="torso"/>
    <framelinvel objtype="site" objname="foot"/>
    <framelinvel objtype="body" objname="lower" reftype="site" refname="imu"/>
    <framelinvel objtype="geom" objname="shin" reftype="xbody" refname="upper" cutoff="0.7"/>
    <frameangvel objtype="xbody" objname="lower"/>
    <frameangvel objtype="site" objname="foot" reftype="body" refname="torso"/>
    <framelinacc objtype="site" objname="foot"/>
    <framelinacc objtype="body" objname="torso"/>
    <frameangacc objtype="geom" objname="shin"/>
    <frameangacc objtype="xbody" objname="upper" cutoff="4"/>
    <subtreecom body="torso"/>
    <subtreecom body="world"/>
    <subtreelinvel body="upper"/>
    <subtreelinvel body="world"/>
    <subtreeangmom body="torso"/>
    <subtreeangmom body="lower" cutoff="0.01"/>
    <subtreeangmom body="world"/>
    <clock name="clock"/>
  </sensor>
  <keyframe>
    <key name="crouch" time="0.5" qpos="0 0 0.4 1 0 0 0 0.3 0.02 0.9 0.1 0.3 0" qvel="0.1 0 0 0 0.2 0 0.5 0 0.3 -0.2 0.1" ctrl="0.3 0 -0.2 0.1"/>
    <key name="zero"/>
    <key qpos="0.1 -0.1 0.6 0.9 0.1 0.1 0.2 -0.4 -0.05 1 0 0 0" mpos="0.5 0.5 0.5" mquat="0 1 1 0"/>
  </keyframe>
</mujoco>
"#;

/// The hand-written model with `flags` (e.g. `contact="disable"`) added to `<option>`.
fn hand(flags: &str) -> String {
    HAND.replace(r#"gravity="0.3 -0.2 -9.81"/>"#, &format!(r#"gravity="0.3 -0.2 -9.81"><flag {flags}/></option>"#))
}

/// Where the compared states come from.
#[derive(Clone, Copy, PartialEq)]
enum States {
    /// `random_state` with halved velocities and inputs.
    Random,
    /// A MuJoCo rollout under random controls, 50 steps between states
    /// (contacts as they arise, not the deep penetrations of random poses,
    /// whose huge forces would leave small torques as rounding residue).
    Rollout,
}

/// What the compared states held.
#[derive(Default)]
struct Seen {
    /// States with constraint rows.
    constrained: usize,
    /// Touch readings above zero.
    touching: usize,
    /// Limit-force readings other than zero.
    limiting: usize,
}

/// Model fields, then the sensors on `states` states of `kind`.
fn check(o: &mut Oracle, xml: &str, what: &str, states: usize, kind: States, seed: u64, worst: &mut Worst) -> Seen {
    use mxt_compiler::scene::SensorType;
    let scene = read_mjcf_str(xml, what).unwrap_or_else(|e| panic!("{what}: mxt cannot read it: {e}"));
    let m = Model::from_scene(&scene).unwrap_or_else(|e| panic!("{what}: Model::from_scene: {e}"));
    let h = o.load_xml(xml);
    let mut d = Data::new(&m);
    let mut rng = Rng::new(seed);
    let mut seen = Seen::default();
    worst.add(&compare_model(&m, &mut OracleRef::new(&mut *o, h)).unwrap_or_else(|e| panic!("{what}: {e}")), what);
    for k in 0..states {
        let state = match kind {
            States::Random => {
                let mut state = random_state(&m, &mut rng);
                state.scale_inputs(0.5, 0.5);
                state
            }
            States::Rollout => rollout_state(o, h, &m, &mut rng, 50),
        };
        let rows = compare_sensors(&m, &mut d, &mut OracleRef::new(&mut *o, h), &state).unwrap_or_else(|e| panic!("{what}: {e}"));
        worst.add(&rows, &format!("{what} state {k}"));
        // With MuJoCo's forces put in, mxt's sensordata is the one compared.
        seen.constrained += usize::from(d.efc.nefc > 0);
        for i in 0..m.nsensor {
            let x = d.sensordata[m.sensor_adr[i]];
            seen.touching += usize::from(m.sensor_type[i] == SensorType::Touch && x > 0.0);
            seen.limiting += usize::from(matches!(m.sensor_type[i], SensorType::JointLimitFrc | SensorType::TendonLimitFrc) && x != 0.0);
        }
    }
    o.free(h);
    seen
}

/// MuJoCo steps `steps` times under random controls from where it is; its state then.
fn rollout_state(o: &mut Oracle, h: common::Model, m: &Model, rng: &mut Rng, steps: usize) -> mxt_oracle::parity::State {
    for _ in 0..steps / 10 {
        let ctrl = common::controls(m, rng);
        o.set_state(h, &[], &[], &ctrl);
        o.call(h, "mj_step", 10);
    }
    let f = o.data_fields(h, &["qpos", "qvel", "ctrl"]);
    mxt_oracle::parity::State {
        qpos: f["qpos"].data.clone(),
        qvel: f["qvel"].data.clone(),
        ctrl: f["ctrl"].data.clone(),
        qfrc_applied: vec![0.0; m.nv],
        xfrc_applied: vec![0.0; 6 * m.nbody],
    }
}

#[test]
fn every_sensor_type_matches_mujoco() {
    let mut o = Oracle::start();
    let mut worst = Worst::default();
    let mut seen = Seen::default();
    for (label, flags) in [
        ("no constraints", r#"constraint="disable""#),
        ("limits", r#"contact="disable""#),
        ("contacts", r#"frictionloss="enable""#),
        ("contacts, elliptic", r#"frictionloss="enable""#),
    ] {
        let mut xml = hand(flags);
        if label.contains("elliptic") {
            xml = xml.replace("<option ", r#"<option cone="elliptic" "#);
        }
        let scene = read_mjcf_str(&xml, label).expect("readable");
        assert_eq!(scene.sensors.len(), 64, "{label}: every <sensor> child is read");
        for (what, xml, kind, n) in [
            (label.to_string(), xml.clone(), States::Random, 12),
            (format!("{label} (re-emitted)"), write_mjcf(&scene), States::Random, 4),
            (format!("{label} (rollout)"), xml.clone(), States::Rollout, 8),
        ] {
            let s = check(&mut o, &xml, &what, n, kind, 3, &mut worst);
            seen.constrained += s.constrained;
            seen.touching += s.touching;
            seen.limiting += s.limiting;
        }
    }
    println!("{} states with rows, {} touch and {} limit-force readings", seen.constrained, seen.touching, seen.limiting);
    assert!(seen.constrained > 20 && seen.touching > 5 && seen.limiting > 5, "the states did not exercise the constraint sensors");
    // Every type was compared.
    for kind in mxt_compiler::scene::SensorType::ALL {
        assert!(worst.get("sensors", kind.keyword()).is_some(), "<{}> was never compared", kind.keyword());
    }
    worst.check("hand-written sensors", STAGE_TOL);
}

/// Touch reads something: with contacts on, some states press the foot or
/// torso on the floor and MuJoCo's touch values are not all zero (else the
/// comparison above would prove little).
#[test]
fn touch_sensors_see_contacts() {
    let mut o = Oracle::start();
    let xml = hand(r#"frictionloss="enable""#);
    let h = o.load_xml(&xml);
    let scene = read_mjcf_str(&xml, "touch").expect("readable");
    let m = Model::from_scene(&scene).expect("model");
    let mut d = Data::new(&m);
    let touches: Vec<usize> = (0..m.nsensor).filter(|&i| m.sensor_type[i] == mxt_compiler::scene::SensorType::Touch).collect();
    let mut seen = vec![false; touches.len()];
    // Drop the model from its first keyframe and let it settle on the floor.
    o.reset(h, Some(1));
    mxt_sim::reset_data_keyframe(&m, &mut d, 1).expect("key 1");
    for step in 0..400 {
        o.call(h, "mj_step", 1);
        mxt_sim::step(&m, &mut d);
        let theirs = o.data_field(h, "sensordata").data;
        for (k, &i) in touches.iter().enumerate() {
            let a = m.sensor_adr[i];
            seen[k] |= theirs[a] > 0.0;
            // On trajectories the solver's tolerance shows: judged loosely here,
            // exactly (1e-9) by every_sensor_type_matches_mujoco.
            let scale = theirs[a].abs().max(1.0);
            assert!((d.sensordata[a] - theirs[a]).abs() <= 1e-4 * scale, "step {step}: touch {k}: {} vs {}", d.sensordata[a], theirs[a]);
        }
    }
    o.free(h);
    assert!(seen.iter().filter(|&&s| s).count() >= 2, "touch sensors that saw a contact: {seen:?}");
}

#[test]
fn random_models_with_sensors_match_mujoco() {
    let mut o = Oracle::start();
    let mut worst = Worst::default();
    let opts = GenOptions { sensors: true, keyframes: true, ..GenOptions::default() };
    let mut nsensor = 0;
    for seed in 0..120 {
        let xml = random_mjcf_with(seed, &opts);
        nsensor += usize::from(xml.contains("<sensor>"));
        check(&mut o, &xml, &format!("random seed {seed}"), 2, States::Random, seed, &mut worst);
    }
    let mut seen = Seen::default();
    for seed in 0..60 {
        let xml = random_contact_mjcf_opts(seed, &opts);
        let s = check(&mut o, &xml, &format!("random contact seed {seed}"), 3, States::Rollout, seed, &mut worst);
        seen.constrained += s.constrained;
        seen.touching += s.touching;
    }
    println!("{nsensor} models with sensors; contact models: {} states with rows, {} touch readings", seen.constrained, seen.touching);
    assert!(nsensor > 100 && seen.constrained > 60 && seen.touching > 10, "the random models did not exercise the sensors");
    worst.check("random models with sensors", STAGE_TOL);
}

/// The dm_control suite models that carry sensors (of the types mxt
/// simulates: quadruped's rangefinders and dog's meshes are out), with
/// contacts on where mxt has a collider for every pair, at states of a
/// MuJoCo rollout under random controls (so feet and fingers touch things).
#[test]
fn package_models_with_sensors_match_mujoco() {
    let mut o = Oracle::start();
    let mut worst = Worst::default();
    let suite = common::package_dir("dm_control").join("suite");
    let (mut with_contacts, mut touching) = (0, 0);
    // (swimmer has sensors too, but fluid forces, which mxt-sim refuses.)
    for (k, name) in ["cheetah", "finger", "hopper", "humanoid", "humanoid_CMU", "manipulator", "stacker", "walker"].iter().enumerate() {
        let path = suite.join(format!("{name}.xml"));
        let mut scene = mxt_compiler::mjcf::read_mjcf_file(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!scene.sensors.is_empty(), "{name}: no sensors read");
        let h = o.load_path(&path);
        let m = match Model::from_scene(&scene) {
            Ok(m) => {
                with_contacts += 1;
                m
            }
            Err(_) => {
                // A pair without an mxt collider (MuJoCo's general convex one): contacts off in both.
                scene.option.flags.contact = false;
                o.set_flags(h, &["contact"], &[]);
                Model::from_scene(&scene).unwrap_or_else(|e| panic!("{name}: {e}"))
            }
        };
        let mut d = Data::new(&m);
        let mut rng = Rng::new(k as u64);
        {
            let mut r = OracleRef::new(&mut o, h);
            worst.add(&compare_model(&m, &mut r).unwrap_or_else(|e| panic!("{name}: {e}")), name);
        }
        for snapshot in 0..4 {
            for _ in 0..10 {
                let ctrl = common::controls(&m, &mut rng);
                o.set_state(h, &[], &[], &ctrl);
                o.call(h, "mj_step", 10);
            }
            let f = o.data_fields(h, &["qpos", "qvel", "ctrl", "sensordata"]);
            touching += usize::from(
                (0..m.nsensor)
                    .any(|i| m.sensor_type[i] == mxt_compiler::scene::SensorType::Touch && f["sensordata"].data[m.sensor_adr[i]] > 0.0),
            );
            let state = mxt_oracle::parity::State {
                qpos: f["qpos"].data.clone(),
                qvel: f["qvel"].data.clone(),
                ctrl: f["ctrl"].data.clone(),
                qfrc_applied: vec![0.0; m.nv],
                xfrc_applied: vec![0.0; 6 * m.nbody],
            };
            let mut r = OracleRef::new(&mut o, h);
            let rows = compare_sensors(&m, &mut d, &mut r, &state).unwrap_or_else(|e| panic!("{name}: {e}"));
            worst.add(&rows, &format!("{name} snapshot {snapshot}"));
        }
        o.free(h);
    }
    println!("{with_contacts} models with contacts, {touching} snapshots with a touch sensor reading");
    assert!(with_contacts >= 3 && touching >= 3, "contacts in {with_contacts} models, touching snapshots {touching}");
    worst.check("package models with sensors", STAGE_TOL);
}

/// `max|a - b| / max(1, max|b|)`: sensor values along a trajectory, judged
/// absolutely where they are small (a balanced torque is rounding noise).
fn traj_err(a: &[f64], b: &[f64]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    let num = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    num / b.iter().fold(1.0f64, |m, x| m.max(x.abs()))
}

/// Resets both simulators to keyframe `key`, steps `steps` times and
/// returns the worst error of qpos, qvel (relative) and sensordata
/// ([`traj_err`]) (checked
/// every `every` steps), after checking the reset state itself exactly.
fn keyframe_run(o: &mut Oracle, m: &Model, h: common::Model, key: usize, steps: usize, every: usize) -> f64 {
    let mut d = Data::new(m);
    // Something to overwrite: the reset must clear it.
    d.qvel.fill(0.3);
    d.time = 7.0;
    mxt_sim::reset_data_keyframe(m, &mut d, key).unwrap_or_else(|e| panic!("key {key}: {e}"));
    o.reset(h, Some(key));
    let f = o.data_fields(h, &["time", "qpos", "qvel", "ctrl", "mocap_pos", "mocap_quat"]);
    for (name, mine) in [
        ("time", &vec![d.time]),
        ("qpos", &d.qpos),
        ("qvel", &d.qvel),
        ("ctrl", &d.ctrl),
        ("mocap_pos", &d.mocap_pos),
        ("mocap_quat", &d.mocap_quat),
    ] {
        assert!(rel_err(mine, &f[name].data) <= 1e-14, "{}: key {key}: {name} {mine:?} vs {:?}", m.name, f[name].data);
    }
    let mask = mxt_oracle::parity::sensor_mask(m, &mut OracleRef::new(&mut *o, h)).expect("mask");
    let masked = |v: &[f64]| v.iter().zip(&mask).filter(|(_, &k)| k).map(|(x, _)| *x).collect::<Vec<f64>>();
    let mut worst: (f64, &str) = (0.0, "");
    let mut done = 0;
    while done < steps {
        let n = every.min(steps - done);
        o.call(h, "mj_step", n);
        for _ in 0..n {
            mxt_sim::step(m, &mut d);
        }
        done += n;
        let f = o.data_fields(h, &["qpos", "qvel", "sensordata", "time"]);
        assert!((d.time - f["time"].data[0]).abs() <= 1e-12, "time");
        for (name, e) in [
            ("qpos", rel_err(&d.qpos, &f["qpos"].data)),
            ("qvel", rel_err(&d.qvel, &f["qvel"].data)),
            ("sensordata", traj_err(&masked(&d.sensordata), &masked(&f["sensordata"].data))),
        ] {
            if e > worst.0 || e.is_nan() {
                worst = (e, name);
            }
        }
    }
    println!("  {}: key {key}: worst {:.2e} ({})", m.name, worst.0, worst.1);
    worst.0
}

#[test]
fn keyframe_reset_then_step_matches_mujoco() {
    let mut o = Oracle::start();
    let mut worst: f64 = 0.0;
    let mut runs = 0;
    // The hand-written model, limits on (contacts off keep it smooth).
    let xml = hand(r#"contact="disable""#);
    let m = Model::from_scene(&read_mjcf_str(&xml, "hand").expect("readable")).expect("model");
    assert_eq!(m.nkey, 3);
    let h = o.load_xml(&xml);
    for key in 0..m.nkey {
        let e = keyframe_run(&mut o, &m, h, key, 300, 50);
        println!("hand key {key}: {e:.2e}");
        worst = worst.max(e);
        runs += 1;
    }
    o.free(h);
    // Random models with keyframes (gentle, so 300 steps stay smooth).
    let opts = GenOptions { sensors: true, keyframes: true, gentle: true, max_bodies: 6, ..GenOptions::default() };
    for seed in 0..40 {
        let xml = random_mjcf_with(seed, &opts);
        let m = Model::from_scene(&read_mjcf_str(&xml, "random").expect("readable")).expect("model");
        let h = o.load_xml(&xml);
        for key in 0..m.nkey {
            let e = keyframe_run(&mut o, &m, h, key, 300, 100);
            assert!(e <= TRAJ_TOL, "random seed {seed} key {key}: {e:.3e}");
            worst = worst.max(e);
            runs += 1;
        }
        o.free(h);
    }
    println!("{runs} keyframe runs, worst {worst:.2e}");
    assert!(runs > 40, "{runs} runs");
    assert!(worst <= TRAJ_TOL, "keyframe trajectories: {worst:.3e}");
}

/// A key index beyond the model's keyframes is an error, and leaves the data alone.
#[test]
fn a_bad_keyframe_index_is_an_error() {
    let m = Model::from_scene(&read_mjcf_str(HAND, "hand").expect("readable")).expect("model");
    let mut d = Data::new(&m);
    d.qvel[0] = 0.25;
    let e = mxt_sim::reset_data_keyframe(&m, &mut d, 3).expect_err("no key 3").to_string();
    assert!(e.contains("keyframe 3") && e.contains("3 keyframe"), "{e}");
    assert_eq!(d.qvel[0], 0.25);
}
