//! Every procedural environment, as emitted, against MuJoCo itself: the
//! compiler issue's catalogue-wide checks. For the 124 procedural names of the
//! paper's appendix tables and every other procedural catalogue name:
//!
//! - MuJoCo loads the emitted MJCF as is;
//! - the MTG's `action_dim` equals MuJoCo's `nu`, and both equal the action
//!   size the name implies (facts 3.1-3.5: ant 2n, claw 4n, centipede 5n - 1,
//!   worm n - 1, one less per missing knee, two less per missing centipede leg);
//! - MuJoCo's `body_mass` summed over the MTG's agent nodes equals the
//!   blueprint mass, computed here from the name alone (torso 10, segment 1,
//!   mass variants per their lists, a missing part subtracts its segments);
//! - under zero control the scene rests for 2 s of MuJoCo time with a finite
//!   state, no MuJoCo instability warning, and the agent root above the ground.
//!
//! All environments share one oracle process.

mod common;

use std::collections::BTreeSet;

use common::Oracle;
use mxt_compiler::catalogue::{Catalogue, Morphology};
use mxt_compiler::{compose, mjcf, mtg};

/// The procedural environment names of the paper's appendix tables
/// (tab:zs_morph_entry, tab:zs_task_ood_entry, tab:zs_task_ood_entry_push),
/// as printed, duplicates removed: 124 names.
const PAPER_ENVS: [&str; 124] = [
    "ant_reach_2",
    "ant_reach_3",
    "ant_reach_4",
    "ant_reach_5",
    "ant_reach_6",
    "ant_touch_3",
    "ant_touch_4",
    "ant_touch_5",
    "ant_touch_6",
    "ant_reach2_handsup_4",
    "ant_reach2_handsup_5",
    "ant_reach2_handsup_6",
    "ant_reach_handsup2_3",
    "ant_reach_handsup2_4",
    "ant_reach_handsup2_5",
    "ant_reach_handsup2_6",
    "ant_reach_handsup_4",
    "ant_reach_handsup_5",
    "ant_reach_handsup_6",
    "claw_reach_2",
    "claw_reach_3",
    "claw_reach_4",
    "claw_reach_5",
    "claw_reach_6",
    "claw_touch_3",
    "claw_touch_4",
    "claw_touch_5",
    "claw_touch_6",
    "claw_reach_handsup_3",
    "claw_reach_handsup_4",
    "claw_reach_handsup_5",
    "claw_reach_handsup_6",
    "claw_reach_hard_handsup_5",
    "claw_reach_hard_handsup_6",
    "centipede_reach_2",
    "centipede_reach_3",
    "centipede_reach_4",
    "centipede_reach_5",
    "centipede_reach_6",
    "centipede_reach_7",
    "centipede_touch_3",
    "centipede_touch_4",
    "centipede_touch_5",
    "centipede_touch_6",
    "centipede_touch_7",
    "worm_touch_3",
    "worm_touch_4",
    "worm_touch_5",
    "worm_touch_6",
    "worm_touch_7",
    "ant_reach_hard_3",
    "ant_reach_hard_4",
    "ant_reach_hard_5",
    "ant_reach_hard_6",
    "centipede_reach_hard_3",
    "centipede_reach_hard_4",
    "centipede_reach_hard_5",
    "centipede_reach_hard_6",
    "centipede_reach_hard_7",
    "ant_reach_hard_4_b",
    "ant_reach_hard_5_b",
    "ant_reach_hard_4_mass_0.5_1.0_3.0",
    "ant_reach_hard_4_mass_0.5_1.0_1.0",
    "ant_reach_hard_4_mass_1.0_3.0_3.0",
    "ant_reach_hard_4_size_0.9_1.0_1.1",
    "ant_reach_hard_5_mass_0.5_1.0_3.0",
    "ant_reach_hard_5_mass_0.5_1.0_1.0",
    "ant_reach_hard_5_mass_1.0_3.0_3.0",
    "ant_reach_hard_5_size_0.9_1.0_1.1",
    "centipede_reach_hard_3_b_r_0",
    "centipede_reach_hard_3_b_l_0",
    "centipede_reach_hard_3_b_r_1",
    "centipede_reach_hard_3_b_l_1",
    "centipede_reach_hard_4_b_r_0",
    "centipede_reach_hard_4_b_r_1",
    "centipede_reach_hard_4_b_l_1",
    "centipede_reach_hard_4_b_r_2",
    "centipede_reach_hard_4_b_l_2",
    "centipede_reach_hard_3_size_0.9_1.0_1.1",
    "centipede_reach_hard_3_mass_0.5_1.0_3.0",
    "centipede_reach_hard_3_mass_0.5_1.0_1.0",
    "centipede_reach_hard_3_mass_1.0_3.0_3.0",
    "centipede_reach_hard_4_size_0.9_1.0_1.1",
    "centipede_reach_hard_4_mass_0.5_1.0_3.0",
    "centipede_reach_hard_4_mass_0.5_1.0_1.0",
    "centipede_reach_hard_4_mass_1.0_3.0_3.0",
    "ant_push_3",
    "ant_push_4",
    "ant_push_5",
    "ant_push_6",
    "centipede_push_3",
    "centipede_push_4",
    "centipede_push_5",
    "centipede_push_6",
    "centipede_push_7",
    "worm_push_4",
    "worm_push_5",
    "ant_push_4_b",
    "ant_push_5_b",
    "ant_push_4_mass_0.5_1.0_3.0",
    "ant_push_4_mass_0.5_1.0_1.0",
    "ant_push_4_mass_1.0_3.0_3.0",
    "ant_push_4_size_0.9_1.0_1.1",
    "ant_push_5_mass_0.5_1.0_3.0",
    "ant_push_5_mass_0.5_1.0_1.0",
    "ant_push_5_mass_1.0_3.0_3.0",
    "ant_push_5_size_0.9_1.0_1.1",
    "centipede_push_3_b_r_0",
    "centipede_push_3_b_l_0",
    "centipede_push_3_b_r_1",
    "centipede_push_3_b_l_1",
    "centipede_push_4_b_r_0",
    "centipede_push_4_b_r_1",
    "centipede_push_4_b_l_1",
    "centipede_push_4_b_r_2",
    "centipede_push_4_b_l_2",
    "centipede_push_3_size_0.9_1.0_1.1",
    "centipede_push_3_mass_0.5_1.0_3.0",
    "centipede_push_3_mass_0.5_1.0_1.0",
    "centipede_push_3_mass_1.0_3.0_3.0",
    "centipede_push_4_size_0.9_1.0_1.1",
    "centipede_push_4_mass_0.5_1.0_3.0",
    "centipede_push_4_mass_0.5_1.0_1.0",
    "centipede_push_4_mass_1.0_3.0_3.0",
];

