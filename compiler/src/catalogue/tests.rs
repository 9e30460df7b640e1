use std::collections::BTreeSet;

use super::*;
use crate::compose;

fn catalogue() -> Catalogue {
    Catalogue::load().expect("the shipped catalogue loads")
}

/// The catalogue files as shipped, with `replace` swapped in for the file whose path ends with `file`.
fn files_with(file: &str, replace: &str) -> Vec<(String, String)> {
    FILES
        .iter()
        .map(|p| {
            let (text, label) = assets::asset(p).unwrap();
            if p.ends_with(file) {
                (replace.to_string(), label)
            } else {
                (text.into_owned(), label)
            }
        })
        .collect()
}

fn shipped(path: &str) -> String {
    assets::asset(path).unwrap().0.into_owned()
}

// ---- the paper's LaTeX tables, read from the reference copy of the paper ----

struct LatexRow {
    subdomain: String,
    name: String,
    d_min: Vec<f64>,
    d_max: Vec<f64>,
    marks: Vec<bool>,
}

fn latex() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/reference/000_78a9a9610dbd53a2.txt");
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The `tabular` body of the table labelled `label`.
fn tabular<'a>(tex: &'a str, label: &str) -> &'a str {
    let at = tex.find(&format!("\\label{{{label}}}")).unwrap_or_else(|| panic!("no table {label}"));
    let start = tex[..at].rfind("\\begin{tabular}").unwrap();
    let end = start + tex[start..].find("\\end{tabular}").unwrap();
    &tex[start..end]
}

fn latex_values(cell: &str) -> Vec<f64> {
    let c = cell.replace("\\{", "").replace("\\}", "");
    c.split(',').filter(|x| !x.trim().is_empty()).map(|x| x.trim().parse().unwrap()).collect()
}

fn latex_rows(tex: &str, label: &str, columns: usize) -> Vec<LatexRow> {
    let mut rows = Vec::new();
    let mut sub = String::new();
    for line in tabular(tex, label).lines() {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix("\\multirow{") {
            let open = rest.find("}{*}{").unwrap() + 5;
            let close = open + rest[open..].find('}').unwrap();
            sub = rest[open..close].replace("\\_", "_");
        } else if !line.starts_with('&') {
            continue;
        }
        let cells: Vec<&str> = line.trim_end_matches("\\\\").trim_end().trim_end_matches("\\\\").split('&').map(str::trim).collect();
        let mut marks: Vec<bool> = cells[4..].iter().map(|c| c.contains("\\CheckmarkBold")).collect();
        marks.resize(columns, false);
        rows.push(LatexRow {
            subdomain: sub.clone(),
            name: cells[1].replace("\\_", "_"),
            d_min: latex_values(cells[2]),
            d_max: latex_values(cells[3]),
            marks,
        });
    }
    rows
}

const TABLES: [(&str, &[&str]); 3] = [
    ("tab:zs_morph_entry", &["in_distribution", "morph_train", "morph_test", "12_env", "25_env"]),
    ("tab:zs_task_ood_entry", &["task_test", "ood_test"]),
    ("tab:zs_task_ood_entry_push", &["push_task_test", "push_ood_test"]),
];

/// The worm_push row that literally says `ant_push_3` means worm_push_3.
fn meant(row: &LatexRow) -> String {
    if row.subdomain == "worm_push" && row.name == "ant_push_3" {
        "worm_push_3".into()
    } else {
        row.name.clone()
    }
}

