//! Sensors and keyframes without the oracle: what a hand-built scene may
//! not ask for (each an error naming the sensor or keyframe), the stages'
//! places in the step (RK4's inner stages leave `sensordata` alone, the
//! disable flag leaves it as it was), cutoffs, and keyframe resets. Parity
//! with MuJoCo is in tests/sensor_parity.rs.

use mxt_scene::scene::{Body, Geom, GeomType, Integrator, Joint, JointType, Keyframe, ObjType, Scene, Sensor, SensorType, Site};
use mxt_sim::{Data, Model};

/// A hinged arm with a site, a ball-jointed hand and a mocap marker.
fn arm() -> Scene {
    let mut s = Scene::new("arm");
    let mut b = Body::new("arm", 0);
    b.pos = [0.0, 0.0, 1.0];
    let mut hinge = Joint::new("shoulder", JointType::Hinge);
    hinge.axis = [0.0, 1.0, 0.0];
    hinge.limited = true;
    hinge.range = [-1.0, 1.0];
    b.joints.push(hinge);
    let mut cap = Geom::new(GeomType::Capsule, [0.05, 0.0, 0.0]);
    cap.fromto = Some([0.0, 0.0, 0.0, 0.4, 0.0, 0.0]);
    b.geoms.push(cap);
    let mut tip = Site::new("tip");
    tip.pos = [0.4, 0.0, 0.0];
    b.sites.push(tip);
    let arm = s.push_body(b);
    let mut hand = Body::new("hand", arm);
    hand.pos = [0.4, 0.0, 0.0];
    hand.joints.push(Joint::new("wrist", JointType::Ball));
    hand.geoms.push(Geom::new(GeomType::Sphere, [0.05, 0.0, 0.0]));
    s.push_body(hand);
    let mut marker = Body::new("marker", 0);
    marker.mocap = true;
    marker.pos = [1.0, 0.0, 0.5];
    marker.geoms.push(Geom::new(GeomType::Sphere, [0.02, 0.0, 0.0]));
    s.push_body(marker);
    s.option.flags.contact = false;
    s
}

