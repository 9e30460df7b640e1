//! The two modes of the collision table (docs/collision.md, "List and
//! broadphase modes"): broadphase mode gives exactly list mode's contacts,
//! in the same order, bit for bit, on random scenes; large models build and
//! collide; the catalogue's models stay in list mode.

use mxt_compiler::scene::{Body, Geom, GeomType, Joint, JointType, Scene};
use mxt_sim::collision::{
    CollisionBody, CollisionGeom, CollisionMode, CollisionModel, CollisionOptions, ContactOverride, Contacts, ExplicitPair, GeomContact,
    GeomShape, PairParams, BROADPHASE_MIN_CANDIDATES,
};
use mxt_sim::rng::Rng;
use mxt_sim::Model;

/// A random plain-data collision scene: bodies with random parents (some
/// with joints, so some are welded to their parent; a few mocap), planes
/// in static bodies, spheres, capsules and boxes with random contype /
/// conaffinity, condim, priority, margin and gap; random excludes and
/// explicit pairs.
struct RandomScene {
    bodies: Vec<CollisionBody>,
    geoms: Vec<CollisionGeom>,
    excludes: Vec<[usize; 2]>,
    pairs: Vec<ExplicitPair>,
    filterparent: bool,
}

fn random_scene(r: &mut Rng) -> RandomScene {
    let nbody = 2 + r.below(25);
    let mut bodies = vec![CollisionBody { parent: 0, has_joints: false, mocap: false }];
    for i in 1..nbody {
        let parent = if r.chance(0.5) { 0 } else { r.below(i) };
        let mocap = parent == 0 && r.chance(0.1);
        bodies.push(CollisionBody { parent, has_joints: !mocap && r.chance(0.7), mocap });
    }
    // Static bodies (the world and bodies welded to it, mocap bodies) may
    // hold planes.
    let mut weld = vec![0usize; nbody];
    for i in 1..nbody {
        weld[i] = if bodies[i].has_joints || bodies[i].mocap { i } else { weld[bodies[i].parent] };
    }
    let statics: Vec<usize> = (0..nbody).filter(|&b| !bodies[weld[b]].has_joints).collect();
    let mut geoms = Vec::new();
    let contact = |r: &mut Rng| GeomContact {
        contype: [0, 1, 1, 1, 2, 3][r.below(6)],
        conaffinity: [0, 1, 1, 1, 2, 3][r.below(6)],
        condim: [1, 3, 4, 6][r.below(4)],
        priority: r.below(3) as i32 - 1,
        friction: [r.range(0.1, 1.5), r.range(0.0, 0.01), r.range(0.0, 0.001)],
        solmix: r.range(0.0, 2.0),
        solref: [r.range(0.005, 0.05), r.range(0.5, 1.5)],
        solimp: [0.9, 0.95, 0.001, 0.5, 2.0],
        margin: if r.chance(0.5) { 0.0 } else { r.range(0.0, 0.1) },
        gap: if r.chance(0.6) { 0.0 } else { r.range(0.0, 0.1) },
    };
    for _ in 0..r.below(3) {
        let body = statics[r.below(statics.len())];
        geoms.push(CollisionGeom { shape: GeomShape { kind: GeomType::Plane, size: [5.0, 5.0, 0.1] }, body, contact: contact(r) });
    }
    let ngeom = geoms.len() + 5 + r.below(60);
    while geoms.len() < ngeom {
        let kind = [GeomType::Sphere, GeomType::Capsule, GeomType::Box][r.below(3)];
        let size = [r.range(0.05, 0.5), r.range(0.05, 0.5), r.range(0.05, 0.5)];
        geoms.push(CollisionGeom { shape: GeomShape { kind, size }, body: r.below(nbody), contact: contact(r) });
    }
    let mut excludes = Vec::new();
    for _ in 0..r.below(4) {
        excludes.push([r.below(nbody), r.below(nbody)]);
    }
    let mut pairs = Vec::new();
    for _ in 0..r.below(5) {
        let (a, b) = (r.below(ngeom), r.below(ngeom));
        if a == b || (geoms[a].shape.kind == GeomType::Plane && geoms[b].shape.kind == GeomType::Plane) {
            continue;
        }
        let params = PairParams {
            condim: [1, 3, 4, 6][r.below(4)],
            friction: [r.range(0.1, 1.0), r.range(0.1, 1.0), 0.005, 0.0001, 0.0001],
            solref: [0.02, 1.0],
            solreffriction: [0.0, 0.0],
            solimp: [0.9, 0.95, 0.001, 0.5, 2.0],
            margin: r.range(0.0, 0.1),
            gap: r.range(0.0, 0.1),
        };
        pairs.push(ExplicitPair { geom: [a, b], params });
    }
    RandomScene { bodies, geoms, excludes, pairs, filterparent: r.chance(0.7) }
}

