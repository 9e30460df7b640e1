//! Procedural blueprints expanded into agents: structure, masses, geometry and
//! kinematics checked against the facts of the original code (facts sections
//! 1 and 3), and malformed input rejected with the file and field named.

use std::f64::consts::PI;

use mxt_compiler::agent::Agent;
use mxt_compiler::blueprint::{build_agent, build_agent_from, Family, Missing, MorphSpec, Side};
use mxt_compiler::scene::{GeomType, JointType, Quat, Scene, Vec3};
use mxt_compiler::Error;
use mxt_math as math;

const L1: f64 = 0.4428427219390869;
const L2: f64 = 0.7256854176521301;

fn spec(family: Family, n: u32) -> MorphSpec {
    MorphSpec { family, n, missing: Vec::new(), mass: None, size: None }
}

fn build(s: &MorphSpec) -> Agent {
    build_agent(s).unwrap_or_else(|e| panic!("{s:?}: {e}"))
}

fn body_names(scene: &Scene) -> Vec<&str> {
    scene.bodies[1..].iter().map(|b| b.name.as_str()).collect()
}

fn actuator_names(scene: &Scene) -> Vec<&str> {
    scene.actuators.iter().map(|a| a.name.as_str()).collect()
}

fn total_mass(scene: &Scene) -> f64 {
    scene.geoms().map(|(_, g)| g.mass.expect("agent geoms carry explicit masses")).sum()
}

fn body_mass(scene: &Scene, name: &str) -> f64 {
    let i = scene.body_index(name).unwrap_or_else(|| panic!("no body {name}"));
    scene.bodies[i].geoms.iter().map(|g| g.mass.unwrap()).sum()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// MuJoCo's forward kinematics (mj_kinematics) for hinge joints at `q`
/// (hinge values in model joint order; the free root joint stays at qpos0).
fn mujoco_fk(scene: &Scene, q: &[f64]) -> Vec<(Vec3, Quat)> {
    let mut out: Vec<(Vec3, Quat)> = vec![([0.0; 3], [1.0, 0.0, 0.0, 0.0])];
    let mut k = 0;
    for b in &scene.bodies[1..] {
        let (pp, pq) = out[b.parent];
        let (mut pos, mut quat) = math::frame_mul(pp, pq, b.pos, b.quat);
        for j in &b.joints {
            if j.kind != JointType::Hinge {
                continue;
            }
            let anchor = math::add(pos, math::quat_rotate(quat, j.pos));
            quat = math::mul_quat(quat, math::axis_angle(j.axis, q[k] - j.ref_));
            pos = math::sub(anchor, math::quat_rotate(quat, j.pos));
            k += 1;
        }
        out.push((pos, quat));
    }
    out
}

fn hinge_count(scene: &Scene) -> usize {
    scene.joints().filter(|(_, j)| j.kind == JointType::Hinge).count()
}

fn quat_close(a: Quat, b: Quat) -> bool {
    let same = a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9);
    let opposite = a.iter().zip(&b).all(|(x, y)| (x + y).abs() < 1e-9);
    same || opposite
}

fn vec_close(a: Vec3, b: Vec3, tol: f64) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
}

fn rz(deg: f64) -> Quat {
    math::axis_angle([0.0, 0.0, 1.0], deg.to_radians())
}

