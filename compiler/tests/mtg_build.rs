//! MTG construction: node and row order, action mapping, goal slots, static
//! features and errors, on hand-built scenes and on catalogue environments.

mod mtg_common;

use mtg_common::*;
use mxt_compiler::catalogue::{Catalogue, Morphology};
use mxt_compiler::compose;
use mxt_compiler::mtg::{build_mtg, LimbClass, Mtg, NodeKind, MTG_VERSION};
use mxt_compiler::scene::{Actuator, Geom, GeomType, Joint, JointType};
use mxt_compiler::task::Metric;
use mxt_compiler::Error;

fn names(m: &Mtg) -> Vec<&str> {
    m.nodes.iter().map(|n| n.name.as_str()).collect()
}

fn row_nodes(m: &Mtg) -> Vec<&str> {
    m.rows.iter().map(|r| m.nodes[r.node].name.as_str()).collect()
}

fn invalid_message(e: Error) -> String {
    match e {
        Error::Invalid { context, message } => format!("{context}: {message}"),
        other => panic!("expected Error::Invalid, got {other}"),
    }
}

#[test]
fn ant_reach_3_rows_follow_body_order_and_actions_follow_rows() {
    let (s, feet) = ant(3, None);
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    assert_eq!(m.version, MTG_VERSION);
    assert_eq!(m.env, "ant_reach_3");
    assert_eq!(names(&m), ["torso", "Aux 1_0", "$ Body 4_0", "Aux 1_1", "$ Body 4_1", "Aux 1_2", "$ Body 4_2", "Ball"]);
    assert_eq!(m.rows.len(), 8);
    assert_eq!(m.action_dim, 6);
    assert_eq!(m.action_rows, [1, 2, 3, 4, 5, 6]);
    assert_eq!(m.action_mask, [0, 1, 1, 1, 1, 1, 1, 0]);
    let v2 = m.layout("mtg_v2_base_m").unwrap();
    assert_eq!((v2.row_count, v2.width, v2.obs_size), (8, 32, 256));
    let v1 = m.layout("mtg_v1_base_m").unwrap();
    assert_eq!(v1.rows, [0, 1, 2, 3, 4, 5, 6], "v1 drops the Ball row");
    assert_eq!(m.layout("amorpheus").unwrap().row_count, 8);
    assert_eq!(m.nodes[7].kind, NodeKind::Goal);
    assert_eq!(m.nodes[7].parent, Some(0));
    assert_eq!(m.nodes[2].parent, Some(1));
    assert_eq!(m.goals.len(), 1);
    assert_eq!(m.goals[0].goal, 7);
    assert_eq!(m.goals[0].targets, [2, 4, 6]);
    for (r, row) in m.rows.iter().enumerate() {
        let expect = if [2, 4, 6, 7].contains(&r) { [1.0, 1.0, 0.0, 0.0, 0.0, 0.0] } else { [0.0; 6] };
        assert_eq!(row.fixed.goal_onehot, expect, "row {r}");
    }
    // Every action's row names the actuator's joint, with MuJoCo's addresses.
    for (a, &r) in m.action_rows.iter().enumerate() {
        assert_eq!(m.rows[r].action, Some(a));
        assert_eq!(m.rows[r].joint.as_deref(), Some(m.nodes[m.rows[r].node].actuators[m.rows[r].dof.unwrap()].joint.as_str()));
        assert_eq!(m.rows[r].qpos_adr, Some(7 + a));
        assert_eq!(m.rows[r].dof_adr, Some(6 + a));
    }
    assert_eq!((m.nq, m.nv, m.nbody), (13, 12, 9));
}

#[test]
fn claw_two_hinge_hip_is_two_rows_of_one_node() {
    let (s, feet) = claw(2);
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    assert_eq!(m.nodes.len(), 8);
    assert_eq!(
        row_nodes(&m),
        ["torso", "Aux 1_0", "Aux 1_0", "Aux 2_0", "$ Body 4_0", "Aux 1_1", "Aux 1_1", "Aux 2_1", "$ Body 4_1", "Ball"]
    );
    assert_eq!(m.action_rows, [1, 2, 3, 4, 5, 6, 7, 8]);
    let hip = &m.nodes[1];
    assert_eq!(hip.rows, [1, 2]);
    assert_eq!(hip.actuators.iter().map(|a| a.action).collect::<Vec<_>>(), [0, 1]);
    assert_eq!(m.rows[1].fixed.dof_index, [1.0, 0.0, 0.0]);
    assert_eq!(m.rows[2].fixed.dof_index, [0.0, 1.0, 0.0]);
    assert_eq!(m.rows[3].fixed.dof_index, [1.0, 0.0, 0.0], "the next body starts counting again");
    assert_eq!((m.rows[1].dof, m.rows[2].dof), (Some(0), Some(1)));
    assert_ne!(m.rows[1].joint, m.rows[2].joint);
    // Rows of one node share the node's morphology columns.
    assert_eq!(m.rows[1].fixed.shape, m.rows[2].fixed.shape);
    assert_eq!(m.layout("mtg_v2_base").unwrap().row_count, 10);
}

