//! The environment catalogue and divisions (data in `assets/catalogue/`,
//! documented in `docs/catalogue.md`).
//!
//! The catalogue is the union of the names the original code registers
//! (`registered.toml`, plus `unimals.toml` for the unimal names) and the names
//! of the paper's appendix tables (`paper.toml`). Divisions (`divisions.toml`)
//! are named lists of catalogue names. An environment name encodes its
//! morphology and task; [`parse_env_name`] decodes it.

use std::cmp::Ordering;
use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::assets;
use crate::blueprint::{Family, Missing, MorphSpec, Side};
use crate::compose::data::{self, Table};
use crate::compose::taskdef::TaskSet;
use crate::error::{Error, Result};

/// The catalogue's data files, relative to `assets/`.
pub const FILES: [&str; 4] = ["catalogue/registered.toml", "catalogue/unimals.toml", "catalogue/paper.toml", "catalogue/divisions.toml"];

/// Largest leg or body count a name may ask for (a guard against typos such as `ant_reach_40`
/// turning into huge scenes; the blueprints set the real limits).
pub const MAX_N: u32 = 64;

/// What an environment name selects.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// The full environment name.
    pub name: String,
    pub morphology: Morphology,
    /// Task family (`reach`, `reach_hard`, `touch`, `push`, `reach_handsup`, ...).
    pub task: String,
}

/// The morphology part of an environment name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Morphology {
    /// A procedural morphology built from a blueprint.
    Procedural(MorphSpec),
    /// A unimal, imported from its MJCF by crate `mxt-unimal`.
    Unimal { id: String },
}

impl Morphology {
    /// The morphology kind task variants are keyed by: `ant`, `claw`, `centipede`, `worm`, `unimal`.
    pub fn kind(&self) -> &'static str {
        match self {
            Morphology::Procedural(m) => m.family.keyword(),
            Morphology::Unimal { .. } => "unimal",
        }
    }
}

/// One catalogue environment.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvEntry {
    pub spec: EnvSpec,
    /// The original code registers this name.
    pub registered: bool,
    /// The paper's table row, when the paper lists this environment.
    pub paper: Option<PaperRow>,
    /// Per goal slot: success threshold d_min and normalizer d_max, as the task defines them.
    pub d_min: Vec<f64>,
    pub d_max: Vec<f64>,
}

impl EnvEntry {
    pub fn name(&self) -> &str {
        &self.spec.name
    }
}

/// Where the paper lists an environment.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperRow {
    /// LaTeX label of the table (`tab:zs_morph_entry`, ...).
    pub table: String,
    /// The table's sub-domain (`ant_reach`, `ant_twisters`, ...).
    pub subdomain: String,
    /// The table's d_min and d_max, one value per goal slot.
    pub d_min: Vec<f64>,
    pub d_max: Vec<f64>,
}

/// A named list of catalogue environments.
#[derive(Clone, Debug, PartialEq)]
pub struct Division {
    pub name: String,
    /// Where it comes from (paper table and column, or the original code's config).
    pub source: String,
    pub description: String,
    pub envs: Vec<String>,
}

/// One unimal morphology of the original code.
#[derive(Clone, Debug, PartialEq)]
pub struct UnimalInfo {
    pub id: String,
    /// `train`, `test` or `train+test` (agent_list.csv).
    pub split: String,
    /// MetaMorph terrain mode of the source xml: `floor`, `vt`, `mvt`.
    pub mode: String,
}

/// The environment catalogue.
#[derive(Clone, Debug)]
pub struct Catalogue {
    entries: Vec<EnvEntry>,
    index: HashMap<String, usize>,
    divisions: Vec<Division>,
    unimals: Vec<UnimalInfo>,
    tasks: TaskSet,
}