fn err(s: &Scene) -> String {
    match Model::from_scene(s) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

fn with_sensor(sensor: Sensor) -> Scene {
    let mut s = arm();
    s.sensors.push(sensor);
    s
}

#[test]
fn bad_sensors_are_errors_that_name_them() {
    let mut named = Sensor::new(SensorType::JointPos, ObjType::Joint, "elbow");
    named.name = "angle".into();
    let e = err(&with_sensor(named));
    assert!(e.contains("sensor 'angle'") && e.contains("unknown joint 'elbow'"), "{e}");

    let e = err(&with_sensor(Sensor::new(SensorType::Gyro, ObjType::Site, "nowhere")));
    assert!(e.contains("sensor #0 <gyro>") && e.contains("unknown site 'nowhere'"), "{e}");

    let e = err(&with_sensor(Sensor::new(SensorType::JointVel, ObjType::Joint, "wrist")));
    assert!(e.contains("joint 'wrist'") && e.contains("<jointvel>"), "{e}");

    let e = err(&with_sensor(Sensor::new(SensorType::BallQuat, ObjType::Joint, "shoulder")));
    assert!(e.contains("joint 'shoulder'") && e.contains("<ballquat>"), "{e}");

    let e = err(&with_sensor(Sensor::new(SensorType::JointLimitFrc, ObjType::Joint, "wrist")));
    assert!(e.contains("not limited"), "{e}");

    let e = err(&with_sensor(Sensor::new(SensorType::Accelerometer, ObjType::Body, "arm")));
    assert!(e.contains("<accelerometer> cannot take a body"), "{e}");

    let mut quat = Sensor::new(SensorType::FrameQuat, ObjType::Site, "tip");
    quat.cutoff = 1.0;
    assert!(err(&with_sensor(quat)).contains("cutoff"));

    let mut noisy = Sensor::new(SensorType::JointPos, ObjType::Joint, "shoulder");
    noisy.noise = -0.1;
    assert!(err(&with_sensor(noisy)).contains("noise"));

    let mut acc = Sensor::new(SensorType::FrameLinAcc, ObjType::Site, "tip");
    (acc.reftype, acc.refname) = (ObjType::Body, "arm".into());
    assert!(err(&with_sensor(acc)).contains("takes no reference frame"));

    let mut rel = Sensor::new(SensorType::FramePos, ObjType::Site, "tip");
    (rel.reftype, rel.refname) = (ObjType::Joint, "shoulder".into());
    assert!(err(&with_sensor(rel)).contains("cannot take a joint as its reference"));
}

#[test]
fn bad_keyframes_are_errors_that_name_them() {
    let mut s = arm();
    s.keyframes.push(Keyframe { name: "pose".into(), qpos: vec![0.1, 0.2], ..Keyframe::default() });
    let e = err(&s);
    assert!(e.contains("keyframe 'pose'") && e.contains("qpos has 2 numbers, the model needs 5"), "{e}");

    let mut s = arm();
    s.keyframes.push(Keyframe { ctrl: vec![1.0], ..Keyframe::default() });
    assert!(err(&s).contains("keyframe #0: ctrl has 1 numbers, the model needs 0"), "{}", err(&s));

    let mut s = arm();
    s.keyframes.push(Keyframe { mquat: vec![0.0; 4], ..Keyframe::default() });
    assert!(err(&s).contains("zero quaternion"));

    let mut s = arm();
    s.keyframes.push(Keyframe { time: f64::NAN, ..Keyframe::default() });
    assert!(err(&s).contains("time must be finite"));
}

#[test]
fn keyframes_fill_defaults_and_reset_the_state() {
    let mut s = arm();
    s.keyframes.push(Keyframe::default());
    s.keyframes.push(Keyframe {
        name: "up".into(),
        time: 2.5,
        qpos: vec![0.3, 0.0, 0.0, 0.0, 2.0],
        qvel: vec![1.0, 2.0, 3.0, 4.0],
        mpos: vec![0.0, 1.0, 2.0],
        mquat: vec![0.0, 2.0, 0.0, 0.0],
        ..Keyframe::default()
    });
    let m = Model::from_scene(&s).expect("model");
    assert_eq!(m.nkey, 2);
    // Key 0 is the model's reference state.
    assert_eq!(&m.key_qpos[..5], &m.qpos0[..]);
    assert_eq!(&m.key_mpos[..3], &[1.0, 0.0, 0.5]);
    assert_eq!(&m.key_mquat[4..], &[0.0, 1.0, 0.0, 0.0], "mquat normalized");
    let mut d = Data::new(&m);
    d.qfrc_applied[0] = 3.0;
    mxt_sim::reset_data_keyframe(&m, &mut d, 1).expect("key 1");
    // The ball's quaternion normalized, as MuJoCo's compiler does.
    assert_eq!((d.time, d.qpos.as_slice(), d.qvel.as_slice()), (2.5, &[0.3, 0.0, 0.0, 0.0, 1.0][..], &[1.0, 2.0, 3.0, 4.0][..]));
    assert_eq!((d.mocap_pos.as_slice(), d.qfrc_applied[0]), (&[0.0, 1.0, 2.0][..], 0.0));
    let e = mxt_sim::reset_data_keyframe(&m, &mut d, 2).expect_err("no key 2").to_string();
    assert!(e.contains("model 'arm'") && e.contains("keyframe 2 does not exist (the model has 2 keyframe(s))"), "{e}");
}

/// A model with a clock, the shoulder angle (cut off at 0.2) and the
/// accelerometer at the tip.
fn clocked(integrator: Integrator) -> (Model, Data) {
    let mut s = arm();
    s.option.integrator = integrator;
    s.sensors.push(Sensor::new(SensorType::Clock, ObjType::Unknown, ""));
    let mut angle = Sensor::new(SensorType::JointPos, ObjType::Joint, "shoulder");
    angle.cutoff = 0.2;
    s.sensors.push(angle);
    s.sensors.push(Sensor::new(SensorType::Accelerometer, ObjType::Site, "tip"));
    let m = Model::from_scene(&s).expect("model");
    assert_eq!((m.nsensor, m.nsensordata, m.sensor_adr.clone()), (3, 5, vec![0, 1, 2]));
    let d = Data::new(&m);
    (m, d)
}

#[test]
fn sensordata_is_of_the_step_start_for_every_integrator() {
    for integrator in [Integrator::Euler, Integrator::ImplicitFast, Integrator::RK4] {
        let (m, mut d) = clocked(integrator);
        d.qpos[0] = 0.5;
        d.qvel[0] = -1.0;
        d.time = 1.25;
        let mut before = d.clone();
        mxt_sim::forward(&m, &mut before);
        mxt_sim::step(&m, &mut d);
        assert_eq!(d.sensordata, before.sensordata, "{integrator:?}");
        assert_eq!(&d.sensordata[..2], &[1.25, 0.2], "{integrator:?}: clock, clamped angle");
    }
}

#[test]
fn a_resting_accelerometer_reads_gravity_up_and_disabled_sensors_keep_their_values() {
    let (mut m, mut d) = clocked(Integrator::Euler);
    // Held at rest by the limit... simpler: the world holds still when nothing moves.
    m.opt.gravity = [0.0, 0.0, -9.81];
    mxt_sim::forward(&m, &mut d);
    // The arm falls freely about the shoulder: the tip's acceleration is
    // not g, but its accelerometer adds the reaction: check against the
    // direct formula instead, a = R' (cacc seen at the tip + w x v).
    let acc = mxt_sim::sensor::object_acceleration(&m, &d, ObjType::Site, 0, true);
    assert_eq!(&d.sensordata[2..5], &acc[3..6]);
    // Welded to the world (no dofs), a site reads +g in its own frame.
    let mut s = arm();
    let mut post = Body::new("post", 0);
    let mut imu = Site::new("imu");
    imu.quat = [0.0, 1.0, 0.0, 0.0];
    post.sites.push(imu);
    s.push_body(post);
    s.sensors.push(Sensor::new(SensorType::Accelerometer, ObjType::Site, "imu"));
    let m2 = Model::from_scene(&s).expect("model");
    let mut d2 = Data::new(&m2);
    mxt_sim::forward(&m2, &mut d2);
    let a = &d2.sensordata[0..3];
    assert!((a[0]).abs() < 1e-12 && (a[1]).abs() < 1e-12 && (a[2] + 9.81).abs() < 1e-12, "upside down: {a:?}");

    m.opt.disableflags |= mxt_sim::model::disable::SENSOR;
    d.sensordata.fill(7.0);
    mxt_sim::forward(&m, &mut d);
    assert!(d.sensordata.iter().all(|&x| x == 7.0), "{:?}", d.sensordata);
}
