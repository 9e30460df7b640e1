//! Observations built from simulator state with nothing but the MTG
//! (docs/mtg.md, "Columns").

mod mtg_common;

use std::f64::consts::{FRAC_PI_2, PI};

use mtg_common::*;
use mxt_compiler::mtg::{build_mtg, exp_map, BodyState, Feature, Mtg, State};
use mxt_math as math;

fn still(xipos: [f64; 3]) -> BodyState {
    BodyState { xipos, xquat: [1.0, 0.0, 0.0, 0.0], linvel: [0.0; 3], angvel: [0.0; 3] }
}

/// Per body a distinct position, so differences identify the bodies.
fn states(m: &Mtg) -> Vec<BodyState> {
    (0..m.nbody).map(|b| still([b as f64, 10.0 * b as f64, 0.5 + 0.01 * b as f64])).collect()
}

/// The columns of `feature` in row `i` of the observation of `config`.
fn cols<'a>(m: &Mtg, config: &str, obs: &'a [f64], i: usize, feature: Feature) -> &'a [f64] {
    let l = m.layout(config).unwrap();
    let c = l.columns.iter().find(|c| c.feature == feature).unwrap();
    &obs[i * l.width + c.start..i * l.width + c.start + c.len]
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
}

#[test]
fn every_layout_gives_obs_size_numbers() {
    let (s, feet) = claw(3);
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    let bodies = states(&m);
    let qpos = vec![0.1; m.nq];
    let qvel = vec![0.2; m.nv];
    for l in &m.layouts {
        let obs = m.observe(&l.config, &State { bodies: &bodies, qpos: &qpos, qvel: &qvel }).unwrap();
        assert_eq!(obs.len(), l.obs_size, "{}", l.config);
        assert_eq!(l.obs_size, l.row_count * l.width);
        assert!(obs.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn positions_are_relative_to_the_root_and_the_parent() {
    let (s, feet) = ant(3, None);
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    let bodies = states(&m);
    let (qpos, qvel) = (vec![0.0; m.nq], vec![0.0; m.nv]);
    let st = State { bodies: &bodies, qpos: &qpos, qvel: &qvel };
    let cfg = "mtg_v2_base_jv_rp_rr_m";
    let obs = m.observe(cfg, &st).unwrap();
    assert!(close(cols(&m, cfg, &obs, 0, Feature::Pos), &[0.0; 3]), "the root's own pos is 0");
    assert!(close(cols(&m, cfg, &obs, 0, Feature::Rp), &[0.0; 3]));
    // Row 2 = $ Body 4_0 (body 3), parent Aux 1_0 (body 2), root torso (body 1).
    let pos = cols(&m, cfg, &obs, 2, Feature::Pos);
    assert!(close(pos, &math::sub(bodies[3].xipos, bodies[1].xipos)), "{pos:?}");
    assert!(close(cols(&m, cfg, &obs, 2, Feature::Rp), &math::sub(bodies[3].xipos, bodies[2].xipos)));
    // The Ball (a goal node) is relative to the root.
    let ball = m.nodes.iter().position(|n| n.name == "Ball").unwrap();
    assert!(close(cols(&m, cfg, &obs, 7, Feature::Rp), &math::sub(bodies[m.nodes[ball].body_id.unwrap()].xipos, bodies[1].xipos)));
}

#[test]
fn velocities_rotations_and_joint_columns() {
    let (s, feet) = ant(2, None);
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    let mut bodies = states(&m);
    bodies[1].linvel = [25.0, -3.0, -11.0];
    bodies[1].angvel = [30.0, 0.0, -40.0];
    bodies[1].xquat = math::axis_angle([0.0, 0.0, 1.0], FRAC_PI_2);
    bodies[2].xquat = math::axis_angle([0.0, 0.0, 1.0], 1.5 * PI);
    let mut qpos = vec![0.0; m.nq];
    let mut qvel = vec![0.0; m.nv];
    let hip = &m.rows[1];
    let knee = &m.rows[2];
    let [lo, _] = hip.range.unwrap();
    qpos[hip.qpos_adr.unwrap()] = lo;
    qpos[knee.qpos_adr.unwrap()] = knee.range.unwrap()[1];
    qvel[knee.dof_adr.unwrap()] = -7.5;
    let st = State { bodies: &bodies, qpos: &qpos, qvel: &qvel };
    let cfg = "mtg_v1_base_jv_rp_rr_m";
    let obs = m.observe(cfg, &st).unwrap();
    assert!(close(cols(&m, cfg, &obs, 0, Feature::Vel), &[10.0, -3.0, -10.0]), "linear velocity is clipped");
    assert!(close(cols(&m, cfg, &obs, 0, Feature::Ang), &[30.0, 0.0, -40.0]), "angular velocity is not");
    assert!(close(cols(&m, cfg, &obs, 0, Feature::Rot), &[0.0, 0.0, FRAC_PI_2]));
    assert!(close(cols(&m, cfg, &obs, 0, Feature::Rr), &[0.0, 0.0, FRAC_PI_2]), "the root's rr is its rotation");
    assert!(close(cols(&m, cfg, &obs, 1, Feature::Rot), &[0.0, 0.0, -FRAC_PI_2]), "3/2 pi folds to -1/2 pi");
    assert!(close(cols(&m, cfg, &obs, 1, Feature::Rr), &[0.0, 0.0, PI]) || close(cols(&m, cfg, &obs, 1, Feature::Rr), &[0.0, 0.0, -PI]));
    assert!(close(cols(&m, cfg, &obs, 1, Feature::Angle), &[0.0]), "at the lower limit");
    assert!(close(cols(&m, cfg, &obs, 2, Feature::Angle), &[1.0]), "at the upper limit");
    assert!(close(cols(&m, cfg, &obs, 2, Feature::Jv), &[-7.5]));
    assert!(close(cols(&m, cfg, &obs, 0, Feature::Angle), &[0.0]), "the root has no joint angle");
    assert!(close(cols(&m, cfg, &obs, 0, Feature::Range), &[0.0, 0.0]));
}

#[test]
fn locked_and_unlimited_joints() {
    let (mut s, feet) = ant(2, None);
    let thigh = s.body_index("Aux 1_0").unwrap();
    s.bodies[thigh].joints[0].range = [0.2, 0.2];
    let shin = s.body_index("$ Body 4_0").unwrap();
    s.bodies[shin].joints[0].limited = false;
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    let bodies = states(&m);
    let mut qpos = vec![0.0; m.nq];
    qpos[m.rows[2].qpos_adr.unwrap()] = 3.0 * PI / 2.0;
    let qvel = vec![0.0; m.nv];
    let obs = m.observe("mtg_v2_base", &State { bodies: &bodies, qpos: &qpos, qvel: &qvel }).unwrap();
    assert!(close(cols(&m, "mtg_v2_base", &obs, 1, Feature::Angle), &[0.5]), "a locked dof reads 0.5");
    assert!(close(cols(&m, "mtg_v2_base", &obs, 2, Feature::Angle), &[0.25]), "3/2 pi wraps to -1/2 pi: a quarter turn");
    assert!(close(cols(&m, "mtg_v2_base", &obs, 2, Feature::Range), &[0.0, 1.0]), "unlimited = the full turn");
    let [a, b] = m.rows[1].fixed.range;
    assert!((a - b).abs() < 1e-15 && (a - (PI + 0.2) / (2.0 * PI)).abs() < 1e-12);
}

#[test]
fn v1_goal_columns_carry_the_goal_relative_to_the_root() {
    let m = build_mtg(&ant_handsup(3)).unwrap();
    let mut bodies = states(&m);
    let ball = m.nodes.iter().find(|n| n.name == "Ball").unwrap().body_id.unwrap();
    let zt = m.nodes.iter().find(|n| n.name == "Z_Target").unwrap().body_id.unwrap();
    bodies[1].xipos = [1.0, 2.0, 0.5];
    bodies[ball].xipos = [4.0, -2.0, 0.0];
    bodies[zt].xipos = [0.0, 0.0, 0.6];
    let (qpos, qvel) = (vec![0.0; m.nq], vec![0.0; m.nv]);
    let cfg = "mtg_v1_base";
    let obs = m.observe(cfg, &State { bodies: &bodies, qpos: &qpos, qvel: &qvel }).unwrap();
    let l = m.layout(cfg).unwrap();
    for (i, &r) in l.rows.iter().enumerate() {
        let name = m.nodes[m.rows[r].node].name.as_str();
        let got = cols(&m, cfg, &obs, i, Feature::GoalRel);
        let expect = match name {
            "$ Body 4_0" => [0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
            "$ Body 4_1" | "$ Body 4_2" => [3.0, -4.0, 0.0, 0.0, 0.0, 0.0],
            _ => [0.0; 6],
        };
        assert!(close(got, &expect), "{name}: {got:?}");
    }
    let v2 = m.observe("mtg_v2_base", &State { bodies: &bodies, qpos: &qpos, qvel: &qvel }).unwrap();
    let zrow = m.layout("mtg_v2_base").unwrap().rows.iter().position(|&r| m.nodes[m.rows[r].node].name == "Z_Target").unwrap();
    assert!(close(cols(&m, "mtg_v2_base", &v2, zrow, Feature::GoalOnehot), &[0.0, 0.0, 1.0, 1.0, 0.0, 0.0]));
}

#[test]
fn a_state_of_the_wrong_size_is_an_error() {
    let (s, feet) = ant(2, None);
    let m = build_mtg(&with_reach(s, &feet, "torso")).unwrap();
    let bodies = states(&m);
    let qpos = vec![0.0; m.nq - 1];
    let qvel = vec![0.0; m.nv];
    let err = m.observe("amorpheus", &State { bodies: &bodies, qpos: &qpos, qvel: &qvel }).unwrap_err().to_string();
    assert!(err.contains("nq 11") && err.contains("ant_reach_2"), "{err}");
}

#[test]
fn exp_map_is_axis_times_angle() {
    let q = math::axis_angle(math::normalize_or_keep([1.0, -2.0, 0.5]), 2.0);
    let v = exp_map(q);
    let n = math::normalize_or_keep([1.0, -2.0, 0.5]);
    assert!(close(&v, &math::scale(n, 2.0)));
    assert!(close(&exp_map(q.map(|x| -x)), &v), "q and -q are one rotation");
    assert!(close(&exp_map([1.0, 0.0, 0.0, 0.0]), &[0.0; 3]));
}
