//! A built Model is the one source of truth: editing its fields changes the
//! next step; capacities come from the model (and `<size>`), overflows are
//! counted, oversize worlds are refused; setconst follows MuJoCo's
//! mj_setConst; the implicit integrator is refused, not substituted.

use mxt_compiler::scene::{Body, Geom, GeomType, Integrator, Joint, JointType, Keyframe, ObjType, Scene, Sensor, SensorType, Site, Solver};
use mxt_sim::{Data, Model};

/// A box and a sphere dropped on a plane, resting within a few steps.
fn drop_scene() -> Scene {
    let mut s = Scene::new("drop");
    s.bodies[0].geoms.push(Geom::new(GeomType::Plane, [5.0, 5.0, 0.1]));
    let mut b = Body::new("box", 0);
    b.pos = [0.0, 0.0, 0.12];
    b.quat = [0.98, 0.1, 0.15, 0.0];
    b.joints.push(Joint::new("box_free", JointType::Free));
    b.geoms.push(Geom::new(GeomType::Box, [0.1, 0.08, 0.06]));
    s.push_body(b);
    let mut ball = Body::new("ball", 0);
    ball.pos = [0.4, 0.0, 0.09];
    ball.joints.push(Joint::new("ball_free", JointType::Free));
    ball.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
    s.push_body(ball);
    s
}

fn run(m: &Model, steps: usize) -> (Vec<f64>, Vec<f64>) {
    let mut d = Data::new(m);
    // A sideways push so friction matters.
    d.qvel[0] = 0.5;
    d.qvel[7] = -0.4;
    let mut contacts = 0;
    for _ in 0..steps {
        mxt_sim::step(m, &mut d);
        contacts = contacts.max(d.contact.len());
    }
    assert!(contacts > 0, "nothing touched");
    (d.qpos, d.qvel)
}

#[test]
fn editing_a_built_model_changes_the_step() {
    let base = Model::from_scene(&drop_scene()).expect("model");
    let reference = run(&base, 60);
    assert_eq!(run(&base, 60), reference, "not deterministic");

    let mut m = base.clone();
    for g in 0..m.ngeom {
        m.geom_friction[3 * g] = 0.2;
    }
    assert_ne!(run(&m, 60), reference, "geom_friction had no effect");

    let mut m = base.clone();
    for g in 0..m.ngeom {
        m.geom_solref[2 * g] = 0.05;
    }
    assert_ne!(run(&m, 60), reference, "geom_solref had no effect");

    let mut m = base.clone();
    m.body_mass[1] *= 3.0;
    assert_ne!(run(&m, 60), reference, "body_mass had no effect");

    let mut m = base.clone();
    m.opt.timestep *= 0.5;
    assert_ne!(run(&m, 60), reference, "opt.timestep had no effect");

    // Through the field table too.
    let mut m = base.clone();
    // Geoms mix frictions by maximum: lower both the floor's and the box's.
    let f = m.field_mut("geom_friction").expect("known");
    f[0] = 0.1;
    f[3] = 0.1;
    assert_ne!(run(&m, 60), reference, "field_mut('geom_friction') had no effect");
}

#[test]
fn explicit_pairs_are_model_fields() {
    let mut s = drop_scene();
    s.pairs.push(mxt_compiler::scene::ContactPair {
        name: String::new(),
        geom1: String::new(),
        geom2: String::new(),
        condim: 3,
        friction: [1.0, 1.0, 0.005, 0.0001, 0.0001],
        solref: [0.02, 1.0],
        solreffriction: [0.0, 0.0],
        solimp: [0.9, 0.95, 0.001, 0.5, 2.0],
        margin: 0.0,
        gap: 0.0,
    });
    s.bodies[0].geoms[0].name = "floor".into();
    s.bodies[1].geoms[0].name = "box".into();
    s.pairs[0].geom1 = "floor".into();
    s.pairs[0].geom2 = "box".into();
    let m = Model::from_scene(&s).expect("model");
    assert_eq!((m.npair, m.pair_geom1[0], m.pair_geom2[0], m.pair_dim[0]), (1, 0, 1, 3));
    assert_eq!(m.collision.candidates()[0].pair, Some(0));
    let reference = run(&m, 60);
    let mut e = m.clone();
    e.pair_friction[0] = 0.1;
    e.pair_friction[1] = 0.1;
    assert_ne!(run(&e, 60), reference, "pair_friction had no effect");
}