#[test]
fn paper_tables_are_in_the_catalogue_with_their_thresholds_and_divisions() {
    let tex = latex();
    let cat = catalogue();
    let mut literal = BTreeSet::new();
    for (label, columns) in TABLES {
        let rows = latex_rows(&tex, label, columns.len());
        assert!(!rows.is_empty(), "{label}");
        for row in &rows {
            literal.insert(row.name.clone());
            cat.entry(&row.name).unwrap_or_else(|e| panic!("{label}: {e}"));
            let e2 = cat.entry(&meant(row)).unwrap();
            assert_eq!(e2.d_min, row.d_min, "{label} {}", row.name);
            assert_eq!(e2.d_max, row.d_max, "{label} {}", row.name);
            let p = e2.paper.as_ref().unwrap_or_else(|| panic!("{} has no paper row", e2.name()));
            assert_eq!((p.table.as_str(), p.subdomain.as_str()), (label, row.subdomain.as_str()));
        }
        for (c, division) in columns.iter().enumerate() {
            let expected: Vec<String> = rows.iter().filter(|r| r.marks[c]).map(meant).collect();
            assert_eq!(cat.division(division).unwrap(), expected, "division {division}");
        }
    }
    assert_eq!(literal.len(), 124, "unique names of the three procedural tables, as printed");
    // The unimal table: 72 ids, 20 per task, d values per task.
    let body = tabular(&tex, "tab:unimal_id");
    let mut ids = Vec::new();
    let mut per_task: [Vec<String>; 3] = Default::default();
    for line in body.lines().map(str::trim).filter(|l| l.starts_with("5506-")) {
        let cells: Vec<&str> = line.trim_end_matches("\\\\").split('&').map(str::trim).collect();
        ids.push(cells[0].to_string());
        for (t, task) in ["reach", "touch", "reach_handsup"].iter().enumerate() {
            if cells.get(3 + t).is_some_and(|c| c.contains("\\CheckmarkBold")) {
                let name = format!("unimal_{task}_{}", cells[0]);
                let e = cat.entry(&name).unwrap();
                assert_eq!((e.d_min.clone(), e.d_max.clone()), (latex_values(cells[1]), latex_values(cells[2])), "{name}");
                per_task[t].push(name);
            }
        }
    }
    let mut known: Vec<&str> = cat.unimals().iter().map(|u| u.id.as_str()).collect();
    let mut ids_sorted: Vec<&str> = ids.iter().map(String::as_str).collect();
    known.sort_unstable();
    ids_sorted.sort_unstable();
    assert_eq!(known, ids_sorted, "the paper's 72 unimal ids are the catalogue's");
    for (t, division) in ["unimal_reach", "unimal_touch", "unimal_twisters"].iter().enumerate() {
        assert_eq!(per_task[t].len(), 20);
        assert_eq!(cat.division(division).unwrap(), per_task[t], "{division}");
    }
    let union: Vec<String> = per_task.concat();
    assert_eq!(cat.division("unimal_60").unwrap(), union);
}

#[test]
fn code_registered_counts() {
    let cat = catalogue();
    let registered = |unimal: bool| {
        cat.entries().iter().filter(|e| e.registered && matches!(e.spec.morphology, Morphology::Unimal { .. }) == unimal).count()
    };
    assert_eq!(registered(false), 573);
    assert_eq!(registered(true), 216);
    assert_eq!(cat.unimals().len(), 72);
    // Every name the code does not register is a paper-only form.
    for e in cat.entries().iter().filter(|e| !e.registered) {
        let n = e.name();
        let paper_form = n.starts_with("centipede_reach_hard_") || n.ends_with("_b") || n.contains("_b_l_") || n.contains("_b_r_");
        assert!(paper_form && e.paper.is_some(), "{n} is neither registered nor a paper-only form");
    }
    // A few registration rules by count (facts 6.4).
    let count = |f: &dyn Fn(&EnvSpec) -> bool| cat.entries().iter().filter(|e| e.registered && f(&e.spec)).count();
    let proc_of = |s: &EnvSpec| match &s.morphology {
        Morphology::Procedural(m) => Some(m.clone()),
        _ => None,
    };
    assert_eq!(count(&|s| s.task == "reach_hard" && proc_of(s).is_some_and(|m| m.size.is_some())), 20);
    assert_eq!(count(&|s| proc_of(s).is_some_and(|m| m.family == Family::Centipede && !m.missing.is_empty())), 216);
    assert_eq!(count(&|s| proc_of(s).is_some_and(|m| m.family == Family::Claw)), 25);
    assert_eq!(count(&|s| proc_of(s).is_some_and(|m| m.family == Family::Worm)), 12);
}

