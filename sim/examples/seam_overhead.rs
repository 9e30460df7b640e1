//! `cargo run --release -p mxt-sim --example seam_overhead [STEPS] [WORLDS]`:
//! what the batched-physics seam costs. The same steps under the same
//! seeded random controls, on catalogue scenes with contacts, four ways:
//!
//! - `direct`: `mxt_sim::step` on one `Data` in a loop (no seam, no checks);
//! - `seam 1`: `Physics::rollout` on a one-world `CpuPhysics` (the path of
//!   `mxt step` and of `mxt bench step`'s single figure);
//! - `direct N`: N `Data`s stepped with rayon, each world's loop inline;
//! - `seam N`: `Physics::rollout` on an N-world `CpuPhysics` (the path of
//!   `VecEnv` and `mxt bench step`'s batch figure).
//!
//! Best of 5 rounds each; the ratios seam / direct should be near 1.

use std::sync::Arc;
use std::time::Instant;

use mxt_sim::physics::Physics;
use mxt_sim::rng::Rng;
use mxt_sim::{CpuPhysics, Data, Model};
use rayon::prelude::*;

fn best(rounds: usize, mut f: impl FnMut()) -> f64 {
    (0..rounds)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let steps = args.first().copied().unwrap_or(2000);
    let worlds = args.get(1).copied().unwrap_or(32);
    println!("{:<18} {:>12} {:>12} {:>7} {:>14} {:>14} {:>7}", "scene", "direct", "seam 1", "ratio", "direct N", "seam N", "ratio");
    for env in ["ant_reach_4", "centipede_touch_4", "claw_reach_4"] {
        let scene = mxt_compiler::compose::compile_env(env).expect("catalogue env");
        let m = Arc::new(Model::from_scene(&scene).expect("model"));
        let mut rng = Rng::new(0);
        let ctrl: Vec<f64> = (0..steps * m.nu).map(|_| rng.range(-1.0, 1.0)).collect();
        let nu = m.nu;

        let direct = best(5, || {
            let mut d = Data::new(&m);
            for k in 0..steps {
                d.ctrl.copy_from_slice(&ctrl[k * nu..(k + 1) * nu]);
                mxt_sim::step(&m, &mut d);
            }
            std::hint::black_box(&d.qpos);
        });
        let seam1 = best(5, || {
            let mut p = CpuPhysics::new(m.clone(), 1).expect("batch");
            let _ = std::hint::black_box(p.rollout(&ctrl, steps));
        });
        // Each world plays the same sequence, shifted by 7 steps per world.
        let mut seq = vec![0.0; steps * worlds * nu];
        for k in 0..steps {
            for w in 0..worlds {
                let s = (k + 7 * w) % steps;
                seq[(k * worlds + w) * nu..(k * worlds + w + 1) * nu].copy_from_slice(&ctrl[s * nu..(s + 1) * nu]);
            }
        }
        let direct_n = best(5, || {
            let mut ds: Vec<Data> = (0..worlds).map(|_| Data::new(&m)).collect();
            ds.par_iter_mut().enumerate().for_each(|(w, d)| {
                for k in 0..steps {
                    let at = (k * worlds + w) * nu;
                    d.ctrl.copy_from_slice(&seq[at..at + nu]);
                    mxt_sim::step(&m, d);
                }
            });
            std::hint::black_box(&ds);
        });
        let seam_n = best(5, || {
            let mut p = CpuPhysics::new(m.clone(), worlds).expect("batch");
            let _ = std::hint::black_box(p.rollout(&seq, steps));
        });
        let sps = |t: f64, n: usize| (steps * n) as f64 / t;
        println!(
            "{env:<18} {:>10.0}/s {:>10.0}/s {:>7.3} {:>12.0}/s {:>12.0}/s {:>7.3}",
            sps(direct, 1),
            sps(seam1, 1),
            direct / seam1,
            sps(direct_n, worlds),
            sps(seam_n, worlds),
            direct_n / seam_n
        );
    }
    println!("({steps} steps, {worlds} worlds, {} rayon threads; ratio = seam steps/s over direct)", rayon::current_num_threads());
}