#[test]
fn setconst_follows_mujoco() {
    let mut m = Model::from_scene(&drop_scene()).expect("model");
    let (sub, w, mean) = (m.body_subtreemass.clone(), m.dof_invweight0.clone(), m.stat_meaninertia);
    m.body_mass[1] *= 2.0;
    m.geom_size[3] *= 2.0;
    // Before setconst the derived constants are those of the compiled masses (as MuJoCo).
    assert_eq!(m.body_subtreemass, sub);
    mxt_sim::setconst(&mut m);
    assert!((m.body_subtreemass[1] - 2.0 * sub[1]).abs() < 1e-12);
    assert!((m.body_subtreemass[0] - (sub[0] + sub[1])).abs() < 1e-12);
    assert!((m.dof_invweight0[0] - 0.5 * w[0]).abs() < 1e-12 * w[0]);
    // MuJoCo 4.0.1's mj_setConst leaves stat.meaninertia (set by the compiler) alone.
    assert_eq!(m.stat_meaninertia, mean);
    let size = [m.geom_size[3], m.geom_size[4], m.geom_size[5]];
    assert!((m.geom_rbound[1] - (size[0] * size[0] + size[1] * size[1] + size[2] * size[2]).sqrt()).abs() < 1e-15);
    // Data copies the model's meaninertia.
    assert_eq!(Data::new(&m).stat_meaninertia, mean);
}

#[test]
fn implicit_set_after_building_is_refused_not_substituted() {
    let mut m = Model::from_scene(&drop_scene()).expect("model");
    assert!(m.validate().is_ok());
    m.opt.integrator = Integrator::Implicit;
    let e = m.validate().expect_err("implicit").to_string();
    assert!(e.contains("implicit") && e.contains("opt.integrator"), "{e}");
    let mut d = Data::new(&m);
    let e = mxt_sim::try_step(&m, &mut d).expect_err("try_step refuses").to_string();
    assert!(e.contains("implicit"), "{e}");
    assert_eq!(d.time, 0.0);
    let q0 = d.qpos.clone();
    mxt_sim::step(&m, &mut d);
    assert_eq!((d.time, &d.qpos), (0.0, &q0), "an implicit step must not advance the state");
    assert_eq!(d.warning_badintegrator.number, 1);
    m.opt.timestep = 0.0;
    m.opt.integrator = Integrator::Euler;
    assert!(m.validate().expect_err("timestep").to_string().contains("timestep"));
}

#[test]
fn field_table_covers_every_array_with_its_shape() {
    // With a sensor, a keyframe and a mocap body, so that those tables' rows are not empty.
    let mut scene = drop_scene();
    scene.bodies[1].sites.push(Site::new("corner"));
    let mut marker = Body::new("marker", 0);
    marker.mocap = true;
    scene.push_body(marker);
    scene.sensors.push(Sensor::new(SensorType::Accelerometer, ObjType::Site, "corner"));
    scene.sensors.push(Sensor::new(SensorType::FrameQuat, ObjType::Body, "ball"));
    scene.keyframes.push(Keyframe { time: 1.0, ..Keyframe::default() });
    let m = Model::from_scene(&scene).expect("model");
    assert!(m.nsensor == 2 && m.nkey == 1 && m.nmocap == 1 && m.nsensordata == 7);
    let mut e = m.clone();
    for f in Model::FIELDS {
        let len = m.field_len(f).unwrap_or_else(|| panic!("{}: unknown size {} or {:?}", f.name, f.rows, f.cols));
        assert_eq!(m.field(f.name).expect("known").len(), len, "{}", f.name);
        assert_eq!(e.field_mut(f.name).expect("known").len(), len, "{}", f.name);
    }
    for f in Model::INT_FIELDS {
        let len = m.field_len(f).unwrap_or_else(|| panic!("{}: unknown size {}", f.name, f.rows));
        assert_eq!(m.int_field(f.name).expect("known").len(), len, "{}", f.name);
    }
    assert!(m.field("no_such_field").is_none() && m.int_field("no_such_field").is_none());
    assert_eq!(m.int_field("geom_bodyid").expect("known"), vec![0, 1, 2]);
}

#[test]
fn small_models_get_their_exact_bounds_and_overflows_are_counted() {
    let mut m = Model::from_scene(&drop_scene()).expect("model");
    assert_eq!(m.ncon_max, m.collision.max_contacts());
    assert_eq!(m.nefc_max, mxt_sim::constraint::max_rows(&m));
    let bytes = m.memory_per_world();
    assert!(bytes > 8 * m.nefc_max * m.nv && bytes < 1 << 20, "{bytes}");
    assert!(Data::try_new(&m).is_ok());

    // Capacity 1: the box's corners do not fit; counted, never silent.
    m.ncon_max = 1;
    let mut d = Data::new(&m);
    for _ in 0..60 {
        mxt_sim::step(&m, &mut d);
    }
    assert_eq!(d.contact.len(), 1);
    assert!(d.warning_contactfull.number >= 1 && d.warning_contactfull.lastinfo >= 1, "{:?}", d.warning_contactfull);
    m.ncon_max = 8;
    m.nefc_max = 2;
    let mut d = Data::new(&m);
    for _ in 0..60 {
        mxt_sim::step(&m, &mut d);
    }
    assert!(d.warning_cnstrfull.number >= 1 && d.efc.nefc <= 2, "{:?}", d.warning_cnstrfull);

    // A limit below one Data's size is refused with an error naming it.
    m.memory_limit = 1000;
    let e = Data::try_new(&m).expect_err("over the limit").to_string();
    assert!(e.contains("memory_limit") && e.contains("bytes"), "{e}");
}

