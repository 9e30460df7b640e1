//! Contacts and constraint rows against MuJoCo 4.0.1, on states taken from
//! MuJoCo rollouts (MuJoCo steps under random controls; its qpos and qvel are
//! then set in mxt's Data): every MxT family on the floor, unimals, and
//! random contact models from `mxt_oracle::randgen`.
//!
//! Contacts are matched by geom pair (then by order within the pair, which
//! is MuJoCo's); rows by (type, id) for friction loss and limits, and through
//! their contact for contact rows. Compared: contact pos, frame, dist,
//! dim, mu; rows' efc_J, efc_pos, efc_margin, efc_frictionloss,
//! efc_diagApprox, efc_R, efc_D, efc_vel, efc_aref.

mod common;

use std::collections::BTreeMap;

use common::Oracle;
use mxt_compiler::compose::compile_env;
use mxt_compiler::mjcf::{read_mjcf_str, write_mjcf};
use mxt_compiler::scene::Scene;
use mxt_oracle::randgen::random_contact_mjcf;
use mxt_sim::efc::ConstraintType;
use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};

/// Contact geometry tolerance (absolute).
const CONTACT_TOL: f64 = 1e-9;
/// Row tolerance: |mxt - MuJoCo| / max(1, |MuJoCo|).
const ROW_TOL: f64 = 1e-9;

#[derive(Default)]
struct Report {
    states: usize,
    contacts: usize,
    rows: usize,
    rows_by_type: BTreeMap<&'static str, usize>,
    /// Worst error per quantity, with where it happened.
    worst: BTreeMap<&'static str, (f64, String)>,
    failures: Vec<String>,
}

impl Report {
    fn err(&mut self, what: &'static str, e: f64, tol: f64, wher: &dyn Fn() -> String) {
        let w = self.worst.entry(what).or_insert((0.0, String::new()));
        if e > w.0 || e.is_nan() {
            *w = (e, wher());
        }
        let bad = e.is_nan() || e > tol;
        if bad && self.failures.len() < 40 {
            self.failures.push(format!("{what}: error {e:.3e} at {}", wher()));
        }
    }

    fn fail(&mut self, msg: String) {
        if self.failures.len() < 40 {
            self.failures.push(msg);
        }
    }

    fn merge(&mut self, o: Report) {
        self.states += o.states;
        self.contacts += o.contacts;
        self.rows += o.rows;
        for (k, n) in o.rows_by_type {
            *self.rows_by_type.entry(k).or_default() += n;
        }
        for (k, (e, w)) in o.worst {
            let s = self.worst.entry(k).or_insert((0.0, String::new()));
            if e > s.0 || e.is_nan() {
                *s = (e, w);
            }
        }
        self.failures.extend(o.failures);
    }

    fn print(&self, title: &str) {
        println!("{title}: {} states, {} contacts, {} rows {:?}", self.states, self.contacts, self.rows, self.rows_by_type);
        for (k, (e, w)) in &self.worst {
            println!("  {k:<18} {e:9.2e}  ({w})");
        }
    }

    fn assert_clean(&self, title: &str) {
        self.print(title);
        assert!(self.failures.is_empty(), "{title}: {} failures:\n  {}", self.failures.len(), self.failures.join("\n  "));
    }
}

