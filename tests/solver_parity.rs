//! The constraint solvers against MuJoCo 4.0.1, independent of mxt's
//! constraint assembly: MuJoCo rolls a scene forward under random controls
//! (so contacts, limits and friction loss are active), then its rows
//! (`efc_J`, `efc_D`, `efc_R`, `efc_aref`, `efc_frictionloss`, types, ids)
//! and contacts (dim, friction, mu) replace mxt's in a `Data` whose smooth
//! stages ran on MuJoCo's state; mxt's solver runs with the same options.
//!
//! - Newton: the primal cost at mxt's `qacc` is within `NEWTON_COST` of the
//!   cost at MuJoCo's (both by `constraint_cost` on MuJoCo's rows), `qacc`
//!   within `NEWTON_QACC`; at MuJoCo's `qacc`, mxt's constraint update gives
//!   MuJoCo's forces and states. The sum of MuJoCo's reported improvements
//!   is compared (measured, printed, not asserted) with the drop of mxt's cost.
//! - CG and PGS: cost no worse than MuJoCo's by more than `ITERATIVE_COST`
//!   (relative), forces feasible (signs, boxes, cones).
//!
//! MuJoCo's islands are disabled so that its solver statistics are for one
//! problem (its answer is the same; mxt has no islands).

mod common;

use common::Oracle;
use mxt_compiler::compose::compile_env;
use mxt_compiler::mjcf::{read_mjcf_str, write_mjcf};
use mxt_compiler::scene::{Cone, Scene, Solver};
use mxt_sim::collision::{Contact, Contacts};
use mxt_sim::efc::{ConstraintState, ConstraintType, Efc};
use mxt_sim::solver::{constraint_cost, evaluate, solve};
use mxt_sim::{Data, Model};
use serde_json::{json, Value};

/// Newton: relative primal-cost gap to MuJoCo's answer.
const NEWTON_COST: f64 = 1e-6;
/// Newton: |qacc - qacc_mujoco|_inf / max(1, |qacc_mujoco|_inf).
const NEWTON_QACC: f64 = 1e-5;
/// CG, PGS: mxt's cost may exceed MuJoCo's by this fraction of it.
const ITERATIVE_COST: f64 = 1e-3;

/// SplitMix64, for the random controls.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        lo + (hi - lo) * ((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Free bodies of every condim dropped on a plane and on each other.
const DROP: &str = r#"<mujoco model="drop">
  <option timestep="0.005"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" condim="3" friction="0.8 0.01 0.001"/>
    <body name="box" pos="0 0 0.09"><freejoint/><geom type="box" size="0.1 0.15 0.1" condim="3" friction="0.6 0.01 0.001"/></body>
    <body name="ball4" pos="0.5 0 0.09"><freejoint/><geom type="sphere" size="0.1" condim="4" friction="0.9 0.02 0.001"/></body>
    <body name="cap6" pos="-0.5 0 0.09"><freejoint/><geom type="capsule" size="0.1 0.2" euler="0 90 0" condim="6" friction="0.7 0.05 0.01"/></body>
    <body name="ball1" pos="0 0.6 0.09"><freejoint/><geom type="sphere" size="0.1" condim="1"/></body>
    <body name="stack" pos="0.02 0.01 0.28"><freejoint/><geom type="box" size="0.08 0.08 0.08" condim="4" friction="0.5 0.02 0.001"/></body>
    <body name="ball6" pos="0 -0.6 0.09"><freejoint/><geom type="sphere" size="0.1" condim="6" friction="1.0 0.03 0.002"/></body>
  </worldbody>
</mujoco>"#;