impl Catalogue {
    /// Loads the catalogue from `assets/catalogue/` and the tasks from `assets/tasks/`.
    pub fn load() -> Result<Catalogue> {
        let tasks = TaskSet::load()?;
        let mut files = Vec::new();
        for path in FILES {
            let (text, label) = assets::asset(path)?;
            files.push((text.into_owned(), label));
        }
        Catalogue::parse(&files, tasks)
    }

    /// Builds the catalogue from the texts of [`FILES`] (in that order, as (text, label) pairs).
    pub fn parse(files: &[(String, String)], tasks: TaskSet) -> Result<Catalogue> {
        let [registered, unimals, paper, divisions] = files else {
            return Err(Error::invalid("catalogue", format!("expected the {} files {FILES:?}", FILES.len())));
        };
        let unimals = parse_unimals(unimals)?;
        let mut builder = Builder { tasks: &tasks, entries: Vec::new(), index: HashMap::new() };
        builder.registered(registered)?;
        for (task, field) in &unimals.1 {
            for u in &unimals.0 {
                builder.add(&format!("unimal_{task}_{}", u.id), true, None, &files[1].1, field)?;
            }
        }
        builder.paper(paper)?;
        let Builder { mut entries, .. } = builder;
        let unimal_rank: HashMap<&str, usize> = unimals.0.iter().enumerate().map(|(i, u)| (u.id.as_str(), i)).collect();
        for e in &entries {
            if let Morphology::Unimal { id } = &e.spec.morphology {
                if !unimal_rank.contains_key(id.as_str()) {
                    return Err(Error::data(&paper.1, "table", format!("'{}': unimal id '{id}' is not in {}", e.name(), files[1].1)));
                }
            }
        }
        entries.sort_by(|a, b| catalogue_order(&a.spec, &b.spec, &unimal_rank));
        let index = entries.iter().enumerate().map(|(i, e)| (e.spec.name.clone(), i)).collect();
        let mut cat = Catalogue { entries, index, divisions: Vec::new(), unimals: unimals.0, tasks };
        cat.divisions = parse_divisions(divisions, &cat)?;
        Ok(cat)
    }

    /// Every environment name, in catalogue order (morphology family, task family, size, variant).
    pub fn names(&self) -> Vec<&str> {
        self.entries.iter().map(|e| e.name()).collect()
    }

    /// Every entry, in catalogue order.
    pub fn entries(&self) -> &[EnvEntry] {
        &self.entries
    }

    /// The entry of `name`, or `Error::UnknownEnv` with the closest names.
    pub fn entry(&self, name: &str) -> Result<&EnvEntry> {
        match self.index.get(name) {
            Some(&i) => Ok(&self.entries[i]),
            None => Err(Error::UnknownEnv { name: name.to_string(), suggestions: self.suggest(name) }),
        }
    }

    /// Up to five catalogue names closest to `name` (edit distance, then catalogue order).
    pub fn suggest(&self, name: &str) -> Vec<String> {
        let mut scored: Vec<(usize, usize)> = self.entries.iter().enumerate().map(|(i, e)| (edit_distance(name, e.name()), i)).collect();
        scored.sort_unstable();
        let limit = (name.chars().count() / 2).max(3);
        scored.into_iter().filter(|(d, _)| *d <= limit).take(5).map(|(_, i)| self.entries[i].spec.name.clone()).collect()
    }

    /// Division names, in file order.
    pub fn division_names(&self) -> Vec<&str> {
        self.divisions.iter().map(|d| d.name.as_str()).collect()
    }

    /// Every division, in file order.
    pub fn divisions(&self) -> &[Division] {
        &self.divisions
    }

    /// The environment names of division `name`, or `Error::UnknownDivision`.
    pub fn division(&self, name: &str) -> Result<Vec<&str>> {
        self.division_info(name).map(|d| d.envs.iter().map(String::as_str).collect())
    }

