use super::*;
use crate::agent::Foot;
use crate::catalogue::parse_env_name;
use crate::scene::Actuator;
use crate::task::{Metric, Sampler, Task};

/// A three-legged test agent: `torso` (free joint) with legs `leg_i` -> `foot_i`.
fn hand_agent(friction: f64) -> Agent {
    let mut scene = Scene::new("hand");
    let mut torso = Body::new("torso", 0);
    torso.pos = [0.0, 0.0, 0.5];
    torso.joints.push(Joint::new("root", JointType::Free));
    let mut g = Geom::new(GeomType::Sphere, [0.25, 0.0, 0.0]);
    g.name = "torso".into();
    torso.geoms.push(g);
    let t = scene.push_body(torso);
    let mut feet = Vec::new();
    for i in 0..3 {
        let a = std::f64::consts::TAU * f64::from(i) / 3.0;
        let mut leg = Body::new(format!("leg_{i}"), t);
        leg.pos = [0.3 * a.cos(), 0.3 * a.sin(), 0.0];
        leg.joints.push(Joint::new(format!("hip_{i}"), JointType::Hinge));
        leg.geoms.push(Geom::new(GeomType::Capsule, [0.08, 0.1, 0.0]));
        let l = scene.push_body(leg);
        let mut foot = Body::new(format!("foot_{i}"), l);
        foot.pos = [0.3 * a.cos(), 0.3 * a.sin(), -0.2];
        foot.joints.push(Joint::new(format!("knee_{i}"), JointType::Hinge));
        foot.geoms.push(Geom::new(GeomType::Capsule, [0.08, 0.1, 0.0]));
        scene.push_body(foot);
        scene.actuators.push(Actuator::motor(format!("hip_{i}"), format!("hip_{i}"), 100.0));
        scene.actuators.push(Actuator::motor(format!("knee_{i}"), format!("knee_{i}"), 100.0));
        feet.push(Foot { limb: i, body: format!("foot_{i}") });
    }
    Agent { scene, root: "torso".into(), feet, friction }
}

fn spec(name: &str) -> EnvSpec {
    parse_env_name(name).unwrap()
}

