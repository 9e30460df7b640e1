//! World-steps per second of GpuPhysics (and CpuPhysics for the ratio) on
//! catalogue environments, homogeneous and mixed, for the record:
//!
//! `cargo run --release -p mxt-gpu --example gpu_bench [--features cuda] -- [--runtime wgpu|cuda]
//!  [--steps K] [--worlds 1024,4096] [--no-contacts] [--cpu] ENV...`
//!
//! Prints, per batch: the first call (building the batch; the first step,
//! which compiles the kernels), the GPU rate under zero and under random
//! controls, the constraint rows and solver iterations per world, and with
//! `--cpu` the CPU rate on the global rayon pool.

use std::sync::Arc;
use std::time::Instant;

use mxt_compiler::compose::compile_env;
use mxt_gpu::GpuPhysics;
use mxt_sim::model::disable;
use mxt_sim::physics::{Field, Physics};
use mxt_sim::rng::Rng;
use mxt_sim::{CpuPhysics, Model};

fn main() {
    let mut args = std::env::args().skip(1);
    let (mut runtime, mut steps, mut worlds, mut contacts, mut cpu) = ("wgpu".to_string(), 100usize, vec![1024usize, 4096], true, false);
    let mut envs = Vec::new();
    while let Some(a) = args.next() {
        match a.as_str() {
            "--runtime" => runtime = args.next().expect("--runtime wgpu|cuda"),
            "--steps" => steps = args.next().and_then(|s| s.parse().ok()).expect("--steps K"),
            "--worlds" => worlds = args.next().expect("--worlds N,M").split(',').map(|s| s.parse().expect("a number")).collect(),
            "--no-contacts" => contacts = false,
            "--cpu" => cpu = true,
            _ => envs.push(a),
        }
    }
    if envs.is_empty() {
        envs = vec!["ant_reach_4".into()];
    }
    let models: Vec<Arc<Model>> = envs
        .iter()
        .map(|n| {
            let mut m = Model::from_scene(&compile_env(n).unwrap_or_else(|e| panic!("{n}: {e}"))).expect("model");
            if !contacts {
                m.opt.disableflags |= disable::CONTACT;
            }
            Arc::new(m)
        })
        .collect();
    println!("runtime {runtime}, {steps} steps, contacts {contacts}, envs {envs:?}");
    println!("worlds | build s | first step s | zero ctrl | random ctrl | rows/world | iters/world | cpu (world-steps/s)");
    for &n in &worlds {
        let batch: Vec<_> = (0..n).map(|w| models[w % models.len()].clone()).collect();
        let t = Instant::now();
        let mut g: Box<dyn Bench> = match runtime.as_str() {
            "wgpu" => Box::new(GpuPhysics::from_models(batch.clone()).unwrap_or_else(|e| panic!("{e}"))),
            #[cfg(feature = "cuda")]
            "cuda" => Box::new(GpuPhysics::from_models_cuda(batch.clone()).unwrap_or_else(|e| panic!("{e}"))),
            other => panic!("unknown runtime {other}"),
        };
        let built = t.elapsed().as_secs_f64();
        let t = Instant::now();
        g.phys().step(1);
        g.sync();
        let first = t.elapsed().as_secs_f64();
        let zero = rate(g.as_mut(), steps, None);
        let nu = g.phys().layout().len(Field::Ctrl);
        let mut r = Rng::new(1);
        let seq: Vec<f64> = (0..steps * nu).map(|_| r.range(-1.0, 1.0)).collect();
        let random = rate(g.as_mut(), steps, Some(&seq));
        let (rows, iters) = g.counts();
        let c = if cpu {
            let mut c = CpuPhysics::from_models(batch).expect("cpu");
            c.step(1);
            let t = Instant::now();
            c.rollout(&seq, steps).expect("cpu");
            format!("{:.0}", (n * steps) as f64 / t.elapsed().as_secs_f64())
        } else {
            "-".into()
        };
        println!("{n:6} | {built:.3} | {first:.3} | {zero:.0} | {random:.0} | {rows:.1} | {iters:.2} | {c}");
    }
}

fn rate(g: &mut dyn Bench, steps: usize, seq: Option<&[f64]>) -> f64 {
    let n = g.phys().nworld();
    let t = Instant::now();
    match seq {
        None => {
            let bad = g.phys().step(steps).len();
            assert_eq!(bad, 0, "instabilities");
        }
        Some(s) => {
            g.phys().rollout(s, steps).expect("rollout");
        }
    }
    g.sync();
    (n * steps) as f64 / t.elapsed().as_secs_f64()
}

/// A GpuPhysics of either runtime.
trait Bench {
    fn phys(&mut self) -> &mut dyn Physics;
    /// Waits for the device (reads a small field back).
    fn sync(&mut self);
    /// Mean rows and solver iterations per world.
    fn counts(&self) -> (f64, f64);
}

impl<R: mxt_gpu::cubecl::Runtime> Bench for GpuPhysics<R> {
    fn phys(&mut self) -> &mut dyn Physics {
        self
    }
    fn sync(&mut self) {
        let mut t = vec![0.0; self.layout().len(Field::Time)];
        self.read(Field::Time, &mut t).expect("read");
    }
    fn counts(&self) -> (f64, f64) {
        let c = self.solver_counts().expect("counts");
        let n = c.len() as f64;
        (c.iter().map(|k| k.nefc as f64).sum::<f64>() / n, c.iter().map(|k| k.niter as f64).sum::<f64>() / n)
    }
}