/// A hinge arm with limits, friction loss and motors, pushing a box on a plane.
const ARM: &str = r#"<mujoco model="arm">
  <option timestep="0.005"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="base" pos="0 0 0.3">
      <joint name="j0" type="hinge" axis="0 0 1" range="-60 60" limited="true" frictionloss="0.2" damping="0.5"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.04"/>
      <body name="l1" pos="0.3 0 0">
        <joint name="j1" type="hinge" axis="0 1 0" range="-10 80" limited="true" frictionloss="0.1" armature="0.01"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.04" condim="4"/>
        <body name="l2" pos="0.3 0 0">
          <joint name="j2" type="slide" axis="1 0 0" range="-0.05 0.1" limited="true" frictionloss="0.5"/>
          <geom type="sphere" size="0.06" condim="6" friction="1 0.05 0.01"/>
        </body>
      </body>
    </body>
    <body name="block" pos="0.55 0.2 0.08"><freejoint/><geom type="box" size="0.08 0.08 0.08"/></body>
  </worldbody>
  <actuator>
    <motor joint="j0" gear="20" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="j1" gear="20" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="j2" gear="30" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>
</mujoco>"#;

fn catalogue(name: &str) -> Scene {
    compile_env(name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn parsed(xml: &str, name: &str) -> Scene {
    read_mjcf_str(xml, name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// What one solver comparison measured.
#[derive(Default, Debug)]
struct Worst {
    cases: usize,
    rows: usize,
    cost_gap: f64,
    qacc_gap: f64,
    force_gap: f64,
    state_mismatch: usize,
    stat_gap: f64,
    smooth_gap: f64,
    iter_ours: usize,
    iter_mj: usize,
}

fn ctype(code: f64, row: usize) -> ConstraintType {
    ConstraintType::from_code(code as i32).unwrap_or_else(|| panic!("row {row}: unknown efc_type {code}"))
}

fn cstate(code: f64) -> ConstraintState {
    use ConstraintState::*;
    [Satisfied, Quadratic, LinearNeg, LinearPos, Cone][code as usize]
}

/// Copies MuJoCo's rows and contacts into `d`.
fn take_rows(o: &mut Oracle, h: common::Model, d: &mut Data, nv: usize) -> (common::Efc, Vec<common::Contact>) {
    let e = o.efc(h);
    let cons = o.contacts(h);
    assert_eq!(e.nv, nv);
    let mut efc = Efc::with_capacity(e.nefc, nv);
    efc.nefc = e.nefc;
    efc.ne = e.ne;
    efc.nf = e.nf;
    efc.nl = e.nl;
    let (ty, id) = (e.get("efc_type"), e.get("efc_id"));
    for i in 0..e.nefc {
        efc.efc_type[i] = ctype(ty[i], i);
        efc.efc_id[i] = id[i] as usize;
    }
    assert!(efc.set_rows_dense(&e.j[..e.nefc * nv]));
    for (dst, name) in [
        (&mut efc.efc_D, "efc_D"),
        (&mut efc.efc_R, "efc_R"),
        (&mut efc.efc_aref, "efc_aref"),
        (&mut efc.efc_frictionloss, "efc_frictionloss"),
        (&mut efc.efc_pos, "efc_pos"),
        (&mut efc.efc_margin, "efc_margin"),
    ] {
        dst[..e.nefc].copy_from_slice(e.get(name));
    }
    d.efc = efc;
    let ours: Vec<Contact> = cons
        .iter()
        .map(|c| Contact {
            dist: c.dist,
            pos: c.pos,
            frame: c.frame,
            includemargin: c.includemargin,
            friction: c.friction,
            solref: c.solref,
            solreffriction: c.solreffriction,
            solimp: c.solimp,
            mu: c.mu,
            dim: c.dim as u32,
            geom: [c.geom1 as usize, c.geom2 as usize],
            exclude: c.exclude as i32,
            efc_address: usize::try_from(c.efc_address).unwrap_or(usize::MAX),
        })
        .collect();
    d.contact = Contacts::with_capacity(ours.len());
    d.contact.set_from(&ours);
    (e, cons)
}

/// Forces in their feasible sets: one-sided rows non-negative, friction
/// loss in its box, elliptic forces in the cone `f0 >= |f_j / friction_j|`.
fn check_feasible(label: &str, d: &Data, force: &[f64]) {
    let e = &d.efc;
    let scale = force.iter().fold(1.0f64, |a, f| a.max(f.abs()));
    let eps = 1e-9 * scale;
    let mut i = 0;
    while i < e.nefc {
        let f = force[i];
        assert!(f.is_finite(), "{label}: row {i} force {f}");
        match e.efc_type[i] {
            ConstraintType::Equality => {}
            ConstraintType::FrictionDof | ConstraintType::FrictionTendon => {
                assert!(f.abs() <= e.efc_frictionloss[i] + eps, "{label}: row {i} friction {f} > {}", e.efc_frictionloss[i])
            }
            ConstraintType::ContactElliptic => {
                let c = &d.contact.as_slice()[e.efc_id[i]];
                let dim = c.dim as usize;
                assert!(f >= -eps, "{label}: row {i} normal {f}");
                let t = (1..dim).map(|j| (force[i + j] / c.friction[j - 1]).powi(2)).sum::<f64>().sqrt();
                assert!(t <= f + 1e-6 * scale, "{label}: row {i} outside its cone: |ft| {t} > f0 {f}");
                i += dim;
                continue;
            }
            _ => assert!(f >= -eps, "{label}: row {i} one-sided force {f}"),
        }
        i += 1;
    }
}

/// Rolls `scene` in MuJoCo with `solver` and compares mxt's solve at `snapshots` states.
fn compare(o: &mut Oracle, label: &str, mut scene: Scene, solver: Solver, cone: Option<Cone>, seed: u64, w: &mut Worst) {
    scene.option.solver = solver;
    if let Some(c) = cone {
        scene.option.cone = c;
    }
    let xml = write_mjcf(&scene);
    let h = o.load_xml(&xml);
    o.set_flags(h, &["island"], &[]);
    let m = Model::from_scene(&scene).unwrap_or_else(|e| panic!("{label}: {e}"));
    let nv = m.nv;
    let meaninertia = o.model_field(h, "stat.meaninertia").data[0];
    let mut d = Data::new(&m);
    assert!((d.stat_meaninertia - meaninertia).abs() <= 1e-9 * meaninertia, "{label}: meaninertia {} vs {meaninertia}", d.stat_meaninertia);
    let range = o.model_field(h, "actuator_ctrlrange").data;
    let mut rng = Rng(seed);
    let mut rows_seen = 0;
    for snapshot in 0..3 {
        for _ in 0..8 {
            let ctrl: Vec<f64> = (0..m.nu).map(|a| rng.uniform(range[2 * a].min(-1.0), range[2 * a + 1].max(1.0))).collect();
            if !ctrl.is_empty() {
                o.set_state(h, &[], &[], &ctrl);
            }
            o.call(h, "mj_step", 5);
        }
        let state = o.data_fields(h, &["qpos", "qvel", "ctrl", "qacc_warmstart"]);
        o.call(h, "mj_forward", 1);
        let out = o.data_fields(h, &["qacc", "qacc_smooth", "qfrc_constraint"]);
        let qacc_mj = &out["qacc"].data;

        d.qpos.copy_from_slice(&state["qpos"].data);
        d.qvel.copy_from_slice(&state["qvel"].data);
        d.ctrl.copy_from_slice(&state["ctrl"].data);
        mxt_sim::fwd_position(&m, &mut d);
        mxt_sim::fwd_velocity(&m, &mut d);
        mxt_sim::fwd_actuation(&m, &mut d);
        mxt_sim::fwd_acceleration(&m, &mut d);
        let smooth = &out["qacc_smooth"].data;
        let sgap =
            (0..nv).map(|k| (d.qacc_smooth[k] - smooth[k]).abs()).fold(0.0, f64::max) / smooth.iter().fold(1.0f64, |a, x| a.max(x.abs()));
        w.smooth_gap = w.smooth_gap.max(sgap);

        let (e, _cons) = take_rows(o, h, &mut d, nv);
        if e.nefc == 0 {
            continue;
        }
        rows_seen += e.nefc;
        d.qacc_warmstart.copy_from_slice(&state["qacc_warmstart"].data);
        solve(&m, &mut d);
        let here = format!("{label} {solver:?} snapshot {snapshot} (nefc {})", e.nefc);
        let c_ours = constraint_cost(&m, &d, &d.qacc);
        let c_mj = constraint_cost(&m, &d, qacc_mj);
        let denom = c_mj.abs().max(1e-12);
        if solver != Solver::PGS {
            // (PGS reports its dual cost.)
            let reported = d.solver_stats.cost;
            assert!((c_ours - reported).abs() <= 1e-8 * denom.max(c_ours.abs()), "{here}: reported cost {reported} vs {c_ours}");
        }
        let qscale = qacc_mj.iter().fold(1.0f64, |a, x| a.max(x.abs()));
        let qgap = (0..nv).map(|k| (d.qacc[k] - qacc_mj[k]).abs()).fold(0.0, f64::max) / qscale;
        check_feasible(&here, &d, &d.efc.efc_force[..e.nefc]);
        let mut qfrc = vec![0.0; nv];
        for i in 0..e.nefc {
            d.efc.row_add(i, d.efc.efc_force[i], &mut qfrc);
        }
        assert!(qfrc.iter().zip(&d.qfrc_constraint).all(|(a, b)| (a - b).abs() <= 1e-9 * (1.0 + a.abs())), "{here}: qfrc_constraint");
        match solver {
            Solver::Newton => {
                let gap = (c_ours - c_mj) / denom;
                assert!(gap.abs() <= NEWTON_COST, "{here}: cost {c_ours} vs MuJoCo {c_mj} (relative {gap:e})");
                assert!(qgap <= NEWTON_QACC, "{here}: qacc gap {qgap:e}\n ours {:?}\n mujoco {qacc_mj:?}", d.qacc);
                w.cost_gap = w.cost_gap.max(gap.abs());
                w.qacc_gap = w.qacc_gap.max(qgap);
                // mxt's constraint update at MuJoCo's answer gives MuJoCo's forces and states.
                let ev = evaluate(&m, &d, qacc_mj);
                let f_mj = e.get("efc_force");
                let s_mj = e.get("efc_state");
                let fscale = f_mj.iter().fold(1.0f64, |a, x| a.max(x.abs()));
                let fgap = (0..e.nefc).map(|i| (ev.force[i] - f_mj[i]).abs()).fold(0.0, f64::max) / fscale;
                assert!(fgap <= 1e-9, "{here}: forces at MuJoCo's qacc differ by {fgap:e}");
                let mism = (0..e.nefc).filter(|&i| ev.state[i] != cstate(s_mj[i])).count();
                assert!(mism == 0, "{here}: {mism} states differ at MuJoCo's qacc");
                w.force_gap = w.force_gap.max(fgap);
                w.state_mismatch += mism;
                // MuJoCo's improvements add up to the drop of mxt's cost from
                // MuJoCo's start (the better of warm start and qacc_smooth) to its answer.
                let v = o.request(json!({"cmd": "solver", "handle": h.handle})).expect("solver stats");
                let niter = v["niter"][0].as_u64().expect("niter") as usize;
                let imp: f64 =
                    v["stats"]["improvement"].as_array().expect("improvement").iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).sum();
                let start = constraint_cost(&m, &d, &state["qacc_warmstart"].data).min(constraint_cost(&m, &d, &out["qacc_smooth"].data));
                let scale = 1.0 / (meaninertia * nv.max(1) as f64);
                if niter > 0 && niter <= 200 {
                    let drop = scale * (start - c_mj);
                    let sg = (imp - drop).abs() / drop.abs().max(1e-12);
                    // Measured, not asserted: see docs/solver.md (open question on MuJoCo's improvement scale).

                    w.stat_gap = w.stat_gap.max(sg);
                }
                w.iter_mj += niter;
                w.iter_ours += d.solver_niter;
            }
            _ => {
                let excess = (c_ours - c_mj) / denom;
                assert!(excess <= ITERATIVE_COST, "{here}: cost {c_ours} vs MuJoCo {c_mj} (relative excess {excess:e})");
                w.cost_gap = w.cost_gap.max(excess.abs());
                w.qacc_gap = w.qacc_gap.max(qgap);
                let niter =
                    o.request(json!({"cmd": "solver", "handle": h.handle})).expect("solver stats")["niter"][0].as_u64().unwrap_or(0);
                w.iter_mj += niter as usize;
                w.iter_ours += d.solver_niter;
            }
        }
        w.cases += 1;
    }
    assert!(rows_seen > 0, "{label}: no constraint rows in any snapshot: the test did not test");
    w.rows += rows_seen;
    o.free(h);
}

fn scenes() -> Vec<(String, Scene, Option<Cone>)> {
    let mut v = Vec::new();
    for name in ["ant_reach_4", "centipede_touch_4", "claw_reach_4", "ant_push_4", "worm_touch_4"] {
        v.push((name.to_string(), catalogue(name), None));
    }
    v.push(("ant_push_4 elliptic".into(), catalogue("ant_push_4"), Some(Cone::Elliptic)));
    for (name, xml) in [("drop", DROP), ("arm", ARM)] {
        v.push((format!("{name} pyramidal"), parsed(xml, name), Some(Cone::Pyramidal)));
        let mut s = parsed(xml, name);
        s.option.impratio = 3.0;
        v.push((format!("{name} elliptic impratio 3"), s, Some(Cone::Elliptic)));
    }
    v
}

fn run(solver: Solver) -> Worst {
    let mut o = Oracle::start();
    let mut w = Worst::default();
    for (i, (label, scene, cone)) in scenes().into_iter().enumerate() {
        compare(&mut o, &label, scene, solver, cone, 17 + i as u64, &mut w);
    }
    eprintln!("{solver:?}: {w:?}");
    assert!(w.cases >= 20, "{solver:?}: only {} snapshots had rows", w.cases);
    w
}

#[test]
fn newton_matches_mujoco() {
    let w = run(Solver::Newton);
    assert!(w.smooth_gap < 1e-9, "smooth stages differ by {:e}", w.smooth_gap);
}

#[test]
fn cg_matches_mujoco() {
    run(Solver::CG);
}

#[test]
fn pgs_matches_mujoco() {
    run(Solver::PGS);
}

/// The warm start is taken when it is better than qacc_smooth and ignored
/// with the WARMSTART flag off; either way Newton reaches the same answer.
#[test]
fn warm_start_is_used_when_better() {
    let mut o = Oracle::start();
    let scene = parsed(DROP, "drop");
    let xml = write_mjcf(&scene);
    let h = o.load_xml(&xml);
    o.call(h, "mj_step", 40);
    let state = o.data_fields(h, &["qpos", "qvel", "qacc_warmstart"]);
    o.call(h, "mj_forward", 1);
    let mut m = Model::from_scene(&scene).expect("model");
    let mut d = Data::new(&m);
    d.qpos.copy_from_slice(&state["qpos"].data);
    d.qvel.copy_from_slice(&state["qvel"].data);
    mxt_sim::fwd_position(&m, &mut d);
    mxt_sim::fwd_velocity(&m, &mut d);
    mxt_sim::fwd_actuation(&m, &mut d);
    mxt_sim::fwd_acceleration(&m, &mut d);
    take_rows(&mut o, h, &mut d, m.nv);
    assert!(d.efc.nefc > 0);
    d.qacc_warmstart.copy_from_slice(&state["qacc_warmstart"].data);
    solve(&m, &mut d);
    assert!(d.solver_stats.warmstarted, "resting bodies: the last step's qacc is the better start");
    let (warm_iter, warm_qacc) = (d.solver_niter, d.qacc.clone());
    m.opt.disableflags |= mxt_sim::model::disable::WARMSTART;
    solve(&m, &mut d);
    assert!(!d.solver_stats.warmstarted);
    assert!(d.solver_niter >= warm_iter, "cold {} < warm {warm_iter}", d.solver_niter);
    let gap = d.qacc.iter().zip(&warm_qacc).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(gap < 1e-6, "warm and cold answers differ by {gap:e}");
    // A useless warm start (far off) is rejected in favour of qacc_smooth.
    m.opt.disableflags &= !mxt_sim::model::disable::WARMSTART;
    d.qacc_warmstart.iter_mut().for_each(|x| *x = 1e4);
    solve(&m, &mut d);
    assert!(!d.solver_stats.warmstarted);
    let _ = Value::Null;
}