    /// Division `name` with its source and description.
    pub fn division_info(&self, name: &str) -> Result<&Division> {
        self.divisions.iter().find(|d| d.name == name).ok_or_else(|| Error::UnknownDivision {
            name: name.to_string(),
            known: self.divisions.iter().map(|d| d.name.clone()).collect(),
        })
    }

    /// The unimal morphologies, in `unimals.toml` order.
    pub fn unimals(&self) -> &[UnimalInfo] {
        &self.unimals
    }

    /// The task definitions the catalogue was checked against.
    pub fn tasks(&self) -> &TaskSet {
        &self.tasks
    }
}

struct Builder<'a> {
    tasks: &'a TaskSet,
    entries: Vec<EnvEntry>,
    index: HashMap<String, usize>,
}

impl Builder<'_> {
    /// Adds `name` (or merges provenance into an existing entry).
    fn add(&mut self, name: &str, registered: bool, paper: Option<PaperRow>, file: &str, field: &str) -> Result<()> {
        if let Some(&i) = self.index.get(name) {
            let e = &mut self.entries[i];
            if registered && e.registered {
                return Err(Error::data(file, field, format!("'{name}' is listed twice")));
            }
            if paper.is_some() && e.paper.is_some() {
                return Err(Error::data(file, field, format!("'{name}' appears in two table rows")));
            }
            e.registered |= registered;
            if paper.is_some() {
                e.paper = paper;
            }
            return check_paper(e, file, field);
        }
        let spec = parse_with(name, self.tasks).map_err(|f| Error::data(file, field, format!("'{name}': {}", f.message())))?;
        let (d_min, d_max) = goal_thresholds(&spec, self.tasks).map_err(|m| Error::data(file, field, format!("'{name}': {m}")))?;
        let e = EnvEntry { spec, registered, paper, d_min, d_max };
        check_paper(&e, file, field)?;
        self.index.insert(name.to_string(), self.entries.len());
        self.entries.push(e);
        Ok(())
    }

    fn registered(&mut self, (text, label): &(String, String)) -> Result<()> {
        let root = data::parse(text, label)?;
        let t = Table::root(label, &root);
        t.only(&["group"])?;
        for g in t.tables("group")? {
            g.only(&["rule", "names"])?;
            g.str("rule")?;
            for (k, name) in g.str_list("names")?.into_iter().enumerate() {
                self.add(name, true, None, label, &format!("{}[{k}]", g.field("names")))?;
            }
        }
        Ok(())
    }

    fn paper(&mut self, (text, label): &(String, String)) -> Result<()> {
        let root = data::parse(text, label)?;
        let t = Table::root(label, &root);
        t.only(&["table"])?;
        for tab in t.tables("table")? {
            tab.only(&["label", "title", "subdomain"])?;
            let table = tab.str("label")?;
            tab.str("title")?;
            for sd in tab.tables("subdomain")? {
                sd.only(&["name", "d_min", "d_max", "envs", "typos"])?;
                let subdomain = sd.str("name")?;
                let (d_min, d_max) = (sd.f64_list("d_min")?, sd.f64_list("d_max")?);
                if d_min.len() != d_max.len() || d_min.is_empty() {
                    return Err(sd.err("d_max", "d_min and d_max need one value per goal slot each"));
                }
                let envs = sd.str_list("envs")?;
                for ty in sd.tables("typos")? {
                    ty.only(&["written", "meant"])?;
                    ty.str("written")?;
                    let meant = ty.str("meant")?;
                    if !envs.contains(&meant) {
                        return Err(ty.err("meant", format!("'{meant}' is not among this sub-domain's envs")));
                    }
                }
                for (k, name) in envs.into_iter().enumerate() {
                    let row =
                        PaperRow { table: table.to_string(), subdomain: subdomain.to_string(), d_min: d_min.clone(), d_max: d_max.clone() };
                    self.add(name, false, Some(row), label, &format!("{}[{k}]", sd.field("envs")))?;
                }
            }
        }
        Ok(())
    }
}