#[test]
fn size_attributes_set_the_capacities() {
    let mut s = drop_scene();
    s.size.nconmax = Some(3);
    s.size.njmax = Some(7);
    s.size.memory = Some("64M".into());
    let m = Model::from_scene(&s).expect("model");
    assert_eq!((m.ncon_max, m.nefc_max, m.memory_limit), (3, 7, 64 << 20));
    s.size.memory = Some("lots".into());
    let e = Model::from_scene(&s).expect_err("bad memory").to_string();
    assert!(e.contains("<size>") && e.contains("lots"), "{e}");
}

/// `n` free unit boxes in a grid above a plane.
pub fn boxes(n: usize) -> Scene {
    let mut s = Scene::new(format!("boxes_{n}"));
    s.bodies[0].geoms.push(Geom::new(GeomType::Plane, [50.0, 50.0, 0.1]));
    let side = (n as f64).sqrt().ceil() as usize;
    for i in 0..n {
        let mut b = Body::new(format!("b{i}"), 0);
        b.pos = [(i % side) as f64 * 0.3, (i / side) as f64 * 0.3, 0.11];
        b.joints.push(Joint::new(format!("j{i}"), JointType::Free));
        b.geoms.push(Geom::new(GeomType::Box, [0.1, 0.1, 0.1]));
        s.push_body(b);
    }
    s
}

#[test]
fn three_thousand_boxes_fit_a_few_hundred_megabytes_with_every_solver() {
    for solver in [Solver::Newton, Solver::CG, Solver::PGS] {
        let mut s = boxes(3000);
        s.option.solver = solver;
        let m = Model::from_scene(&s).expect("model");
        assert!(m.ncon_max < m.collision.max_contacts() && m.ncon_max >= 3000 * 4, "ncon_max {}", m.ncon_max);
        // The row-sparse efc_J: a box's rows hold its 6 dofs (12 for box-box),
        // so the four pyramidal rows of each of 4 contacts per box all fit.
        assert_eq!(m.efc_row_cap, 12);
        assert!(m.nefc_max >= 3000 * 4 * 4, "nefc_max {}", m.nefc_max);
        let bytes = m.memory_per_world();
        assert!(bytes < 400 << 20, "{solver:?}: {bytes} bytes");
        let d = Data::try_new(&m).expect("fits");
        assert_eq!(d.efc.capacity, m.nefc_max);
    }
    // Under a `<size memory>` smaller than one Data: refused, the largest buffer named.
    let mut s = boxes(3000);
    s.size.memory = Some("16M".into());
    let m = Model::from_scene(&s).expect("model");
    let e = Data::try_new(&m).expect_err("over the limit").to_string();
    assert!(e.contains("memory_limit") && e.contains("16777216"), "{e}");
}

#[test]
fn ten_thousand_boxes_build_with_a_broadphase_and_fit_one_data() {
    // 50 M candidate pairs: counted, not stored (tests/broadphase.rs
    // collides them); with the row-sparse efc_J and no dense nv x nv
    // Hessian (nv = 60,000) one Data with Newton fits the default limit.
    let m = Model::from_scene(&boxes(10_000)).expect("model");
    assert_eq!(m.collision.mode(), mxt_sim::collision::CollisionMode::Broadphase);
    assert_eq!(m.collision.ncandidates(), 10_001 * 10_000 / 2);
    assert!(m.nefc_max >= 10_000 * 4 * 4, "nefc_max {}", m.nefc_max);
    let bytes = m.memory_per_world();
    assert!(bytes < 1 << 30, "{bytes} bytes");
    let d = Data::try_new(&m).expect("fits");
    assert_eq!(d.efc.capacity, m.nefc_max);
}

#[test]
fn kinematic_trees_are_contiguous_dof_ranges() {
    let m = Model::from_scene(&boxes(3)).expect("model");
    assert_eq!((m.ntree, m.tree_dofadr.clone(), m.tree_dofnum.clone()), (3, vec![0, 6, 12], vec![6, 6, 6]));
    assert_eq!(m.dof_treeid, (0..18).map(|i| i / 6).collect::<Vec<_>>());
    assert_eq!(m.efc_minv_cap(), 12);
    let ant = Model::from_scene(&mxt_compiler::compose::compile_env("ant_reach_4").expect("env")).expect("model");
    // The ant is one tree; the goal marker has no dofs.
    assert_eq!((ant.ntree, ant.tree_dofnum[0]), (1, ant.nv));
    assert_eq!(ant.efc_minv_cap(), ant.nv);
}
