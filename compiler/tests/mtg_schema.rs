//! Emitted MTG files validate against the committed JSON Schema
//! (docs/mtg.schema.json), and the schema rejects what it should.

mod mtg_common;

use mtg_common::*;
use mxt_compiler::compose;
use mxt_compiler::mtg::{build_mtg, MTG_VERSION};
use serde_json::Value;

fn validator() -> jsonschema::Validator {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/mtg.schema.json");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let schema: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(schema["properties"]["version"]["const"], MTG_VERSION, "the schema pins MTG_VERSION");
    jsonschema::validator_for(&schema).unwrap()
}

fn errors(v: &jsonschema::Validator, doc: &Value) -> Vec<String> {
    v.iter_errors(doc).map(|e| format!("{} at {}", e, e.instance_path)).collect()
}

#[test]
fn emitted_mtgs_validate() {
    let v = validator();
    let mut scenes = vec![ant_handsup(3)];
    let (s, feet) = claw(2);
    scenes.push(with_reach(s, &feet, "torso"));
    let (s, _) = ant(2, None);
    scenes.push(s);
    for name in ["ant_reach_4", "claw_push_3", "centipede_push_2", "worm_touch_3", "ant_reach2_handsup_4", "ant_reach_handsup2_3"] {
        scenes.push(compose::compile_env(name).unwrap());
    }
    for scene in &scenes {
        let doc: Value = serde_json::from_str(&build_mtg(scene).unwrap().to_json()).unwrap();
        let errs = errors(&v, &doc);
        assert!(errs.is_empty(), "{}: {errs:#?}", scene.model);
    }
}

#[test]
fn the_schema_rejects_broken_documents() {
    let v = validator();
    let (s, feet) = ant(2, None);
    let good: Value = serde_json::from_str(&build_mtg(&with_reach(s, &feet, "torso")).unwrap().to_json()).unwrap();
    assert!(v.is_valid(&good));
    let mut cases: Vec<(&str, Value)> = Vec::new();
    let mut d = good.clone();
    d["version"] = 2.into();
    cases.push(("future version", d));
    let mut d = good.clone();
    d.as_object_mut().unwrap().remove("rows");
    cases.push(("missing rows", d));
    let mut d = good.clone();
    d["nodes"][1]["kind"] = "limb".into();
    cases.push(("unknown node kind", d));
    let mut d = good.clone();
    d["rows"][1]["static"]["dof_index"] = serde_json::json!([0.5, 0, 0]);
    cases.push(("non-binary one-hot", d));
    let mut d = good.clone();
    d["layouts"][0]["columns"][0]["feature"] = "torque".into();
    cases.push(("unknown feature", d));
    let mut d = good.clone();
    d["extra"] = true.into();
    cases.push(("unknown field", d));
    for (what, doc) in cases {
        assert!(!v.is_valid(&doc), "{what} should be rejected");
    }
}