/// The task's values must equal the paper's wherever the paper gives them.
fn check_paper(e: &EnvEntry, file: &str, field: &str) -> Result<()> {
    if let Some(p) = &e.paper {
        if p.d_min != e.d_min || p.d_max != e.d_max {
            return Err(Error::data(
                file,
                field,
                format!(
                    "'{}': the paper's d_min {:?} / d_max {:?} differ from the task's {:?} / {:?} (assets/tasks/{}.toml)",
                    e.name(),
                    p.d_min,
                    p.d_max,
                    e.d_min,
                    e.d_max,
                    e.spec.task
                ),
            ));
        }
    }
    Ok(())
}

fn goal_thresholds(spec: &EnvSpec, tasks: &TaskSet) -> std::result::Result<(Vec<f64>, Vec<f64>), String> {
    let fam = tasks.family(&spec.task).ok_or_else(|| format!("no task family '{}'", spec.task))?;
    let v =
        fam.variant(spec.morphology.kind()).ok_or_else(|| format!("task '{}' has no variant for {}", spec.task, spec.morphology.kind()))?;
    Ok((v.goals.iter().map(|g| g.d_min).collect(), v.goals.iter().map(|g| g.d_max).collect()))
}

/// The unimals and the registered unimal tasks, each with its field path (for messages).
type UnimalData = (Vec<UnimalInfo>, Vec<(String, String)>);

fn parse_unimals((text, label): &(String, String)) -> Result<UnimalData> {
    let root = data::parse(text, label)?;
    let t = Table::root(label, &root);
    t.only(&["registered_tasks", "unimal"])?;
    let tasks: Vec<(String, String)> =
        t.str_list("registered_tasks")?.into_iter().enumerate().map(|(i, s)| (s.to_string(), format!("registered_tasks[{i}]"))).collect();
    let mut out: Vec<UnimalInfo> = Vec::new();
    for u in t.tables("unimal")? {
        u.only(&["id", "split", "mode"])?;
        let id = u.str("id")?;
        if !valid_unimal_id(id) {
            return Err(u.err("id", format!("'{id}' is not a unimal id (digits and dashes)")));
        }
        if out.iter().any(|o| o.id == id) {
            return Err(u.err("id", format!("'{id}' is listed twice")));
        }
        let split = u.str("split")?;
        if !["train", "test", "train+test"].contains(&split) {
            return Err(u.err("split", format!("'{split}': expected train, test or train+test")));
        }
        out.push(UnimalInfo { id: id.to_string(), split: split.to_string(), mode: u.str("mode")?.to_string() });
    }
    Ok((out, tasks))
}

fn parse_divisions((text, label): &(String, String), cat: &Catalogue) -> Result<Vec<Division>> {
    let root = data::parse(text, label)?;
    let t = Table::root(label, &root);
    t.only(&["division"])?;
    let mut out: Vec<Division> = Vec::new();
    for d in t.tables("division")? {
        d.only(&["name", "source", "description", "envs", "union"])?;
        let name = d.str("name")?;
        if name.is_empty() || !name.bytes().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'_') {
            return Err(d.err("name", format!("'{name}': division names are snake_case")));
        }
        if out.iter().any(|o| o.name == name) {
            return Err(d.err("name", format!("'{name}' is defined twice")));
        }
        let mut envs: Vec<String> = Vec::new();
        match (d.has("envs"), d.has("union")) {
            (true, false) => {
                for (k, e) in d.str_list("envs")?.into_iter().enumerate() {
                    let field = format!("{}[{k}]", d.field("envs"));
                    if let Err(err) = cat.entry(e) {
                        return Err(Error::data(label, field, err.to_string()));
                    }
                    if envs.iter().any(|x| x == e) {
                        return Err(Error::data(label, field, format!("'{e}' is listed twice")));
                    }
                    envs.push(e.to_string());
                }
            }
            (false, true) => {
                for (k, part) in d.str_list("union")?.into_iter().enumerate() {
                    let earlier = out.iter().find(|o| o.name == part).ok_or_else(|| {
                        Error::data(label, format!("{}[{k}]", d.field("union")), format!("'{part}' is not a division defined earlier"))
                    })?;
                    for e in &earlier.envs {
                        if !envs.contains(e) {
                            envs.push(e.clone());
                        }
                    }
                }
            }
            _ => return Err(d.err("envs", "a division has exactly one of `envs` and `union`")),
        }
        if envs.is_empty() {
            return Err(d.err("envs", "a division must not be empty"));
        }
        out.push(Division {
            name: name.to_string(),
            source: d.str("source")?.to_string(),
            description: d.str("description")?.to_string(),
            envs,
        });
    }
    Ok(out)
}