/// A deterministic sequence of numbers in [0, 1) (no RNG dependency needed).
fn unit_samples(count: usize, seed: u64) -> Vec<f64> {
    let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (0..count)
        .map(|_| {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect()
}

#[test]
fn ant_bodies_actuators_masses_and_feet() {
    for n in [2, 3, 4, 5, 6, 7, 8, 12] {
        let a = build(&spec(Family::Ant, n));
        let s = &a.scene;
        let mut bodies = vec!["torso".to_string()];
        let mut acts = Vec::new();
        for i in 0..n {
            bodies.push(format!("Aux 1_{i}"));
            bodies.push(format!("$ Body 4_{i}"));
            acts.push(format!("torso_Aux 1_{i}"));
            acts.push(format!("Aux 1_$ Body 4_{i}"));
        }
        assert_eq!(body_names(s), bodies);
        assert_eq!(actuator_names(s), acts, "action dim 2n");
        assert!(s.actuators.iter().all(|x| x.gear[0] == 350.0 && x.joint == x.name));
        assert!(close(total_mass(s), 10.0 + 2.0 * f64::from(n), 1e-12));
        assert_eq!(a.root, "torso");
        assert_eq!(a.friction, 1.0);
        let feet: Vec<(u32, String)> = a.feet.iter().map(|f| (f.limb, f.body.clone())).collect();
        assert_eq!(feet, (0..n).map(|i| (i, format!("$ Body 4_{i}"))).collect::<Vec<_>>());
    }
}

#[test]
fn claw_has_two_hinges_per_hip_and_four_actions_per_leg() {
    for n in [2, 3, 4, 6, 8, 10] {
        let a = build(&spec(Family::Claw, n));
        let s = &a.scene;
        let mut bodies = vec!["torso".to_string()];
        let mut acts = Vec::new();
        for i in 0..n {
            bodies.extend([format!("Aux 1_{i}"), format!("Aux 2_{i}"), format!("$ Body 4_{i}")]);
            acts.extend([
                format!("torso_Aux 1_{i}"),
                format!("torso_Aux 1_{i}_2"),
                format!("Aux 1_Aux 2_{i}"),
                format!("Aux 2_$ Body 4_{i}"),
            ]);
        }
        assert_eq!(body_names(s), bodies);
        assert_eq!(actuator_names(s), acts, "action dim 4n");
        assert!(s.actuators.iter().all(|x| x.gear[0] == 500.0));
        assert!(close(total_mass(s), 10.0 + 3.0 * f64::from(n), 1e-12));
        // Both hip hinges sit on Aux 1_i: yaw (vertical) first, then pitch (horizontal).
        let hip = &s.bodies[s.body_index("Aux 1_0").unwrap()];
        assert_eq!(hip.joints.len(), 2);
        let world_axis = |k: usize| math::quat_rotate(hip.quat, hip.joints[k].axis);
        assert!(vec_close(world_axis(0), [0.0, 0.0, 1.0], 1e-12));
        assert!(close(world_axis(1)[2], 0.0, 1e-12));
        assert_eq!(a.feet.len(), n as usize);
    }
}

#[test]
fn centipede_order_follows_the_original_config() {
    for n in [2, 3, 5, 7, 8, 9] {
        let a = build(&spec(Family::Centipede, n));
        let s = &a.scene;
        let (mut bodies, mut acts) = (Vec::new(), Vec::new());
        for j in 0..n {
            bodies.extend([
                format!("torso_{j}"),
                format!("Aux 1_{j}"),
                format!("$ Body 4_{j}"),
                format!("Aux 2_{j}"),
                format!("$ Body 5_{j}"),
            ]);
            acts.extend([
                format!("torso_{j}_Aux 1_{j}"),
                format!("Aux 1_$ Body 4_{j}"),
                format!("torso_{j}_Aux 2_{j}"),
                format!("Aux 2_$ Body 5_{j}"),
            ]);
            if j + 1 < n {
                acts.push(format!("torso_{j}_torso_{}", j + 1));
            }
        }
        assert_eq!(body_names(s), bodies);
        assert_eq!(actuator_names(s), acts, "action dim 5n - 1");
        assert_eq!(s.actuators.len() as u32, 5 * n - 1);
        for x in &s.actuators {
            let want = if x.name.contains("_torso_") { 300.0 } else { 350.0 };
            assert_eq!(x.gear[0], want, "{}", x.name);
        }
        assert!(close(total_mass(s), 14.0 * f64::from(n), 1e-12));
        assert_eq!(a.root, "torso_0");
        // Feet: all side-4 (left) then all side-5 (right).
        let feet: Vec<(u32, String)> = a.feet.iter().map(|f| (f.limb, f.body.clone())).collect();
        let mut want: Vec<(u32, String)> = (0..n).map(|j| (j, format!("$ Body 4_{j}"))).collect();
        want.extend((0..n).map(|j| (n + j, format!("$ Body 5_{j}"))));
        assert_eq!(feet, want);
        // Torsos line up along +x, 0.5 apart; the left leg is on +y.
        let poses = mujoco_fk(s, &vec![0.0; hinge_count(s)]);
        let mids: Vec<f64> = s.joints().filter(|(_, j)| j.kind == JointType::Hinge).map(|(_, j)| j.ref_).collect();
        let poses_mid = mujoco_fk(s, &mids);
        for j in 0..n {
            let t = s.body_index(&format!("torso_{j}")).unwrap();
            assert!(close(poses_mid[t].0[0], 0.5 * f64::from(j), 1e-12));
            assert!(close(poses_mid[t].0[1], 0.0, 1e-12));
            let left = s.body_index(&format!("Aux 1_{j}")).unwrap();
            assert!(poses_mid[left].0[1] > 0.3);
        }
        assert_eq!(poses.len(), s.bodies.len());
    }
}

#[test]
fn worm_is_a_chain_of_torsos() {
    for n in [2, 3, 4, 7, 8, 16] {
        let a = build(&spec(Family::Worm, n));
        let s = &a.scene;
        assert_eq!(body_names(s), (0..n).map(|j| format!("torso_{j}")).collect::<Vec<_>>());
        assert_eq!(actuator_names(s), (0..n - 1).map(|j| format!("torso_{j}_torso_{}", j + 1)).collect::<Vec<_>>());
        assert!(s.actuators.iter().all(|x| x.gear[0] == 3000.0));
        assert!(close(total_mass(s), 10.0 * f64::from(n), 1e-12));
        assert!(a.feet.is_empty());
        for j in 1..n as usize {
            assert_eq!(s.bodies[j + 1].parent, j, "torso_j+1 hangs off torso_j");
            assert!(vec_close(s.bodies[j + 1].pos, [0.5, 0.0, 0.0], 1e-12));
        }
    }
}

#[test]
fn root_heights_match_the_brax_default_pose() {
    // Facts, derived default poses: torso centre z.
    for (family, z) in [(Family::Ant, 0.5133), (Family::Claw, 0.4897), (Family::Centipede, 0.5133), (Family::Worm, 0.25)] {
        for n in [2, 3, 4, 6, 8] {
            let a = build(&spec(family, n));
            let root = &a.scene.bodies[1];
            assert!(close(root.pos[2], z, 1e-3), "{family:?} {n}: {}", root.pos[2]);
            assert!(close(root.pos[0], 0.0, 0.0) && close(root.pos[1], 0.0, 0.0));
            assert_eq!(root.joints.len(), 1);
            assert_eq!(root.joints[0].kind, JointType::Free);
            assert_eq!(root.joints[0].name, "root");
            // The lowest point of every geom at qpos0 is at z >= 0, and one touches 0.
            let poses = mujoco_fk(&a.scene, &qpos0_hinges(&a.scene));
            let mut lowest = f64::INFINITY;
            for (bi, g) in a.scene.geoms() {
                let (c, q) = math::frame_mul(poses[bi].0, poses[bi].1, g.pos, g.quat);
                let reach = if g.kind == GeomType::Capsule { math::quat_rotate(q, [0.0, 0.0, g.size[1]])[2].abs() } else { 0.0 };
                lowest = lowest.min(c[2] - reach - g.size[0]);
            }
            assert!(close(lowest, 0.0, 1e-12), "{family:?} {n}: lowest {lowest}");
        }
    }
}

fn qpos0_hinges(scene: &Scene) -> Vec<f64> {
    scene.joints().filter(|(_, j)| j.kind == JointType::Hinge).map(|(_, j)| j.ref_).collect()
}

#[test]
fn feet_sit_where_the_facts_place_them() {
    // Ant: foot body centre at radius 0.625 from the torso axis, z 0.297. Claw: radius 0.570.
    for (family, radius, z) in [(Family::Ant, 0.625, Some(0.297)), (Family::Claw, 0.570, None)] {
        for n in [2, 3, 5] {
            let a = build(&spec(family, n));
            let poses = mujoco_fk(&a.scene, &qpos0_hinges(&a.scene));
            for (i, foot) in a.feet.iter().enumerate() {
                let p = poses[a.scene.body_index(&foot.body).unwrap()].0;
                assert!(close(p[0].hypot(p[1]), radius, 1e-3), "{family:?} {n} {}: {p:?}", foot.body);
                if let Some(z) = z {
                    assert!(close(p[2], z, 1e-3), "{p:?}");
                }
                let theta = 2.0 * PI * i as f64 / f64::from(n);
                let bearing = p[1].atan2(p[0]);
                assert!(close((bearing - theta + 3.0 * PI).rem_euclid(2.0 * PI) - PI, 0.0, 1e-9), "leg {i} bearing");
            }
        }
    }
}

/// Brax v1 kinematics of ant/claw legs written from the facts (section 1:
/// child = parent · ref · R(a0, q0) · R(a1, q1); anchors at the offsets).
/// One Brax joint: parent offset, child offset, reference rotation, (axis, angle) per DOF.
type BraxJoint = (Vec3, Vec3, Quat, Vec<(Vec3, f64)>);

fn brax_leg(torso: Vec3, theta_deg: f64, joints: &[BraxJoint]) -> Vec<(Vec3, Quat)> {
    let mut out = Vec::new();
    let (mut pos, mut rot) = (torso, [1.0, 0.0, 0.0, 0.0]);
    for (k, (off_p, off_c, reference, dofs)) in joints.iter().enumerate() {
        let reference = if k == 0 { math::mul_quat(rz(theta_deg), *reference) } else { *reference };
        let local = dofs.iter().fold(reference, |q, (axis, angle)| math::mul_quat(q, math::axis_angle(*axis, *angle)));
        let local_pos = math::sub(*off_p, math::quat_rotate(local, *off_c));
        pos = math::add(pos, math::quat_rotate(rot, local_pos));
        rot = math::mul_quat(rot, local);
        out.push((pos, rot));
    }
    out
}

#[test]
fn mujoco_kinematics_equal_brax_kinematics_at_any_joint_angle() {
    let z = [0.0, 0.0, 1.0];
    let y = [0.0, 1.0, 0.0];
    for (family, n) in [(Family::Ant, 3), (Family::Ant, 5), (Family::Claw, 2), (Family::Claw, 4)] {
        let a = build(&spec(family, n));
        let s = &a.scene;
        let hinges: Vec<&mxt_compiler::scene::Joint> = s.joints().filter(|(_, j)| j.kind == JointType::Hinge).map(|(_, j)| j).collect();
        for trial in 0..5 {
            let u = unit_samples(hinges.len(), trial * 31 + u64::from(n));
            let q: Vec<f64> = hinges.iter().zip(&u).map(|(j, u)| j.range[0] + u * (j.range[1] - j.range[0])).collect();
            let mj = mujoco_fk(s, &q);
            let torso = mj[1].0;
            let per_leg = hinges.len() / n as usize;
            for i in 0..n as usize {
                let qi = &q[i * per_leg..(i + 1) * per_leg];
                let theta = 360.0 * i as f64 / f64::from(n);
                let chain = match family {
                    Family::Ant => vec![
                        ([0.30142136, 0.0, 0.0], [0.0; 3], [1.0, 0.0, 0.0, 0.0], vec![(z, qi[0])]),
                        ([0.14142136, 0.0, 0.0], [-0.28284271, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], vec![(y, qi[1])]),
                    ],
                    _ => vec![
                        ([0.28, 0.0, 0.0], [0.0; 3], [1.0, 0.0, 0.0, 0.0], vec![(z, qi[0]), (y, qi[1])]),
                        ([0.12, 0.0, 0.0], [-0.12, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], vec![(y, qi[2])]),
                        ([0.12, 0.0, 0.0], [-0.12, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], vec![(y, qi[3])]),
                    ],
                };
                // Brax writes the hip's parent offset in the torso frame: (d cos θ, d sin θ, 0).
                let mut chain = chain;
                chain[0].0 = math::quat_rotate(rz(theta), chain[0].0);
                let brax = brax_leg(torso, theta, &chain);
                for (k, (bp, bq)) in brax.iter().enumerate() {
                    let (mp, mq) = mj[1 + 1 + i * chain.len() + k];
                    assert!(vec_close(*bp, mp, 1e-9), "{family:?} leg {i} seg {k}: {bp:?} vs {mp:?}");
                    assert!(quat_close(*bq, mq), "{family:?} leg {i} seg {k}: {bq:?} vs {mq:?}");
                }
            }
        }
    }
}

#[test]
fn joint_ranges_defaults_and_physics_parameters() {
    let deg = |d: f64| d.to_radians();
    type Range<'a> = (&'a str, f64, f64);
    let cases: [(Family, &[Range]); 4] = [
        (Family::Ant, &[("torso_Aux 1_1", -30.0, 30.0), ("Aux 1_$ Body 4_1", 30.0, 70.0)]),
        (
            Family::Claw,
            &[
                ("torso_Aux 1_1", -30.0, 30.0),
                ("torso_Aux 1_1_2", -30.0, 30.0),
                ("Aux 1_Aux 2_1", 10.0, 80.0),
                ("Aux 2_$ Body 4_1", 30.0, 60.0),
            ],
        ),
        (Family::Centipede, &[("torso_1_Aux 2_1", -30.0, 30.0), ("Aux 2_$ Body 5_1", 30.0, 70.0), ("torso_0_torso_1", -60.0, 60.0)]),
        (Family::Worm, &[("torso_1_torso_2", -60.0, 60.0)]),
    ];
    for (family, joints) in cases {
        let a = build(&spec(family, 3));
        for &(name, lo, hi) in joints {
            let (_, j) = a.scene.joints().find(|(_, j)| j.name == name).unwrap_or_else(|| panic!("no joint {name}"));
            assert!(j.limited);
            assert!(close(j.range[0], deg(lo), 1e-12) && close(j.range[1], deg(hi), 1e-12), "{name}: {:?}", j.range);
            assert!(close(j.ref_, deg(0.5 * (lo + hi)), 1e-12), "{name}: default angle is mid-range");
        }
        for (_, j) in a.scene.joints().filter(|(_, j)| j.kind == JointType::Hinge) {
            // The worm's damping is 0.1 x its strength (docs/physics.md).
            let damping = if family == Family::Worm { 300.0 } else { 35.0 };
            assert_eq!((j.damping, j.armature, j.stiffness, j.frictionloss), (damping, 1.0, 0.0, 0.0), "{}", j.name);
        }
        assert_eq!(a.scene.joints().filter(|(_, j)| j.kind == JointType::Free).count(), 1);
        assert_eq!(hinge_count(&a.scene), a.scene.actuators.len());
        for x in &a.scene.actuators {
            assert!(x.ctrllimited && x.ctrlrange == [-1.0, 1.0]);
        }
        for (_, g) in a.scene.geoms() {
            assert_eq!((g.contype, g.conaffinity, g.condim), (1, 2, 3));
            assert_eq!(g.friction, [1.0, 0.005, 0.0001]);
        }
        // Depth-first pre-order: every body's subtree is contiguous after it.
        let s = &a.scene;
        for i in 2..s.bodies.len() {
            let p = s.bodies[i].parent;
            assert!(p < i);
            for k in p + 1..i {
                let mut anc = k;
                while anc > p {
                    anc = s.bodies[anc].parent;
                }
                assert_eq!(anc, p, "body {k} between {p} and its child {i} must descend from {p}");
            }
        }
    }
}

#[test]
fn missing_parts_remove_segments_joints_and_feet() {
    // Ant leg 1 loses its shin.
    let mut s = spec(Family::Ant, 4);
    s.missing = vec![Missing::Shin { leg: 1 }];
    let a = build(&s);
    assert!(a.scene.body_index("$ Body 4_1").is_none() && a.scene.body_index("Aux 1_1").is_some());
    assert_eq!(a.scene.actuators.len(), 7);
    assert!(!actuator_names(&a.scene).contains(&"Aux 1_$ Body 4_1"));
    assert!(close(total_mass(&a.scene), 10.0 + 8.0 - 1.0, 1e-12));
    assert_eq!(a.feet.iter().map(|f| f.limb).collect::<Vec<_>>(), vec![0, 2, 3]);

    // Claw leg 0 loses its distal segment and joint.
    let mut s = spec(Family::Claw, 3);
    s.missing = vec![Missing::Shin { leg: 0 }];
    let a = build(&s);
    assert!(a.scene.body_index("$ Body 4_0").is_none() && a.scene.body_index("Aux 2_0").is_some());
    assert_eq!(a.scene.actuators.len(), 11);
    assert!(close(total_mass(&a.scene), 10.0 + 9.0 - 1.0, 1e-12));
    assert_eq!(a.feet.iter().map(|f| f.limb).collect::<Vec<_>>(), vec![1, 2]);

    // Centipede: torso 1 left shin, torso 0 whole right leg.
    let n = 3;
    let mut s = spec(Family::Centipede, n);
    s.missing = vec![Missing::CentipedeShin { side: Side::Left, torso: 1 }, Missing::CentipedeLeg { side: Side::Right, torso: 0 }];
    let a = build(&s);
    for gone in ["$ Body 4_1", "Aux 2_0", "$ Body 5_0"] {
        assert!(a.scene.body_index(gone).is_none(), "{gone}");
    }
    assert!(a.scene.body_index("Aux 1_1").is_some());
    assert_eq!(a.scene.actuators.len() as u32, 5 * n - 1 - 1 - 2);
    assert!(close(total_mass(&a.scene), 14.0 * f64::from(n) - 3.0, 1e-12));
    let feet: Vec<&str> = a.feet.iter().map(|f| f.body.as_str()).collect();
    assert_eq!(feet, vec!["$ Body 4_0", "$ Body 4_2", "$ Body 5_1", "$ Body 5_2"]);
    assert_eq!(a.feet.iter().map(|f| f.limb).collect::<Vec<_>>(), vec![0, 2, 4, 5]);
    // The removed shin does not change the root height (the other feet still touch the ground).
    assert!(close(a.scene.bodies[1].pos[2], 0.5133, 1e-3));
}

#[test]
fn mass_lists_set_absolute_leg_masses_cyclically() {
    let mut s = spec(Family::Ant, 4);
    s.mass = Some(vec![0.5, 1.0, 3.0]);
    let a = build(&s);
    for (i, m) in [0.5, 1.0, 3.0, 0.5].into_iter().enumerate() {
        assert_eq!(body_mass(&a.scene, &format!("Aux 1_{i}")), m);
        assert_eq!(body_mass(&a.scene, &format!("$ Body 4_{i}")), m);
    }
    assert_eq!(body_mass(&a.scene, "torso"), 10.0);
    assert!(close(total_mass(&a.scene), 10.0 + 2.0 * 5.0, 1e-12));

    // Centipede: the cycle advances left then right, and carries on across torsos.
    let mut s = spec(Family::Centipede, 3);
    s.mass = Some(vec![0.5, 1.0, 3.0, 2.0]);
    let a = build(&s);
    let want = [0.5, 1.0, 3.0, 2.0, 0.5, 1.0];
    for j in 0..3 {
        assert_eq!(body_mass(&a.scene, &format!("Aux 1_{j}")), want[2 * j]);
        assert_eq!(body_mass(&a.scene, &format!("$ Body 4_{j}")), want[2 * j]);
        assert_eq!(body_mass(&a.scene, &format!("Aux 2_{j}")), want[2 * j + 1]);
        assert_eq!(body_mass(&a.scene, &format!("$ Body 5_{j}")), want[2 * j + 1]);
        assert_eq!(body_mass(&a.scene, &format!("torso_{j}")), 10.0);
    }
    // Geometry is unchanged by a mass list.
    assert_eq!(a.scene.bodies[1].pos, build(&spec(Family::Centipede, 3)).scene.bodies[1].pos);
}

/// World anchor of hinge `joint` at qpos0, seen from its parent body.
fn parent_side_anchor(scene: &Scene, child: &str) -> Vec3 {
    let i = scene.body_index(child).unwrap();
    let b = &scene.bodies[i];
    math::add(b.pos, math::quat_rotate(b.quat, b.joints[0].pos))
}

fn capsule(scene: &Scene, body: &str) -> (f64, f64) {
    let g = &scene.bodies[scene.body_index(body).unwrap()].geoms[0];
    assert_eq!(g.kind, GeomType::Capsule);
    (g.size[0], g.size[1])
}

#[test]
fn size_lists_scale_legs_and_recompute_offsets() {
    let mut s = spec(Family::Ant, 4);
    s.size = Some(vec![0.9, 1.0, 1.1]);
    let a = build(&s);
    for (i, f) in [0.9, 1.0, 1.1, 0.9].into_iter().enumerate() {
        let theta = 2.0 * PI * i as f64 / 4.0;
        let hip = parent_side_anchor(&a.scene, &format!("Aux 1_{i}"));
        let d = f * L1 / 2.0 + 0.08 * f;
        assert!(vec_close(hip, [d * theta.cos(), d * theta.sin(), 0.0], 1e-7), "leg {i}: {hip:?}");
        // The knee anchor, in the thigh frame, is at s (L1/2 - 0.08).
        let knee = parent_side_anchor(&a.scene, &format!("$ Body 4_{i}"));
        assert!(vec_close(knee, [f * (L1 / 2.0 - 0.08), 0.0, 0.0], 1e-7), "{knee:?}");
        let shin = &a.scene.bodies[a.scene.body_index(&format!("$ Body 4_{i}")).unwrap()];
        assert!(vec_close(shin.joints[0].pos, [-f * (L2 / 2.0 - 0.08), 0.0, 0.0], 1e-7));
        let (r, half) = capsule(&a.scene, &format!("Aux 1_{i}"));
        assert!(close(r, 0.08 * f, 1e-12) && close(half, f * (L1 / 2.0 - 0.08), 1e-12));
        let (r, half) = capsule(&a.scene, &format!("$ Body 4_{i}"));
        assert!(close(r, 0.08 * f, 1e-12) && close(half, f * (L2 / 2.0 - 0.08), 1e-12));
    }
    assert!(close(total_mass(&a.scene), 18.0, 1e-12), "size does not rescale mass");

    // Claw: the hip offset keeps an unscaled 0.08.
    let mut s = spec(Family::Claw, 2);
    s.size = Some(vec![1.1, 0.8]);
    let a = build(&s);
    for (i, f) in [1.1, 0.8].into_iter().enumerate() {
        let hip = parent_side_anchor(&a.scene, &format!("Aux 1_{i}"));
        assert!(close(hip[0].hypot(hip[1]), 0.2 * f + 0.08, 1e-12), "{hip:?}");
        let inner = parent_side_anchor(&a.scene, &format!("Aux 2_{i}"));
        assert!(vec_close(inner, [0.12 * f, 0.0, 0.0], 1e-12));
        let b = &a.scene.bodies[a.scene.body_index(&format!("$ Body 4_{i}")).unwrap()];
        assert!(vec_close(b.joints[0].pos, [-0.12 * f, 0.0, 0.0], 1e-12));
        assert_eq!(capsule(&a.scene, &format!("Aux 2_{i}")).0, 0.08 * f);
    }
    assert!(close(total_mass(&a.scene), 16.0, 1e-12));

    // Centipede: left then right, across torsos; torso joints are not scaled.
    let mut s = spec(Family::Centipede, 2);
    s.size = Some(vec![0.9, 1.0, 1.1]);
    let a = build(&s);
    for (body, f) in [("Aux 1_0", 0.9), ("Aux 2_0", 1.0), ("Aux 1_1", 1.1), ("Aux 2_1", 0.9)] {
        let hip = parent_side_anchor(&a.scene, body);
        assert!(close(hip[1].abs(), f * (L1 / 2.0 + 0.08), 1e-7) && close(hip[0], 0.0, 1e-12), "{body}: {hip:?}");
    }
    assert!(vec_close(a.scene.bodies[a.scene.body_index("torso_1").unwrap()].pos, [0.5, 0.0, 0.0], 1e-12));
    // A smaller or larger leg changes how high the torso stands.
    let big = build(&MorphSpec { size: Some(vec![1.5]), ..spec(Family::Ant, 3) });
    assert!(close(big.scene.bodies[1].pos[2], 1.5 * 0.51334, 1e-3), "{}", big.scene.bodies[1].pos[2]);
}

fn data_error(e: Error) -> (String, String, String) {
    match e {
        Error::Data { file, field, message } => (file, field, message),
        other => panic!("expected a Data error, got {other}"),
    }
}

fn ant_text() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/blueprints/ant.toml")).unwrap()
}

