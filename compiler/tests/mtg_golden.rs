//! Golden MTG files, one per morphology family (`compiler/tests/golden/`),
//! and the node-order examples of the facts (section 14) on catalogue envs.
//! `MXT_BLESS=1 cargo test -p mxt-compiler --test mtg_golden` rewrites the
//! golden files after an intended change; review the diff before committing.

use std::path::PathBuf;

use mxt_compiler::compose::compile_env;
use mxt_compiler::mtg::{build_mtg, Mtg};

const GOLDEN: [&str; 4] = ["ant_reach_4", "claw_reach_2", "centipede_push_2", "worm_touch_3"];

fn golden_path(env: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(format!("{env}.mtg.json"))
}

fn mtg(env: &str) -> Mtg {
    build_mtg(&compile_env(env).unwrap()).unwrap()
}

#[test]
fn mtg_files_match_the_golden_files() {
    let bless = std::env::var_os("MXT_BLESS").is_some_and(|v| v == "1");
    let mut stale = Vec::new();
    for env in GOLDEN {
        let json = mtg(env).to_json();
        let path = golden_path(env);
        if bless {
            mxt_compiler::atomic::write_atomic(&path, json.as_bytes()).unwrap();
            continue;
        }
        let want = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e} (run with MXT_BLESS=1 to create it)", path.display()));
        if want != json {
            let line =
                want.lines().zip(json.lines()).position(|(a, b)| a != b).map_or(want.lines().count().min(json.lines().count()), |i| i);
            stale.push(format!("{env}: first difference at line {}", line + 1));
        }
        let back = Mtg::from_json(&want, &path.display().to_string()).unwrap();
        assert_eq!(back.env, env);
    }
    assert!(stale.is_empty(), "MTG output differs from the golden files (MXT_BLESS=1 to accept):\n{}", stale.join("\n"));
}

fn row_names(m: &Mtg, config: &str) -> Vec<String> {
    m.layout(config).unwrap().rows.iter().map(|&r| m.nodes[m.rows[r].node].name.clone()).collect()
}

#[test]
fn ant_reach_3_has_8_rows_and_256_observations_in_mtg_v2_base_m() {
    let m = mtg("ant_reach_3");
    assert_eq!(
        row_names(&m, "mtg_v2_base_m"),
        ["torso", "Aux 1_0", "$ Body 4_0", "Aux 1_1", "$ Body 4_1", "Aux 1_2", "$ Body 4_2", "Ball"]
    );
    assert_eq!(m.layout("mtg_v2_base_m").unwrap().obs_size, 256);
    assert_eq!(m.action_rows, [1, 2, 3, 4, 5, 6]);
    let hips_knees: Vec<&str> = m.action_rows.iter().map(|&r| m.rows[r].joint.as_deref().unwrap()).collect();
    assert_eq!(hips_knees, ["torso_Aux 1_0", "Aux 1_$ Body 4_0", "torso_Aux 1_1", "Aux 1_$ Body 4_1", "torso_Aux 1_2", "Aux 1_$ Body 4_2"]);
}

#[test]
fn claw_reach_2_has_two_rows_per_hip_and_10_rows() {
    let m = mtg("claw_reach_2");
    let leg = |i: usize| [format!("Aux 1_{i}"), format!("Aux 1_{i}"), format!("Aux 2_{i}"), format!("$ Body 4_{i}")];
    let mut want = vec!["torso".to_string()];
    want.extend(leg(0));
    want.extend(leg(1));
    want.push("Ball".into());
    assert_eq!(row_names(&m, "mtg_v2_base"), want);
    assert_eq!(m.action_dim, 8);
    assert_eq!(m.action_rows, (1..=8).collect::<Vec<_>>());
    assert_eq!((m.rows[1].dof, m.rows[2].dof), (Some(0), Some(1)));
}

#[test]
fn centipede_push_2_has_12_rows_in_v2_and_loses_only_the_target_in_v1() {
    let m = mtg("centipede_push_2");
    let v2 = row_names(&m, "mtg_v2_base");
    assert_eq!(v2.len(), 12);
    assert_eq!(&v2[..6], ["torso_0", "Aux 1_0", "$ Body 4_0", "Aux 2_0", "$ Body 5_0", "torso_1"]);
    assert_eq!(&v2[10..], ["Box", "Target"]);
    assert_eq!(m.action_dim, 9);
    let v1 = row_names(&m, "mtg_v1_base");
    assert_eq!(v1.len(), 11);
    assert_eq!(v1.last().unwrap(), "Box");
}

/// The MJCF that `mxt compile` writes carries everything the MTG needs: read
/// back, it gives the same graph.
#[test]
fn the_mtg_of_the_written_mjcf_is_the_same() {
    for env in GOLDEN.into_iter().chain(["ant_reach_handsup_3", "claw_push_2"]) {
        let scene = compile_env(env).unwrap();
        let xml = mxt_compiler::mjcf::write_mjcf(&scene);
        let back = mxt_compiler::mjcf::read_mjcf_str(&xml, env).unwrap_or_else(|e| panic!("{env}: {e}"));
        assert_eq!(build_mtg(&back).unwrap().to_json(), build_mtg(&scene).unwrap().to_json(), "{env}");
    }
}