/// Why a name does not parse.
#[derive(Debug)]
enum ParseFail {
    /// Not of the form `<morphology>_<task>_<n>[variant]` or `unimal_<task>_<id>`.
    NoMatch,
    /// Of that form, with a bad part.
    Bad(String),
}

impl ParseFail {
    fn message(&self) -> String {
        match self {
            ParseFail::NoMatch => "not of the form <morphology>_<task>_<n>[_variant] or unimal_<task>_<id>".into(),
            ParseFail::Bad(m) => m.clone(),
        }
    }
}

/// Decodes an environment name into its morphology and task.
///
/// Grammar (docs/catalogue.md): `<family>_<task>_<n>` followed by at most one
/// missing-part marker (`_b` = leg 0, `_b_<j>`; centipede `_b_<4|5|l|r>_<j>`
/// with optional `_all`), then optional `_mass_<v>_<v>...` and `_size_<v>_<v>...`;
/// or `unimal_<task>_<id>`. The task must have a variant for the morphology.
/// The name need not be in the catalogue. Names of the wrong form give
/// `Error::UnknownEnv` with the closest catalogue names; names of the right form
/// with a bad part (a leg index out of range, a task the morphology lacks) give
/// `Error::Invalid` saying why.
pub fn parse_env_name(name: &str) -> Result<EnvSpec> {
    let tasks = TaskSet::load()?;
    parse_with(name, &tasks).map_err(|f| match f {
        ParseFail::NoMatch => {
            let suggestions = Catalogue::load().map(|c| c.suggest(name)).unwrap_or_default();
            Error::UnknownEnv { name: name.to_string(), suggestions }
        }
        ParseFail::Bad(m) => Error::invalid(format!("environment '{name}'"), m),
    })
}

fn parse_with(name: &str, tasks: &TaskSet) -> std::result::Result<EnvSpec, ParseFail> {
    let (morph, rest) = name.split_once('_').ok_or(ParseFail::NoMatch)?;
    let family = match morph {
        "ant" => Some(Family::Ant),
        "claw" => Some(Family::Claw),
        "centipede" => Some(Family::Centipede),
        "worm" => Some(Family::Worm),
        "unimal" => None,
        _ => return Err(ParseFail::NoMatch),
    };
    let (task, args) = tasks
        .names_longest_first()
        .into_iter()
        .find_map(|t| rest.strip_prefix(t).and_then(|r| r.strip_prefix('_')).map(|r| (t, r)))
        .ok_or(ParseFail::NoMatch)?;
    let fam = tasks.family(task).ok_or(ParseFail::NoMatch)?;
    let morphology = match family {
        None => {
            if !valid_unimal_id(args) {
                return Err(ParseFail::NoMatch);
            }
            Morphology::Unimal { id: args.to_string() }
        }
        Some(family) => Morphology::Procedural(parse_morph(family, args)?),
    };
    let kind = morphology.kind();
    let variant = fam.variant(kind).ok_or_else(|| {
        ParseFail::Bad(format!("task '{task}' has no variant for {kind} ({} serves: {})", fam.file, fam.kinds().join(", ")))
    })?;
    if let Morphology::Procedural(m) = &morphology {
        if m.n < variant.min_n {
            return Err(ParseFail::Bad(format!("task '{task}' needs {kind} n >= {}, got {}", variant.min_n, m.n)));
        }
        if matches!(m.family, Family::Ant | Family::Claw) {
            for k in variant.named_limbs() {
                if k >= m.n {
                    return Err(ParseFail::Bad(format!("task '{task}' singles out leg {k}, but there are legs 0 to {} only", m.n - 1)));
                }
                if m.missing.iter().any(|x| matches!(x, Missing::Shin { leg } if *leg == k)) {
                    return Err(ParseFail::Bad(format!("task '{task}' singles out leg {k}, whose shin is removed")));
                }
            }
        }
    }
    Ok(EnvSpec { name: name.to_string(), morphology, task: task.to_string() })
}