fn compose(agent: &Agent, name: &str) -> (Scene, Task) {
    let scene = compose_env(agent, &spec(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    let task = scene.task.clone().unwrap();
    (scene, task)
}

/// Names of the bodies after the agent's.
fn added(scene: &Scene, agent: &Agent) -> Vec<String> {
    scene.bodies[agent.scene.bodies.len()..].iter().map(|b| b.name.clone()).collect()
}

#[test]
fn scene_conventions() {
    let agent = hand_agent(0.6);
    let (scene, task) = compose(&agent, "ant_push_3");
    assert_eq!(scene.model, "ant_push_3");
    assert_eq!(scene.option.timestep, TIMESTEP);
    assert_eq!(scene.option.gravity, [0.0, 0.0, -9.8]);
    assert_eq!(scene.option.integrator, crate::scene::Integrator::Euler);
    // The agent is unchanged except its geoms' contact bits and friction.
    assert_eq!(scene.bodies.len(), agent.scene.bodies.len() + 2);
    assert_eq!(scene.actuators, agent.scene.actuators);
    for (a, b) in agent.scene.bodies.iter().zip(&scene.bodies).skip(1) {
        assert_eq!((&a.name, a.pos, a.parent, &a.joints), (&b.name, b.pos, b.parent, &b.joints));
        for g in &b.geoms {
            assert_eq!((g.contype, g.conaffinity, g.friction[0]), (1, 2, 0.6));
        }
    }
    let ground = &scene.bodies[0].geoms[0];
    assert_eq!((ground.name.as_str(), ground.kind, ground.contype, ground.conaffinity), ("ground", GeomType::Plane, 2, 1));
    assert_eq!(ground.friction, [0.6, 0.005, 0.0001]);
    // Push: the box first, then the target (the original's component order).
    assert_eq!(added(&scene, &agent), ["Box", "Target"]);
    let bx = &scene.bodies[scene.body_index("Box").unwrap()];
    assert!(!bx.mocap);
    assert_eq!((bx.joints[0].name.as_str(), bx.joints[0].kind), ("Box_root", JointType::Free));
    let g = &bx.geoms[0];
    assert_eq!((g.kind, g.size, g.mass, g.contype, g.conaffinity), (GeomType::Box, [1.0, 1.0, 0.75], Some(1.0), 3, 3));
    assert_eq!(bx.pos, [4.0, 0.0, 0.75]);
    let target = &scene.bodies[scene.body_index("Target").unwrap()];
    assert!(target.mocap && target.joints.is_empty() && target.parent == 0);
    let g = &target.geoms[0];
    assert_eq!((g.kind, g.size[0], g.contype, g.conaffinity), (GeomType::Sphere, 1.0, 0, 0));
    assert!((target.pos[0] - 8.0).abs() < 1e-12 && target.pos[1].abs() < 1e-12 && target.pos[2] == 0.0);
    // The task.
    assert_eq!((task.family.as_str(), task.root.as_str(), task.success_bonus), ("push", "torso", 20.0));
    assert_eq!((task.episode_length, task.frame_skip), (1000, 10));
    assert_eq!(task.objects.len(), 1);
    assert_eq!(task.objects[0].body, "Box");
    assert!(matches!(task.objects[0].sampler, Sampler::Annulus { r_min, r_max, z } if (r_min, r_max, z) == (3.5, 4.5, 0.75)));
    assert_eq!(task.goals.len(), 1);
    let goal = &task.goals[0];
    assert_eq!((goal.body.as_str(), goal.targets.as_slice(), goal.metric), ("Target", &["Box".to_string()][..], Metric::Xy));
    match &goal.sampler {
        Some(Sampler::Sector { r_min, r_max, t_min, t_max, reference, z }) => {
            assert_eq!((*r_min, *r_max, reference.as_str(), *z), (7.5, 8.5, "Box", 0.0));
            assert!((t_max - 1.0 / 15.0).abs() < 1e-15 && (t_min + 1.0 / 15.0).abs() < 1e-15);
        }
        other => panic!("{other:?}"),
    }
    let scales: Vec<(crate::task::RewardKind, f64)> = task.reward.iter().map(|r| (r.kind, r.scale)).collect();
    use crate::task::RewardKind::*;
    assert_eq!(scales, [(DistanceXy, 0.0), (Moving, 0.005), (Fraction, 0.005), (Moving, 0.15)]);
    assert_eq!((task.reward[1].a.as_slice(), task.reward[1].b.as_str()), (&["torso".to_string()][..], "Box"));
    assert_eq!((task.reward[3].a.as_slice(), task.reward[3].b.as_str()), (&["Box".to_string()][..], "Target"));
}

#[test]
fn reach_targets_every_foot() {
    let agent = hand_agent(1.0);
    let (scene, task) = compose(&agent, "ant_reach_3");
    assert_eq!(added(&scene, &agent), ["Ball"]);
    let ball = &scene.bodies[scene.body_index("Ball").unwrap()];
    assert!(ball.mocap);
    assert_eq!((ball.geoms[0].size[0], ball.geoms[0].mass, ball.geoms[0].contype, ball.geoms[0].conaffinity), (0.1, Some(1.0), 0, 0));
    assert_eq!(ball.pos, [8.75, 0.0, 0.0]);
    let g = &task.goals[0];
    assert_eq!(g.targets, ["foot_0", "foot_1", "foot_2"]);
    assert_eq!((g.d_min, g.d_max), (0.1, 8.75));
    assert!(matches!(g.sampler, Some(Sampler::Annulus { r_min, r_max, z }) if (r_min, r_max, z) == (7.5, 10.0, 0.0)));
    assert_eq!(task.reward.len(), 1);
    assert_eq!(
        (task.reward[0].kind, task.reward[0].a.clone(), task.reward[0].b.as_str()),
        (crate::task::RewardKind::Nearest, g.targets.clone(), "Ball")
    );
    assert!(task.objects.is_empty());
}

/// Fidelity (docs/fidelity.md): centipede_reach's goals lie around the paper's d_max 3.0, not at the
/// released code's 5.0-6.0, which stays centipede_reach_hard's (d_max 5.5); the two annuli do not
/// overlap, so centipede_reach_hard is a task the in-distribution data never shows.
#[test]
fn centipede_reach_is_nearer_than_reach_hard() {
    let annulus = |name: &str| {
        let s = compile_env(name).unwrap();
        let g = s.task.as_ref().unwrap().goals[0].clone();
        let Some(Sampler::Annulus { r_min, r_max, z }) = g.sampler else { panic!("{name}: {:?}", g.sampler) };
        assert_eq!(z, 0.0);
        assert_eq!(s.bodies[s.body_index("Ball").unwrap()].pos, [0.5 * (r_min + r_max), 0.0, 0.0], "{name}");
        (r_min, r_max, g.d_min, g.d_max)
    };
    assert_eq!(annulus("centipede_reach_3"), (2.5, 3.5, 0.1, 3.0));
    assert_eq!(annulus("centipede_reach_7_b_4_2"), (2.5, 3.5, 0.1, 3.0));
    assert_eq!(annulus("centipede_reach_hard_3"), (5.0, 6.0, 0.1, 5.5));
    let (reach, hard) = (annulus("centipede_reach_5"), annulus("centipede_reach_hard_5"));
    assert!(hard.0 > reach.1, "reach_hard's nearest goal must lie beyond reach's farthest");
}

/// Fidelity decisions kept against the released code (docs/fidelity.md): centipede_push succeeds
/// at the paper's d_min 1.5 (the code: 1.0), claw_reach_handsup keeps the code's ball annulus with
/// the paper's d_max 1.4.
#[test]
fn kept_paper_thresholds() {
    let s = compile_env("centipede_push_4").unwrap();
    let t = s.task.as_ref().unwrap();
    assert_eq!((t.goals[0].d_min, t.goals[0].d_max, t.success_bonus), (1.5, 3.75, 20.0));
    assert_eq!(s.bodies[s.body_index("Target").unwrap()].geoms[0].size[0], 1.0);
    let s = compile_env("claw_reach_handsup_4").unwrap();
    let t = s.task.as_ref().unwrap();
    assert!(matches!(t.goals[0].sampler, Some(Sampler::Annulus { r_min, r_max, .. }) if (r_min, r_max) == (1.25, 1.75)));
    assert_eq!((t.goals[0].d_max, t.goals[1].d_max), (1.4, 0.625));
}

#[test]
fn touch_ball_is_a_free_object_and_the_root_is_the_target() {
    let agent = hand_agent(1.0);
    let (scene, task) = compose(&agent, "ant_touch_3");
    let ball = &scene.bodies[scene.body_index("Ball").unwrap()];
    assert!(!ball.mocap);
    assert_eq!(ball.joints[0].name, "Ball_root");
    let g = &ball.geoms[0];
    assert_eq!((g.size[0], g.mass, g.contype, g.conaffinity), (0.25, Some(100.0), 3, 3));
    assert_eq!(ball.pos, [3.5, 0.0, 0.25]);
    assert_eq!(task.goals[0].targets, ["torso"]);
    assert_eq!(task.goals[0].sampler, None);
    assert_eq!(task.objects[0].body, "Ball");
    assert_eq!((task.goals[0].d_min, task.goals[0].d_max), (0.5, 3.5));
    // The unimal variant of touch: threshold 0.35, same scene.
    let unimal = EnvSpec { name: "unimal_touch_x".into(), morphology: Morphology::Unimal { id: "5506-0".into() }, task: "touch".into() };
    let s = compose_env(&agent, &unimal).unwrap();
    assert_eq!(s.task.as_ref().unwrap().goals[0].d_min, 0.35);
}

#[test]
fn hands_up_tasks_raise_limbs() {
    let agent = hand_agent(1.0);
    let (scene, task) = compose(&agent, "ant_reach_handsup_3");
    assert_eq!(added(&scene, &agent), ["Ball", "Z_Target"]);
    assert_eq!(task.goals[0].targets, ["foot_1", "foot_2"]);
    assert_eq!((task.goals[1].body.as_str(), task.goals[1].metric), ("Z_Target", Metric::Z));
    assert_eq!(task.goals[1].targets, ["foot_0"]);
    assert!(matches!(task.goals[1].sampler, Some(Sampler::UniformZ { z_min, z_max }) if (z_min, z_max) == (0.5, 0.6)));
    assert_eq!(scene.bodies[scene.body_index("Z_Target").unwrap()].pos, [0.0, 0.0, 0.55]);
    assert_eq!(task.reward[1].a, ["foot_0"]);

    let (scene, task) = compose(&agent, "ant_reach2_handsup_3");
    assert_eq!(added(&scene, &agent), ["Ball_1", "Ball_2", "Z_Target"]);
    let bodies: Vec<&str> = task.goals.iter().map(|g| g.body.as_str()).collect();
    assert_eq!(bodies, ["Ball_1", "Ball_2", "Z_Target"]);
    assert_eq!(task.goals[1].targets, ["foot_1", "foot_2"]);
    assert_eq!((task.goals[0].d_max, task.goals[1].d_max, task.goals[2].d_max), (1.4, 1.4, 0.625));

    let (scene, task) = compose(&agent, "ant_reach_handsup2_3");
    assert_eq!(added(&scene, &agent), ["Ball", "Z_Target_1", "Z_Target_2"]);
    assert_eq!(task.goals[0].targets, ["foot_1"]);
    assert_eq!(task.goals[1].targets, ["foot_0"]);
    assert_eq!(task.goals[2].targets, ["foot_2"]);
    // Distinct colours for distinct markers.
    let rgba: Vec<[f64; 4]> =
        ["Ball", "Z_Target_1", "Z_Target_2"].iter().map(|n| scene.bodies[scene.body_index(n).unwrap()].geoms[0].rgba).collect();
    assert!(rgba[0] != rgba[1] && rgba[1] != rgba[2] && rgba[0] != rgba[2]);
}

#[test]
fn bad_agents_are_errors() {
    let mut agent = hand_agent(1.0);
    agent.feet.retain(|f| f.limb != 0);
    let err = compose_env(&agent, &spec("ant_reach_handsup_3")).unwrap_err().to_string();
    assert!(err.contains("limb 0"), "{err}");

    let mut agent = hand_agent(1.0);
    agent.scene.bodies[0].geoms.push(Geom::new(GeomType::Plane, [1.0, 1.0, 1.0]));
    let err = compose_env(&agent, &spec("ant_reach_3")).unwrap_err().to_string();
    assert!(err.contains("world body"), "{err}");

    let mut agent = hand_agent(1.0);
    agent.scene.bodies[3].name = "Ball".into();
    agent.feet[0].body = "Ball".into();
    let err = compose_env(&agent, &spec("ant_reach_3")).unwrap_err().to_string();
    assert!(err.contains("'Ball'"), "{err}");

    let agent = hand_agent(1.0);
    let worm = EnvSpec { name: "x".into(), morphology: spec("worm_touch_3").morphology, task: "reach".into() };
    let err = compose_env(&agent, &worm).unwrap_err().to_string();
    assert!(err.contains("no variant for worm"), "{err}");
}

#[test]
fn catalogue_envs_per_family() {
    // Real agents from the blueprints: the targets are the blueprint's feet.
    let s = compile_env("ant_reach_4_b_2").unwrap();
    let t = s.task.as_ref().unwrap();
    assert_eq!(t.goals[0].targets, ["$ Body 4_0", "$ Body 4_1", "$ Body 4_3"]);
    let s = compile_env("centipede_touch_4").unwrap();
    let t = s.task.as_ref().unwrap();
    assert_eq!((t.root.as_str(), t.goals[0].targets.as_slice()), ("torso_0", &["torso_0".to_string()][..]));
    assert!(matches!(t.objects[0].sampler, Sampler::Annulus { r_min, r_max, .. } if (r_min, r_max) == (9.0, 12.0)));
    let s = compile_env("centipede_reach_hard_3_b_l_0").unwrap();
    let t = s.task.as_ref().unwrap();
    assert_eq!(t.goals[0].targets.len(), 5);
    assert!(!t.goals[0].targets.contains(&"$ Body 4_0".to_string()));
    assert_eq!(t.goals[0].d_max, 5.5);
    let s = compile_env("worm_push_3").unwrap();
    let t = s.task.as_ref().unwrap();
    assert_eq!((t.success_bonus, t.goals[0].d_min, t.reward[3].scale), (25.0, 1.5, 0.2));
    assert_eq!(s.bodies[s.body_index("Target").unwrap()].geoms[0].size[0], 1.5);
    let s = compile_env("claw_reach_handsup_3").unwrap();
    let t = s.task.as_ref().unwrap();
    assert_eq!(t.goals[1].targets, ["$ Body 4_0"]);
    assert_eq!(t.goals[0].targets, ["$ Body 4_1", "$ Body 4_2"]);
    let err = compile_env("unimal_reach_5506-0-2-01-15-36-43").unwrap_err().to_string();
    assert!(err.contains("mxt-unimal"), "{err}");
    assert!(matches!(compile_env("ant_reach_9"), Err(Error::UnknownEnv { .. })));
}
