//! The compiler's hostile MJCF cases (`compiler/tests/hostile/cases.rs`)
//! through the unimal importer: `Ok` or an error with a message, never a panic.

#[path = "../../compiler/tests/hostile/cases.rs"]
mod cases;

use cases::{mutations, run, structural_cases, truncations, Expect, Rng};
use mxt_unimal::import_unimal_str;

fn check(text: &str) -> Result<(), String> {
    import_unimal_str(text, "hostile.xml", "hostile").map(|_| ()).map_err(|e| e.to_string())
}

#[test]
fn hostile_mjcf_never_panics_the_importer() {
    let mut cases = structural_cases();
    // Models MuJoCo loads need not be unimals.
    for c in &mut cases {
        if matches!(c.expect, Expect::Ok) {
            c.expect = Expect::Any;
        }
    }
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/unimals");
    let mut files: Vec<_> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|x| x == "xml")).collect();
    files.sort();
    let mut rng = Rng::new(5);
    for p in files.iter().take(4) {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(p).unwrap();
        truncations(&name, &text, 100, &mut cases);
        mutations(&name, &text, 200, &mut rng, &mut cases);
    }
    let failures = run(&cases, check);
    assert!(failures.is_empty(), "{} of {} cases failed:\n{}", failures.len(), cases.len(), failures.join("\n"));
}