fn valid_unimal_id(id: &str) -> bool {
    !id.is_empty() && id.bytes().all(|c| c.is_ascii_digit() || c == b'-') && id.bytes().any(|c| c.is_ascii_digit())
}

/// A canonical decimal integer (no sign, no leading zeros).
fn int_token(s: &str) -> Option<u32> {
    if s.is_empty() || !s.bytes().all(|c| c.is_ascii_digit()) || (s.len() > 1 && s.starts_with('0')) {
        return None;
    }
    s.parse().ok()
}

fn float_token(s: &str) -> Option<f64> {
    if s.is_empty() || !s.bytes().all(|c| c.is_ascii_digit() || c == b'.') {
        return None;
    }
    s.parse().ok()
}

fn parse_morph(family: Family, args: &str) -> std::result::Result<MorphSpec, ParseFail> {
    let tok: Vec<&str> = args.split('_').collect();
    let n = int_token(tok[0]).ok_or(ParseFail::NoMatch)?;
    let kw = family.keyword();
    let n_min = match family {
        Family::Ant | Family::Claw => 1,
        Family::Centipede | Family::Worm => 2,
    };
    if n < n_min || n > MAX_N {
        return Err(ParseFail::Bad(format!("{kw} takes n from {n_min} to {MAX_N}, got {n}")));
    }
    let mut i = 1;
    let mut missing = Vec::new();
    if tok.get(i) == Some(&"b") {
        i += 1;
        match family {
            Family::Ant | Family::Claw => {
                // The paper's `_b` (no index) removes leg 0's shin.
                let leg = match tok.get(i).and_then(|t| int_token(t)) {
                    Some(j) => {
                        i += 1;
                        j
                    }
                    None => 0,
                };
                if leg >= n {
                    return Err(ParseFail::Bad(format!("leg {leg} does not exist: {kw} with n = {n} has legs 0 to {}", n - 1)));
                }
                missing.push(Missing::Shin { leg });
            }
            Family::Centipede => {
                let side = match tok.get(i).copied() {
                    Some("4" | "l") => Side::Left,
                    Some("5" | "r") => Side::Right,
                    _ => return Err(ParseFail::NoMatch),
                };
                let torso = tok.get(i + 1).and_then(|t| int_token(t)).ok_or(ParseFail::NoMatch)?;
                i += 2;
                if torso >= n {
                    return Err(ParseFail::Bad(format!("torso {torso} does not exist: centipede with n = {n} has torsos 0 to {}", n - 1)));
                }
                if tok.get(i) == Some(&"all") {
                    i += 1;
                    missing.push(Missing::CentipedeLeg { side, torso });
                } else {
                    missing.push(Missing::CentipedeShin { side, torso });
                }
            }
            Family::Worm => return Err(ParseFail::Bad("a worm has no legs to remove parts of".into())),
        }
    }
    let mut lists = [None, None];
    for (slot, key) in ["mass", "size"].into_iter().enumerate() {
        if tok.get(i) != Some(&key) {
            continue;
        }
        i += 1;
        let mut values = Vec::new();
        while let Some(v) = tok.get(i).and_then(|t| float_token(t)) {
            values.push(v);
            i += 1;
        }
        if values.is_empty() {
            return Err(ParseFail::NoMatch);
        }
        if let Some(bad) = values.iter().find(|v| **v <= 0.0) {
            return Err(ParseFail::Bad(format!("{key} values must be positive, got {bad}")));
        }
        if family == Family::Worm {
            return Err(ParseFail::Bad(format!("a worm has no legs, so a {key} list does not apply")));
        }
        lists[slot] = Some(values);
    }
    if i != tok.len() {
        return Err(ParseFail::NoMatch);
    }
    let [mass, size] = lists;
    Ok(MorphSpec { family, n, missing, mass, size })
}

