//! Collision detection against MuJoCo, seeded from MuJoCo's own state (MJX
//! style): MuJoCo computes the geom poses (`mj_kinematics`) and its contacts
//! (`mj_collision`); mxt's collider runs on exactly those poses; contacts are
//! matched by geom pair (not by index) and compared field by field.
//!
//! - `pairs_*`: every supported shape pair, 100 random models (sizes,
//!   margins, gaps, contact attributes) x several random poses each,
//!   near-touching and penetrating, with degenerate orientations mixed in.
//! - `box_box_*`: shallow contacts must match exactly; for deep
//!   penetrations MuJoCo's 4.0.1 box-box collider sometimes prefers a face
//!   axis over a slightly shallower edge axis by a rule not reproduced here,
//!   so only the agreement rate is bounded there.
//! - `mxt_scenes`: catalogue environments in states from short MuJoCo
//!   rollouts under random controls, and the unimal fixtures.
//! - `filters`: parent-child, weld, world, mocap, exclude, explicit pairs,
//!   contype/conaffinity, priorities, override, contact disabled.

mod common;

use std::collections::BTreeMap;
use std::fmt::Write as _;

use common::Oracle;
use mxt_compiler::compose::compile_env;
use mxt_compiler::mjcf::{read_mjcf_file, write_mjcf};
use mxt_compiler::scene::{Body, ContactPair, Exclude, Geom, GeomType, Joint, JointType, Scene};
use mxt_sim::collision::{CollisionModel, CollisionOptions, Contacts};

/// Absolute tolerance on positions, distances and frames.
const TOL: f64 = 1e-9;

/// SplitMix64: small, deterministic, independent of the crates under test.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03)
    }
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn chance(&mut self, p: f64) -> bool {
        self.uniform(0.0, 1.0) < p
    }
    fn normal(&mut self) -> f64 {
        let u = self.uniform(1e-12, 1.0);
        let v = self.uniform(0.0, 1.0);
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
    fn unit(&mut self) -> [f64; 3] {
        let v = [self.normal(), self.normal(), self.normal()];
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / n, v[1] / n, v[2] / n]
    }
    fn quat(&mut self) -> [f64; 4] {
        let q = [self.normal(), self.normal(), self.normal(), self.normal()];
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    }
}

fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Third column (z axis) of the rotation of a unit quaternion.
fn quat_z(q: [f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = q;
    [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)]
}

fn random_size(kind: GeomType, rng: &mut Rng) -> [f64; 3] {
    match kind {
        GeomType::Plane => [0.0, 0.0, 1.0],
        GeomType::Sphere => [rng.uniform(0.05, 0.5), 0.0, 0.0],
        GeomType::Capsule | GeomType::Cylinder => [rng.uniform(0.05, 0.4), rng.uniform(0.05, 0.6), 0.0],
        GeomType::Box | GeomType::Ellipsoid => [rng.uniform(0.05, 0.5), rng.uniform(0.05, 0.5), rng.uniform(0.05, 0.5)],
    }
}