#[test]
fn centipede_push_2_v1_drops_the_target_and_keeps_the_box() {
    let (s, _) = centipede(2);
    let m = build_mtg(&with_push(s, "torso_0")).unwrap();
    assert_eq!(
        names(&m),
        [
            "torso_0",
            "Aux 1_0",
            "$ Body 4_0",
            "Aux 2_0",
            "$ Body 5_0",
            "torso_1",
            "Aux 1_1",
            "$ Body 4_1",
            "Aux 2_1",
            "$ Body 5_1",
            "Box",
            "Target"
        ]
    );
    assert_eq!(m.action_dim, 9);
    assert_eq!(m.action_rows, (1..=9).collect::<Vec<_>>());
    assert_eq!(m.nodes[10].kind, NodeKind::Object);
    assert_eq!(m.nodes[11].kind, NodeKind::Goal);
    assert_eq!(m.layout("mtg_v2_base").unwrap().row_count, 12);
    let v1 = m.layout("mtg_v1_base").unwrap();
    assert_eq!(v1.row_count, 11);
    assert!(v1.rows.contains(&10) && !v1.rows.contains(&11));
    assert_eq!(m.goals[0].targets, [10]);
    assert_eq!(m.rows[10].goal_slots, [0]);
    assert_eq!(m.rows[5].goal_slots, Vec::<usize>::new(), "no agent row carries the push goal");
    assert_eq!(m.nodes[5].parent, Some(0), "torso_1 hangs from torso_0");
    assert_eq!(m.nodes[6].parent, Some(5));
}