/// Catalogue order: morphology family (ant, claw, centipede, worm, unimal),
/// task family (reach, reach_hard, touch, push, the hands-up tasks), n (unimal:
/// `unimals.toml` order), then the variant (plain, missing part, mass, size), then the name.
fn catalogue_order(a: &EnvSpec, b: &EnvSpec, unimal_rank: &HashMap<&str, usize>) -> Ordering {
    const MORPHS: [&str; 5] = ["ant", "claw", "centipede", "worm", "unimal"];
    const TASKS: [&str; 8] =
        ["reach", "reach_hard", "touch", "push", "reach_handsup", "reach_hard_handsup", "reach2_handsup", "reach_handsup2"];
    let morph = |s: &EnvSpec| MORPHS.iter().position(|m| *m == s.morphology.kind()).unwrap_or(MORPHS.len());
    let task = |s: &EnvSpec| (TASKS.iter().position(|t| *t == s.task).unwrap_or(TASKS.len()), s.task.clone());
    morph(a)
        .cmp(&morph(b))
        .then_with(|| task(a).cmp(&task(b)))
        .then_with(|| match (&a.morphology, &b.morphology) {
            (Morphology::Procedural(x), Morphology::Procedural(y)) => morph_order(x, y),
            (Morphology::Unimal { id: x }, Morphology::Unimal { id: y }) => {
                let r = |id: &str| unimal_rank.get(id).copied().unwrap_or(usize::MAX);
                r(x).cmp(&r(y)).then_with(|| x.cmp(y))
            }
            _ => Ordering::Equal,
        })
        .then_with(|| a.name.cmp(&b.name))
}

fn morph_order(a: &MorphSpec, b: &MorphSpec) -> Ordering {
    let class = |m: &MorphSpec| {
        if !m.missing.is_empty() {
            1
        } else if m.mass.is_some() {
            2
        } else if m.size.is_some() {
            3
        } else {
            0
        }
    };
    let missing_key = |m: &MorphSpec| -> Vec<(u8, u8, u32)> {
        m.missing
            .iter()
            .map(|x| match *x {
                Missing::Shin { leg } => (0, 0, leg),
                Missing::CentipedeShin { side, torso } => (0, side as u8, torso),
                Missing::CentipedeLeg { side, torso } => (1, side as u8, torso),
            })
            .collect()
    };
    let list = |l: &Option<Vec<f64>>, r: &Option<Vec<f64>>| -> Ordering {
        let (l, r) = (l.as_deref().unwrap_or(&[]), r.as_deref().unwrap_or(&[]));
        for (x, y) in l.iter().zip(r) {
            match x.total_cmp(y) {
                Ordering::Equal => continue,
                o => return o,
            }
        }
        l.len().cmp(&r.len())
    };
    a.n.cmp(&b.n)
        .then_with(|| class(a).cmp(&class(b)))
        .then_with(|| missing_key(a).cmp(&missing_key(b)))
        .then_with(|| list(&a.mass, &b.mass))
        .then_with(|| list(&a.size, &b.size))
}

/// Levenshtein distance over characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.chars().enumerate() {
        cur[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests;
