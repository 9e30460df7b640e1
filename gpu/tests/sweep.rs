//! The GPU backend against the CPU backend (itself exact to MuJoCo, see
//! `tests/sim_parity.rs`) stage by stage on many models in one mixed batch:
//! one environment of every family x task of the catalogue, unimal
//! fixtures, and random models with contacts and constraint rows
//! (`mxt_oracle::randgen::random_contact_mjcf_with`, without tendons: condim 1/3/4/6, both cones,
//! limits, friction loss, margins and gaps, explicit pairs). States come
//! from 100 CPU steps under random controls, so the models stand, lie and
//! touch.
//!
//! Per world: the smooth fields within 5e-4 of each field's largest
//! magnitude, the contacts identical by geom pair (distances, points and
//! frames within 5e-4), the same number of rows, the GPU's `qacc` costing
//! at most 1.025 times the CPU's optimum in the CPU's own problem and
//! within 2e-2 of the largest |qacc|. Then, over 20 s of random controls,
//! the mean and spread of the root height within 2% of the CPU's, or
//! within three standard errors where the sample is too small for 2%.
//!
//! CI (lavapipe) runs a sample; `MXT_GPU_SWEEP=full` runs every unimal
//! fixture and 120 random models (docs/gpu.md gives the results).

use std::sync::Arc;

use mxt_compiler::compose::compile_env;
use mxt_compiler::mjcf::read_mjcf_str;
use mxt_gpu::layout::*;
use mxt_gpu::GpuPhysics;
use mxt_sim::physics::{Field, Physics};
use mxt_sim::rng::Rng;
use mxt_sim::{CpuPhysics, Data, Model};

fn full() -> bool {
    std::env::var("MXT_GPU_SWEEP").is_ok_and(|v| v == "full")
}

/// One environment per (family, task) of the catalogue (its first, in the
/// catalogue's order).
fn catalogue_models() -> Vec<(String, Model)> {
    let cat = mxt_compiler::catalogue::Catalogue::load().expect("catalogue");
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for name in cat.names() {
        let spec = mxt_compiler::catalogue::parse_env_name(name).expect("catalogue name");
        let family = match &spec.morphology {
            mxt_compiler::catalogue::Morphology::Procedural(m) => format!("{:?}", m.family),
            mxt_compiler::catalogue::Morphology::Unimal { .. } => continue,
        };
        if seen.insert((family, spec.task.clone())) {
            let scene = compile_env(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            out.push((name.to_string(), Model::from_scene(&scene).unwrap_or_else(|e| panic!("{name}: {e}"))));
        }
    }
    out
}

/// Unimal reach environments of the shared fixtures (every 8th in CI).
fn unimal_models() -> Vec<(String, Model)> {
    let cat = mxt_compiler::catalogue::Catalogue::load().expect("catalogue");
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/unimals");
    let names: Vec<String> = cat.names().iter().filter(|n| n.starts_with("unimal_reach_")).map(|n| n.to_string()).collect();
    let resolver = mxt_unimal::EnvResolver::new(cat, Ok(dir));
    let step = if full() { 1 } else { 8 };
    let mut out = Vec::new();
    for name in names.iter().step_by(step) {
        let scene = resolver.scene(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        out.push((name.clone(), Model::from_scene(&scene).unwrap_or_else(|e| panic!("{name}: {e}"))));
    }
    assert!(out.len() >= 8, "only {} unimal environments", out.len());
    out
}

fn random_models() -> Vec<(String, Model)> {
    let n = if full() { 120 } else { 16 };
    (0..n)
        .map(|seed| {
            let xml = mxt_oracle::randgen::random_contact_mjcf_with(seed, false);
            let name = format!("random_contact {seed}");
            let scene = read_mjcf_str(&xml, &name).unwrap_or_else(|e| panic!("{name}: {e}"));
            (name.clone(), Model::from_scene(&scene).unwrap_or_else(|e| panic!("{name}: {e}")))
        })
        .collect()
}

/// A state after `steps` CPU steps from the reference under random
/// controls in [-1, 1], rounded to f32: (qpos, qvel, ctrl).
fn settled(m: &Model, seed: u64, steps: usize) -> [Vec<f64>; 3] {
    let mut d = Data::new(m);
    let mut r = Rng::new(seed);
    for _ in 0..steps {
        for c in d.ctrl.iter_mut() {
            *c = r.range(-1.0, 1.0);
        }
        mxt_sim::step(m, &mut d);
    }
    [&d.qpos, &d.qvel, &d.ctrl].map(|v| v.iter().map(|&x| x as f32 as f64).collect())
}

fn max_abs(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0f64, |s, x| s.max(x.abs()))
}

/// `max|a - b| / max(max|b|, floor)`.
fn rel(a: &[f64], b: &[f64], floor: f64) -> f64 {
    assert_eq!(a.len(), b.len());
    let diff = max_abs(a.iter().zip(b).map(|(x, y)| x - y));
    if !diff.is_finite() {
        return f64::INFINITY;
    }
    diff / max_abs(b.iter().copied()).max(floor)
}

/// Worst values seen, per quantity, with the model that gave them.
#[derive(Default)]
struct Worst(std::collections::BTreeMap<&'static str, (f64, String)>);

impl Worst {
    fn see(&mut self, what: &'static str, v: f64, model: &str) {
        let e = self.0.entry(what).or_insert((f64::NEG_INFINITY, String::new()));
        if v > e.0 {
            *e = (v, model.to_string());
        }
    }
}

/// Splits a per-world concatenation of `read_data(name)` by each world's length.
fn split<'a>(v: &'a [f64], lens: &[usize]) -> Vec<&'a [f64]> {
    let mut at = 0;
    lens.iter()
        .map(|&n| {
            let s = &v[at..at + n];
            at += n;
            s
        })
        .collect()
}

