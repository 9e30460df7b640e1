//! Editing a built model, against MuJoCo 4.0.1: the same edits of
//! `geom_friction`, `geom_solref`, `body_mass` and `opt.timestep` on both
//! sides (MjModel arrays through the oracle's `set_model` / `set_option`),
//! then 100 steps of ant_reach_4 under the same random controls: qpos and
//! qvel agree at every step within the contact trajectory tolerance, and
//! differ from the unedited run (the edits took effect). Once without
//! `mj_setConst` (MuJoCo keeps `body_subtreemass` and the `invweight0`s of
//! the compiled masses), once with it on both sides (`mxt_sim::setconst`).

mod common;

use common::Oracle;
use common::{controls, max_abs_diff};
use mxt_compiler::compose::compile_env;
use mxt_compiler::mjcf::write_mjcf;
use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};

/// Per-step tolerance (absolute, qpos and qvel), as tests/contact_trajectory.rs.
const TRAJ_TOL: f64 = 1e-4;
const STEPS: usize = 100;

/// The four edits, applied to mxt's model; returns the edited arrays for the oracle.
fn edit(m: &mut Model) -> Vec<(&'static str, Vec<f64>)> {
    for g in 0..m.ngeom {
        m.geom_friction[3 * g] *= 0.4;
        m.geom_solref[2 * g] *= 2.5;
    }
    let torso = m.body_id("torso").unwrap_or(1);
    m.body_mass[torso] *= 1.7;
    m.opt.timestep *= 0.5;
    vec![("geom_friction", m.geom_friction.clone()), ("geom_solref", m.geom_solref.clone()), ("body_mass", m.body_mass.clone())]
}

/// Steps both sides and returns mxt's final qpos (after asserting parity at every step).
fn run(m: &Model, o: &mut Oracle, om: common::Model, label: &str) -> Vec<f64> {
    let mut d = Data::new(m);
    o.reset(om, None);
    let mut rng = Rng::new(11);
    let (mut worst_q, mut worst_v, mut max_contacts) = (0.0f64, 0.0f64, 0usize);
    for step in 0..STEPS {
        let ctrl = controls(m, &mut rng);
        d.ctrl.copy_from_slice(&ctrl);
        o.set_state(om, &[], &[], &ctrl);
        mxt_sim::step(m, &mut d);
        o.call(om, "mj_step", 1);
        let st = o.data_fields(om, &["qpos", "qvel"]);
        let eq = max_abs_diff(&d.qpos, &st["qpos"].data);
        let ev = max_abs_diff(&d.qvel, &st["qvel"].data);
        max_contacts = max_contacts.max(d.contact.len());
        worst_q = worst_q.max(eq);
        worst_v = worst_v.max(ev);
        assert!(eq <= TRAJ_TOL && ev <= TRAJ_TOL, "{label}, step {step}: qpos error {eq:.3e}, qvel error {ev:.3e}");
    }
    println!("{label}, {STEPS} steps: worst qpos {worst_q:.2e}, qvel {worst_v:.2e}, up to {max_contacts} contacts");
    assert!(max_contacts >= 1, "{label}: the ant touched nothing, so no contact was compared");
    assert_eq!(d.warning_contactfull.number + d.warning_cnstrfull.number, 0, "{label}: buffers overflowed");
    d.qpos
}

#[test]
fn edited_ant_reach_4_matches_mujoco() {
    let scene = compile_env("ant_reach_4").expect("ant_reach_4 compiles");
    let xml = write_mjcf(&scene);
    let base = Model::from_scene(&scene).expect("model");
    let mut o = Oracle::start();

    let om = o.load_xml(&xml);
    let unedited = run(&base, &mut o, om, "unedited");
    o.free(om);

    for with_setconst in [false, true] {
        let label = if with_setconst { "edited, then setconst" } else { "edited" };
        let mut m = base.clone();
        let fields = edit(&mut m);
        let om = o.load_xml(&xml);
        let refs: Vec<(&str, &[f64])> = fields.iter().map(|(k, v)| (*k, v.as_slice())).collect();
        o.set_model(om, &refs);
        o.set_option(om, "timestep", &[m.opt.timestep]);
        if with_setconst {
            mxt_sim::setconst(&mut m);
            o.call(om, "mj_setConst", 1);
            let mj = o.model_fields(om, &["body_subtreemass", "dof_invweight0"]);
            assert!(max_abs_diff(&m.body_subtreemass, &mj["body_subtreemass"].data) <= 1e-12, "{label}: body_subtreemass");
            let w = &mj["dof_invweight0"].data;
            let rel = m.dof_invweight0.iter().zip(w).map(|(a, b)| (a - b).abs() / b.abs().max(1e-12)).fold(0.0, f64::max);
            assert!(rel <= 1e-9, "{label}: dof_invweight0 off by {rel:.2e}");
        }
        let edited = run(&m, &mut o, om, label);
        o.free(om);
        assert!(max_abs_diff(&edited, &unedited) > 1e-6, "{label}: the edits changed nothing");
    }
}