#[test]
fn height_goal_hangs_from_its_foot_and_uses_slot_one() {
    let m = build_mtg(&ant_handsup(3)).unwrap();
    let z = names(&m).iter().position(|&n| n == "Z_Target").unwrap();
    let foot0 = names(&m).iter().position(|&n| n == "$ Body 4_0").unwrap();
    assert_eq!(m.nodes[z].parent, Some(foot0));
    assert_eq!(m.goals[1].metric, Metric::Z);
    assert_eq!(m.rows[m.nodes[foot0].rows[0]].fixed.goal_onehot, [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
    let foot1 = names(&m).iter().position(|&n| n == "$ Body 4_1").unwrap();
    assert_eq!(m.rows[m.nodes[foot1].rows[0]].fixed.goal_onehot, [1.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    let v1 = m.layout("mtg_v1_base").unwrap();
    assert_eq!(v1.row_count, 7, "both goal rows (Ball, Z_Target) go in v1");
}

#[test]
fn broken_leg_loses_its_shin_row_and_action() {
    let (s, feet) = ant(3, Some(1));
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    assert_eq!(names(&m), ["torso", "Aux 1_0", "$ Body 4_0", "Aux 1_1", "Aux 1_2", "$ Body 4_2", "Ball"]);
    assert_eq!(m.action_rows, [1, 2, 3, 4, 5]);
}

#[test]
fn static_features_follow_the_original_definitions() {
    let (mut s, feet) = ant(2, None);
    // A heavy shin: its mass column is clipped at 100 and its inertia at 10.
    let shin = s.body_index("$ Body 4_1").unwrap();
    let inertial = s.bodies[shin].inertial.as_mut().unwrap();
    inertial.mass = 150.0;
    inertial.diaginertia = [12.0, 3.0, 11.0];
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    let torso = &m.rows[0].fixed;
    assert_eq!(torso.id, [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(torso.shape, [0.25, 0.25, 0.25], "a sphere is (r, r, r)");
    assert_eq!((torso.mass, torso.inertia), (10.0, [1.0, 1.0, 1.0]));
    assert_eq!((torso.gear, torso.range, torso.dof_index), (0.0, [0.0, 0.0], [0.0; 3]));
    let hip = &m.rows[1].fixed;
    assert_eq!(hip.id, [0.0, 1.0, 0.0, 0.0]);
    assert!((hip.gear - 3.5).abs() < 1e-12, "gear 350 x 0.01");
    let [lo, hi] = hip.range;
    assert!((lo - 150.0 / 360.0).abs() < 1e-12 && (hi - 210.0 / 360.0).abs() < 1e-12, "(180 + [-30, 30]) / 360: {lo} {hi}");
    let knee = &m.rows[2].fixed;
    assert_eq!(knee.id, [0.0, 0.0, 1.0, 0.0]);
    assert!((knee.shape[2] - (2.0 * 0.28284271 + 2.0 * 0.08)).abs() < 1e-12, "capsule length is tip to tip");
    let heavy = &m.rows[4].fixed;
    assert_eq!((heavy.mass, heavy.inertia), (100.0, [10.0, 3.0, 10.0]));
    assert_eq!(m.nodes[4].mass, 150.0, "the node keeps the unclipped compiled mass");
    assert_eq!(m.nodes[m.nodes.len() - 1].limb_class, Some(LimbClass::Zeros));
}

#[test]
fn scene_without_task_takes_the_first_body_as_root() {
    let (mut s, _) = ant(2, None);
    marker(&mut s, "Ball", 0.1, [1.0, 0.0, 0.0]);
    // Static scenery (a jointless, non-mocap body that is no goal) is no node.
    let mut wall = mxt_compiler::scene::Body::new("wall", 0);
    wall.geoms = vec![Geom::new(GeomType::Box, [1.0, 0.1, 1.0])];
    s.push_body(wall);
    let m = build_mtg(&s).unwrap();
    assert_eq!(m.task, None);
    assert_eq!(names(&m), ["torso", "Aux 1_0", "$ Body 4_0", "Aux 1_1", "$ Body 4_1", "Ball"]);
    assert!(m.goals.is_empty());
    assert_eq!(m.layout("mtg_v1_base").unwrap().row_count, 6, "no goal slot, nothing to drop");
}

#[test]
fn json_is_deterministic_and_round_trips() {
    let (s, _) = centipede(3);
    let scene = with_push(s, "torso_0");
    let a = build_mtg(&scene).unwrap().to_json();
    let b = build_mtg(&scene.clone()).unwrap().to_json();
    assert_eq!(a, b);
    assert!(a.ends_with("}\n"));
    let back = Mtg::from_json(&a, "test").unwrap();
    assert_eq!(back, build_mtg(&scene).unwrap());
    assert_eq!(back.to_json(), a);
    let future = a.replacen(&format!("\"version\": {MTG_VERSION}"), "\"version\": 99", 1);
    let err = Mtg::from_json(&future, "future.mtg.json").unwrap_err().to_string();
    assert!(err.contains("future.mtg.json") && err.contains("99"), "{err}");
}

#[test]
fn unknown_config_error_lists_the_known_ones() {
    let (s, feet) = ant(2, None);
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    let err = m.layout("mtg_v3").unwrap_err().to_string();
    assert!(err.contains("mtg_v3") && err.contains("mtg_v2_base_m"), "{err}");
    assert_eq!(m.layouts.len(), 18);
}

#[test]
fn bad_scenes_are_errors_that_say_where() {
    let (s, feet) = ant(2, None);
    let base = with_reach(s, &feet, "torso");

    let mut bad = base.clone();
    bad.task.as_mut().unwrap().root = "tors".into();
    assert!(invalid_message(build_mtg(&bad).unwrap_err()).contains("root body 'tors'"));

    let mut bad = base.clone();
    let g = bad.task.as_ref().unwrap().goals[0].clone();
    bad.task.as_mut().unwrap().goals = vec![g.clone(), g.clone(), g.clone(), g];
    assert!(invalid_message(build_mtg(&bad).unwrap_err()).contains("4 goals"));

    let mut bad = base.clone();
    bad.task.as_mut().unwrap().goals[0].targets.push("$ Body 4_9".into());
    let msg = invalid_message(build_mtg(&bad).unwrap_err());
    assert!(msg.contains("task.goals[0]") && msg.contains("$ Body 4_9"), "{msg}");

    let mut bad = base.clone();
    bad.task.as_mut().unwrap().goals[0].body = "Aux 1_0".into();
    assert!(invalid_message(build_mtg(&bad).unwrap_err()).contains("part of the agent"));

    let mut bad = base.clone();
    let shin = bad.body_index("$ Body 4_0").unwrap();
    bad.bodies[shin].joints = vec![Joint::new("knee_ball", JointType::Ball)];
    let msg = invalid_message(build_mtg(&bad).unwrap_err());
    assert!(msg.contains("'$ Body 4_0'") && msg.contains("ball joint 'knee_ball'"), "{msg}");

    let mut bad = base.clone();
    bad.actuators.push(Actuator::motor("second", "torso_Aux 1_0", 1.0));
    let msg = invalid_message(build_mtg(&bad).unwrap_err());
    assert!(msg.contains("actuator 'second'") && msg.contains("already driven"), "{msg}");

    let mut bad = base.clone();
    bad.actuators.push(Actuator::motor("on_root", "torso_root", 1.0));
    let msg = invalid_message(build_mtg(&bad).unwrap_err());
    assert!(msg.contains("actuator 'on_root'") && msg.contains("torso_root"), "{msg}");

    let mut bad = base.clone();
    let thigh = bad.body_index("Aux 1_0").unwrap();
    for k in 0..3 {
        bad.bodies[thigh].joints.push(hinge(&format!("extra{k}"), [1.0, 0.0, 0.0], [-10.0, 10.0], [0.0; 3]));
    }
    assert!(invalid_message(build_mtg(&bad).unwrap_err()).contains("4 hinge/slide joints"));
}

/// Rows per family (facts 7.6): ant 1 + 2n (a missing shin: one less), claw
/// 1 + 4n, centipede 5n (minus missing parts), worm n; plus one row per goal
/// or object node. Every catalogue env's action is rows 1..=nu, as in the original.
#[test]
fn every_procedural_catalogue_env_has_the_original_row_count_and_action_rows() {
    let catalogue = Catalogue::load().unwrap();
    let mut checked = 0;
    for entry in catalogue.entries() {
        let Morphology::Procedural(spec) = &entry.spec.morphology else { continue };
        let name = entry.name();
        let scene = compose::compile_env_in(&catalogue, name).unwrap();
        let m = build_mtg(&scene).unwrap_or_else(|e| panic!("{name}: {e}"));
        let n = spec.n as usize;
        use mxt_compiler::blueprint::{Family, Missing};
        let missing: usize = spec
            .missing
            .iter()
            .map(|p| match p {
                Missing::Shin { .. } | Missing::CentipedeShin { .. } => 1,
                Missing::CentipedeLeg { .. } => 2,
            })
            .sum();
        let agent_rows = match spec.family {
            Family::Ant => 1 + 2 * n,
            Family::Claw => 1 + 4 * n,
            Family::Centipede => 5 * n,
            Family::Worm => n,
        } - missing;
        let extra = m.nodes.iter().filter(|x| x.kind != NodeKind::Agent).count();
        let g = match entry.spec.task.as_str() {
            "reach" | "reach_hard" | "touch" => 1,
            "push" | "reach_handsup" | "reach_hard_handsup" => 2,
            "reach2_handsup" | "reach_handsup2" => 3,
            other => panic!("{name}: task {other} not in the facts' table"),
        };
        assert_eq!(extra, g, "{name}: goal/object nodes");
        assert_eq!(m.rows.len(), agent_rows + g, "{name}");
        assert_eq!(m.action_rows, (1..=m.action_dim).collect::<Vec<_>>(), "{name}");
        assert_eq!(m.action_dim, scene.actuators.len());
        let v1 = m.layout("mtg_v1_base").unwrap().row_count;
        let push = entry.spec.task == "push";
        assert_eq!(v1, m.rows.len() - if push { 1 } else { g }, "{name}: v1 drops the goal rows, push keeps its Box");
        checked += 1;
    }
    assert!(checked >= 573, "only {checked} procedural envs");
}

/// Bodies without a name (as in Gymnasium's Ant) get `PARENT/K` labels,
/// stable and unique, as node names; a tendon actuator's action sits on its
/// first joint's row.
#[test]
fn unnamed_bodies_get_path_labels_and_tendon_actions_land_on_a_row() {
    let xml = r#"<mujoco>
      <worldbody>
        <body name="torso"><freejoint/><geom size="0.2"/>
          <body name="leg"><geom size="0.1" fromto="0 0 0 0.2 0 0" type="capsule"/>
            <body pos="0.2 0 0"><joint name="hip" axis="0 0 1"/><geom size="0.1" fromto="0 0 0 0.2 0 0" type="capsule"/>
              <body pos="0.2 0 0"><joint name="knee" axis="0 1 0"/><geom size="0.1" fromto="0 0 0 0.2 0 0" type="capsule"/></body>
            </body>
          </body>
          <body name="leg/0"><joint name="other" axis="0 1 0"/><geom size="0.1"/></body>
        </body>
      </worldbody>
      <tendon><fixed name="hipknee"><joint joint="knee" coef="1"/><joint joint="hip" coef="-1"/></fixed></tendon>
      <actuator><motor name="t" tendon="hipknee"/><motor name="h" joint="hip"/></actuator>
    </mujoco>"#;
    let scene = mxt_compiler::mjcf::read_mjcf_str(xml, "unnamed.xml").unwrap();
    assert_eq!(mxt_compiler::mtg::body_labels(&scene), ["world", "torso", "leg", "leg/0#3", "leg/0#3/0", "leg/0"]);
    let m = build_mtg(&scene).unwrap();
    assert!(m.nodes.iter().all(|n| !n.name.is_empty() && n.body.as_deref().is_some_and(|b| !b.is_empty())), "{:?}", names(&m));
    let knee = m.rows.iter().position(|r| r.joint.as_deref() == Some("knee")).unwrap();
    assert_eq!(m.rows[knee].action, Some(0), "the tendon actuator drives the knee row");
}
