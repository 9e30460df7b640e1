//! URDF emission, read back with an independent parser (urdf-rs): a link per
//! agent body, joints and limits, inertials, capsule pieces, and forward
//! kinematics of the URDF chain equal to MuJoCo's body poses of the scene.

mod mtg_common;

use std::collections::HashMap;

use mtg_common::*;
use mxt_compiler::compiled::compile;
use mxt_compiler::scene::{Geom, GeomType, Joint, JointType, Quat, Scene, Vec3, QUAT_IDENTITY};
use mxt_compiler::urdf::{link_names, sanitize, write_urdf};
use mxt_compiler::{compose, Error};
use mxt_math as math;

fn parse(scene: &Scene) -> urdf_rs::Robot {
    let text = write_urdf(scene).unwrap();
    urdf_rs::read_from_string(&text).unwrap_or_else(|e| panic!("{}: {e}\n{text}", scene.model))
}

/// MuJoCo's kinematics (mj_kinematics) of the agent with the root at the
/// origin: per body, the world pose at joint values `q` (by joint name).
fn mujoco_poses(scene: &Scene, q: &HashMap<String, f64>) -> Vec<(Vec3, Quat)> {
    let mut poses: Vec<(Vec3, Quat)> = vec![([0.0; 3], QUAT_IDENTITY); scene.bodies.len()];
    for (i, b) in scene.bodies.iter().enumerate().skip(1) {
        let (mut pos, mut quat) = if b.joints.iter().any(|j| j.kind == JointType::Free) {
            ([0.0; 3], QUAT_IDENTITY)
        } else {
            let (pp, pq) = poses[b.parent];
            math::frame_mul(pp, pq, b.pos, b.quat)
        };
        for j in &b.joints {
            let v = q.get(&j.name).copied().unwrap_or(j.ref_) - j.ref_;
            match j.kind {
                JointType::Hinge => {
                    let anchor = math::add(pos, math::quat_rotate(quat, j.pos));
                    quat = math::quat_normalize(math::mul_quat(quat, math::axis_angle(math::normalize_or_keep(j.axis), v)));
                    pos = math::sub(anchor, math::quat_rotate(quat, j.pos));
                }
                JointType::Slide => pos = math::add(pos, math::quat_rotate(quat, math::scale(math::normalize_or_keep(j.axis), v))),
                JointType::Free | JointType::Ball => {}
            }
        }
        poses[i] = (pos, quat);
    }
    poses
}

fn rpy_quat(rpy: [f64; 3]) -> Quat {
    math::mul_quat(
        math::axis_angle([0.0, 0.0, 1.0], rpy[2]),
        math::mul_quat(math::axis_angle([0.0, 1.0, 0.0], rpy[1]), math::axis_angle([1.0, 0.0, 0.0], rpy[0])),
    )
}

/// URDF forward kinematics from the base link, joint values by URDF joint name.
fn urdf_poses(robot: &urdf_rs::Robot, q: &HashMap<String, f64>) -> HashMap<String, (Vec3, Quat)> {
    let children: std::collections::HashSet<&str> = robot.joints.iter().map(|j| j.child.link.as_str()).collect();
    let base = robot.links.iter().find(|l| !children.contains(l.name.as_str())).unwrap();
    let mut poses = HashMap::from([(base.name.clone(), ([0.0; 3], QUAT_IDENTITY))]);
    let mut pending: Vec<&urdf_rs::Joint> = robot.joints.iter().collect();
    while !pending.is_empty() {
        let before = pending.len();
        pending.retain(|j| {
            let Some(&(pp, pq)) = poses.get(&j.parent.link) else { return true };
            let (mut pos, mut quat) = math::frame_mul(pp, pq, *j.origin.xyz, rpy_quat(*j.origin.rpy));
            let v = q.get(&j.name).copied().unwrap_or(0.0);
            match j.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    quat = math::mul_quat(quat, math::axis_angle(*j.axis.xyz, v));
                }
                urdf_rs::JointType::Prismatic => pos = math::add(pos, math::quat_rotate(quat, math::scale(*j.axis.xyz, v))),
                _ => {}
            }
            poses.insert(j.child.link.clone(), (pos, quat));
            false
        });
        assert!(pending.len() < before, "URDF joints do not form a tree");
    }
    poses
}

fn same_rotation(a: Quat, b: Quat) -> bool {
    let (ma, mb) = (math::quat_to_mat(a), math::quat_to_mat(b));
    ma.iter().zip(&mb).all(|(x, y)| (x - y).abs() < 1e-9)
}

