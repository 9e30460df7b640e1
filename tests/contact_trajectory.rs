//! Whole-step parity with contacts: mxt's `step` (collision, rows, Newton,
//! Euler) against MuJoCo 4.0.1's `mj_step` on compiled catalogue scenes.
//!
//! - 100 steps of ant_reach_4 from the reference pose under the same random
//!   controls: qpos and qvel agree at every step.
//! - 20 s of ant_reach_4 under seeded random controls held for a control
//!   step (10 physics steps): the torso height statistics agree. Contact
//!   dynamics are chaotic, so the two runs drift apart after a while; their
//!   statistics must not.

mod common;

use common::Oracle;
use common::{controls, max_abs_diff};
use mxt_compiler::compose::compile_env;
use mxt_compiler::mjcf::write_mjcf;
use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};

/// Per-step tolerance of the 100-step trajectory (absolute, qpos and qvel).
const TRAJ_TOL: f64 = 1e-4;

#[test]
fn ant_reach_4_hundred_steps_match_mujoco() {
    let scene = compile_env("ant_reach_4").expect("ant_reach_4 compiles");
    let xml = write_mjcf(&scene);
    let m = Model::from_scene(&scene).expect("model");
    let mut d = Data::new(&m);
    let mut o = Oracle::start();
    let om = o.load_xml(&xml);
    o.reset(om, None);
    let mut rng = Rng::new(11);
    let (mut worst_q, mut worst_v, mut max_contacts) = (0.0f64, 0.0f64, 0usize);
    for step in 0..100 {
        let ctrl = controls(&m, &mut rng);
        d.ctrl.copy_from_slice(&ctrl);
        o.set_state(om, &[], &[], &ctrl);
        mxt_sim::step(&m, &mut d);
        o.call(om, "mj_step", 1);
        let st = o.data_fields(om, &["qpos", "qvel"]);
        let eq = max_abs_diff(&d.qpos, &st["qpos"].data);
        let ev = max_abs_diff(&d.qvel, &st["qvel"].data);
        max_contacts = max_contacts.max(d.contact.len());
        worst_q = worst_q.max(eq);
        worst_v = worst_v.max(ev);
        assert!(eq <= TRAJ_TOL && ev <= TRAJ_TOL, "step {step}: qpos error {eq:.3e}, qvel error {ev:.3e}");
    }
    println!("ant_reach_4, 100 steps: worst qpos {worst_q:.2e}, qvel {worst_v:.2e}, up to {max_contacts} contacts");
    assert!(max_contacts >= 1, "the ant touched nothing, so no contact was compared");
}

/// (mean, std, min, max) of a series.
fn stats(x: &[f64]) -> (f64, f64, f64, f64) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let min = x.iter().copied().fold(f64::INFINITY, f64::min);
    let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean, var.sqrt(), min, max)
}

#[test]
fn ant_reach_4_torso_height_over_20_s_matches_mujoco() {
    let scene = compile_env("ant_reach_4").expect("ant_reach_4 compiles");
    let xml = write_mjcf(&scene);
    let m = Model::from_scene(&scene).expect("model");
    let torso = m.names_body.iter().position(|n| n == "torso").expect("a torso body");
    let mut d = Data::new(&m);
    let mut o = Oracle::start();
    let om = o.load_xml(&xml);
    o.reset(om, None);
    let frame_skip = 10;
    let control_steps = (20.0 / (m.opt.timestep * frame_skip as f64)).round() as usize;
    let mut rng = Rng::new(5);
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for _ in 0..control_steps {
        let ctrl = controls(&m, &mut rng);
        d.ctrl.copy_from_slice(&ctrl);
        o.set_state(om, &[], &[], &ctrl);
        for _ in 0..frame_skip {
            mxt_sim::step(&m, &mut d);
        }
        o.call(om, "mj_step", frame_skip);
        ours.push(d.xpos[3 * torso + 2]);
        theirs.push(o.data_field(om, "xpos").at(torso, 2));
    }
    assert!(ours.iter().all(|h| h.is_finite()), "mxt's torso height went non-finite");
    let (a, b) = (stats(&ours), stats(&theirs));
    println!("torso height over 20 s (mean, std, min, max): mxt {a:.4?}, MuJoCo {b:.4?}");
    // The same controls drive both, so the means agree closely even after the
    // runs part; spread and extremes within a few millimetres to centimetres.
    assert!((a.0 - b.0).abs() <= 0.01, "mean torso height: mxt {:.4}, MuJoCo {:.4}", a.0, b.0);
    assert!((a.1 - b.1).abs() <= 0.01 + 0.2 * b.1, "torso height std: mxt {:.4}, MuJoCo {:.4}", a.1, b.1);
    assert!(
        (a.2 - b.2).abs() <= 0.03 && (a.3 - b.3).abs() <= 0.05,
        "torso height range: mxt [{:.4}, {:.4}], MuJoCo [{:.4}, {:.4}]",
        a.2,
        a.3,
        b.2,
        b.3
    );
}