#[test]
fn every_name_parses_back_to_its_entry() {
    let cat = catalogue();
    for e in cat.entries() {
        assert_eq!(parse_with(e.name(), cat.tasks()).unwrap(), e.spec, "{}", e.name());
        assert_eq!(e.d_min.len(), e.d_max.len());
    }
    // Catalogue order is deterministic and grouped by morphology family.
    assert_eq!(catalogue().names(), cat.names());
    let kinds: Vec<&str> = unique_in_order(cat.entries().iter().map(|e| e.spec.morphology.kind()));
    assert_eq!(kinds, ["ant", "claw", "centipede", "worm", "unimal"]);
    assert_eq!(cat.names()[0], "ant_reach_2");
}

fn unique_in_order<'a>(v: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut out: Vec<&str> = Vec::new();
    for x in v {
        if out.last() != Some(&x) {
            assert!(!out.contains(&x), "{x} is not contiguous");
            out.push(x);
        }
    }
    out
}

#[test]
fn name_grammar() {
    let tasks = TaskSet::load().unwrap();
    let morph = |name: &str| match parse_with(name, &tasks).unwrap().morphology {
        Morphology::Procedural(m) => m,
        other => panic!("{other:?}"),
    };
    assert_eq!(morph("ant_reach_hard_4_b"), morph("ant_reach_hard_4_b_0"));
    assert_eq!(morph("ant_reach_hard_4_b").missing, vec![Missing::Shin { leg: 0 }]);
    assert_eq!(morph("centipede_push_3_b_l_1"), morph("centipede_push_3_b_4_1"));
    assert_eq!(morph("centipede_push_3_b_r_0").missing, vec![Missing::CentipedeShin { side: Side::Right, torso: 0 }]);
    assert_eq!(morph("centipede_reach_7_b_5_6_all").missing, vec![Missing::CentipedeLeg { side: Side::Right, torso: 6 }]);
    let m = morph("ant_push_5_mass_0.5_1.0_3.0");
    assert_eq!((m.family, m.n, m.mass, m.size), (Family::Ant, 5, Some(vec![0.5, 1.0, 3.0]), None));
    assert_eq!(morph("ant_reach_hard_2_size_0.8_1.0_1.5").size, Some(vec![0.8, 1.0, 1.5]));
    let s = parse_with("claw_reach_hard_handsup_5", &tasks).unwrap();
    assert_eq!((s.task.as_str(), morph("claw_reach_hard_handsup_5").family), ("reach_hard_handsup", Family::Claw));
    assert_eq!(parse_with("ant_reach_handsup2_3", &tasks).unwrap().task, "reach_handsup2");
    let u = parse_with("unimal_reach_handsup_5506-0-2-01-15-36-43", &tasks).unwrap();
    assert_eq!(u.morphology, Morphology::Unimal { id: "5506-0-2-01-15-36-43".into() });
    assert_eq!(u.task, "reach_handsup");
    // Not of the grammar's form.
    for bad in
        ["ant", "ant_reach", "antt_reach_3", "ant_reach_x", "ant_reach_03", "ant_reach_3_foo", "ant_reach_3_mass", "centipede_reach_3_b"]
    {
        assert!(matches!(parse_with(bad, &tasks), Err(ParseFail::NoMatch)), "{bad}");
    }
    // Of the form, with a bad part.
    for (bad, why) in [
        ("ant_reach_4_b_4", "leg 4"),
        ("centipede_push_3_b_l_3", "torso 3"),
        ("worm_reach_3", "no variant for worm"),
        ("ant_reach2_handsup_2", "n >= 3"),
        ("ant_reach_handsup_4_b_0", "leg 0"),
        ("worm_touch_3_b_0", "worm"),
        ("ant_reach_0", "n from 1"),
        ("ant_reach_4_mass_0.0_1.0", "positive"),
    ] {
        match parse_with(bad, &tasks) {
            Err(ParseFail::Bad(m)) => assert!(m.contains(why), "{bad}: {m}"),
            other => panic!("{bad}: {other:?}"),
        }
    }
}

