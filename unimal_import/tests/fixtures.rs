//! The unimal fixtures (`../shared/fixtures/unimals`, read in place): import,
//! end effectors, MTG alignment, the three unimal environments of every id,
//! and MuJoCo (the oracle Python) loading what we emit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use mxt_compiler::mjcf::{read_mjcf_file, write_mjcf};
use mxt_compiler::mtg::build_mtg;
use mxt_compiler::scene::{JointType, Scene};
use mxt_unimal::{compile_unimal_env, compile_unimal_env_in, find_unimal_file, import_unimal, unimal_id, ROOT, UNIMAL_FRICTION};
use serde_json::Value;

const TASKS: [&str; 3] = ["reach", "touch", "reach_handsup"];

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/unimals")
}

fn fixtures() -> Vec<PathBuf> {
    let dir = fixture_dir();
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "xml"))
        .collect();
    v.sort();
    assert!(v.len() >= 70, "{} unimal fixtures in {}", v.len(), dir.display());
    v
}

fn id_of(path: &Path) -> String {
    let stem = path.file_stem().unwrap().to_str().unwrap();
    unimal_id(stem).unwrap_or_else(|| panic!("{stem}: no unimal id")).to_string()
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mxt-unimal-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Leaves of the body tree (no child body), root excluded, in body order.
fn leaves(scene: &Scene) -> Vec<String> {
    (2..scene.bodies.len()).filter(|&i| !scene.bodies.iter().any(|b| b.parent == i)).map(|i| scene.bodies[i].name.clone()).collect()
}

#[test]
fn every_fixture_imports_with_root_torso_and_leaf_limbs_as_feet() {
    for f in fixtures() {
        let raw = read_mjcf_file(&f).unwrap();
        let agent = import_unimal(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert_eq!(agent.root, ROOT);
        assert_eq!(agent.scene.bodies[1].name, ROOT);
        assert_eq!(agent.friction, UNIMAL_FRICTION);
        let feet: Vec<String> = agent.feet.iter().map(|x| x.body.clone()).collect();
        assert_eq!(feet, leaves(&raw), "{}", f.display());
        assert!(feet.len() >= 3 && feet.iter().all(|b| b.starts_with("limb/")), "{}: {feet:?}", f.display());
        let ranks: Vec<u32> = agent.feet.iter().map(|x| x.limb).collect();
        assert_eq!(ranks, (0..feet.len() as u32).collect::<Vec<_>>());
        // Physics is the file's: only the sliding friction and the model name change.
        assert_eq!(agent.scene.bodies.len(), raw.bodies.len());
        assert_eq!(agent.scene.actuators, raw.actuators);
        assert_eq!(agent.scene.option, raw.option);
        for (a, r) in agent.scene.bodies.iter().zip(&raw.bodies) {
            assert_eq!((&a.name, a.parent, a.pos, a.quat, &a.joints), (&r.name, r.parent, r.pos, r.quat, &r.joints));
            for (ga, gr) in a.geoms.iter().zip(&r.geoms) {
                assert_eq!(ga.friction[0], UNIMAL_FRICTION);
                assert_eq!(
                    (ga.size, ga.fromto, ga.density, ga.friction[1..].to_vec()),
                    (gr.size, gr.fromto, gr.density, gr.friction[1..].to_vec())
                );
            }
        }
        assert_eq!(agent.scene.model, f.file_stem().unwrap().to_str().unwrap());
        // The file's sensors are read, and left out of the agent (docs/unimal.md).
        assert!(!raw.sensors.is_empty() && agent.scene.sensors.is_empty() && agent.scene.keyframes.is_empty(), "{}", f.display());
    }
}

/// Checks that the MTG of `scene` has one node per agent body, one row per
/// hinge (one row for a body without hinges), and that the hinge rows map
/// one-to-one onto the actuators, each to the actuator of its own joint.
fn check_alignment(what: &str, scene: &Scene) -> usize {
    let m = build_mtg(scene).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(m.action_dim, scene.actuators.len(), "{what}");
    let root = scene.body_index(ROOT).unwrap();
    let agent_bodies: Vec<usize> = (1..scene.bodies.len())
        .filter(|&i| {
            let mut b = i;
            while b != 0 && b != root {
                b = scene.bodies[b].parent;
            }
            b == root
        })
        .collect();
    let agent_nodes: Vec<_> = m.nodes.iter().filter(|n| n.kind == mxt_compiler::mtg::NodeKind::Agent).collect();
    assert_eq!(agent_nodes.len(), agent_bodies.len(), "{what}");
    let mut two_hinge = 0;
    for (n, &b) in agent_nodes.iter().zip(&agent_bodies) {
        let body = &scene.bodies[b];
        assert_eq!(n.body.as_deref(), Some(body.name.as_str()), "{what}");
        let hinges: Vec<&str> = body.joints.iter().filter(|j| j.kind == JointType::Hinge).map(|j| j.name.as_str()).collect();
        assert_eq!(n.rows.len(), hinges.len().max(1), "{what}: body {}", body.name);
        two_hinge += usize::from(hinges.len() == 2);
        for (k, (&r, joint)) in n.rows.iter().zip(&hinges).enumerate() {
            let row = &m.rows[r];
            assert_eq!((row.dof, row.joint.as_deref()), (Some(k), Some(*joint)), "{what}: body {}", body.name);
            let a = row.action.unwrap_or_else(|| panic!("{what}: hinge {joint} has no action"));
            assert_eq!(scene.actuators[a].joint, *joint, "{what}: row of {joint} carries action {a}");
            assert_eq!(m.action_rows[a], r, "{what}");
        }
    }
    // Bijective: each actuator's row carries that actuator, and no other row acts.
    let acting: Vec<usize> = m.rows.iter().enumerate().filter(|(_, r)| r.action.is_some()).map(|(i, _)| i).collect();
    assert_eq!(acting.len(), m.action_dim, "{what}");
    for (a, &r) in m.action_rows.iter().enumerate() {
        assert_eq!(m.rows[r].action, Some(a), "{what}");
    }
    two_hinge
}

#[test]
fn mtg_of_every_unimal_has_a_row_and_an_action_per_hinge() {
    let mut two_hinge = 0;
    for f in fixtures() {
        let agent = import_unimal(&f).unwrap();
        two_hinge += check_alignment(&f.display().to_string(), &agent.scene);
    }
    assert!(two_hinge > 0, "the fixtures have bodies with two hinges");
}

#[test]
fn every_fixture_environment_composes() {
    let dir = fixture_dir();
    for f in fixtures() {
        let id = id_of(&f);
        let agent = import_unimal(&f).unwrap();
        for task in TASKS {
            let name = format!("unimal_{task}_{id}");
            let scene = compile_unimal_env_in(&name, &dir).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(scene.model, name);
            let t = scene.task.as_ref().unwrap_or_else(|| panic!("{name}: no task"));
            assert_eq!((t.family.as_str(), t.root.as_str()), (task, ROOT));
            assert_eq!(&scene.actuators, &agent.scene.actuators, "{name}");
            assert!(scene.body_index("Ball").is_some(), "{name}");
            let feet: Vec<String> = agent.feet.iter().map(|x| x.body.clone()).collect();
            match task {
                "reach" => assert_eq!(t.goals[0].targets, feet, "{name}"),
                "touch" => assert_eq!(t.goals[0].targets, vec![ROOT.to_string()], "{name}"),
                _ => {
                    // The raised limb is the first end effector in body order.
                    let z = t.goals.iter().find(|g| g.body == "Z_Target").unwrap_or_else(|| panic!("{name}: no Z_Target goal"));
                    assert_eq!(z.targets, vec![feet[0].clone()], "{name}");
                    let ball = t.goals.iter().find(|g| g.body == "Ball").unwrap();
                    assert_eq!(ball.targets, feet[1..].to_vec(), "{name}");
                }
            }
            check_alignment(&name, &scene);
        }
    }
}

#[test]
fn the_default_directory_lookup_finds_the_fixtures() {
    let f = &fixtures()[0];
    let name = format!("unimal_touch_{}", id_of(f));
    let a = compile_unimal_env(&name).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(a, compile_unimal_env_in(&name, &fixture_dir()).unwrap());
}

#[test]
fn missing_directories_and_files_are_clear_errors() {
    let id = id_of(&fixtures()[0]);
    let name = format!("unimal_reach_{id}");
    let empty = scratch("empty");
    let e = compile_unimal_env_in(&name, &empty).unwrap_err().to_string();
    assert!(e.contains(&name) && e.contains(&id) && e.contains(&empty.display().to_string()), "{e}");
    let missing = empty.join("nowhere");
    let e = compile_unimal_env_in(&name, &missing).unwrap_err().to_string();
    assert!(e.contains(&name) && e.contains(&id) && e.contains(&missing.display().to_string()), "{e}");
    // A well-formed id that no file has.
    let e = compile_unimal_env_in("unimal_touch_1-2-3", &fixture_dir()).unwrap_err().to_string();
    assert!(e.contains("unimal_touch_1-2-3") && e.contains("1-2-3") && e.contains("fixtures/unimals"), "{e}");
    // Two files for one id.
    let src = &fixtures()[0];
    std::fs::copy(src, empty.join(format!("floor-{id}.xml"))).unwrap();
    std::fs::copy(src, empty.join(format!("vt-{id}.xml"))).unwrap();
    let e = find_unimal_file(&empty, &id, &name).unwrap_err().to_string();
    assert!(e.contains("2 files") && e.contains(&name), "{e}");
    std::fs::remove_file(empty.join(format!("vt-{id}.xml"))).unwrap();
    assert_eq!(find_unimal_file(&empty, &id, &name).unwrap(), empty.join(format!("floor-{id}.xml")));
    let e = compile_unimal_env_in("ant_reach_3", &fixture_dir()).unwrap_err().to_string();
    assert!(e.contains("ant_reach_3") && e.contains("not a unimal"), "{e}");
    std::fs::remove_dir_all(empty).unwrap();
}

/// The oracle Python: `$MXT_ORACLE_PYTHON`, else the repository's `.venv`.
fn oracle_python() -> PathBuf {
    let p = match std::env::var_os("MXT_ORACLE_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"),
    };
    assert!(p.exists(), "no oracle Python at {} (set MXT_ORACLE_PYTHON or run scripts/test)", p.display());
    p
}

/// Loads each (emitted, original) pair in MuJoCo; reports sizes, the tree's
/// leaves, and the largest difference per physics field between the agent part
/// of the emitted model and the original (matched by joint, actuator and body name).
const ORACLE: &str = r#"
import json, sys
import numpy as np
import mujoco

def by_name(m, kind, n):
    return {mujoco.mj_id2name(m, kind, i): i for i in range(n)}

out = []
for item in json.load(open(sys.argv[1])):
    m = mujoco.MjModel.from_xml_path(item["xml"])
    o = mujoco.MjModel.from_xml_path(item["orig"])
    parents = set(int(p) for p in m.body_parentid[1:])
    leaves = [m.body(i).name for i in range(2, m.nbody) if i not in parents and m.body(i).name.startswith("limb/")]
    diff = {}
    def put(key, a, b):
        diff[key] = max(diff.get(key, 0.0), float(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float)))) if np.size(a) else 0.0)
    oj, mj = by_name(o, mujoco.mjtObj.mjOBJ_JOINT, o.njnt), by_name(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)
    for name, i in oj.items():
        j = mj[name]
        put("jnt_range", o.jnt_range[i], m.jnt_range[j])
        put("jnt_limited", o.jnt_limited[i], m.jnt_limited[j])
        put("jnt_stiffness", o.jnt_stiffness[i], m.jnt_stiffness[j])
        put("jnt_solimp", o.jnt_solimp[i], m.jnt_solimp[j])
        put("jnt_solref", o.jnt_solref[i], m.jnt_solref[j])
        put("jnt_axis", o.jnt_axis[i], m.jnt_axis[j])
        d0, d1 = o.jnt_dofadr[i], m.jnt_dofadr[j]
        put("dof_damping", o.dof_damping[d0], m.dof_damping[d1])
        put("dof_armature", o.dof_armature[d0], m.dof_armature[d1])
    oa, ma = by_name(o, mujoco.mjtObj.mjOBJ_ACTUATOR, o.nu), by_name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)
    for name, i in oa.items():
        put("actuator_gear", o.actuator_gear[i], m.actuator_gear[ma[name]])
        put("actuator_ctrlrange", o.actuator_ctrlrange[i], m.actuator_ctrlrange[ma[name]])
    ob, mb = by_name(o, mujoco.mjtObj.mjOBJ_BODY, o.nbody), by_name(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody)
    for name, i in ob.items():
        if i == 0:
            continue
        put("body_mass", o.body_mass[i], m.body_mass[mb[name]])
        put("body_inertia", o.body_inertia[i], m.body_inertia[mb[name]])
        put("body_pos", o.body_pos[i], m.body_pos[mb[name]])
    agent_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in [mb[n] for n in ob if n != "world"]]
    fr = [float(m.geom_friction[g][0]) for g in agent_geoms]
    out.append({"nu": int(m.nu), "nbody": int(m.nbody), "leaves": leaves, "diff": diff, "friction": fr})