#[test]
fn malformed_blueprints_name_the_file_and_field() {
    let text = ant_text();
    let s = spec(Family::Ant, 4);
    let check = |edited: String, field: &str, says: &str| {
        let e = build_agent_from(&s, &edited, "bad.toml").expect_err(field);
        let (file, got, message) = data_error(e);
        assert_eq!(file, "bad.toml");
        assert_eq!(got, field, "{message}");
        assert!(message.contains(says), "{field}: {message}");
    };
    check(text.replacen("radius = 0.25 ", "", 1), "torso.radius", "missing field");
    check(text.replacen("radius = 0.25", "radius = -0.25", 1), "torso.radius", "positive");
    // The second segment's radius (the shin).
    let second = text.rfind("radius = 0.08").unwrap();
    let mut edited = text.clone();
    edited.replace_range(second..second + "radius = 0.08".len(), "radius = -0.08");
    check(edited, "leg[0].segment[1].radius", "positive");
    check(text.replacen("strength = 350.0", "strength = 350.0\ncolour = 1", 1), "leg[0].segment[0].joint.colour", "unknown field");
    check(text.replacen("mass = 1.0", "mass = \"heavy\"", 1), "leg[0].segment[0].mass", "invalid type");
    check(text.replacen("[[-30.0, 30.0]]", "[[-30.0, 30.0, 1.0]]", 1), "leg[0].segment[0].joint.angle_limits[0]", "2 numbers");
    check(text.replacen("[[30.0, 70.0]]", "[[70.0, 30.0]]", 1), "leg[0].segment[1].joint.angle_limits[0]", "below");
    check(text.replacen("[[30.0, 70.0]]", "[]", 1), "leg[0].segment[1].joint.angle_limits", "1 to 3");
    check(text.replacen("length = 0.7256854176521301", "length = 0.1", 1), "leg[0].segment[1].length", "diameter");
    check(text.replacen("condim = 3", "condim = 2", 1), "contact.condim", "1, 3, 4, 6");
    check(text.replacen("friction = [1.0, 0.005, 0.0001]", "friction = [1.0]", 1), "contact.friction", "3 numbers");
    check(text.replacen("n_max = 64", "n_max = 1", 1), "n_max", "below n_min");
    check(text.replacen("layout = \"radial\"", "layout = \"spiral\"", 1), "layout", "unknown variant");
    check(text.replacen("body = \"Aux 1_{i}\"", "body = \"Aux 1_{k}\"", 1), "leg[0].segment[0].body", "placeholder {k}");
    check(text.replacen("body = \"Aux 1_{i}\"", "body = \"Aux 1\"", 1), "leg[0].segment[0].body", "produced twice");
    check(text.replacen("family = \"ant\"", "family = \"claw\"", 1), "family", "asked for 'ant'");
    check(text.replacen("[[leg]]\n", "[[leg]]\nangle = 3.0\n", 1), "leg[0].angle", "radial");
    check(text[..text.find("[[leg]]").unwrap()].to_string(), "leg", "exactly one leg template, found 0");
    check(text.replacen("[torso]", "[torso", 1), "torso", "");
}