/// Simulated time each scene must rest for, in seconds.
const REST_SECONDS: f64 = 2.0;
/// Lowest allowed height of the agent root after resting.
const ROOT_MIN_Z: f64 = 0.05;

/// What the name says about the agent, worked out without the compiler.
#[derive(Debug, PartialEq)]
struct Expected {
    mass: f64,
    action_dim: usize,
}

/// Parses `<family>_<task...>_<n>[_b...][_mass_v...][_size_v...]` and applies
/// the blueprint rules of the original code (facts 3.1-3.5).
fn expected(name: &str) -> Result<Expected, String> {
    let tokens: Vec<&str> = name.split('_').collect();
    let family = tokens[0];
    let n_at = tokens.iter().skip(1).position(|t| !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit())).map(|p| p + 1);
    let n_at = n_at.ok_or_else(|| format!("no body count in '{name}'"))?;
    let n: usize = tokens[n_at].parse().map_err(|e| format!("body count of '{name}': {e}"))?;
    let rest = &tokens[n_at + 1..];

    let mut broken: Vec<Vec<&str>> = Vec::new();
    let mut masses: Option<Vec<f64>> = None;
    let mut i = 0;
    while i < rest.len() {
        let key = rest[i];
        i += 1;
        let start = i;
        while i < rest.len() && !matches!(rest[i], "b" | "mass" | "size") {
            i += 1;
        }
        let args = &rest[start..i];
        match key {
            "b" => broken.push(args.to_vec()),
            "mass" | "size" => {
                let values: Result<Vec<f64>, _> = args.iter().map(|a| a.parse::<f64>()).collect();
                let values = values.map_err(|e| format!("{key} list of '{name}': {e}"))?;
                if values.is_empty() {
                    return Err(format!("empty {key} list in '{name}'"));
                }
                if key == "mass" {
                    masses = Some(values);
                }
            }
            other => return Err(format!("unexpected part '{other}' in '{name}'")),
        }
    }
    // Leg k's segment mass: the mass list taken cyclically, else 1.
    let leg_mass = |k: usize| masses.as_ref().map_or(1.0, |m| m[k % m.len()]);

    let (torso_mass, legs, segments_per_leg, mut action_dim) = match family {
        "ant" => (10.0, n, 2, 2 * n),
        "claw" => (10.0, n, 3, 4 * n),
        // Torso j carries leg 2j (left, side 4) and leg 2j + 1 (right, side 5).
        "centipede" => (10.0 * n as f64, 2 * n, 2, 5 * n - 1),
        "worm" => (10.0 * n as f64, 0, 0, n - 1),
        other => return Err(format!("'{name}' is not a procedural family ({other})")),
    };
    let mut mass = torso_mass + (0..legs).map(|k| segments_per_leg as f64 * leg_mass(k)).sum::<f64>();

    for part in &broken {
        match (family, part.as_slice()) {
            // Ant or claw leg j loses its distal segment and the joint to it.
            ("ant" | "claw", [j]) => {
                let j: usize = j.parse().map_err(|e| format!("leg index of '{name}': {e}"))?;
                mass -= leg_mass(j);
                action_dim -= 1;
            }
            // The paper's `_b` without an index: one leg's distal segment.
            ("ant" | "claw", []) if masses.is_none() => {
                mass -= 1.0;
                action_dim -= 1;
            }
            ("centipede", [side, j, tail @ ..]) => {
                let right = match *side {
                    "4" | "l" => false,
                    "5" | "r" => true,
                    s => return Err(format!("centipede side '{s}' in '{name}'")),
                };
                let j: usize = j.parse().map_err(|e| format!("torso index of '{name}': {e}"))?;
                let leg = 2 * j + right as usize;
                match tail {
                    [] => {
                        mass -= leg_mass(leg);
                        action_dim -= 1;
                    }
                    ["all"] => {
                        mass -= 2.0 * leg_mass(leg);
                        action_dim -= 2;
                    }
                    _ => return Err(format!("bad missing part {part:?} in '{name}'")),
                }
            }
            _ => return Err(format!("bad missing part {part:?} in '{name}'")),
        }
    }
    Ok(Expected { mass, action_dim })
}