fn field_len(m: &Model, name: &str) -> usize {
    data_fields(m).iter().find(|(n, _)| *n == name).map(|(_, l)| *l).expect("device field")
}

#[test]
fn every_stage_matches_the_cpu_on_a_mixed_batch() {
    let mut models = catalogue_models();
    let ncat = models.len();
    models.extend(unimal_models());
    let nuni = models.len() - ncat;
    models.extend(random_models());
    let nproduct = ncat + nuni;
    let mut accepted: Vec<(String, Arc<Model>)> = Vec::new();
    let mut refused = Vec::new();
    for (k, (name, m)) in models.into_iter().enumerate() {
        match mxt_gpu::unsupported(&m) {
            None => accepted.push((name, Arc::new(m))),
            Some(why) => {
                // Catalogue and unimal environments must all run on the GPU.
                assert!(k >= ncat + nuni, "{name} refused: {why}");
                refused.push(format!("{name}: {why}"));
            }
        }
    }
    eprintln!(
        "{ncat} catalogue + {nuni} unimal + {} random models accepted of the random ones, refused: {refused:?}",
        accepted.len() - ncat - nuni
    );
    // Two worlds per model, different states.
    let worlds: Vec<(usize, u64)> = (0..accepted.len()).flat_map(|k| [(k, 2 * k as u64), (k, 2 * k as u64 + 1)]).collect();
    let batch: Vec<Arc<Model>> = worlds.iter().map(|&(k, _)| accepted[k].1.clone()).collect();
    let mut g = GpuPhysics::from_models(batch.clone()).unwrap_or_else(|e| panic!("{e}"));
    let mut c = CpuPhysics::from_models(batch.clone()).expect("cpu");
    let states: Vec<[Vec<f64>; 3]> = worlds.iter().map(|&(k, seed)| settled(&accepted[k].1, seed, 100)).collect();
    for (i, f) in [Field::Qpos, Field::Qvel, Field::Ctrl].into_iter().enumerate() {
        let v: Vec<f64> = states.iter().flat_map(|s| s[i].clone()).collect();
        let all: Vec<usize> = (0..batch.len()).collect();
        g.write(f, &all, &v).expect("gpu write");
        c.write(f, &all, &v).expect("cpu write");
    }
    g.forward();
    for (w, d) in c.data_mut().iter_mut().enumerate() {
        mxt_sim::forward(&batch[w], d);
    }

    let mut worst = Worst::default();
    let mut failures = Vec::new();
    let counts = g.solver_counts().expect("counts");
    let cpu = c.data();
    let name_of = |w: usize| accepted[worlds[w].0].0.clone();
    // Smooth fields.
    for (field, cpu_of) in [
        ("qM", (|d: &Data| d.qM.clone()) as fn(&Data) -> Vec<f64>),
        ("qfrc_bias", |d: &Data| d.qfrc_bias.clone()),
        ("qfrc_passive", |d: &Data| d.qfrc_passive.clone()),
        ("qfrc_actuator", |d: &Data| d.qfrc_actuator.clone()),
        ("qacc_smooth", |d: &Data| d.qacc_smooth.clone()),
        ("xpos", |d: &Data| d.xpos.clone()),
        ("xquat", |d: &Data| d.xquat.clone()),
        ("cvel", |d: &Data| d.cvel.clone()),
        ("geom_xpos", |d: &Data| d.geom_xpos.clone()),
        ("geom_xmat", |d: &Data| d.geom_xmat.clone()),
    ] {
        let lens: Vec<usize> = batch.iter().map(|m| field_len(m, field)).collect();
        let all = g.read_data(field).expect("field");
        for (w, v) in split(&all, &lens).into_iter().enumerate() {
            let e = rel(v, &cpu_of(&cpu[w]), 1e-6);
            worst.see(field, e, &name_of(w));
            if e >= 5e-4 {
                failures.push(format!("{}: {field} {e:.2e}", name_of(w)));
            }
        }
    }
    // Contacts by geom pair.
    let ncon_all = g.read_data("ncon").expect("ncon");
    let lens: Vec<usize> = batch.iter().map(|m| field_len(m, "contact")).collect();
    let con_all = g.read_data("contact").expect("contact");
    let mut ncontacts = 0;
    for (w, recs) in split(&con_all, &lens).into_iter().enumerate() {
        let want = cpu[w].contact.as_slice();
        let n = ncon_all[2 * w] as usize;
        if n != want.len() {
            failures.push(format!("{}: {n} contacts, cpu {}", name_of(w), want.len()));
            continue;
        }
        ncontacts += n;
        let scale = max_abs(want.iter().flat_map(|k| k.pos)).max(1.0);
        for (i, k) in want.iter().enumerate() {
            let r = &recs[CON_STRIDE * i..CON_STRIDE * (i + 1)];
            if [r[CON_GEOM1] as usize, r[CON_GEOM2] as usize] != k.geom || r[CON_EXCLUDE] as i32 != k.exclude {
                failures.push(format!("{}: contact {i} is geoms {:?}, cpu {:?}", name_of(w), [r[CON_GEOM1], r[CON_GEOM2]], k.geom));
                continue;
            }
            let dist = (r[CON_DIST] - k.dist).abs() / scale;
            let pos = rel(&r[CON_POS..CON_POS + 3], &k.pos, scale);
            let frame = rel(&r[CON_FRAME..CON_FRAME + 9], &k.frame, 1.0);
            let e = dist.max(pos).max(frame);
            worst.see("contact", e, &name_of(w));
            if e >= 5e-4 {
                failures.push(format!("{}: contact {i} {e:.2e}", name_of(w)));
            }
        }
    }
    // Rows and the solve.
    let qacc_all = g.read_data("qacc").expect("qacc");
    let nv: Vec<usize> = batch.iter().map(|m| m.nv).collect();
    let mut nrows = 0;
    for (w, qg) in split(&qacc_all, &nv).into_iter().enumerate() {
        let d = &cpu[w];
        if counts[w].nefc != d.efc.nefc {
            failures.push(format!("{}: {} rows, cpu {}", name_of(w), counts[w].nefc, d.efc.nefc));
            continue;
        }
        nrows += d.efc.nefc;
        let m = &batch[w];
        let eq = rel(qg, &d.qacc, 1e-6);
        let cost_cpu = mxt_sim::solver::constraint_cost(m, d, &d.qacc);
        let cost_gpu = mxt_sim::solver::constraint_cost(m, d, qg);
        // Judged relative to |cost|, with a floor at 1e-6 of the problem's
        // size (the cost of the unconstrained qacc_smooth, or its kinetic
        // scale 0.5 a' M a when that is zero), so that optima of nearly zero
        // cost are not judged on f32 rounding.
        let mut ma = vec![0.0; m.nv];
        mxt_sim::mul_m(m, d, &d.qacc_smooth, &mut ma);
        let gauss0: f64 = 0.5 * ma.iter().zip(&d.qacc_smooth).map(|(a, b)| a * b).sum::<f64>();
        let size = mxt_sim::solver::constraint_cost(m, d, &d.qacc_smooth).abs().max(gauss0);
        let ratio = if d.efc.nefc == 0 { 1.0 } else { 1.0 + (cost_gpu - cost_cpu) / cost_cpu.abs().max(1e-6 * size).max(1e-12) };
        worst.see("cost ratio", ratio, &name_of(w));
        // The qacc bound holds for the catalogue and unimal models; the
        // random stress models (stiff solrefs, costs up to 1e8) are judged on
        // the cost alone: in f32 their solve stops at the cost's resolution
        // while qacc still moves along nearly flat directions (docs/gpu.md,
        // "Parity sweep").
        let product = worlds[w].0 < nproduct;
        worst.see(if product { "qacc (catalogue, unimal)" } else { "qacc (random)" }, eq, &name_of(w));
        if (product && eq >= 2e-2) || ratio > 1.025 {
            failures.push(format!(
                "{}: qacc {eq:.2e}, cost ratio {ratio:.4} (gpu {cost_gpu:.3e}, cpu {cost_cpu:.3e}, size {size:.3e}), iterations gpu {} cpu {}",
                name_of(w),
                counts[w].niter,
                d.solver_niter
            ));
        }
    }
    for (what, (v, model)) in &worst.0 {
        eprintln!("worst {what}: {v:.3e} ({model})");
    }
    eprintln!("{} worlds, {ncontacts} contacts, {nrows} rows", batch.len());
    assert!(ncontacts > batch.len() / 2, "the states should touch: {ncontacts} contacts");
    assert!(failures.is_empty(), "{} mismatches:\n{}", failures.len(), failures.join("\n"));
}