fn type_name(t: ConstraintType) -> &'static str {
    match t {
        ConstraintType::Equality => "equality",
        ConstraintType::FrictionDof => "friction_dof",
        ConstraintType::FrictionTendon => "friction_tendon",
        ConstraintType::LimitJoint => "limit_joint",
        ConstraintType::LimitTendon => "limit_tendon",
        ConstraintType::ContactFrictionless => "contact_frictionless",
        ConstraintType::ContactPyramidal => "contact_pyramidal",
        ConstraintType::ContactElliptic => "contact_elliptic",
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

/// Compares mxt's contacts and rows with MuJoCo's at MuJoCo's current state.
fn compare_now(o: &mut Oracle, om: common::Model, m: &Model, d: &mut Data, what: &str, rep: &mut Report) {
    o.call(om, "mj_forward", 1);
    let st = o.data_fields(om, &["qpos", "qvel"]);
    d.qpos.copy_from_slice(&st["qpos"].data);
    d.qvel.copy_from_slice(&st["qvel"].data);
    mxt_sim::fwd_position(m, d);
    mxt_sim::fwd_velocity(m, d);
    let oc = o.contacts(om);
    let oe = o.efc(om);
    rep.states += 1;
    let ours = d.contact.as_slice();
    if d.contact.dropped() > 0 || d.efc.overflow > 0 {
        rep.fail(format!("{what}: dropped {} contacts, {} rows overflow", d.contact.dropped(), d.efc.overflow));
    }

    // Contacts by geom pair, then order within the pair.
    let mut seen: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    let mut matched: Vec<Option<usize>> = Vec::with_capacity(oc.len());
    for c in &oc {
        let key = (c.geom1 as usize, c.geom2 as usize);
        let k = seen.entry(key).or_default();
        let mine = ours.iter().enumerate().filter(|(_, x)| (x.geom[0], x.geom[1]) == key).map(|(i, _)| i).nth(*k);
        *k += 1;
        matched.push(mine);
    }
    let mut count_ours: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    for c in ours {
        *count_ours.entry((c.geom[0], c.geom[1])).or_default() += 1;
    }
    if count_ours != seen {
        rep.fail(format!("{what}: contacts per geom pair differ: mxt {count_ours:?}, MuJoCo {seen:?}"));
        return;
    }
    for (ci, c) in oc.iter().enumerate() {
        let Some(j) = matched[ci] else { continue };
        let mine = &ours[j];
        rep.contacts += 1;
        let wher = || format!("{what}, contact {ci} (geoms {} {})", c.geom1, c.geom2);
        rep.err("contact dist", (mine.dist - c.dist).abs(), CONTACT_TOL, &wher);
        let ep = (0..3).map(|k| (mine.pos[k] - c.pos[k]).abs()).fold(0.0, f64::max);
        rep.err("contact pos", ep, CONTACT_TOL, &wher);
        let ef = (0..9).map(|k| (mine.frame[k] - c.frame[k]).abs()).fold(0.0, f64::max);
        rep.err("contact frame", ef, CONTACT_TOL, &wher);
        rep.err("contact mu", rel(mine.mu, c.mu), ROW_TOL, &wher);
        if mine.dim as i64 != c.dim || (mine.efc_address == usize::MAX) != (c.efc_address < 0) {
            rep.fail(format!("{}: dim {} / {}, rows {} / {}", wher(), mine.dim, c.dim, mine.efc_address != usize::MAX, c.efc_address >= 0));
        }
    }

    // Rows: MuJoCo row index -> mxt row index.
    let otype = oe.get("efc_type").to_vec();
    let oid = oe.get("efc_id").to_vec();
    let efc = &d.efc;
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    let mut seen_rows: BTreeMap<(i32, usize), usize> = BTreeMap::new();
    for r in 0..oe.nefc {
        let t = ConstraintType::from_code(otype[r] as i32).expect("known row type");
        if t.is_contact() {
            continue;
        }
        let key = (t.code(), oid[r] as usize);
        let k = seen_rows.entry(key).or_default();
        let mine = (0..efc.nefc).filter(|&i| efc.efc_type[i] == t && efc.efc_id[i] == key.1).nth(*k);
        *k += 1;
        match mine {
            Some(i) => pairs.push((r, i)),
            None => rep.fail(format!("{what}: MuJoCo row {r} ({t:?} id {}) missing in mxt", key.1)),
        }
    }
    let ours_noncontact = (0..efc.nefc).filter(|&i| !efc.efc_type[i].is_contact()).count();
    if ours_noncontact != seen_rows.values().sum::<usize>() {
        rep.fail(format!("{what}: mxt has {ours_noncontact} non-contact rows, MuJoCo {}", seen_rows.values().sum::<usize>()));
    }
    let mut ours_contact_rows = 0;
    for (ci, c) in oc.iter().enumerate() {
        let (Some(j), true) = (matched[ci], c.efc_address >= 0) else { continue };
        let mine = &ours[j];
        if mine.efc_address == usize::MAX {
            continue;
        }
        let a = c.efc_address as usize;
        let n = (a..oe.nefc)
            .take_while(|&r| oid[r] as usize == ci && ConstraintType::from_code(otype[r] as i32).is_some_and(|t| t.is_contact()))
            .count();
        let nm = (mine.efc_address..efc.nefc).take_while(|&r| efc.efc_id[r] == j && efc.efc_type[r].is_contact()).count();
        if n != nm {
            rep.fail(format!("{what}: contact {ci} has {n} rows in MuJoCo, {nm} in mxt"));
            continue;
        }
        ours_contact_rows += n;
        for k in 0..n {
            pairs.push((a + k, mine.efc_address + k));
        }
    }
    let total_contact_rows = (0..efc.nefc).filter(|&i| efc.efc_type[i].is_contact()).count();
    if total_contact_rows != ours_contact_rows {
        rep.fail(format!("{what}: mxt has {total_contact_rows} contact rows, {ours_contact_rows} matched"));
    }

    let fields: [(&'static str, &str, &[f64]); 9] = [
        ("efc_pos", "efc_pos", &efc.efc_pos),
        ("efc_margin", "efc_margin", &efc.efc_margin),
        ("efc_frictionloss", "efc_frictionloss", &efc.efc_frictionloss),
        ("efc_diagApprox", "efc_diagA", &efc.efc_diagApprox),
        ("efc_R", "efc_R", &efc.efc_R),
        ("efc_D", "efc_D", &efc.efc_D),
        ("efc_vel", "efc_vel", &efc.efc_vel),
        ("efc_aref", "efc_aref", &efc.efc_aref),
        ("efc_type", "efc_type", &[]),
    ];
    for &(r, i) in &pairs {
        rep.rows += 1;
        *rep.rows_by_type.entry(type_name(efc.efc_type[i])).or_default() += 1;
        let wher = || format!("{what}, MuJoCo row {r} ({:?} id {})", efc.efc_type[i], efc.efc_id[i]);
        if efc.efc_type[i].code() != otype[r] as i32 {
            rep.fail(format!("{}: mxt type {:?}", wher(), efc.efc_type[i]));
        }
        for (name, theirs, mine) in &fields {
            if mine.is_empty() {
                continue;
            }
            rep.err(name, rel(mine[i], oe.get(theirs)[r]), ROW_TOL, &wher);
        }
        let ej = (0..m.nv).map(|k| rel(efc.j_at(i, k), oe.j_at(r, k))).fold(0.0, f64::max);
        rep.err("efc_J", ej, ROW_TOL, &wher);
    }
}

/// Loads `scene` in both, then compares at `snapshots` states of each of
/// `seeds` MuJoCo rollouts under random controls (`steps` steps apart).
fn run_rollouts(o: &mut Oracle, scene: &Scene, xml: &str, label: &str, seeds: u64, snapshots: usize, steps: usize) -> Report {
    let m = Model::from_scene(scene).unwrap_or_else(|e| panic!("{label}: Model::from_scene: {e}"));
    let mut d = Data::new(&m);
    let om = o.load_xml(xml);
    assert_eq!((m.nq, m.nv, m.ngeom), (om.nq, om.nv, om.ngeom), "{label}: sizes");
    let range = o.model_field(om, "actuator_ctrlrange");
    let mut rep = Report::default();
    // mj_setConst's quantities the rows' diagonal approximation uses.
    let w = o.model_fields(om, &["dof_invweight0", "body_invweight0"]);
    for (name, mine) in [("dof_invweight0", &m.dof_invweight0), ("body_invweight0", &m.body_invweight0)] {
        let theirs = &w[name].data;
        assert_eq!(mine.len(), theirs.len(), "{label}: {name} length");
        let e = mine.iter().zip(theirs).map(|(a, b)| rel(*a, *b)).fold(0.0, f64::max);
        rep.err(if name == "dof_invweight0" { "dof_invweight0" } else { "body_invweight0" }, e, ROW_TOL, &|| label.to_string());
    }
    for seed in 0..seeds {
        let mut rng = Rng::new(seed + 77);
        o.reset(om, None);
        for snap in 0..snapshots {
            let ctrl: Vec<f64> = (0..om.nu)
                .map(|i| {
                    let (lo, hi) = if m.actuator_ctrllimited[i] { (range.at(i, 0), range.at(i, 1)) } else { (-1.0, 1.0) };
                    rng.range(lo, hi)
                })
                .collect();
            o.set_state(om, &[], &[], &ctrl);
            o.call(om, "mj_step", steps);
            compare_now(o, om, &m, &mut d, &format!("{label} seed {seed} snapshot {snap}"), &mut rep);
        }
    }
    o.free(om);
    rep
}

#[test]
fn mxt_families_on_the_floor() {
    let mut o = Oracle::start();
    let mut total = Report::default();
    for name in ["ant_reach_4", "centipede_touch_4", "claw_reach_4", "worm_touch_4", "ant_push_4", "ant_touch_4"] {
        let scene = compile_env(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        let xml = write_mjcf(&scene);
        let rep = run_rollouts(&mut o, &scene, &xml, name, 3, 6, 40);
        rep.print(name);
        total.merge(rep);
    }
    total.assert_clean("MxT families");
}

#[test]
fn unimals_on_the_floor() {
    let dir = common::oracle::repo_root().join("../shared/fixtures/unimals");
    let cat = mxt_compiler::catalogue::Catalogue::load().expect("catalogue");
    // The first three catalogue unimals with a fixture, on the touch task (a ball too).
    let names: Vec<String> = cat
        .names()
        .into_iter()
        .filter(|n| n.starts_with("unimal_touch_"))
        .filter(|n| mxt_unimal::compile_unimal_env_in(n, &dir).is_ok())
        .take(3)
        .map(String::from)
        .collect();
    assert_eq!(names.len(), 3, "three unimal touch environments with fixtures in {}", dir.display());
    let mut o = Oracle::start();
    let mut total = Report::default();
    for name in &names {
        let scene = mxt_unimal::compile_unimal_env_in(name, &dir).unwrap_or_else(|e| panic!("{name}: {e}"));
        let xml = write_mjcf(&scene);
        let rep = run_rollouts(&mut o, &scene, &xml, name, 2, 6, 40);
        rep.print(name);
        total.merge(rep);
    }
    total.assert_clean("unimals");
}

#[test]
fn random_contact_models() {
    let mut o = Oracle::start();
    let mut total = Report::default();
    for seed in 0..120 {
        let xml = random_contact_mjcf(seed);
        let label = format!("random contact seed {seed}");
        let scene = read_mjcf_str(&xml, &label).unwrap_or_else(|e| panic!("{label}: {e}\n{xml}"));
        let rep = run_rollouts(&mut o, &scene, &xml, &label, 1, 4, 25);
        total.merge(rep);
    }
    total.assert_clean("random contact models");
    assert!(total.rows_by_type.len() >= 5, "row types covered: {:?}", total.rows_by_type);
    for kind in ["equality", "friction_tendon", "limit_tendon"] {
        assert!(total.rows_by_type.get(kind).is_some_and(|&n| n > 0), "no {kind} rows: {:?}", total.rows_by_type);
    }
}
