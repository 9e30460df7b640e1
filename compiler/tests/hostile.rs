//! Hostile input: whatever the bytes, the MJCF reader (and what runs on what
//! it returns) gives `Ok` or an error with a message, never a panic, a stack
//! overflow or an unbounded allocation. Inputs are generated here; the seeds
//! are the catalogue's compiled MJCF and the unimal fixtures (read in place).

#[path = "hostile/cases.rs"]
mod cases;

use cases::{mutations, number_cases, run, structural_cases, truncations, Case, Rng};
use mxt_compiler::catalogue::{Catalogue, Morphology};
use mxt_compiler::{compiled, compose, mjcf, mtg, urdf};

/// Reads `text`; a scene it returns must write out and read back to itself,
/// and compile, build its MTG and write URDF or give errors with messages.
/// Broken invariants panic (and fail the case).
fn check(text: &str) -> Result<(), String> {
    let scene = mjcf::read_mjcf_str(text, "hostile.xml").map_err(|e| e.to_string())?;
    let xml = mjcf::write_mjcf(&scene);
    let back = mjcf::read_mjcf_str(&xml, "hostile-reemitted.xml").unwrap_or_else(|e| panic!("re-emitted MJCF does not read back: {e}"));
    assert!(back == scene, "re-emitted MJCF reads back to a different scene");
    let not_empty = |e: mxt_compiler::Error| {
        let m = e.to_string();
        assert!(!m.trim().is_empty(), "an error with an empty message");
    };
    match compiled::compile(&scene) {
        Ok(c) => {
            for (i, b) in c.bodies.iter().enumerate() {
                let finite = b.mass.is_finite() && b.inertia.iter().chain(&b.ipos).chain(&b.iquat).all(|x| x.is_finite());
                assert!(finite, "body {i} compiles to non-finite mass or inertia: {b:?}");
            }
        }
        Err(e) => not_empty(e),
    }
    if scene.task.is_some() {
        if let Err(e) = mtg::build_mtg(&scene) {
            not_empty(e);
        }
    }
    if let Err(e) = urdf::write_urdf(&scene) {
        not_empty(e);
    }
    Ok(())
}

fn assert_none_failed(what: &str, cases: &[Case], failures: Vec<String>) {
    assert!(failures.is_empty(), "{what}: {} of {} cases failed:\n{}", failures.len(), cases.len(), failures.join("\n"));
}

/// The unimal fixtures (beside the repository; read in place, never copied).
fn unimal_fixtures(n: usize) -> Vec<(String, String)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/unimals");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("unimal fixtures at {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "xml"))
        .collect();
    files.sort();
    files
        .into_iter()
        .take(n)
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read_to_string(&p).unwrap()))
        .collect()
}

#[test]
fn deep_nesting_huge_sizes_bad_references_and_encodings() {
    let cases = structural_cases();
    assert_none_failed("structural", &cases, run(&cases, check));
}

#[test]
fn small_model_reads_and_compiles() {
    check(SMALL).unwrap();
}

#[test]
fn nan_inf_and_extreme_numbers_in_every_attribute() {
    let mut cases = Vec::new();
    number_cases("small", SMALL, &mut cases);
    assert!(cases.len() > 500, "{} cases", cases.len());
    assert_none_failed("numbers", &cases, run(&cases, check));
}

#[test]
fn truncated_and_mutated_models() {
    let mut cases = Vec::new();
    let mut rng = Rng::new(17);
    truncations("small", SMALL, 400, &mut cases);
    mutations("small", SMALL, 400, &mut rng, &mut cases);
    for (name, xml) in catalogue_seeds(3) {
        truncations(&name, &xml, 100, &mut cases);
        mutations(&name, &xml, 100, &mut rng, &mut cases);
    }
    for (name, xml) in unimal_fixtures(3) {
        truncations(&name, &xml, 100, &mut cases);
        mutations(&name, &xml, 100, &mut rng, &mut cases);
    }
    assert_none_failed("truncations and mutations", &cases, run(&cases, check));
}

