//! Steps per second of GpuPhysics against CpuPhysics on a mixed batch of
//! catalogue environments (constraints disabled), for the record:
//!
//! `cargo run --release -p mxt-gpu --example gpu_bench [-- STEPS [WORLDS...]]`
//!
//! Prints, per batch size, the first-call latency (building the batch:
//! device, upload; then the first step, which compiles the kernel), the
//! GPU rate, and the CPU rate on the global rayon pool. World-steps per second count every
//! world's step.

use std::sync::Arc;
use std::time::Instant;

use mxt_compiler::compose::compile_env;
use mxt_gpu::GpuPhysics;
use mxt_sim::model::disable;
use mxt_sim::physics::Physics;
use mxt_sim::{CpuPhysics, Model};

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().expect("numbers")).collect();
    let steps = args.first().copied().unwrap_or(200);
    let sizes = if args.len() > 1 { args[1..].to_vec() } else { vec![64, 256, 1024] };
    let envs: Vec<Arc<Model>> = ["ant_reach_4", "centipede_touch_4", "claw_reach_4", "worm_touch_4"]
        .iter()
        .map(|n| {
            let mut m = Model::from_scene(&compile_env(n).expect("compile")).expect("model");
            m.opt.disableflags |= disable::CONSTRAINT;
            Arc::new(m)
        })
        .collect();
    println!("{steps} steps, mixed batch of {} environments, {} cores", envs.len(), cores());
    println!("worlds | first call: build + first step (s) | gpu | cpu | (world-steps/s)");
    for n in sizes {
        let models: Vec<_> = (0..n).map(|w| envs[w % envs.len()].clone()).collect();
        let t = Instant::now();
        let mut g = GpuPhysics::from_models(models.clone()).unwrap_or_else(|e| panic!("{e}"));
        let built = t.elapsed().as_secs_f64();
        let t = Instant::now();
        g.step(1);
        let first = t.elapsed().as_secs_f64();
        let rate = |p: &mut dyn Physics, k: usize| {
            let t = Instant::now();
            p.step(k);
            (n * k) as f64 / t.elapsed().as_secs_f64()
        };
        let single = rate(&mut g, steps);
        let mut c = CpuPhysics::from_models(models).expect("cpu");
        c.step(1);
        let cpu = rate(&mut c, steps);
        println!("{n:6} | {built:.3} + {first:.3} | {single:12.0} | {cpu:12.0}");
    }
}

fn cores() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}
