//! Hand-built scenes shaped like the MxT-Bench families (facts section 3),
//! with explicit inertials so their compiled mass and inertia are known exactly.
#![allow(dead_code)]

use mxt_compiler::scene::{Actuator, Body, Geom, GeomType, Inertial, Joint, JointType, Quat, Scene, Vec3, QUAT_IDENTITY};
use mxt_compiler::task::{Goal, Metric, ObjectInit, Sampler, Task};
use mxt_math as math;

pub const DEG: f64 = std::f64::consts::PI / 180.0;

pub fn hinge(name: &str, axis: Vec3, range_deg: [f64; 2], pos: Vec3) -> Joint {
    let mut j = Joint::new(name, JointType::Hinge);
    j.axis = axis;
    j.pos = pos;
    j.limited = true;
    j.range = [range_deg[0] * DEG, range_deg[1] * DEG];
    j
}

/// A capsule along the body's local x axis, centred at `centre`.
pub fn capsule_x(radius: f64, half: f64, centre: Vec3) -> Geom {
    let mut g = Geom::new(GeomType::Capsule, [radius, half, 0.0]);
    g.pos = centre;
    g.quat = math::axis_angle([0.0, 1.0, 0.0], std::f64::consts::FRAC_PI_2);
    g
}

#[allow(clippy::too_many_arguments)]
pub fn add_body(scene: &mut Scene, name: &str, parent: usize, pos: Vec3, quat: Quat, joints: Vec<Joint>, geom: Geom, mass: f64) -> usize {
    let mut b = Body::new(name, parent);
    b.pos = pos;
    b.quat = quat;
    b.joints = joints;
    b.geoms = vec![geom];
    b.inertial = Some(Inertial { pos: [0.0; 3], quat: QUAT_IDENTITY, mass, diaginertia: [1.0, 1.0, 1.0] });
    scene.push_body(b)
}

pub fn motor(scene: &mut Scene, joint: &str, gear: f64) {
    scene.actuators.push(Actuator::motor(joint, joint, gear));
}

fn torso(scene: &mut Scene, name: &str) -> usize {
    let free = Joint::new(format!("{name}_root"), JointType::Free);
    add_body(scene, name, 0, [0.0, 0.0, 0.6], QUAT_IDENTITY, vec![free], Geom::new(GeomType::Sphere, [0.25, 0.0, 0.0]), 10.0)
}

fn yaw(theta: f64) -> Quat {
    math::axis_angle([0.0, 0.0, 1.0], theta)
}

/// An ant with `n` legs (facts 3.1 names), leg `broken` without its shin.
pub fn ant(n: usize, broken: Option<usize>) -> (Scene, Vec<String>) {
    let mut s = Scene::new(format!("ant_{n}"));
    let t = torso(&mut s, "torso");
    let mut feet = Vec::new();
    for i in 0..n {
        let th = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
        let hip = format!("torso_Aux 1_{i}");
        let thigh = add_body(
            &mut s,
            &format!("Aux 1_{i}"),
            t,
            [0.30142136 * th.cos(), 0.30142136 * th.sin(), 0.0],
            yaw(th),
            vec![hinge(&hip, [0.0, 0.0, 1.0], [-30.0, 30.0], [0.0; 3])],
            capsule_x(0.08, 0.14142136, [0.0; 3]),
            1.0,
        );
        motor(&mut s, &hip, 350.0);
        if broken == Some(i) {
            continue;
        }
        let knee = format!("Aux 1_$ Body 4_{i}");
        let shin = format!("$ Body 4_{i}");
        add_body(
            &mut s,
            &shin,
            thigh,
            [0.14142136 + 0.28284271, 0.0, 0.0],
            QUAT_IDENTITY,
            vec![hinge(&knee, [0.0, 1.0, 0.0], [30.0, 70.0], [-0.28284271, 0.0, 0.0])],
            capsule_x(0.08, 0.28284271, [0.0; 3]),
            1.0,
        );
        motor(&mut s, &knee, 350.0);
        feet.push(shin);
    }
    (s, feet)
}