#[test]
fn unknown_env_suggests_close_names() {
    let cat = catalogue();
    match cat.entry("ant_rech_4") {
        Err(Error::UnknownEnv { name, suggestions }) => {
            assert_eq!(name, "ant_rech_4");
            assert_eq!(suggestions.first().map(String::as_str), Some("ant_reach_4"));
            assert!(suggestions.len() <= 5 && !suggestions.is_empty());
        }
        other => panic!("{other:?}"),
    }
    // Parseable but not catalogued: still unknown to the catalogue.
    assert!(matches!(cat.entry("ant_reach_9"), Err(Error::UnknownEnv { .. })));
    let msg = parse_env_name("centipede_tuch_4").unwrap_err().to_string();
    assert!(msg.contains("unknown environment 'centipede_tuch_4'") && msg.contains("centipede_touch_4"), "{msg}");
    let msg = parse_env_name("ant_reach_4_b_9").unwrap_err().to_string();
    assert!(msg.contains("leg 9"), "{msg}");
    assert!(cat.suggest("zzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzz").is_empty());
}

#[test]
fn unknown_division_lists_known_ones() {
    let cat = catalogue();
    match cat.division("morph_tset") {
        Err(Error::UnknownDivision { name, known }) => {
            assert_eq!(name, "morph_tset");
            assert_eq!(known, cat.division_names());
            assert!(known.contains(&"morph_test".to_string()));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(cat.division("code_example").unwrap().len(), 10);
    assert_eq!(cat.division("code_ant_reach_zs_5_test").unwrap(), ["ant_reach_5"]);
}

#[test]
fn d_max_follows_the_distribution_mean_except_where_the_paper_says_otherwise() {
    use crate::task::Sampler;
    let tasks = TaskSet::load().unwrap();
    // (family, kind, goal slot) where the paper's number differs from the mean of the bounds.
    let exceptions = [("reach_handsup", "claw", 0, 1.4)];
    for fam in &tasks.families {
        for v in &fam.variants {
            for (slot, g) in v.goals.iter().enumerate() {
                let body = v.body(&g.body).unwrap();
                let mean = match &body.sampler {
                    Sampler::Annulus { r_min, r_max, .. } => 0.5 * (r_min + r_max),
                    Sampler::UniformZ { z_min, z_max } => 0.5 * (z_min + z_max),
                    // Push: mean target radius minus the mean radius of the box it is placed around.
                    Sampler::Sector { r_min, r_max, reference, .. } => match &v.body(reference).unwrap().sampler {
                        Sampler::Annulus { r_min: a, r_max: b, .. } => 0.5 * (r_min + r_max) - 0.5 * (a + b),
                        other => panic!("{other:?}"),
                    },
                };
                for kind in &v.morphologies {
                    let expected =
                        exceptions.iter().find(|(f, k, s, _)| *f == fam.family && k == kind && *s == slot).map(|e| e.3).unwrap_or(mean);
                    assert!((g.d_max - expected).abs() < 1e-12, "{} {kind} goal {slot}: d_max {} vs {expected}", fam.family, g.d_max);
                }
            }
        }
    }
}

#[test]
fn malformed_catalogue_data_names_file_and_field() {
    let tasks = TaskSet::load().unwrap();
    let check = |file: &str, text: &str, field: &str| {
        let err = Catalogue::parse(&files_with(file, text), tasks.clone()).unwrap_err();
        match &err {
            Error::Data { file: f, field: got, .. } => {
                assert!(f.ends_with(file), "{err}");
                assert_eq!(got, field, "{err}");
            }
            other => panic!("{other:?}"),
        }
    };
    let div = shipped("catalogue/divisions.toml");
    check("divisions.toml", &div.replacen("\"ant_reach_3\",", "\"ant_reach_33\",", 1), "division[0].envs[1]");
    check("divisions.toml", &div.replacen("name = \"morph_train\"", "name = \"Morph Train\"", 1), "division[1].name");
    check("divisions.toml", &div.replacen("union = [\"unimal_reach\"", "union = [\"unimal_nope\"", 1), "division[12].union[0]");
    check("divisions.toml", "[[division]]\nname = \"x\"\nsource = \"s\"\ndescription = \"d\"\n", "division[0].envs");
    check("divisions.toml", "[[division]\n", "(syntax)");
    let reg = shipped("catalogue/registered.toml");
    check("registered.toml", &reg.replacen("\"ant_reach_2\",", "\"ant_reach_2\",\n\"ant_reach_2\",", 1), "group[0].names[1]");
    check("registered.toml", &reg.replacen("\"ant_reach_2\",", "\"ant_raech_2\",", 1), "group[0].names[0]");
    check("registered.toml", &reg.replacen("rule = ", "rulez = ", 1), "group[0].rulez");
    let paper = shipped("catalogue/paper.toml");
    check("paper.toml", &paper.replacen("d_max = [8.75]", "d_max = [8.5]", 1), "table[0].subdomain[0].envs[0]");
    check("paper.toml", &paper.replacen("d_min = [0.1]", "d_min = [\"0.1\"]", 1), "table[0].subdomain[0].d_min[0]");
    let uni = shipped("catalogue/unimals.toml");
    check("unimals.toml", &uni.replacen("split = \"train\"", "split = \"dev\"", 1), "unimal[0].split");
}

#[test]
fn malformed_task_data_names_file_and_field() {
    let files = |replace: &str, with: &str| -> Vec<(String, String)> {
        assets::list("tasks")
            .into_iter()
            .map(|p| {
                let (t, l) = assets::asset(p).unwrap();
                let t = if p.ends_with("/push.toml") { t.replacen(replace, with, 1) } else { t.into_owned() };
                (t, l)
            })
            .collect()
    };
    let check = |replace: &str, with: &str, field: &str| {
        let err = TaskSet::parse(&files(replace, with)).unwrap_err();
        match &err {
            Error::Data { file, field: got, .. } => {
                assert!(file.ends_with("tasks/push.toml"), "{err}");
                assert_eq!(got, field, "{err}");
            }
            other => panic!("{other:?}"),
        }
    };
    assert!(TaskSet::parse(&files("", "")).is_ok());
    check("d_min = 1.0\n", "", "variant[0].goal[0].d_min");
    check("metric = \"xy\"", "metric = \"xz\"", "variant[0].goal[0].metric");
    check("reference = \"Box\"", "reference = \"Target\"", "variant[0].body[1].sampler.reference");
    check("targets = \"body:Box\"", "targets = \"body:Crate\"", "variant[0].goal[0].targets");
    check("morphologies = [\"centipede\"]", "morphologies = [\"ant\"]", "variant[1].morphologies");
    check("kind = \"moving\"", "kind = \"moving_fast\"", "variant[0].reward[1].kind");
    check("size = [1.0, 1.0, 0.75]", "size = [1.0, 1.0]", "variant[0].body[0].size");
    check("mass = 1.0", "mas = 1.0", "variant[0].body[0].mas");
    check("frame_skip = 10", "frame_skip = 0", "frame_skip");
    check("family = \"push\"", "family = \"pushing\"", "family");
}

#[test]
fn every_procedural_catalogue_env_compiles() {
    let cat = catalogue();
    let mut n = 0;
    for e in cat.entries() {
        if matches!(e.spec.morphology, Morphology::Unimal { .. }) {
            let err = compose::compile_env_in(&cat, e.name()).unwrap_err().to_string();
            assert!(err.contains("mxt-unimal"), "{err}");
            continue;
        }
        let scene = compose::compile_env_in(&cat, e.name()).unwrap_or_else(|err| panic!("{}: {err}", e.name()));
        let task = scene.task.as_ref().unwrap();
        assert_eq!(scene.model, e.name());
        assert_eq!(task.goals.iter().map(|g| g.d_min).collect::<Vec<_>>(), e.d_min, "{}", e.name());
        assert_eq!(task.goals.iter().map(|g| g.d_max).collect::<Vec<_>>(), e.d_max, "{}", e.name());
        if let Some(p) = &e.paper {
            assert_eq!(task.goals.len(), p.d_max.len(), "{}", e.name());
        }
        n += 1;
    }
    assert_eq!(n, 573 + cat.entries().iter().filter(|e| !e.registered).count());
}