impl RandomScene {
    fn build(&self, broadphase_min: usize) -> CollisionModel {
        CollisionModel::with_broadphase_threshold(
            &self.bodies,
            self.geoms.clone(),
            &self.excludes,
            self.pairs.clone(),
            self.filterparent,
            &|g| format!("geom #{g}"),
            broadphase_min,
        )
        .expect("random scene")
    }
}

/// Random poses in a cube of side `extent` (small: many overlaps), with
/// random orientations.
fn random_poses(r: &mut Rng, ngeom: usize, extent: f64) -> (Vec<f64>, Vec<f64>) {
    let mut xpos = Vec::with_capacity(3 * ngeom);
    let mut xmat = Vec::with_capacity(9 * ngeom);
    for _ in 0..ngeom {
        for _ in 0..3 {
            xpos.push(r.range(-0.5 * extent, 0.5 * extent));
        }
        xmat.extend_from_slice(&mxt_math::quat2mat(r.quat()));
    }
    (xpos, xmat)
}

fn random_options(r: &mut Rng) -> CollisionOptions {
    let override_ = r.chance(0.3).then(|| ContactOverride {
        margin: r.range(0.0, 0.1),
        solref: [0.03, 1.1],
        solimp: [0.8, 0.9, 0.002, 0.4, 3.0],
        friction: [0.7, 0.7, 0.01, 0.001, 0.001],
    });
    CollisionOptions { contact: true, override_ }
}

/// The contacts as text: `{:?}` prints every f64 exactly (shortest
/// round-trip form, sign of zero included), so equal text is equal bits.
fn bits(c: &Contacts) -> String {
    format!("{:?} dropped {}", c.as_slice(), c.dropped())
}

#[test]
fn broadphase_mode_gives_list_mode_contacts_bit_for_bit() {
    let mut r = Rng::new(20240611);
    let (mut total, mut scenes_with_contacts, mut overrides) = (0usize, 0usize, 0usize);
    for scene in 0..300 {
        let s = random_scene(&mut r);
        let list = s.build(usize::MAX);
        let bp = s.build(0);
        assert_eq!((list.mode(), bp.mode()), (CollisionMode::List, CollisionMode::Broadphase));
        assert_eq!(list.ncandidates(), list.candidates().len());
        assert_eq!(bp.ncandidates(), list.ncandidates(), "scene {scene}");
        assert_eq!(bp.max_contacts(), list.max_contacts(), "scene {scene}");
        assert!(bp.candidates().is_empty());
        let mut visited = Vec::new();
        bp.table().for_each_candidate(|c| visited.push(*c));
        assert_eq!(visited, list.candidates(), "scene {scene}: for_each_candidate");

        // One buffer each, reused over several passes (the broadphase
        // scratch lives in it), at poses from crowded to sparse.
        let mut out_list = list.contact_buffer();
        let mut out_bp = bp.contact_buffer();
        for pass in 0..6 {
            let extent = [0.5, 1.0, 2.0, 4.0, 1.5, 8.0][pass];
            let (xpos, xmat) = random_poses(&mut r, s.geoms.len(), extent);
            let opt = random_options(&mut r);
            overrides += opt.override_.is_some() as usize;
            let a = list.collide(&xpos, &xmat, &opt, &mut out_list);
            let b = bp.collide(&xpos, &xmat, &opt, &mut out_bp);
            assert_eq!(a, b, "scene {scene} pass {pass}");
            assert_eq!(bits(&out_list), bits(&out_bp), "scene {scene} pass {pass}");
            total += out_list.len();
            scenes_with_contacts += (!out_list.is_empty()) as usize;

            // A small buffer overflows the same way in both modes.
            let cap = out_list.len() / 2;
            let (mut small_list, mut small_bp) = (Contacts::with_capacity(cap), Contacts::with_capacity(cap));
            assert_eq!(list.collide(&xpos, &xmat, &opt, &mut small_list), bp.collide(&xpos, &xmat, &opt, &mut small_bp));
            assert_eq!(bits(&small_list), bits(&small_bp), "scene {scene} pass {pass}, capacity {cap}");
        }
    }
    println!("{total} contacts compared, {scenes_with_contacts} passes with contacts, {overrides} with override");
    assert!(total > 10_000 && scenes_with_contacts > 1000 && overrides > 300, "the scenes must collide: {total}");
}

