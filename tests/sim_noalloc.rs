//! No heap allocation inside a step: a counting global allocator (this test
//! binary's own) counts what the current thread allocates while `forward`
//! and `step` run, for every integrator, with a sensor of every type.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use mxt_compiler::scene::{
    Actuator, BiasType, Body, Cone, GainType, Geom, GeomType, Integrator, Joint, JointType, ObjType, Scene, Sensor, SensorTarget,
    SensorType, Site, Tendon, TendonJoint,
};
use mxt_sim::{Data, Model};

struct Counting;

thread_local! {
    // Per thread, so tests running in parallel do not count each other.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count_one() {
    if COUNTING.with(|c| c.get()) {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(|n| n.get());
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(|n| n.get()) - before
}

/// One sensor of every type on the named objects (a limited `hinge`, a
/// `ball` joint when there is one); a limited tendon over `hinge` is added,
/// and a site of every shape on `body`.
fn add_every_sensor(s: &mut Scene, body: &str, hinge: &str, ball: Option<&str>, actuator: &str) {
    let b = s.body_index(body).expect("body");
    for (k, kind) in [GeomType::Sphere, GeomType::Capsule, GeomType::Ellipsoid, GeomType::Cylinder, GeomType::Box].into_iter().enumerate() {
        let mut site = Site::new(format!("zone{k}"));
        site.kind = kind;
        site.size = [0.3, 0.2, 0.25];
        s.bodies[b].sites.push(site);
    }
    let mut t = Tendon::new("cable");
    t.joints.push(TendonJoint { joint: hinge.into(), coef: 1.5 });
    t.limited = true;
    t.range = [-0.3, 0.3];
    s.tendons.push(t);
    for kind in SensorType::ALL {
        let (objtype, name) = match kind.target() {
            SensorTarget::Site => (ObjType::Site, "zone1".to_string()),
            SensorTarget::Joint if matches!(kind, SensorType::BallQuat | SensorType::BallAngVel) => match ball {
                Some(j) => (ObjType::Joint, j.to_string()),
                None => continue,
            },
            SensorTarget::Joint => (ObjType::Joint, hinge.to_string()),
            SensorTarget::Tendon => (ObjType::Tendon, "cable".to_string()),
            SensorTarget::Actuator => (ObjType::Actuator, actuator.to_string()),
            SensorTarget::Body => (ObjType::Body, body.to_string()),
            SensorTarget::Frame => (ObjType::Site, "zone4".to_string()),
            SensorTarget::None => (ObjType::Unknown, String::new()),
        };
        let mut sensor = Sensor::new(kind, objtype, name);
        if kind.takes_reference() {
            (sensor.reftype, sensor.refname) = (ObjType::XBody, body.to_string());
        }
        s.sensors.push(sensor);
    }
    // Every site shape as a touch zone.
    for k in 0..5 {
        s.sensors.push(Sensor::new(SensorType::Touch, ObjType::Site, format!("zone{k}")));
    }
}

/// A free torso with a ball limb, a hinge chain, a standalone free body, a
/// mocap body and actuators of every kind: every stage has work to do.
fn scene(integrator: Integrator) -> Scene {
    let mut s = Scene::new("noalloc");
    s.option.integrator = integrator;
    s.option.flags.contact = false;
    s.option.flags.limit = false;
    let mut torso = Body::new("torso", 0);
    torso.pos = [0.0, 0.0, 1.0];
    torso.joints.push(Joint::new("root", JointType::Free));
    torso.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
    let t = s.push_body(torso);
    let mut limb = Body::new("limb", t);
    limb.pos = [0.2, 0.0, 0.0];
    let mut ball = Joint::new("ball", JointType::Ball);
    ball.damping = 0.2;
    ball.stiffness = 0.5;
    limb.joints.push(ball);
    let mut cap = Geom::new(GeomType::Capsule, [0.03, 0.0, 0.0]);
    cap.fromto = Some([0.0, 0.0, 0.0, 0.3, 0.0, 0.0]);
    limb.geoms.push(cap);
    let l = s.push_body(limb);
    let mut fore = Body::new("fore", l);
    fore.pos = [0.3, 0.0, 0.0];
    let mut hinge = Joint::new("knee", JointType::Hinge);
    hinge.axis = [0.0, 1.0, 0.0];
    hinge.damping = 0.3;
    hinge.armature = 0.01;
    fore.joints.push(hinge);
    let mut slide = Joint::new("piston", JointType::Slide);
    slide.stiffness = 1.0;
    fore.joints.push(slide);
    fore.geoms.push(Geom::new(GeomType::Box, [0.1, 0.03, 0.03]));
    s.push_body(fore);
    let mut spinner = Body::new("spinner", 0);
    spinner.pos = [1.0, 0.0, 1.0];
    spinner.joints.push(Joint::new("spin", JointType::Free));
    spinner.geoms.push(Geom::new(GeomType::Ellipsoid, [0.2, 0.1, 0.05]));
    s.push_body(spinner);
    let mut mocap = Body::new("target", 0);
    mocap.mocap = true;
    mocap.geoms.push(Geom::new(GeomType::Sphere, [0.05, 0.0, 0.0]));
    s.push_body(mocap);
    s.actuators.push(Actuator::motor("motor", "knee", 1.0));
    let mut servo = Actuator::motor("servo", "piston", 1.0);
    servo.gainprm[0] = 2.0;
    servo.biastype = BiasType::Affine;
    servo.biasprm[1] = -2.0;
    servo.biasprm[2] = -0.3;
    servo.forcelimited = true;
    servo.forcerange = [-1.0, 1.0];
    s.actuators.push(servo);
    let mut general = Actuator::motor("general", "knee", 0.5);
    general.gaintype = GainType::Affine;
    general.gainprm[2] = -0.1;
    general.ctrllimited = true;
    general.ctrlrange = [-1.0, 1.0];
    s.actuators.push(general);
    let knee = s.bodies.iter_mut().flat_map(|b| b.joints.iter_mut()).find(|j| j.name == "knee").expect("knee");
    knee.limited = true;
    knee.range = [-1.0, 1.0];
    add_every_sensor(&mut s, "limb", "knee", Some("ball"), "motor");
    s
}

#[test]
fn forward_and_step_allocate_nothing() {
    for integrator in [Integrator::Euler, Integrator::ImplicitFast, Integrator::RK4] {
        let model = Model::from_scene(&scene(integrator)).expect("scene compiles");
        let mut d = Data::new(&model);
        d.qvel.iter_mut().enumerate().for_each(|(i, v)| *v = 0.3 * (i as f64 - 2.0));
        d.ctrl.copy_from_slice(&[0.5, -0.2, 2.0]);
        d.xfrc_applied[6 + 2] = 1.0;
        let n = allocations_in(|| mxt_sim::forward(&model, &mut d));
        assert_eq!(n, 0, "{integrator:?}: forward allocated {n} times");
        let n = allocations_in(|| {
            for _ in 0..50 {
                mxt_sim::step(&model, &mut d);
            }
        });
        assert_eq!(n, 0, "{integrator:?}: 50 steps allocated {n} times");
        assert!(d.qpos.iter().all(|x| x.is_finite()), "{integrator:?}: state stays finite");
        assert!(d.time > 0.0);
    }
}

/// A floor with a free box, a free sphere and a hinged capsule (limited,
/// with friction loss) resting on it: contacts and every row type.
fn contact_scene(cone: Cone, condim: u32) -> Scene {
    let mut s = Scene::new("noalloc_contacts");
    s.option.cone = cone;
    let mut floor = Geom::new(GeomType::Plane, [5.0, 5.0, 0.1]);
    floor.condim = condim;
    s.bodies[0].geoms.push(floor);
    let mut boxb = Body::new("box", 0);
    boxb.pos = [0.0, 0.0, 0.099];
    boxb.joints.push(Joint::new("box_free", JointType::Free));
    boxb.geoms.push(Geom::new(GeomType::Box, [0.1, 0.1, 0.1]));
    s.push_body(boxb);
    let mut ball = Body::new("ball", 0);
    ball.pos = [0.5, 0.0, 0.099];
    ball.joints.push(Joint::new("ball_free", JointType::Free));
    ball.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
    s.push_body(ball);
    let mut arm = Body::new("arm", 0);
    arm.pos = [-0.6, 0.0, 0.05];
    let mut hinge = Joint::new("arm_hinge", JointType::Hinge);
    hinge.axis = [0.0, 1.0, 0.0];
    hinge.limited = true;
    hinge.range = [-0.2, 0.2];
    hinge.frictionloss = 0.1;
    arm.joints.push(hinge);
    let mut cap = Geom::new(GeomType::Capsule, [0.05, 0.0, 0.0]);
    cap.fromto = Some([0.0, 0.0, 0.0, 0.3, 0.0, 0.0]);
    arm.geoms.push(cap);
    s.push_body(arm);
    s.actuators.push(Actuator::motor("arm_motor", "arm_hinge", 1.0));
    add_every_sensor(&mut s, "box", "arm_hinge", None, "arm_motor");
    s
}

#[test]
fn steps_with_contacts_and_limits_allocate_nothing() {
    for (cone, condim) in [(Cone::Pyramidal, 3), (Cone::Elliptic, 6), (Cone::Pyramidal, 1)] {
        let model = Model::from_scene(&contact_scene(cone, condim)).expect("scene compiles");
        let mut d = Data::new(&model);
        d.ctrl[0] = 1.0;
        d.qpos[7 + 7] = 0.3;
        let n = allocations_in(|| mxt_sim::forward(&model, &mut d));
        assert_eq!(n, 0, "{cone:?}: forward allocated {n} times");
        assert!(d.contact.len() >= 3 && d.efc.nefc > d.contact.len(), "{cone:?}: contacts {} rows {}", d.contact.len(), d.efc.nefc);
        let n = allocations_in(|| {
            for _ in 0..50 {
                mxt_sim::step(&model, &mut d);
            }
        });
        assert_eq!(n, 0, "{cone:?}: 50 steps allocated {n} times");
        assert!(d.qpos.iter().all(|x| x.is_finite()));
        // The touch zones on the box hold its floor contacts.
        let touch = (0..model.nsensor).filter(|&i| model.sensor_type[i] == SensorType::Touch).map(|i| d.sensordata[model.sensor_adr[i]]);
        assert!(touch.fold(0.0, f64::max) > 0.0, "{cone:?}: no touch sensor felt the floor");
    }
}

#[test]
fn the_counter_sees_allocations() {
    // Guards the test above against a counter that never counts.
    let n = allocations_in(|| {
        let v: Vec<u64> = (0..100).collect();
        std::hint::black_box(v);
    });
    assert!(n >= 1);
}
