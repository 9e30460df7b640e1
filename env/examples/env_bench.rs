//! `cargo run --release -p mxt-env --example env_bench [BATCH] [STEPS]`: the
//! measurement of `mxt bench envs` without the CLI's dependencies (for
//! machines where only this binary is copied): control steps per second of a
//! VecEnv of mixed procedural environments, one thread and all threads.

use mxt_compiler::catalogue::Catalogue;
use mxt_compiler::compose;
use mxt_env::bench::{self, MIX};
use mxt_env::EnvConfig;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse()).collect::<Result<_, _>>()?;
    let batch = args.first().copied().unwrap_or(64);
    let steps = args.get(1).copied().unwrap_or(200);
    let catalogue = Catalogue::load()?;
    let scenes = bench::mix(batch).into_iter().map(|n| compose::compile_env_in(&catalogue, n)).collect::<Result<Vec<_>, _>>()?;
    let cfg = EnvConfig::default();
    let mut counts = vec![1];
    let all = rayon::current_num_threads();
    for n in [2, 4, 8, 16] {
        if n < all {
            counts.push(n);
        }
    }
    if all > 1 {
        counts.push(all);
    }
    println!("{batch} environments ({}), {steps} control steps, {}", MIX.join(", "), cfg.obs);
    for n in counts {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build()?;
        let t = pool.install(|| bench::measure(&scenes, &cfg, steps, 0))?;
        println!(
            "{n:>3} threads: {:>10.0} env steps/s, {:>11.0} physics steps/s, {} resets, {:.2} s",
            t.env_steps_per_s, t.physics_steps_per_s, t.resets, t.seconds
        );
    }
    Ok(())
}
