//! MTG and URDF of the unimal MJCF fixtures (MuJoCo names `torso/0`, `limb/k`,
//! two hinges on some bodies), read as plain scenes without a task.

use std::path::PathBuf;

use mxt_compiler::mjcf::read_mjcf_file;
use mxt_compiler::mtg::{build_mtg, LimbClass};
use mxt_compiler::scene::JointType;
use mxt_compiler::urdf::{link_names, write_urdf};

fn fixtures() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/unimals");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "xml"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_unimal_fixture_gives_an_aligned_graph_and_a_urdf() {
    let files = fixtures();
    assert!(files.len() >= 70, "{} fixtures", files.len());
    let mut two_hinge_bodies = 0;
    for f in &files {
        let scene = read_mjcf_file(f).unwrap();
        let m = build_mtg(&scene).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        // One row per hinge, one for a node without hinges (the free root).
        let expect: usize = m.nodes.iter().map(|n| n.joints.iter().filter(|j| j.kind == JointType::Hinge).count().max(1)).sum();
        assert_eq!(m.rows.len(), expect, "{}", f.display());
        assert_eq!(m.action_dim, scene.actuators.len());
        assert!(m.action_rows.iter().all(|&r| m.rows[r].action.is_some()));
        two_hinge_bodies += m.nodes.iter().filter(|n| n.rows.len() == 2).count();
        assert_eq!(m.nodes[0].limb_class, Some(LimbClass::Root), "{}", f.display());
        for n in &m.nodes[1..] {
            let me = m.nodes.iter().position(|x| x.name == n.name).unwrap();
            let leaf = !m.nodes.iter().any(|c| c.parent == Some(me));
            let class = n.limb_class.unwrap_or_else(|| panic!("{}: {} has no class", f.display(), n.name));
            if leaf {
                assert_eq!(class, LimbClass::Zeros, "{}: end effector {}", f.display(), n.name);
            } else {
                assert_ne!(class, LimbClass::Root);
            }
        }
        let urdf = write_urdf(&scene).unwrap();
        let robot = urdf_rs::read_from_string(&urdf).unwrap();
        for (_, link) in link_names(&scene).unwrap() {
            assert!(robot.links.iter().any(|l| l.name == link), "{}: {link}", f.display());
        }
    }
    assert!(two_hinge_bodies > 0, "some unimal bodies carry two hinges");
}
