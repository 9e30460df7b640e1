//! The physics crate stays physics: its normal dependencies (and those of
//! the scene IR it reads) are a short, fixed list, so no file-format,
//! recording, learning or Python-spawning code can creep in unnoticed.
//! `cargo tree -p mxt-sim -e normal` shows the same; this test fails first.

/// The `[dependencies]` names of the manifest at `path` (relative to the
/// workspace root).
fn dependencies(path: &str) -> Vec<String> {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path);
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let mut in_deps = false;
    let mut names = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
            continue;
        }
        if in_deps && !line.is_empty() && !line.starts_with('#') {
            let name = line.split(['=', '.', ' ']).next().unwrap_or("").to_string();
            names.push(name);
        }
    }
    names.sort();
    names
}

#[test]
fn the_physics_crate_depends_on_math_scene_and_three_small_crates_only() {
    assert_eq!(dependencies("sim/Cargo.toml"), ["mxt-math", "mxt-scene", "rayon", "serde", "thiserror"]);
    assert_eq!(dependencies("scene/Cargo.toml"), ["mxt-math", "serde", "thiserror"]);
    assert_eq!(dependencies("math/Cargo.toml"), Vec::<String>::new());
}