#[test]
fn n_outside_the_family_range_is_a_data_error() {
    for family in [Family::Ant, Family::Claw, Family::Centipede, Family::Worm] {
        let (file, field, message) = data_error(build_agent(&spec(family, 1)).unwrap_err());
        assert_eq!(file, format!("assets/blueprints/{}.toml", family.keyword()));
        assert_eq!(field, "n_min");
        assert!(message.contains("n = 1"), "{message}");
        let (_, field, _) = data_error(build_agent(&spec(family, 65)).unwrap_err());
        assert_eq!(field, "n_max");
    }
}

#[test]
fn variants_that_do_not_fit_the_morphology_are_rejected() {
    let invalid = |s: MorphSpec, says: &str| match build_agent(&s) {
        Err(Error::Invalid { message, .. }) => assert!(message.contains(says), "{message}"),
        other => panic!("{s:?}: expected Invalid, got {other:?}"),
    };
    invalid(MorphSpec { missing: vec![Missing::Shin { leg: 4 }], ..spec(Family::Ant, 4) }, "legs 0 to 3");
    invalid(MorphSpec { missing: vec![Missing::Shin { leg: 0 }], ..spec(Family::Centipede, 3) }, "only ant and claw");
    invalid(MorphSpec { missing: vec![Missing::CentipedeLeg { side: Side::Left, torso: 0 }], ..spec(Family::Ant, 3) }, "no Left legs");
    invalid(
        MorphSpec { missing: vec![Missing::CentipedeShin { side: Side::Right, torso: 3 }], ..spec(Family::Centipede, 3) },
        "torsos 0 to 2",
    );
    invalid(MorphSpec { missing: vec![Missing::Shin { leg: 1 }, Missing::Shin { leg: 1 }], ..spec(Family::Claw, 3) }, "same leg");
    invalid(MorphSpec { mass: Some(vec![1.0]), ..spec(Family::Worm, 3) }, "no legs");
    invalid(MorphSpec { size: Some(vec![1.0, -0.5]), ..spec(Family::Ant, 3) }, "positive");
    invalid(MorphSpec { mass: Some(vec![]), ..spec(Family::Ant, 3) }, "empty");
}