#[test]
fn random_bytes() {
    let mut rng = Rng::new(3);
    let cases: Vec<Case> = (0..2000)
        .map(|i| {
            let len = rng.below(300);
            let mut b: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
            // Half of them start like MJCF, so the reader gets past the XML.
            if i % 2 == 0 {
                b.splice(0..0, b"<mujoco><worldbody><body>".iter().copied());
            }
            cases::case(format!("random bytes {i}"), String::from_utf8_lossy(&b), cases::Expect::Any)
        })
        .collect();
    assert_none_failed("random bytes", &cases, run(&cases, check));
}

/// Files: UTF-16 and invalid UTF-8 are I/O errors naming the path.
#[test]
fn files_that_are_not_utf8() {
    let dir = std::env::temp_dir().join(format!("mxt-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let utf16: Vec<u8> =
        [0xFF, 0xFE].into_iter().chain("<mujoco><worldbody/></mujoco>".encode_utf16().flat_map(u16::to_le_bytes)).collect();
    for (name, bytes) in [("utf16.xml", utf16), ("latin1.xml", b"<mujoco model=\"caf\xe9\"/>".to_vec())] {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        let err = mjcf::read_mjcf_file(&path).expect_err(name).to_string();
        assert!(err.contains(name), "{name}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Include chains: files nest bodies further than one file can; the body
/// depth still has MuJoCo's limit, and include counts theirs.
#[test]
fn long_include_chains() {
    let dir = std::env::temp_dir().join(format!("mxt-hostile-inc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // 300 files, each a body that includes the next.
    for i in 0..300 {
        let inner = if i + 1 < 300 { format!("<include file=\"f{}.xml\"/>", i + 1) } else { "<geom size=\"1\"/>".into() };
        std::fs::write(dir.join(format!("f{i}.xml")), format!("<mujoco><body>{inner}</body></mujoco>")).unwrap();
    }
    let main = dir.join("main.xml");
    std::fs::write(&main, "<mujoco><worldbody><include file=\"f0.xml\"/></worldbody></mujoco>").unwrap();
    let err = mjcf::read_mjcf_file(&main).expect_err("300 includes").to_string();
    assert!(err.contains("more than 256 included files"), "{err}");
    // Two files of 400 nested bodies each: 800 deep in all.
    let deep = |n: usize, inner: &str| format!("<mujoco>{}{inner}{}</mujoco>", "<body>".repeat(n), "</body>".repeat(n));
    std::fs::write(dir.join("d1.xml"), deep(400, "<geom size=\"1\"/>")).unwrap();
    std::fs::write(
        &main,
        format!("<mujoco><worldbody>{}<include file=\"d1.xml\"/>{}</worldbody></mujoco>", "<body>".repeat(400), "</body>".repeat(400)),
    )
    .unwrap();
    let err = mjcf::read_mjcf_file(&main).expect_err("800 deep").to_string();
    assert!(err.contains("bodies nested more than 498 levels deep, counting included files"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A small model that uses most of what the reader supports.
const SMALL: &str = r#"<mujoco model="small">
  <compiler angle="degree" eulerseq="xyz" autolimits="true" inertiafromgeom="auto"/>
  <option timestep="0.005" gravity="0 0 -9.81" integrator="RK4" cone="elliptic" impratio="2">
    <flag contact="enable" gravity="enable"/>
  </option>
  <size njmax="100" nconmax="50" nstack="1000"/>
  <default>
    <joint damping="0.5" armature="0.01" limited="true" range="-30 30"/>
    <geom friction="0.8 0.1 0.01" density="900" rgba="1 0 0 1"/>
    <default class="leg">
      <geom type="capsule" size="0.05"/>
      <joint axis="0 1 0" stiffness="1" springref="5"/>
      <default class="shin">
        <geom size="0.04" margin="0.01" gap="0.005" solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2"/>
      </default>
    </default>
    <motor ctrlrange="-1 1" gear="50"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1" conaffinity="1" condim="3"/>
    <site name="target" pos="1 0 0.1" size="0.05"/>
    <body name="torso" pos="0 0 0.75" euler="0 0 10">
      <freejoint name="root"/>
      <geom name="torso_geom" type="sphere" size="0.25" mass="5"/>
      <body name="thigh" childclass="leg" pos="0.2 0 0" axisangle="0 0 1 30">
        <joint name="hip" type="hinge" pos="0 0 0"/>
        <geom name="thigh_geom" fromto="0 0 0 0.4 0 0"/>
        <body name="shin" pos="0.4 0 0" xyaxes="1 0 0 0 1 0">
          <joint name="knee" class="shin" type="hinge" range="-60 0"/>
          <geom name="shin_geom" class="shin" fromto="0 0 0 0 0 -0.4"/>
          <site name="foot" pos="0 0 -0.4" size="0.02"/>
        </body>
      </body>
      <body name="arm" pos="-0.2 0 0" zaxis="0 1 1">
        <joint name="shoulder" type="ball" range="0 45"/>
        <joint name="slider" type="slide" axis="1 0 0" range="-0.1 0.1"/>
        <inertial pos="0 0 0" mass="1" fullinertia="0.1 0.2 0.3 0.01 0.02 0.03"/>
        <geom name="arm_geom" type="box" size="0.1 0.05 0.05"/>
      </body>
    </body>
    <body name="ball" pos="2 0 0.2" quat="1 0 0 0">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
      <geom name="ball_geom" type="ellipsoid" size="0.1 0.1 0.2"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip_motor" joint="hip"/>
    <position name="knee_pos" joint="knee" kp="10" ctrlrange="-1 0"/>
    <velocity name="slide_vel" joint="slider" kv="2"/>
    <general name="gen" joint="hip" gainprm="3" biasprm="0 -1 -0.1" biastype="affine" dyntype="filter" dynprm="0.1"/>
  </actuator>
  <contact>
    <exclude body1="thigh" body2="shin"/>
    <pair geom1="floor" geom2="ball_geom" condim="4" friction="1 1 0.01 0.001 0.001"/>
  </contact>
</mujoco>
"#;

/// Catalogue environments whose compiled MJCF seed the mutations: per family
/// and task (the name's first two words, `ant_push`), the smallest file; at
/// most `max`, in name order.
fn catalogue_seeds(max: usize) -> Vec<(String, String)> {
    let catalogue = Catalogue::load().expect("catalogue loads");
    let mut best: std::collections::BTreeMap<String, (String, String)> = std::collections::BTreeMap::new();
    for entry in catalogue.entries() {
        if !matches!(entry.spec.morphology, Morphology::Procedural(_)) {
            continue;
        }
        let name = entry.name().to_string();
        let key = name.split('_').take(2).collect::<Vec<_>>().join("_");
        let scene = compose::compile_env_in(&catalogue, &name).expect("catalogue env compiles");
        let xml = mjcf::write_mjcf(&scene);
        if !matches!(best.get(&key), Some((_, b)) if b.len() <= xml.len()) {
            best.insert(key, (name, xml));
        }
    }
    best.into_values().take(max).collect()
}

/// Writes the libFuzzer seed corpus (`fuzz/corpus/read_mjcf/`): the small
/// model above, the malformed-file corpus and catalogue MJCF. Run by hand:
/// `cargo test -p mxt-compiler --test hostile -- --ignored write_fuzz_seeds`.
#[test]
#[ignore]
fn write_fuzz_seeds() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = root.join("fuzz/corpus/read_mjcf");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("seed-small.xml"), SMALL).unwrap();
    for e in std::fs::read_dir(root.join("compiler/tests/malformed")).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        std::fs::copy(&p, dir.join(format!("seed-malformed-{name}"))).unwrap();
    }
    for (name, xml) in catalogue_seeds(usize::MAX) {
        println!("{name}: {} bytes", xml.len());
        std::fs::write(dir.join(format!("seed-{name}.xml")), xml).unwrap();
    }
}