print(json.dumps(out))
"#;

#[test]
fn mujoco_loads_every_emitted_agent_and_environment_with_the_unimal_physics() {
    let dir = scratch("oracle");
    let mut items = Vec::new();
    let mut expect = Vec::new();
    for f in fixtures() {
        let id = id_of(&f);
        let agent = import_unimal(&f).unwrap();
        let feet: Vec<String> = agent.feet.iter().map(|x| x.body.clone()).collect();
        let mut scenes = vec![(format!("agent-{id}"), agent.scene.clone())];
        for task in TASKS {
            let name = format!("unimal_{task}_{id}");
            scenes.push((name.clone(), compile_unimal_env_in(&name, &fixture_dir()).unwrap()));
        }
        for (name, scene) in scenes {
            let path = dir.join(format!("{name}.xml"));
            std::fs::write(&path, write_mjcf(&scene)).unwrap();
            let action_dim = build_mtg(&scene).unwrap().action_dim;
            items.push(serde_json::json!({"xml": path, "orig": f}));
            expect.push((name, action_dim, scene.bodies.len(), feet.clone()));
        }
    }
    let list = dir.join("items.json");
    std::fs::write(&list, serde_json::to_string(&items).unwrap()).unwrap();
    let script = dir.join("check.py");
    std::fs::write(&script, ORACLE).unwrap();
    let python = oracle_python();
    let run = Command::new(&python).arg(&script).arg(&list).current_dir(&dir).output().unwrap();
    assert!(run.status.success(), "{} failed:\n{}", python.display(), String::from_utf8_lossy(&run.stderr));
    let got: Vec<Value> = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(got.len(), expect.len());
    let mut worst: BTreeMap<String, f64> = BTreeMap::new();
    for (g, (name, action_dim, nbody, feet)) in got.iter().zip(&expect) {
        assert_eq!(g["nu"].as_u64(), Some(*action_dim as u64), "{name}: MuJoCo nu vs MTG action_dim");
        assert_eq!(g["nbody"].as_u64(), Some(*nbody as u64), "{name}");
        let leaves: Vec<String> = serde_json::from_value(g["leaves"].clone()).unwrap();
        assert_eq!(&leaves, feet, "{name}: MuJoCo's leaf bodies vs the agent's feet");
        let fr: Vec<f64> = serde_json::from_value(g["friction"].clone()).unwrap();
        assert!(!fr.is_empty() && fr.iter().all(|&x| x == UNIMAL_FRICTION), "{name}: {fr:?}");
        for (k, v) in g["diff"].as_object().unwrap() {
            let v = v.as_f64().unwrap();
            let w = worst.entry(k.clone()).or_insert(0.0);
            *w = w.max(v);
            assert!(v <= 1e-9, "{name}: {k} differs from the original by {v}");
        }
    }
    for field in ["jnt_range", "jnt_solimp", "dof_damping", "dof_armature", "actuator_gear", "body_mass"] {
        assert!(worst.contains_key(field), "{field} was compared");
    }
    std::fs::remove_dir_all(dir).unwrap();
}