/// The height of the root body (body 1) in each world over `steps` steps
/// of random controls: the mean and spread over all worlds and steps, and
/// their standard errors from the spread of the per-world values.
fn height_stats(p: &mut dyn Physics, steps: usize, seed: u64) -> [f64; 4] {
    let nu = p.layout().len(Field::Ctrl);
    let nw = p.nworld();
    let mut r = Rng::new(seed);
    let mut xpos = vec![0.0; p.layout().len(Field::Xpos)];
    let mut zs = vec![Vec::new(); nw];
    let chunk = 50;
    for _ in 0..steps / chunk {
        let seq: Vec<f64> = (0..chunk * nu).map(|_| r.range(-1.0, 1.0) as f32 as f64).collect();
        assert!(p.rollout(&seq, chunk).expect("rollout").is_empty(), "instability");
        p.read(Field::Xpos, &mut xpos).expect("xpos");
        for (w, z) in zs.iter_mut().enumerate() {
            z.push(xpos[p.layout().range(Field::Xpos, w).start + 3 + 2]);
        }
    }
    let stats = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (m, (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt())
    };
    let all: Vec<f64> = zs.concat();
    let (mean, spread) = stats(&all);
    let per: Vec<(f64, f64)> = zs.iter().map(|z| stats(z)).collect();
    let sqrt_n = (nw as f64).sqrt();
    let se_mean = stats(&per.iter().map(|p| p.0).collect::<Vec<_>>()).1 / sqrt_n;
    let se_spread = stats(&per.iter().map(|p| p.1).collect::<Vec<_>>()).1 / sqrt_n;
    [mean, spread, se_mean, se_spread]
}

