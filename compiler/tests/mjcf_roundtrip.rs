//! read(write(scene)) == scene, for random scenes and for every model we
//! can read; and writing is deterministic (a read-back scene writes the same bytes).

mod common_mjcf;

use common_mjcf::random::random_scene;
use common_mjcf::{suite_models, unimal_fixtures};
use mxt_compiler::mjcf::{read_mjcf_file, read_mjcf_str, write_mjcf};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn random_scenes_survive_write_then_read(seed in any::<u64>()) {
        let scene = random_scene(seed);
        let xml = write_mjcf(&scene);
        let back = read_mjcf_str(&xml, "random.xml").map_err(|e| TestCaseError::fail(format!("{e}\n{xml}")))?;
        prop_assert_eq!(&back, &scene);
        prop_assert_eq!(write_mjcf(&back), xml);
    }
}

fn check_round_trip(files: &[std::path::PathBuf]) {
    for f in files {
        let scene = read_mjcf_file(f).unwrap_or_else(|e| panic!("{e}"));
        let xml = write_mjcf(&scene);
        let back = read_mjcf_str(&xml, "re-emitted.xml").unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert_eq!(back, scene, "{}", f.display());
        assert_eq!(write_mjcf(&back), xml, "{}", f.display());
    }
}

#[test]
fn unimal_fixtures_survive_write_then_read() {
    check_round_trip(&unimal_fixtures());
}

#[test]
fn dm_control_models_survive_write_then_read() {
    check_round_trip(&suite_models());
}

#[test]
fn the_task_travels_in_custom_text() {
    let scene = (0..).map(random_scene).find(|s| s.task.is_some()).unwrap();
    let xml = write_mjcf(&scene);
    assert!(xml.contains("<text name=\"mxt_task\" data=\"{"), "{xml}");
    assert_eq!(read_mjcf_str(&xml, "t.xml").unwrap().task, scene.task);
}