#[test]
fn broadphase_mode_matches_list_mode_at_degenerate_poses() {
    // NaN and infinite positions, a huge sphere (a bounding sum that could
    // overflow), negative, huge and NaN margins, coincident centres: the
    // sweep must still propose every pair the bounding test would pass.
    let mut r = Rng::new(7);
    for scene in 0..100 {
        let mut s = random_scene(&mut r);
        if r.chance(0.5) {
            let g = s.geoms.len() - 1;
            s.geoms[g].shape = GeomShape { kind: GeomType::Sphere, size: [[1e301, f64::INFINITY, 1e308][r.below(3)], 0.0, 0.0] };
        }
        if r.chance(0.5) {
            let g = r.below(s.geoms.len());
            s.geoms[g].contact.margin = [-0.05, -1e250, 1e250, f64::NAN][r.below(4)];
        }
        let (list, bp) = (s.build(usize::MAX), s.build(0));
        let (mut out_list, mut out_bp) = (list.contact_buffer(), bp.contact_buffer());
        for pass in 0..4 {
            let (mut xpos, xmat) = random_poses(&mut r, s.geoms.len(), 1.0);
            for _ in 0..3 {
                let k = r.below(xpos.len());
                xpos[k] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e308, 0.0][r.below(5)];
            }
            if pass == 3 {
                // Every geom at one point.
                xpos.iter_mut().for_each(|x| *x = 0.25);
            }
            let opt = random_options(&mut r);
            let a = list.collide(&xpos, &xmat, &opt, &mut out_list);
            let b = bp.collide(&xpos, &xmat, &opt, &mut out_bp);
            assert_eq!(a, b, "scene {scene} pass {pass}");
            assert_eq!(bits(&out_list), bits(&out_bp), "scene {scene} pass {pass}");
        }
    }
}

/// `n` free boxes of half-size 0.1 resting on a plane (centres at 0.099:
/// 1 mm into it), 0.3 apart in a square grid.
fn boxes(n: usize) -> Scene {
    let mut s = Scene::new(format!("boxes_{n}"));
    s.bodies[0].geoms.push(Geom::new(GeomType::Plane, [50.0, 50.0, 0.1]));
    let side = (n as f64).sqrt().ceil() as usize;
    for i in 0..n {
        let mut b = Body::new(format!("b{i}"), 0);
        b.pos = [(i % side) as f64 * 0.3, (i / side) as f64 * 0.3, 0.099];
        b.joints.push(Joint::new(format!("j{i}"), JointType::Free));
        b.geoms.push(Geom::new(GeomType::Box, [0.1, 0.1, 0.1]));
        s.push_body(b);
    }
    s
}

#[test]
fn ten_thousand_boxes_build_and_rest_on_four_corners_each() {
    let n = 10_000;
    let mut s = boxes(n);
    // Newton's dense nv x nv scratch would be 28.8 GB at nv = 60,000.
    s.option.solver = mxt_compiler::scene::Solver::CG;
    let m = Model::from_scene(&s).expect("10,000 free boxes build");
    assert_eq!(m.collision.mode(), CollisionMode::Broadphase);
    assert_eq!(m.collision.ncandidates(), (n + 1) * n / 2);
    assert!(m.collision.candidates().is_empty());
    assert!(m.ncon_max >= 4 * n, "ncon_max {}", m.ncon_max);
    // One collision pass at the initial poses.
    let mut d = mxt_sim::Data::new(&m);
    mxt_sim::kinematics(&m, &mut d);
    mxt_sim::constraint::fwd_collision(&m, &mut d);
    assert_eq!(d.contact.dropped(), 0);
    assert_eq!(d.contact.len(), 4 * n, "4 corner contacts per box, no box-box contact");
    for (k, c) in d.contact.as_slice().iter().enumerate() {
        assert_eq!(c.geom, [0, 1 + k / 4], "contacts in geom order");
        assert!((c.dist + 0.001).abs() < 1e-12, "dist {}", c.dist);
    }
    // A second pass reuses the scratch and finds the same.
    let first = d.contact.as_slice().to_vec();
    mxt_sim::constraint::fwd_collision(&m, &mut d);
    assert_eq!(d.contact.as_slice(), &first[..]);
}