#[test]
fn expectations_match_hand_counts() {
    let cases: [(&str, f64, usize); 12] = [
        ("ant_reach_4", 18.0, 8),
        ("ant_push_3_b_1", 15.0, 5),
        ("ant_reach_hard_5_b", 19.0, 9),
        // Legs 0..4 get 0.5, 1, 3, 0.5: 10 + 2 * 5.
        ("ant_reach_hard_4_mass_0.5_1.0_3.0", 20.0, 8),
        ("ant_touch_4_size_0.9_1.0_1.1", 18.0, 8),
        ("claw_touch_3", 19.0, 12),
        ("centipede_reach_3", 42.0, 14),
        ("centipede_push_3_b_r_0", 41.0, 13),
        ("centipede_reach_2_b_4_1_all", 26.0, 7),
        // Six legs cycle 1, 3, 3, 1, 3, 3: 30 + 2 * 14.
        ("centipede_reach_hard_3_mass_1.0_3.0_3.0", 58.0, 14),
        ("worm_touch_5", 50.0, 4),
        ("ant_reach2_handsup_6", 22.0, 12),
    ];
    for (name, mass, action_dim) in cases {
        assert_eq!(expected(name), Ok(Expected { mass, action_dim }), "{name}");
    }
    assert!(expected("unimal_reach_5506-0-2-01-15-36-43").is_err());
    assert!(expected("ant_reach_4_q_1").is_err());
}

/// Compiles, emits and checks one environment; `Err` says what failed.
fn check_env(oracle: &mut Oracle, name: &str) -> Result<(), String> {
    let want = expected(name)?;
    let scene = compose::compile_env(name).map_err(|e| format!("compile_env: {e}"))?;
    let xml = mjcf::write_mjcf(&scene);
    let graph = mtg::build_mtg(&scene).map_err(|e| format!("build_mtg: {e}"))?;
    let root = scene.task.as_ref().map(|t| t.root.clone()).ok_or("the scene has no task")?;

    let m = oracle.try_load_xml(&xml).map_err(|e| format!("MuJoCo rejects the MJCF: {e}"))?;
    let result = check_loaded(oracle, m, &graph, &root, &want);
    oracle.free(m);
    result
}