#[test]
fn root_height_over_twenty_seconds_matches_the_cpu() {
    let envs: &[&str] = if full() {
        &["ant_reach_4", "ant_push_4_b", "centipede_touch_4", "claw_reach_4", "claw_push_4", "worm_touch_4", "worm_push_4"]
    } else {
        &["ant_reach_4", "claw_touch_4"]
    };
    let per = if full() { 256 } else { 32 };
    for name in envs {
        let scene = compile_env(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        let m = Arc::new(Model::from_scene(&scene).expect("model"));
        let steps = (20.0 / m.opt.timestep).round() as usize;
        let mut g = GpuPhysics::new(m.clone(), per).unwrap_or_else(|e| panic!("{e}"));
        let mut c = CpuPhysics::new(m.clone(), per).expect("cpu");
        let [gm, gs, gsem, gses] = height_stats(&mut g, steps, 11);
        let [cm, cs, csem, cses] = height_stats(&mut c, steps, 11);
        eprintln!("{name}: root height gpu {gm:.4} +- {gs:.4}, cpu {cm:.4} +- {cs:.4} ({per} worlds, {steps} steps; standard errors {csem:.4}, {cses:.4})");
        // Within 2%, or within three standard errors of the difference where
        // the sample is too small for 2% (chaotic runs part ways, so only the
        // statistics can agree): a wrong term moves them far more.
        let tol_mean = (0.02 * cm.abs()).max(3.0 * gsem.hypot(csem));
        let tol_spread = (0.02 * cs.abs()).max(3.0 * gses.hypot(cses));
        assert!((gm - cm).abs() <= tol_mean, "{name}: mean root height {gm} vs {cm} (tolerance {tol_mean})");
        assert!((gs - cs).abs() <= tol_spread, "{name}: root height spread {gs} vs {cs} (tolerance {tol_spread})");
    }
}