#[test]
fn a_model_steps_the_same_in_both_modes() {
    // 120 boxes and spheres dropped in a heap onto a plane: the Model's own
    // table (list mode) against a broadphase table of the same model.
    let mut s = Scene::new("heap");
    s.bodies[0].geoms.push(Geom::new(GeomType::Plane, [5.0, 5.0, 0.1]));
    let mut r = Rng::new(3);
    for i in 0..120 {
        let mut b = Body::new(format!("b{i}"), 0);
        b.pos = [r.range(-0.4, 0.4), r.range(-0.4, 0.4), r.range(0.1, 1.0)];
        b.quat = r.quat();
        b.joints.push(Joint::new(format!("j{i}"), JointType::Free));
        let kind = if i % 2 == 0 { GeomType::Box } else { GeomType::Sphere };
        b.geoms.push(Geom::new(kind, [0.06, 0.05, 0.04]));
        s.push_body(b);
    }
    s.option.solver = mxt_compiler::scene::Solver::CG;
    let list = Model::from_scene(&s).expect("model");
    assert_eq!(list.collision.mode(), CollisionMode::List);
    let mut bp = list.clone();
    let movable: Vec<bool> = (0..bp.nbody).map(|b| bp.body_jntnum[bp.body_weldid[b]] > 0).collect();
    let bodies = mxt_sim::collision::TableBodies { parentid: &bp.body_parentid, weldid: &bp.body_weldid, movable: &movable };
    let filterparent = !bp.disabled(mxt_sim::model::disable::FILTERPARENT);
    assert!(bp.nexclude == 0 && bp.npair == 0);
    bp.collision =
        mxt_sim::collision::CollisionTable::build_with_threshold(&bp, bodies, &[], &[], filterparent, true, &|g| format!("#{g}"), 0)
            .expect("table");
    assert_eq!(bp.collision.mode(), CollisionMode::Broadphase);
    // Broadphase mode bounds the rows without enumerating the pairs.
    assert!(mxt_sim::constraint::max_rows(&bp) >= mxt_sim::constraint::max_rows(&list));
    let (mut dl, mut db) = (mxt_sim::Data::new(&list), mxt_sim::Data::new(&bp));
    let mut most = 0;
    for step in 0..100 {
        mxt_sim::step(&list, &mut dl);
        mxt_sim::step(&bp, &mut db);
        assert_eq!(format!("{:?}", dl.contact.as_slice()), format!("{:?}", db.contact.as_slice()), "step {step}");
        most = most.max(dl.contact.len());
    }
    assert_eq!(format!("{:?}", (&dl.qpos, &dl.qvel)), format!("{:?}", (&db.qpos, &db.qvel)));
    assert!(most > 100, "the heap must touch: {most} contacts");
}

#[test]
fn catalogue_models_use_list_mode() {
    // Unimal environments read the unimals' MJCF from the shared fixtures.
    let cat = mxt_compiler::catalogue::Catalogue::load().expect("catalogue");
    let unimals = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/unimals");
    let resolver = mxt_unimal::EnvResolver::new(cat.clone(), Ok(unimals));
    let mut most = (0, String::new());
    for e in cat.entries() {
        let scene = resolver.scene(e.name()).unwrap_or_else(|err| panic!("{}: {err}", e.name()));
        let m = Model::from_scene(&scene).expect("model");
        assert_eq!(m.collision.mode(), CollisionMode::List, "{}", e.name());
        if m.collision.ncandidates() > most.0 {
            most = (m.collision.ncandidates(), e.name().to_string());
        }
    }
    println!("most candidates: {} ({})", most.0, most.1);
    assert!(most.0 < BROADPHASE_MIN_CANDIDATES / 8, "{most:?}");
}