/// Deterministic joint values spread over each joint's range.
fn sample_q(scene: &Scene, k: usize) -> HashMap<String, f64> {
    let mut q = HashMap::new();
    for (n, (_, j)) in scene.joints().enumerate() {
        if matches!(j.kind, JointType::Hinge | JointType::Slide) {
            let t = ((n * 7 + k * 13) % 11) as f64 / 10.0;
            let [lo, hi] = if j.limited { j.range } else { [-3.0, 3.0] };
            q.insert(j.name.clone(), lo + t * (hi - lo));
        }
    }
    q
}

fn check_kinematics(scene: &Scene) {
    let robot = parse(scene);
    let links = link_names(scene).unwrap();
    for k in 0..4 {
        let q = sample_q(scene, k);
        let mj = mujoco_poses(scene, &q);
        let uq: HashMap<String, f64> =
            q.iter().map(|(n, v)| (sanitize(n), v - scene.joints().find(|(_, j)| &j.name == n).unwrap().1.ref_)).collect();
        let ur = urdf_poses(&robot, &uq);
        for (b, link) in &links {
            let (p, r) = ur[link];
            let (mp, mr) = mj[*b];
            assert!(math::norm(math::sub(p, mp)) < 1e-9, "{}: {link} at {p:?}, MuJoCo {mp:?}", scene.model);
            assert!(same_rotation(r, mr), "{}: {link} rotation", scene.model);
        }
    }
}

#[test]
fn a_link_per_agent_body_and_nothing_of_the_scene_besides() {
    for name in ["ant_reach_4", "claw_reach_2", "centipede_push_2", "worm_touch_3"] {
        let scene = compose::compile_env(name).unwrap();
        let robot = parse(&scene);
        let links = link_names(&scene).unwrap();
        let root = scene.body_index(&scene.task.as_ref().unwrap().root).unwrap();
        let agent: Vec<usize> = (1..scene.bodies.len())
            .filter(|&i| {
                let mut b = i;
                while b != 0 && b != root {
                    b = scene.bodies[b].parent;
                }
                b == root
            })
            .collect();
        assert_eq!(links.iter().map(|(b, _)| *b).collect::<Vec<_>>(), agent, "{name}");
        let urdf_links: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
        for (b, l) in &links {
            assert!(urdf_links.contains(&l.as_str()), "{name}: no link for body '{}'", scene.bodies[*b].name);
            assert_eq!(*l, sanitize(&scene.bodies[*b].name));
        }
        let dummies = urdf_links.iter().filter(|l| l.contains("__dof") || l.contains("__anchor")).count();
        assert_eq!(urdf_links.len(), links.len() + dummies, "{name}: only agent links and chain links");
        assert!(!urdf_links.iter().any(|l| l.contains("Ball") || l.contains("Box") || l.contains("Target")), "{name}");
        // Every actuated hinge is a revolute joint with the actuator's gear as effort.
        let compiled = compile(&scene).unwrap();
        for act in &scene.actuators {
            let j = robot.joints.iter().find(|j| j.name == sanitize(&act.joint)).unwrap();
            assert_eq!(j.joint_type, urdf_rs::JointType::Revolute, "{name}: {}", act.joint);
            assert!((j.limit.effort - act.gear[0].abs()).abs() < 1e-9);
            let (_, mj) = scene.joints().find(|(_, x)| x.name == act.joint).unwrap();
            assert!((j.limit.lower - (mj.range[0] - mj.ref_)).abs() < 1e-12 && (j.limit.upper - (mj.range[1] - mj.ref_)).abs() < 1e-12);
        }
        for (b, l) in &links {
            let link = robot.links.iter().find(|x| &x.name == l).unwrap();
            assert!((link.inertial.mass.value - compiled.bodies[*b].mass).abs() < 1e-12, "{name}: {l} mass");
            let i = &link.inertial.inertia;
            assert!(close3([i.ixx, i.iyy, i.izz], compiled.bodies[*b].inertia), "{name}: {l} inertia");
        }
        check_kinematics(&scene);
    }
}

fn close3(a: Vec3, b: Vec3) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12)
}

