//! Throughput of a [`VecEnv`]: control steps per second under seeded random
//! actions (uniform in each actuator's ctrlrange), used by `mxt bench envs`.

use std::time::Instant;

use mxt_compiler::scene::Scene;
use mxt_compiler::Result;

use super::{EnvConfig, VecEnv};
use mxt_sim::rng::Rng;

/// The environments of `mxt bench envs` (every procedural morphology family
/// and task family), cycled to fill the batch: environment `i` is
/// `MIX[i % MIX.len()]`. One list, so the CLI, the example and the Python
/// benchmark measure the same batch.
pub const MIX: [&str; 8] = [
    "ant_reach_4",
    "claw_push_3",
    "centipede_touch_4",
    "worm_push_4",
    "ant_reach_handsup_4",
    "ant_push_3",
    "claw_reach_handsup_3",
    "ant_reach2_handsup_4",
];

/// The names of a benchmark batch of `batch` environments ([`MIX`] cycled).
pub fn mix(batch: usize) -> Vec<&'static str> {
    (0..batch).map(|i| MIX[i % MIX.len()]).collect()
}

/// One measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct Throughput {
    /// Environments in the batch.
    pub envs: usize,
    /// Timed control steps of the whole batch.
    pub steps: usize,
    pub seconds: f64,
    /// Control steps of single environments per second (`envs * steps / seconds`).
    pub env_steps_per_s: f64,
    /// Physics steps per second (`env_steps_per_s * frame_skip`, averaged over environments).
    pub physics_steps_per_s: f64,
    /// Episodes that ended (and were reset) during the timed steps.
    pub resets: usize,
}

/// Steps a [`VecEnv`] of `scenes` for 5 untimed then `steps` timed control
/// steps on the current rayon pool; actions are drawn before the clock starts.
pub fn measure(scenes: &[Scene], cfg: &EnvConfig, steps: usize, seed: u64) -> Result<Throughput> {
    measure_vec_env(VecEnv::new(scenes, cfg, seed)?, steps, seed)
}

/// [`measure`] of a [`VecEnv`] already built (e.g. over a GPU batch).
pub fn measure_vec_env(mut venv: VecEnv, steps: usize, seed: u64) -> Result<Throughput> {
    let mut rng = Rng::new(seed ^ 1);
    let mut draw = |venv: &VecEnv| -> Vec<Vec<f64>> {
        venv.envs()
            .iter()
            .map(|e| {
                e.ctrl_range()
                    .iter()
                    .map(|r| match r {
                        Some([lo, hi]) => rng.range(*lo, *hi),
                        None => rng.range(-1.0, 1.0),
                    })
                    .collect()
            })
            .collect()
    };
    for _ in 0..5 {
        let a = draw(&venv);
        venv.step(&a)?;
    }
    let actions: Vec<Vec<Vec<f64>>> = (0..steps).map(|_| draw(&venv)).collect();
    let skip = venv.envs().iter().map(|e| e.frame_skip() as f64).sum::<f64>() / venv.len().max(1) as f64;
    let mut resets = 0;
    let t = Instant::now();
    for a in &actions {
        venv.step(a)?;
        resets += venv.ended().iter().filter(|e| e.is_some()).count();
    }
    let seconds = t.elapsed().as_secs_f64().max(1e-12);
    let rate = (steps * venv.len()) as f64 / seconds;
    Ok(Throughput { envs: venv.len(), steps, seconds, env_steps_per_s: rate, physics_steps_per_s: rate * skip, resets })
}