fn rbound(kind: GeomType, s: [f64; 3]) -> f64 {
    match kind {
        GeomType::Plane => 0.0,
        GeomType::Sphere => s[0],
        GeomType::Capsule => s[0] + s[1],
        GeomType::Cylinder => s[0].hypot(s[1]),
        GeomType::Box => (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt(),
        GeomType::Ellipsoid => s[0].max(s[1]).max(s[2]),
    }
}

/// Random contact attributes, so that mixing is exercised too.
fn random_contact_attrs(g: &mut Geom, rng: &mut Rng) {
    if rng.chance(0.4) {
        g.margin = rng.uniform(0.0, 0.08);
    }
    if rng.chance(0.25) {
        g.gap = rng.uniform(0.0, 0.05);
    }
    if rng.chance(0.3) {
        g.friction = [rng.uniform(0.2, 1.5), rng.uniform(0.0, 0.02), rng.uniform(0.0, 0.001)];
    }
    if rng.chance(0.3) {
        g.condim = [1, 3, 4, 6][(rng.next_u64() % 4) as usize];
    }
    if rng.chance(0.2) {
        g.priority = (rng.next_u64() % 3) as i32;
    }
    if rng.chance(0.3) {
        g.solmix = rng.uniform(0.0, 3.0);
        g.solref = [rng.uniform(0.005, 0.05), rng.uniform(0.5, 2.0)];
        g.solimp = [rng.uniform(0.8, 0.9), rng.uniform(0.9, 0.99), rng.uniform(0.001, 0.01), 0.5, 2.0];
    }
}

/// A scene of two geoms: a plane (in the world, at `plane_pose`) and a free
/// body, or two free bodies.
fn pair_scene(k1: GeomType, s1: [f64; 3], k2: GeomType, s2: [f64; 3], plane_pose: ([f64; 3], [f64; 4]), rng: &mut Rng) -> Scene {
    let mut scene = Scene::new("collision_pair");
    for (i, (k, s)) in [(k1, s1), (k2, s2)].into_iter().enumerate() {
        let mut g = Geom::new(k, s);
        g.name = format!("g{i}");
        random_contact_attrs(&mut g, rng);
        if k == GeomType::Plane {
            g.pos = plane_pose.0;
            g.quat = plane_pose.1;
            scene.bodies[0].geoms.push(g);
        } else {
            let mut b = Body::new(format!("b{i}"), 0);
            b.joints.push(Joint::new(format!("j{i}"), JointType::Free));
            b.geoms.push(g);
            scene.push_body(b);
        }
    }
    scene
}

/// Per-field worst error and the failures found.
#[derive(Default)]
struct Report {
    configs: usize,
    contacts: usize,
    max_err: f64,
    failures: Vec<String>,
    count_hist: BTreeMap<usize, usize>,
    by_types: BTreeMap<String, usize>,
}

impl Report {
    fn fail(&mut self, what: String) {
        if self.failures.len() < 20 {
            self.failures.push(what);
        } else if self.failures.len() == 20 {
            self.failures.push("...".into());
        }
    }
}

fn max_abs(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// MuJoCo's and mxt's contacts of one geom pair.
type Group<'a> = (Vec<&'a common::Contact>, Vec<&'a mxt_sim::collision::Contact>);

/// Runs mj_kinematics + mj_collision in the oracle and mxt's collider on
/// MuJoCo's geom poses; compares contacts grouped by geom pair. Returns the
/// number of geom pairs whose contacts differ.
fn compare_now(
    o: &mut Oracle,
    m: common::Model,
    coll: &CollisionModel,
    opt: &CollisionOptions,
    buf: &mut Contacts,
    rep: &mut Report,
    label: &str,
) -> usize {
    o.call(m, "mj_kinematics", 1);
    o.call(m, "mj_collision", 1);
    let f = o.data_fields(m, &["geom_xpos", "geom_xmat"]);
    let (xpos, xmat) = (&f["geom_xpos"].data, &f["geom_xmat"].data);
    let theirs = o.contacts(m);
    if let Err(e) = coll.collide(xpos, xmat, opt, buf) {
        rep.fail(format!("{label}: collide failed: {e}"));
        return 1;
    }
    rep.configs += 1;
    let mut groups: BTreeMap<(usize, usize), Group> = BTreeMap::new();
    for c in &theirs {
        groups.entry((c.geom1 as usize, c.geom2 as usize)).or_default().0.push(c);
    }
    for c in buf.as_slice() {
        groups.entry((c.geom[0], c.geom[1])).or_default().1.push(c);
    }
    let mut bad = 0;
    let kinds: Vec<GeomType> = coll.geoms.iter().map(|g| g.shape.kind).collect();
    for ((g1, g2), (mj, me)) in &groups {
        *rep.count_hist.entry(mj.len()).or_default() += 1;
        *rep.by_types.entry(format!("{}-{}", kinds[*g1].keyword(), kinds[*g2].keyword())).or_default() += mj.len();
        if mj.len() != me.len() {
            bad += 1;
            let mut s = format!("{label}: geoms ({g1},{g2}): MuJoCo {} contacts, mxt {}", mj.len(), me.len());
            for c in mj {
                let _ = write!(s, "\n    mj  dist {:.12} pos {:?} n {:?}", c.dist, c.pos, &c.frame[..3]);
            }
            for c in me {
                let _ = write!(s, "\n    mxt dist {:.12} pos {:?} n {:?}", c.dist, c.pos, &c.frame[..3]);
            }
            rep.fail(s);
            continue;
        }
        let mut pair_bad = false;
        for (a, b) in mj.iter().zip(me) {
            rep.contacts += 1;
            let geo = [(a.dist - b.dist).abs(), max_abs(&a.pos, &b.pos), max_abs(&a.frame, &b.frame)].into_iter().fold(0.0, f64::max);
            rep.max_err = rep.max_err.max(geo);
            let params = [
                (a.includemargin - b.includemargin).abs(),
                max_abs(&a.friction, &b.friction),
                max_abs(&a.solref, &b.solref),
                max_abs(&a.solreffriction, &b.solreffriction),
                max_abs(&a.solimp, &b.solimp),
            ]
            .into_iter()
            .fold(0.0, f64::max);
            let flags_ok = a.dim == b.dim as i64 && a.exclude == b.exclude as i64;
            if !(geo <= TOL && params <= 1e-12 && flags_ok) {
                pair_bad = true;
                rep.fail(format!(
                    "{label}: geoms ({g1},{g2}): geometry err {geo:.3e}, params err {params:.3e}, dim {} vs {}, exclude {} vs {}\n    mj  dist {:.12} pos {:?} frame {:?}\n    mxt dist {:.12} pos {:?} frame {:?}",
                    a.dim, b.dim, a.exclude, b.exclude, a.dist, a.pos, a.frame, b.dist, b.pos, b.frame
                ));
            }
        }
        if pair_bad {
            bad += 1;
        }
    }
    bad
}

/// Free-joint qpos of a pose.
fn free_qpos(pos: [f64; 3], quat: [f64; 4]) -> [f64; 7] {
    [pos[0], pos[1], pos[2], quat[0], quat[1], quat[2], quat[3]]
}

/// A random pose pair for two free geoms (or one geom over a plane): near
/// touching to deeply penetrating, with aligned or almost aligned
/// orientations in some draws (parallel-axis branches).
fn random_poses(k1: GeomType, s1: [f64; 3], k2: GeomType, s2: [f64; 3], plane: ([f64; 3], [f64; 4]), rng: &mut Rng) -> Vec<f64> {
    let mut q1 = rng.quat();
    let mut q2 = rng.quat();
    if rng.chance(0.15) {
        q2 = if rng.chance(0.5) { q1 } else { [1.0, 0.0, 0.0, 0.0] };
        if k1 == GeomType::Plane {
            q2 = plane.1;
        }
        if rng.chance(0.5) {
            let e = [1.0, rng.normal() * 1e-6, rng.normal() * 1e-6, rng.normal() * 1e-6];
            q2 = quat_mul(q2, e);
            let n = q2.iter().map(|x| x * x).sum::<f64>().sqrt();
            q2 = q2.map(|x| x / n);
        }
        if rng.chance(0.3) {
            // A quarter turn about a local axis: faces parallel, axes swapped.
            let mut r = [std::f64::consts::FRAC_1_SQRT_2, 0.0, 0.0, 0.0];
            r[1 + (rng.next_u64() % 3) as usize] = std::f64::consts::FRAC_1_SQRT_2;
            q2 = quat_mul(q2, r);
        }
    }
    if k1 == GeomType::Plane {
        let n = quat_z(plane.1);
        let base = [plane.0[0] + rng.normal() * 0.5, plane.0[1] + rng.normal() * 0.5, plane.0[2] + rng.normal() * 0.5];
        let h0 = (base[0] - plane.0[0]) * n[0] + (base[1] - plane.0[1]) * n[1] + (base[2] - plane.0[2]) * n[2];
        let h = rng.uniform(-0.7, 1.1) * rbound(k2, s2);
        let p = [base[0] + n[0] * (h - h0), base[1] + n[1] * (h - h0), base[2] + n[2] * (h - h0)];
        return free_qpos(p, q2).to_vec();
    }
    let p1 = [rng.normal() * 0.3, rng.normal() * 0.3, rng.normal() * 0.3];
    let d = rng.unit();
    let r = (rbound(k1, s1) + rbound(k2, s2)) * rng.uniform(0.0, 1.0);
    let p2 = [p1[0] + d[0] * r, p1[1] + d[1] * r, p1[2] + d[2] * r];
    let mut q = free_qpos(p1, q1).to_vec();
    if rng.chance(0.1) {
        q1 = [1.0, 0.0, 0.0, 0.0];
        q[3..7].copy_from_slice(&q1);
    }
    q.extend_from_slice(&free_qpos(p2, q2));
    q
}

fn run_pairs(k1: GeomType, k2: GeomType, seeds: u64, poses: usize) -> Report {
    let mut o = Oracle::start();
    let mut rep = Report::default();
    for seed in 0..seeds {
        let mut rng = Rng::new(seed * 7919 + (k1 as u64) * 131 + k2 as u64);
        let (s1, s2) = (random_size(k1, &mut rng), random_size(k2, &mut rng));
        let plane = ([rng.normal() * 0.3, rng.normal() * 0.3, rng.normal() * 0.3], rng.quat());
        let scene = pair_scene(k1, s1, k2, s2, plane, &mut rng);
        let coll = CollisionModel::from_scene(&scene).unwrap_or_else(|e| panic!("collision model: {e}"));
        let opt = CollisionOptions::from_options(&scene.option);
        let mut buf = coll.contact_buffer();
        let m = o.load_xml(&write_mjcf(&scene));
        for k in 0..poses {
            let qpos = random_poses(k1, s1, k2, s2, plane, &mut rng);
            o.set_state(m, &qpos, &[], &[]);
            compare_now(&mut o, m, &coll, &opt, &mut buf, &mut rep, &format!("{}-{} seed {seed} pose {k}", k1.keyword(), k2.keyword()));
        }
        o.free(m);
    }
    println!(
        "{}-{}: {} configurations, {} contacts compared, max |err| {:.2e}, pairs by MuJoCo contact count {:?}",
        k1.keyword(),
        k2.keyword(),
        rep.configs,
        rep.contacts,
        rep.max_err,
        rep.count_hist
    );
    rep
}

fn assert_clean(rep: Report) {
    assert!(rep.failures.is_empty(), "{} mismatches:\n{}", rep.failures.len(), rep.failures.join("\n"));
    assert!(rep.contacts > 0, "no contacts were compared");
}

const SEEDS: u64 = 100;
const POSES: usize = 8;

#[test]
fn pairs_plane_sphere() {
    assert_clean(run_pairs(GeomType::Plane, GeomType::Sphere, SEEDS, POSES));
}

#[test]
fn pairs_plane_capsule() {
    assert_clean(run_pairs(GeomType::Plane, GeomType::Capsule, SEEDS, POSES));
}

#[test]
fn pairs_plane_box() {
    assert_clean(run_pairs(GeomType::Plane, GeomType::Box, SEEDS, POSES));
}

#[test]
fn pairs_plane_cylinder() {
    assert_clean(run_pairs(GeomType::Plane, GeomType::Cylinder, SEEDS, POSES));
}

#[test]
fn pairs_plane_ellipsoid() {
    assert_clean(run_pairs(GeomType::Plane, GeomType::Ellipsoid, SEEDS, POSES));
}

#[test]
fn pairs_sphere_sphere() {
    assert_clean(run_pairs(GeomType::Sphere, GeomType::Sphere, SEEDS, POSES));
}

#[test]
fn pairs_sphere_capsule() {
    assert_clean(run_pairs(GeomType::Sphere, GeomType::Capsule, SEEDS, POSES));
}

#[test]
fn pairs_sphere_cylinder() {
    assert_clean(run_pairs(GeomType::Sphere, GeomType::Cylinder, SEEDS, POSES));
}

#[test]
fn pairs_sphere_box() {
    assert_clean(run_pairs(GeomType::Sphere, GeomType::Box, SEEDS, POSES));
}

#[test]
fn pairs_capsule_capsule() {
    assert_clean(run_pairs(GeomType::Capsule, GeomType::Capsule, SEEDS, POSES));
}

#[test]
fn pairs_capsule_box() {
    assert_clean(run_pairs(GeomType::Capsule, GeomType::Box, SEEDS, POSES));
}

/// Box pairs in contact with a penetration of at most `max_pen` (placed by
/// bisection along a random direction with mxt's own collider).
fn run_box_box(seeds: u64, poses: usize, max_pen: f64) -> (Report, usize) {
    let mut o = Oracle::start();
    let mut rep = Report::default();
    let mut bad = 0;
    for seed in 0..seeds {
        let mut rng = Rng::new(seed * 104_729 + 17);
        let (s1, s2) = (random_size(GeomType::Box, &mut rng), random_size(GeomType::Box, &mut rng));
        let scene = pair_scene(GeomType::Box, s1, GeomType::Box, s2, ([0.0; 3], [1.0, 0.0, 0.0, 0.0]), &mut rng);
        let coll = CollisionModel::from_scene(&scene).unwrap_or_else(|e| panic!("collision model: {e}"));
        let opt = CollisionOptions::from_options(&scene.option);
        let mut buf = coll.contact_buffer();
        let m = o.load_xml(&write_mjcf(&scene));
        for k in 0..poses {
            let mut qpos = random_poses(GeomType::Box, s1, GeomType::Box, s2, ([0.0; 3], [1.0, 0.0, 0.0, 0.0]), &mut rng);
            if max_pen.is_finite() {
                place_shallow(&mut o, m, &coll, &opt, &mut buf, &mut qpos, rng.uniform(-max_pen, 0.0), &mut rng);
            }
            o.set_state(m, &qpos, &[], &[]);
            bad += compare_now(&mut o, m, &coll, &opt, &mut buf, &mut rep, &format!("box-box seed {seed} pose {k}"));
        }
        o.free(m);
    }
    (rep, bad)
}

/// Moves body 2 along a random direction until the deepest contact is at
/// `target` (bisection on mxt's contacts at MuJoCo's poses).
#[allow(clippy::too_many_arguments)]
fn place_shallow(
    o: &mut Oracle,
    m: common::Model,
    coll: &CollisionModel,
    opt: &CollisionOptions,
    buf: &mut Contacts,
    qpos: &mut [f64],
    target: f64,
    rng: &mut Rng,
) {
    let d = rng.unit();
    let p1 = [qpos[0], qpos[1], qpos[2]];
    let (mut lo, mut hi) = (0.0, 3.0);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        for i in 0..3 {
            qpos[7 + i] = p1[i] + d[i] * mid;
        }
        o.set_state(m, qpos, &[], &[]);
        o.call(m, "mj_kinematics", 1);
        let f = o.data_fields(m, &["geom_xpos", "geom_xmat"]);
        let deepest = match coll.collide(&f["geom_xpos"].data, &f["geom_xmat"].data, opt, buf) {
            Ok(_) => buf.as_slice().iter().map(|c| c.dist).fold(f64::INFINITY, f64::min),
            Err(_) => f64::NEG_INFINITY,
        };
        if deepest < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    for i in 0..3 {
        qpos[7 + i] = p1[i] + d[i] * hi;
    }
}

#[test]
fn box_box_shallow() {
    let (rep, _) = run_box_box(SEEDS, 3, 0.002);
    println!(
        "box-box (penetration <= 2 mm): {} configurations, {} contacts, max |err| {:.2e}, counts {:?}",
        rep.configs, rep.contacts, rep.max_err, rep.count_hist
    );
    assert_clean(rep);
}

#[test]
fn box_box_deep_agreement() {
    let (rep, bad) = run_box_box(SEEDS, POSES, f64::INFINITY);
    let pairs: usize = rep.count_hist.values().sum();
    let rate = bad as f64 / pairs.max(1) as f64;
    println!(
        "box-box (random, deep): {} configurations, {pairs} colliding pairs, {bad} differ ({:.1}%), max |err| over same-count pairs {:.2e}",
        rep.configs,
        100.0 * rate,
        rep.max_err
    );
    assert_eq!(rep.configs, (SEEDS as usize) * POSES, "not every configuration ran");
    assert!(pairs > 300, "too few colliding box pairs ({pairs})");
    // Deep random overlaps: MuJoCo sometimes keeps a face axis where a
    // slightly shallower edge axis exists (measured: about 9% of deep
    // pairs); more than that means a regression in the manifolds.
    assert!(rate < 0.12, "box-box deep agreement regressed ({bad} of {pairs} differ):\n{}", rep.failures.join("\n"));
}

/// A catalogue scene or fixture, states from MuJoCo rollouts under random
/// controls; contacts compared after each burst of steps.
fn run_scene(o: &mut Oracle, scene: &Scene, label: &str, seeds: u64, rep: &mut Report) {
    let coll = CollisionModel::from_scene(scene).unwrap_or_else(|e| panic!("{label}: collision model: {e}"));
    let opt = CollisionOptions::from_options(&scene.option);
    let mut buf = coll.contact_buffer();
    let m = o.load_xml(&write_mjcf(scene));
    let range = o.model_field(m, "actuator_ctrlrange");
    // The free joint of a pushable box, to bring it next to the agent.
    let mut adr = 0;
    let mut box_adr = None;
    for body in &scene.bodies {
        for j in &body.joints {
            if body.name == "Box" && j.kind == JointType::Free {
                box_adr = Some(adr);
            }
            adr += j.kind.nq();
        }
    }
    for seed in 0..seeds {
        let mut rng = Rng::new(seed + 1000);
        o.reset(m, None);
        if let (Some(a), true) = (box_adr, seed % 2 == 1) {
            let mut qpos = o.data_field(m, "qpos").data;
            let ang = rng.uniform(0.0, 2.0 * std::f64::consts::PI);
            let r = rng.uniform(1.6, 2.0);
            qpos[a] = qpos[0] + r * ang.cos();
            qpos[a + 1] = qpos[1] + r * ang.sin();
            let yaw = rng.uniform(-0.5, 0.5);
            qpos[a + 3..a + 7].copy_from_slice(&[yaw.cos(), 0.0, 0.0, yaw.sin()]);
            o.set_state(m, &qpos, &[], &[]);
        }
        // Short bursts when the box was brought close: its contacts with
        // the agent are brief (the box is light).
        let (bursts, steps) = if box_adr.is_some() && seed % 2 == 1 { (12, 10) } else { (4, 40) };
        for burst in 0..bursts {
            let ctrl: Vec<f64> = (0..m.nu).map(|i| rng.uniform(range.at(i, 0).max(-1.0), range.at(i, 1).min(1.0))).collect();
            o.set_state(m, &[], &[], &ctrl);
            o.call(m, "mj_step", steps);
            compare_now(o, m, &coll, &opt, &mut buf, rep, &format!("{label} seed {seed} burst {burst}"));
        }
    }
    o.free(m);
}

#[test]
fn mxt_scenes() {
    let mut o = Oracle::start();
    let mut total = Report::default();
    for name in ["ant_reach_4", "ant_touch_4", "ant_push_4", "worm_push_3", "claw_touch_4", "centipede_push_3"] {
        let scene = compile_env(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut rep = Report::default();
        run_scene(&mut o, &scene, name, 20, &mut rep);
        println!(
            "{name}: {} states, {} contacts compared, max |err| {:.2e}, MuJoCo contacts by type {:?}",
            rep.configs, rep.contacts, rep.max_err, rep.by_types
        );
        total.configs += rep.configs;
        total.contacts += rep.contacts;
        total.max_err = total.max_err.max(rep.max_err);
        total.failures.extend(rep.failures);
    }
    let dir = common::oracle::repo_root().join("../shared/fixtures/unimals");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("unimal fixtures at {}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "xml"))
        .collect();
    files.sort();
    let mut rep = Report::default();
    for path in files.iter().take(12) {
        let scene = read_mjcf_file(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        run_scene(&mut o, &scene, &path.file_name().unwrap_or_default().to_string_lossy(), 3, &mut rep);
    }
    println!(
        "unimal fixtures: {} states, {} contacts compared, max |err| {:.2e}, MuJoCo contacts by type {:?}",
        rep.configs, rep.contacts, rep.max_err, rep.by_types
    );
    total.contacts += rep.contacts;
    total.failures.extend(rep.failures);
    assert_clean(total);
}

/// Every filter and mixing rule at once: all geoms overlap near the origin,
/// so each candidate pair MuJoCo keeps has contacts.
fn filter_scene(filterparent: bool, override_: bool) -> Scene {
    let mut s = Scene::new("collision_filters");
    s.option.flags.filterparent = filterparent;
    s.option.flags.override_ = override_;
    s.option.o_margin = 0.05;
    s.option.o_solref = [0.03, 0.8];
    s.option.o_friction = [0.7, 0.7, 0.01, 0.001, 0.001];
    let sphere = |name: &str, r: f64, x: f64| {
        let mut g = Geom::new(GeomType::Sphere, [r, 0.0, 0.0]);
        g.name = name.into();
        g.pos = [x, 0.0, 0.0];
        g
    };
    let mut floor = Geom::new(GeomType::Plane, [5.0, 5.0, 0.1]);
    floor.name = "floor".into();
    floor.pos = [0.0, 0.0, -0.1];
    s.bodies[0].geoms.push(floor);
    s.bodies[0].geoms.push(sphere("world_ball", 0.2, 0.0));
    // A chain: a (free) -> b (hinge) -> c (welded to b) -> d (hinge).
    let mut a = Body::new("a", 0);
    a.joints.push(Joint::new("ja", JointType::Free));
    let mut ga = sphere("ga", 0.25, 0.0);
    ga.priority = 1;
    ga.friction = [0.4, 0.01, 0.0002];
    a.geoms.push(ga);
    let ia = s.push_body(a);
    let mut b = Body::new("b", ia);
    b.pos = [0.1, 0.0, 0.0];
    b.joints.push(Joint::new("jb", JointType::Hinge));
    let mut gb = Geom::new(GeomType::Capsule, [0.1, 0.2, 0.0]);
    gb.name = "gb".into();
    gb.solmix = 3.0;
    gb.solref = [0.01, 0.5];
    gb.margin = 0.02;
    gb.gap = 0.01;
    b.geoms.push(gb);
    let ib = s.push_body(b);
    let mut c = Body::new("c", ib);
    c.pos = [0.0, 0.1, 0.0];
    let mut gc = Geom::new(GeomType::Box, [0.1, 0.15, 0.2]);
    gc.name = "gc".into();
    gc.condim = 6;
    c.geoms.push(gc);
    let ic = s.push_body(c);
    let mut d = Body::new("d", ic);
    d.joints.push(Joint::new("jd", JointType::Hinge));
    let mut gd = sphere("gd", 0.2, -0.05);
    gd.solref = [-500.0, -20.0];
    d.geoms.push(gd);
    d.geoms.push(sphere("gd2", 0.15, 0.05));
    s.push_body(d);
    // Another free body excluded from a, and one that only pairs explicitly.
    let mut e = Body::new("e", 0);
    e.joints.push(Joint::new("je", JointType::Free));
    let mut ge = Geom::new(GeomType::Box, [0.2, 0.2, 0.2]);
    ge.name = "ge".into();
    e.geoms.push(ge);
    s.push_body(e);
    let mut f = Body::new("f", 0);
    f.joints.push(Joint::new("jf", JointType::Free));
    let mut gf = sphere("gf", 0.3, 0.0);
    gf.contype = 4;
    gf.conaffinity = 4;
    f.geoms.push(gf);
    s.push_body(f);
    // A mocap body with a hinged child; mocap vs world must not collide.
    let mut mo = Body::new("mocap", 0);
    mo.mocap = true;
    mo.geoms.push(sphere("gmocap", 0.2, 0.1));
    let imo = s.push_body(mo);
    let mut mc = Body::new("mocap_child", imo);
    mc.joints.push(Joint::new("jmc", JointType::Hinge));
    mc.geoms.push(sphere("gmocap_child", 0.2, 0.0));
    s.push_body(mc);
    s.excludes.push(Exclude { name: String::new(), body1: "e".into(), body2: "a".into() });
    s.pairs.push(ContactPair {
        name: String::new(),
        geom1: "gf".into(),
        geom2: "ga".into(),
        condim: 4,
        friction: [0.3, 0.4, 0.01, 0.002, 0.003],
        solref: [0.04, 0.9],
        solreffriction: [0.05, 1.1],
        solimp: [0.85, 0.9, 0.002, 0.4, 3.0],
        margin: 0.01,
        gap: 0.02,
    });
    s.pairs.push(ContactPair {
        name: String::new(),
        geom1: "gb".into(),
        geom2: "ga".into(),
        condim: 1,
        friction: [1.0, 1.0, 0.005, 0.0001, 0.0001],
        solref: [0.02, 1.0],
        solreffriction: [0.0, 0.0],
        solimp: [0.9, 0.95, 0.001, 0.5, 2.0],
        margin: 0.0,
        gap: 0.0,
    });
    s
}

#[test]
fn filters() {
    let mut o = Oracle::start();
    let mut rep = Report::default();
    for (fp, ov) in [(true, false), (false, false), (true, true)] {
        let scene = filter_scene(fp, ov);
        let coll = CollisionModel::from_scene(&scene).unwrap_or_else(|e| panic!("collision model: {e}"));
        let opt = CollisionOptions::from_options(&scene.option);
        let mut buf = coll.contact_buffer();
        let m = o.load_xml(&write_mjcf(&scene));
        o.reset(m, None);
        let before = rep.contacts;
        compare_now(&mut o, m, &coll, &opt, &mut buf, &mut rep, &format!("filters (filterparent {fp}, override {ov})"));
        println!("filters (filterparent {fp}, override {ov}): {} contacts, candidates {}", rep.contacts - before, coll.ncandidates());
        assert!(rep.contacts - before >= 10, "the filter scene should produce many contacts");
        o.free(m);
    }
    // The contact flag.
    let mut scene = filter_scene(true, false);
    scene.option.flags.contact = false;
    let coll = CollisionModel::from_scene(&scene).unwrap_or_else(|e| panic!("collision model: {e}"));
    let opt = CollisionOptions::from_options(&scene.option);
    let mut buf = coll.contact_buffer();
    let m = o.load_xml(&write_mjcf(&scene));
    compare_now(&mut o, m, &coll, &opt, &mut buf, &mut rep, "filters (contact disabled)");
    assert_eq!(buf.len(), 0, "contact flag off: no contacts");
    assert!(rep.failures.is_empty(), "{}", rep.failures.join("\n"));
}