/// A claw with `n` legs: a 2-hinge hip (yaw, pitch) on `Aux 1_i`.
pub fn claw(n: usize) -> (Scene, Vec<String>) {
    let mut s = Scene::new(format!("claw_{n}"));
    let t = torso(&mut s, "torso");
    let mut feet = Vec::new();
    for i in 0..n {
        let th = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
        let (h1, h2) = (format!("torso_Aux 1_{i}_yaw"), format!("torso_Aux 1_{i}_pitch"));
        let a1 = add_body(
            &mut s,
            &format!("Aux 1_{i}"),
            t,
            [0.28 * th.cos(), 0.28 * th.sin(), 0.0],
            yaw(th),
            vec![hinge(&h1, [0.0, 0.0, 1.0], [-30.0, 30.0], [0.0; 3]), hinge(&h2, [0.0, 1.0, 0.0], [-30.0, 30.0], [0.0; 3])],
            capsule_x(0.08, 0.12, [0.0; 3]),
            1.0,
        );
        motor(&mut s, &h1, 500.0);
        motor(&mut s, &h2, 500.0);
        let j2 = format!("Aux 1_Aux 2_{i}");
        let a2 = add_body(
            &mut s,
            &format!("Aux 2_{i}"),
            a1,
            [0.24, 0.0, 0.0],
            QUAT_IDENTITY,
            vec![hinge(&j2, [0.0, 1.0, 0.0], [10.0, 80.0], [-0.12, 0.0, 0.0])],
            capsule_x(0.08, 0.12, [0.0; 3]),
            1.0,
        );
        motor(&mut s, &j2, 500.0);
        let j3 = format!("Aux 2_$ Body 4_{i}");
        let foot = format!("$ Body 4_{i}");
        add_body(
            &mut s,
            &foot,
            a2,
            [0.24, 0.0, 0.0],
            QUAT_IDENTITY,
            vec![hinge(&j3, [0.0, 1.0, 0.0], [30.0, 60.0], [-0.12, 0.0, 0.0])],
            capsule_x(0.08, 0.12, [0.0; 3]),
            1.0,
        );
        motor(&mut s, &j3, 500.0);
        feet.push(foot);
    }
    (s, feet)
}

/// A centipede with `n` torsos (facts 3.3 body and actuator order).
pub fn centipede(n: usize) -> (Scene, Vec<String>) {
    let mut s = Scene::new(format!("centipede_{n}"));
    let mut prev = torso(&mut s, "torso_0");
    let mut feet4 = Vec::new();
    let mut feet5 = Vec::new();
    for j in 0..n {
        let t = if j == 0 {
            prev
        } else {
            let bj = format!("torso_{}_torso_{j}", j - 1);
            let b = add_body(
                &mut s,
                &format!("torso_{j}"),
                prev,
                [0.5, 0.0, 0.0],
                QUAT_IDENTITY,
                vec![hinge(&bj, [0.0, 0.0, 1.0], [-60.0, 60.0], [-0.25, 0.0, 0.0])],
                Geom::new(GeomType::Sphere, [0.25, 0.0, 0.0]),
                10.0,
            );
            motor(&mut s, &bj, 300.0);
            b
        };
        for (aux, body, sign) in [(1, 4, 1.0), (2, 5, -1.0)] {
            let th = sign * std::f64::consts::FRAC_PI_2;
            let hip = format!("torso_{j}_Aux {aux}_{j}");
            let thigh = add_body(
                &mut s,
                &format!("Aux {aux}_{j}"),
                t,
                [0.0, sign * 0.30142136, 0.0],
                yaw(th),
                vec![hinge(&hip, [0.0, 0.0, 1.0], [-30.0, 30.0], [0.0; 3])],
                capsule_x(0.08, 0.14142136, [0.0; 3]),
                1.0,
            );
            motor(&mut s, &hip, 350.0);
            let knee = format!("Aux {aux}_$ Body {body}_{j}");
            let foot = format!("$ Body {body}_{j}");
            add_body(
                &mut s,
                &foot,
                thigh,
                [0.42426407, 0.0, 0.0],
                QUAT_IDENTITY,
                vec![hinge(&knee, [0.0, 1.0, 0.0], [30.0, 70.0], [-0.28284271, 0.0, 0.0])],
                capsule_x(0.08, 0.28284271, [0.0; 3]),
                1.0,
            );
            motor(&mut s, &knee, 350.0);
            if body == 4 {
                feet4.push(foot)
            } else {
                feet5.push(foot)
            }
        }
        prev = t;
    }
    feet4.extend(feet5);
    (s, feet4)
}