fn check_loaded(oracle: &mut Oracle, m: common::Model, graph: &mtg::Mtg, root: &str, want: &Expected) -> Result<(), String> {
    let mut problems = Vec::new();
    if graph.action_dim != m.nu {
        problems.push(format!("MTG action_dim {} != MuJoCo nu {}", graph.action_dim, m.nu));
    }
    if m.nu != want.action_dim {
        problems.push(format!("MuJoCo nu {} != {} from the name", m.nu, want.action_dim));
    }

    let body_names = oracle.names(m, "body");
    let body_mass = oracle.model_field(m, "body_mass").data;
    let mut agent_bodies = BTreeSet::new();
    for node in graph.nodes.iter().filter(|n| n.kind == mtg::NodeKind::Agent) {
        match &node.body {
            Some(b) => {
                agent_bodies.insert(b.as_str());
            }
            None => problems.push(format!("agent node '{}' names no body", node.name)),
        }
    }
    let mut mass = 0.0;
    for body in &agent_bodies {
        match body_names.iter().position(|n| n == body) {
            Some(id) => mass += body_mass[id],
            None => problems.push(format!("MTG agent body '{body}' is not a MuJoCo body")),
        }
    }
    if (mass - want.mass).abs() > 1e-9 * want.mass.max(1.0) {
        problems.push(format!("MuJoCo mass of the {} agent bodies {mass} != blueprint mass {}", agent_bodies.len(), want.mass));
    }

    let timestep = oracle.model_field(m, "opt.timestep").scalar();
    if timestep.is_nan() || timestep <= 0.0 {
        return Err(format!("bad timestep {timestep}"));
    }
    let steps = (REST_SECONDS / timestep).round() as usize;
    oracle.set_data(m, &[("ctrl", &vec![0.0; m.nu])]);
    oracle.call(m, "mj_step", steps);
    let state = oracle.data_fields(m, &["time", "qpos", "qvel", "qacc", "xpos"]);
    for (field, value) in &state {
        if !value.all_finite() {
            problems.push(format!("{field} not finite after resting"));
        }
    }
    // MuJoCo resets the state when it diverges (autoreset), so a finite
    // state alone does not prove stability: the warnings do.
    for (warning, count) in oracle.warnings(m) {
        if count > 0 && matches!(warning.as_str(), "mjWARN_BADQACC" | "mjWARN_BADQPOS" | "mjWARN_BADQVEL" | "mjWARN_INERTIA") {
            problems.push(format!("MuJoCo warned {warning} {count} times"));
        }
    }
    let time = state["time"].scalar();
    if (time - steps as f64 * timestep).abs() > 1e-9 {
        problems.push(format!("time {time} after {steps} steps of {timestep}"));
    }
    match body_names.iter().position(|n| n == root) {
        Some(id) => {
            let z = state["xpos"].row(id)[2];
            if z.is_nan() || z <= ROOT_MIN_Z {
                problems.push(format!("root '{root}' at z = {z} after {REST_SECONDS} s (must stay above {ROOT_MIN_Z})"));
            }
        }
        None => problems.push(format!("root '{root}' is not a MuJoCo body")),
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems.join("; "))
    }
}

/// The paper's names first, then every other procedural catalogue name.
fn env_names(catalogue: &Catalogue) -> Vec<String> {
    let mut names: Vec<String> = PAPER_ENVS.iter().map(|s| s.to_string()).collect();
    let mut seen: BTreeSet<String> = names.iter().cloned().collect();
    for entry in catalogue.entries() {
        if matches!(entry.spec.morphology, Morphology::Procedural(_)) && seen.insert(entry.name().to_string()) {
            names.push(entry.name().to_string());
        }
    }
    names
}

#[test]
fn every_procedural_env_loads_and_rests_in_mujoco() {
    let catalogue = Catalogue::load().expect("catalogue loads");
    for name in PAPER_ENVS {
        let entry = catalogue.entry(name).unwrap_or_else(|e| panic!("paper env '{name}' not in the catalogue: {e}"));
        assert!(matches!(entry.spec.morphology, Morphology::Procedural(_)), "paper env '{name}' is not procedural");
    }
    let names = env_names(&catalogue);
    assert!(names.len() > PAPER_ENVS.len(), "the catalogue has procedural envs beyond the paper's");

    let mut oracle = Oracle::start();
    let mut failures = Vec::new();
    for name in &names {
        if let Err(e) = check_env(&mut oracle, name) {
            failures.push(format!("{name}: {e}"));
        }
    }
    assert!(failures.is_empty(), "{} of {} procedural environments fail in MuJoCo:\n{}", failures.len(), names.len(), failures.join("\n"));
    println!("{} procedural environments checked in MuJoCo ({} from the paper's tables)", names.len(), PAPER_ENVS.len());
}