#[test]
fn capsules_become_a_cylinder_and_two_spheres() {
    let (s, _) = ant(2, None);
    let robot = parse(&s);
    let thigh = robot.links.iter().find(|l| l.name == "Aux_1_0").unwrap();
    assert_eq!(thigh.visual.len(), 3);
    assert_eq!(thigh.collision.len(), 3);
    let mut spheres = Vec::new();
    for v in &thigh.visual {
        match &v.geometry {
            urdf_rs::Geometry::Cylinder { radius, length } => {
                assert!((radius - 0.08).abs() < 1e-12 && (length - 2.0 * 0.14142136).abs() < 1e-12);
            }
            urdf_rs::Geometry::Sphere { radius } => {
                assert!((radius - 0.08).abs() < 1e-12);
                spheres.push(*v.origin.xyz);
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    // The capsule runs along the body's x axis: end spheres at +-half-length on x.
    spheres.sort_by(|a, b| a[0].total_cmp(&b[0]));
    assert!(close3(spheres[0].map(|x| (x * 1e9).round() / 1e9), [-0.14142136, 0.0, 0.0]), "{spheres:?}");
    assert!(close3(spheres[1].map(|x| (x * 1e9).round() / 1e9), [0.14142136, 0.0, 0.0]));
}

#[test]
fn claw_hip_chains_two_revolutes_through_a_dof_link() {
    let (s, feet) = claw(2);
    let scene = with_reach(s, &feet, "torso");
    let robot = parse(&scene);
    let first = robot.joints.iter().find(|j| j.name == sanitize("torso_Aux 1_0_yaw")).unwrap();
    let second = robot.joints.iter().find(|j| j.name == sanitize("torso_Aux 1_0_pitch")).unwrap();
    assert_eq!(first.child.link, "Aux_1_0__dof1");
    assert_eq!(second.parent.link, "Aux_1_0__dof1");
    assert_eq!(second.child.link, "Aux_1_0");
    assert!(close3(*first.axis.xyz, [0.0, 0.0, 1.0]) && close3(*second.axis.xyz, [0.0, 1.0, 0.0]));
    check_kinematics(&scene);
}

#[test]
fn off_origin_anchors_slides_and_fixed_roots_keep_mujoco_kinematics() {
    let (mut s, feet) = claw(3);
    // Two hinges with different anchors, a slide, a jointless body and a root fixed to the world.
    let a1 = s.body_index("Aux 1_1").unwrap();
    s.bodies[a1].joints[1].pos = [0.05, -0.02, 0.03];
    s.bodies[a1].joints[0].pos = [-0.04, 0.01, 0.0];
    let a2 = s.body_index("Aux 2_2").unwrap();
    let mut slide = Joint::new("extend", JointType::Slide);
    slide.axis = [1.0, 0.0, 0.0];
    slide.limited = true;
    slide.range = [-0.1, 0.2];
    s.bodies[a2].joints.push(slide);
    let foot = s.body_index("$ Body 4_0").unwrap();
    s.bodies[foot].joints.clear();
    s.bodies[1].joints.clear();
    s.bodies[1].quat = math::axis_angle(math::normalize_or_keep([1.0, 1.0, 0.0]), 0.3);
    let scene = with_reach(s, &feet, "torso");
    check_kinematics(&scene);
    let robot = parse(&scene);
    assert!(robot.links.iter().any(|l| l.name == "world"), "a fixed root hangs from a world link");
    assert!(robot.joints.iter().any(|j| j.name == "extend" && j.joint_type == urdf_rs::JointType::Prismatic));
}

#[test]
fn shapes_urdf_cannot_express_are_errors() {
    let (mut s, _) = ant(2, None);
    let b = s.body_index("$ Body 4_1").unwrap();
    s.bodies[b].geoms.push(Geom::new(GeomType::Ellipsoid, [0.1, 0.2, 0.3]));
    match write_urdf(&s).unwrap_err() {
        Error::Invalid { context, message } => {
            assert!(context.contains("$ Body 4_1") && message.contains("ellipsoid"), "{context}: {message}");
        }
        other => panic!("{other}"),
    }
    let (mut s, _) = ant(2, None);
    let b = s.body_index("Aux 1_0").unwrap();
    s.bodies[b].joints = vec![Joint::new("hip_ball", JointType::Ball)];
    assert!(write_urdf(&s).unwrap_err().to_string().contains("ball joint 'hip_ball'"));
}

#[test]
fn urdf_bytes_are_deterministic() {
    let scene = compose::compile_env("centipede_push_3").unwrap();
    assert_eq!(write_urdf(&scene).unwrap(), write_urdf(&scene.clone()).unwrap());
}