/// A mocap goal marker that never collides.
pub fn marker(scene: &mut Scene, name: &str, radius: f64, pos: Vec3) -> usize {
    let mut b = Body::new(name, 0);
    b.mocap = true;
    b.pos = pos;
    let mut g = Geom::new(GeomType::Sphere, [radius, 0.0, 0.0]);
    g.contype = 0;
    g.conaffinity = 0;
    b.geoms = vec![g];
    scene.push_body(b)
}

/// A free object.
pub fn object(scene: &mut Scene, name: &str, geom: Geom, mass: f64, pos: Vec3) -> usize {
    let mut b = Body::new(name, 0);
    b.pos = pos;
    b.joints = vec![Joint::new(format!("{name}_free"), JointType::Free)];
    b.geoms = vec![geom];
    b.inertial = Some(Inertial { pos: [0.0; 3], quat: QUAT_IDENTITY, mass, diaginertia: [0.4, 0.4, 0.4] });
    scene.push_body(b)
}

pub fn goal(body: &str, targets: &[String], metric: Metric) -> Goal {
    Goal {
        body: body.into(),
        targets: targets.to_vec(),
        metric,
        sampler: Some(Sampler::Annulus { r_min: 7.5, r_max: 10.0, z: 0.0 }),
        d_min: 0.1,
        d_max: 8.75,
    }
}

pub fn task(family: &str, root: &str, goals: Vec<Goal>, objects: Vec<ObjectInit>) -> Task {
    Task {
        family: family.into(),
        root: root.into(),
        goals,
        objects,
        reward: Vec::new(),
        success_bonus: 0.0,
        episode_length: 1000,
        frame_skip: 10,
    }
}

/// `{family}_reach_{n}`: the agent plus a reach Ball.
pub fn with_reach(mut s: Scene, feet: &[String], root: &str) -> Scene {
    marker(&mut s, "Ball", 0.1, [8.0, 0.0, 0.0]);
    s.model = s.model.replace('_', "_reach_");
    s.task = Some(task("reach", root, vec![goal("Ball", feet, Metric::Xy)], Vec::new()));
    s
}

/// `{family}_push_{n}`: the agent plus a Box and a push Target.
pub fn with_push(mut s: Scene, root: &str) -> Scene {
    object(&mut s, "Box", Geom::new(GeomType::Box, [1.0, 1.0, 0.75]), 1.0, [4.0, 0.0, 0.75]);
    marker(&mut s, "Target", 1.0, [8.0, 0.0, 0.0]);
    s.model = s.model.replace('_', "_push_");
    let init = ObjectInit { body: "Box".into(), sampler: Sampler::Annulus { r_min: 3.5, r_max: 4.5, z: 0.75 } };
    s.task = Some(task("push", root, vec![goal("Target", &["Box".to_string()], Metric::Xy)], vec![init]));
    s
}

/// `ant_reach_handsup_{n}`: Ball for the feet except leg 0, Z_Target for leg 0.
pub fn ant_handsup(n: usize) -> Scene {
    let (mut s, feet) = ant(n, None);
    marker(&mut s, "Ball", 0.1, [4.0, 0.0, 0.0]);
    marker(&mut s, "Z_Target", 0.1, [0.0, 0.0, 0.55]);
    s.model = format!("ant_reach_handsup_{n}");
    let goals = vec![goal("Ball", &feet[1..], Metric::Xy), goal("Z_Target", &feet[..1], Metric::Z)];
    s.task = Some(task("reach_handsup", "torso", goals, Vec::new()));
    s
}
