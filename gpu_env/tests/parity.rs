//! The device runtime against the CPU one on the same states.
//!
//! Two GPU batches of the same worlds, stepped with the same controls, stay
//! bit-identical (the physics is deterministic and worlds are independent).
//! One is driven by [`GpuVecEnv`] (observations, rewards and episode ends on
//! the device), the other by the CPU runtime [`VecEnv`] over the same kind of
//! batch; so every observation, reward, flag and episode end can be compared
//! step for step, resets included, and any difference is the device task
//! code's (f32 against f64).

use std::sync::Arc;

use mxt_compiler::scene::Scene;
use mxt_env::{EnvConfig, EnvTask, VecEnv};
use mxt_gpu::GpuPhysics;
use mxt_gpu_env::GpuVecEnv;
use mxt_sim::physics::{Field, Physics};

fn unimal_scene(prefix: &str) -> Scene {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/unimals");
    let cat = mxt_compiler::catalogue::Catalogue::load().unwrap();
    let name = cat.names().into_iter().find(|n| n.starts_with(prefix)).unwrap().to_string();
    mxt_unimal::compile_unimal_env_in(&name, &dir).unwrap()
}

fn scenes(names: &[&str]) -> Vec<Scene> {
    names.iter().map(|n| if n.starts_with("unimal_") { unimal_scene(n) } else { mxt_unimal::env_scene(n).unwrap() }).collect()
}

fn tasks(scenes: &[Scene], cfg: &EnvConfig, episode_length: u32) -> Vec<EnvTask> {
    scenes
        .iter()
        .map(|s| {
            let mut t = EnvTask::new(s, cfg).unwrap();
            t.set_episode_length(episode_length);
            t
        })
        .collect()
}

fn batch(tasks: &[EnvTask]) -> GpuPhysics {
    GpuPhysics::from_models(tasks.iter().map(|t| t.model_arc().clone()).collect::<Vec<Arc<_>>>()).unwrap()
}

/// A small deterministic generator of actions in [-1.2, 1.2] (beyond the
/// control ranges, so clipping is exercised).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.4 - 1.2
    }
}

/// Largest `|a - b| / max(1, |b|)`, and where.
fn worst(a: &[f32], b: &[f32]) -> (f64, usize) {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).enumerate().fold((0.0, 0), |acc, (i, (&x, &y))| {
        let e = (x as f64 - y as f64).abs() / (y as f64).abs().max(1.0);
        if e > acc.0 || e.is_nan() {
            (e, i)
        } else {
            acc
        }
    })
}

struct Pair {
    gpu: GpuVecEnv,
    cpu: VecEnv,
}

impl Pair {
    fn new(names: &[&str], cfg: &EnvConfig, episode_length: u32, seed: u64) -> Pair {
        let sc = scenes(names);
        let t = tasks(&sc, cfg, episode_length);
        let cpu = VecEnv::with_physics(t.clone(), Box::new(batch(&t)), seed).unwrap();
        let gpu = GpuVecEnv::new(t.clone(), batch(&t), seed).unwrap();
        assert_eq!((gpu.rows(), gpu.width()), (cpu.rows(), cpu.width()));
        let p = Pair { gpu, cpu };
        p.check_obs("after the first reset");
        p
    }

    fn check_obs(&self, when: &str) {
        let want = self.cpu.batch_obs();
        let got = self.gpu.obs().unwrap();
        let (e, i) = worst(&got, &want.obs);
        let per_env = want.rows * want.width;
        assert!(
            e <= 2e-4,
            "{when}: observation of '{}' row {} column {}: device {} cpu {} (error {e:.2e})",
            self.cpu.env(i / per_env).name(),
            (i % per_env) / want.width,
            i % want.width,
            got[i],
            want.obs[i]
        );
        assert_eq!(self.gpu.row_mask(), &want.row_mask[..], "{when}: row masks");
        assert_eq!(self.gpu.action_mask(), &want.action_mask[..], "{when}: action masks");
    }

    /// One step of both with the same per-row actions; compares everything.
    fn step(&mut self, per_row: &[f32], when: &str) {
        let wide: Vec<f64> = per_row.iter().map(|&x| x as f64).collect();
        let cpu: Vec<_> = self.cpu.step_rows(&wide).unwrap().to_vec();
        let gpu: Vec<_> = self.gpu.step_rows(per_row).unwrap().to_vec();
        for (i, (c, g)) in cpu.iter().zip(&gpu).enumerate() {
            let name = self.cpu.env(i).name();
            assert_eq!(
                (c.terminated, c.truncated, c.success, c.instability.is_some()),
                (g.terminated, g.truncated, g.success, g.instability.is_some()),
                "{when}: flags of '{name}' (world {i})"
            );
            let e = (c.reward - g.reward).abs() / c.reward.abs().max(1.0);
            assert!(e <= 1e-4, "{when}: reward of '{name}' (world {i}): device {} cpu {}", g.reward, c.reward);
            match (&self.cpu.ended()[i], &self.gpu.ended()[i]) {
                (None, None) => {}
                (Some(c), Some(g)) => {
                    assert_eq!((c.seed, c.length, c.success), (g.seed, g.length, g.success), "{when}: episode end of '{name}'");
                    let close = |a: f64, b: f64| (a - b).abs() <= 1e-4 * b.abs().max(1.0);
                    assert!(
                        close(g.episode_return, c.episode_return),
                        "{when}: return of '{name}': {} vs {}",
                        g.episode_return,
                        c.episode_return
                    );
                    assert!(
                        close(g.normalized_distance, c.normalized_distance),
                        "{when}: normalized distance of '{name}': {} vs {}",
                        g.normalized_distance,
                        c.normalized_distance
                    );
                    assert_eq!(g.final_obs.len(), c.final_obs.len(), "{when}: final observation of '{name}'");
                    let (e, k) = worst(
                        &g.final_obs.iter().map(|&x| x as f32).collect::<Vec<_>>(),
                        &c.final_obs.iter().map(|&x| x as f32).collect::<Vec<_>>(),
                    );
                    assert!(e <= 2e-4, "{when}: final observation of '{name}' at {k}: error {e:.2e}");
                    assert_eq!(g.distances.len(), c.distances.len());
                    assert!(g.distances.iter().zip(&c.distances).all(|(&a, &b)| close(a, b)), "{when}: distances of '{name}'");
                }
                (c, g) => panic!("{when}: '{name}' ended on one side only: cpu {c:?}, device {g:?}"),
            }
        }
        self.check_obs(when);
    }

    fn actions(&self, rng: &mut Lcg) -> Vec<f32> {
        (0..self.cpu.len() * self.cpu.rows()).map(|_| rng.next()).collect()
    }

    /// The same edit of both batches.
    fn write(&mut self, field: Field, worlds: &[usize], values: &[f64]) {
        self.cpu.physics_mut().write(field, worlds, values).unwrap();
        self.gpu.physics_mut().write(field, worlds, values).unwrap();
    }
}

/// Every family x task of the catalogue and a unimal of each task, in one
/// mixed batch: observations (the default config), rewards, flags and
/// episode ends by length over two episodes.
#[test]
fn every_task_family_matches_the_cpu_runtime() {
    let names = [
        "ant_reach_4",
        "ant_reach_hard_4",
        "ant_touch_4",
        "ant_push_3",
        "ant_reach_handsup2_3",
        "ant_reach2_handsup_3",
        "centipede_reach_3",
        "centipede_reach_hard_3",
        "centipede_touch_3",
        "centipede_push_3",
        "claw_reach_2",
        "claw_touch_3",
        "claw_push_2",
        "claw_reach_hard_handsup_2",
        "worm_touch_4",
        "worm_push_4",
        "unimal_reach_5",
        "unimal_touch_5",
        "unimal_reach_handsup_5",
    ];
    let mut p = Pair::new(&names, &EnvConfig::default(), 4, 11);
    let mut rng = Lcg(5);
    for k in 0..9 {
        let a = p.actions(&mut rng);
        p.step(&a, &format!("step {k}"));
    }
    assert!(p.gpu.ended().iter().all(Option::is_none) && p.gpu.steps().iter().all(|s| !s.truncated));
    assert_eq!(p.gpu.normalized_distances().len(), names.len());
}

/// The observation configs of the MTG (static and dynamic columns, goal
/// encodings) with a history of three frames: every third in CI (every
/// dynamic feature and both goal encodings are among them), all with
/// `MXT_GPU_SWEEP=full`.
#[test]
fn observation_configs_with_history() {
    let sc = scenes(&["ant_touch_4"]);
    let all: Vec<String> = mxt_compiler::mtg::build_mtg(&sc[0]).unwrap().layouts.iter().map(|l| l.config.clone()).collect();
    assert!(all.len() >= 10, "{all:?}");
    let full = std::env::var("MXT_GPU_SWEEP").is_ok_and(|v| v == "full");
    let configs: Vec<&String> = all.iter().enumerate().filter(|(k, _)| full || k % 3 == 0).map(|(_, c)| c).collect();
    // The sample must still see every dynamic feature of any config.
    let mtg = mxt_compiler::mtg::build_mtg(&sc[0]).unwrap();
    let features = |cs: &[&String]| -> std::collections::BTreeSet<String> {
        cs.iter().flat_map(|c| mtg.layout(c).unwrap().columns.iter().map(|col| format!("{:?}", col.feature))).collect()
    };
    assert_eq!(features(&configs), features(&all.iter().collect::<Vec<_>>()), "the sample of configs misses a feature");
    for (k, c) in configs.iter().enumerate() {
        let cfg = EnvConfig { obs: c.to_string(), history: 3, frame_skip: 0 };
        let mut p = Pair::new(&["ant_touch_4", "centipede_push_3"], &cfg, 1000, k as u64);
        let mut rng = Lcg(k as u64);
        for s in 0..3 {
            let a = p.actions(&mut rng);
            p.step(&a, &format!("{c}, step {s}"));
        }
    }
}

/// A world placed at its goal succeeds (bonus, terminated, reset); a world
/// thrown into divergence ends truncated with no reward; both restart.
#[test]
fn success_and_divergence_end_episodes_as_on_the_cpu() {
    let mut p = Pair::new(&["ant_touch_4", "ant_reach_4", "claw_push_2"], &EnvConfig::default(), 1000, 3);
    // The touch ball (metric xy, d_min 0.5) just above the ant's torso:
    // success at the next step.
    let t = &p.cpu.env(0);
    let ball = t.goal_ids()[0].body;
    let torso = t.goal_ids()[0].targets[0];
    let mut xipos = vec![0.0; p.cpu.physics().layout().len(Field::Xipos)];
    p.cpu.physics().read(Field::Xipos, &mut xipos).unwrap();
    let r = p.cpu.physics().layout().range(Field::Xipos, 0);
    let at = &xipos[r][3 * torso..3 * torso + 3];
    let m = t.model();
    let j = m.body_jntadr[ball] as usize;
    let qa = m.jnt_qposadr[j];
    let mut qpos = vec![0.0; m.nq];
    let mut all = vec![0.0; p.cpu.physics().layout().len(Field::Qpos)];
    p.cpu.physics().read(Field::Qpos, &mut all).unwrap();
    qpos.copy_from_slice(&all[p.cpu.physics().layout().range(Field::Qpos, 0)]);
    qpos[qa..qa + 3].copy_from_slice(&[at[0], at[1], at[2] + 0.6]);
    p.write(Field::Qpos, &[0], &qpos);
    // World 1 diverges.
    let nv = p.cpu.env(1).model().nv;
    p.write(Field::Qvel, &[1], &vec![1e12; nv]);
    let zero = vec![0.0; p.cpu.len() * p.cpu.rows()];
    p.step(&zero, "the scripted step");
    let (s0, s1) = (&p.gpu.steps()[0], &p.gpu.steps()[1]);
    assert!(s0.success && s0.terminated, "{s0:?}");
    assert!(s1.truncated && s1.instability.is_some() && s1.reward == 0.0, "{s1:?}");
    assert!(p.gpu.ended()[0].is_some() && p.gpu.ended()[1].is_some() && p.gpu.ended()[2].is_none());
    assert_eq!(p.gpu.warnings().len(), 1);
    let mut rng = Lcg(9);
    for k in 0..2 {
        let a = p.actions(&mut rng);
        p.step(&a, &format!("after the ends, step {k}"));
    }
}

/// A non-finite action is an error naming the environment and the action,
/// and nothing is stepped.
#[test]
fn a_nan_action_is_refused_before_stepping() {
    let sc = scenes(&["ant_reach_4", "claw_reach_2"]);
    let t = tasks(&sc, &EnvConfig::default(), 1000);
    let mut env = GpuVecEnv::new(t.clone(), batch(&t), 1).unwrap();
    let before = env.obs().unwrap();
    let mut a = vec![0.0f32; env.len() * env.rows()];
    let row = env.envs()[1].action_rows()[2];
    a[env.rows() + row] = f32::NAN;
    let e = env.step_rows(&a).unwrap_err().to_string();
    assert!(e.contains("claw_reach_2") && e.contains("action[2]") && e.contains("nothing was stepped"), "{e}");
    let mut time = vec![0.0; 2];
    env.physics().read(Field::Time, &mut time).unwrap();
    assert_eq!(time, [0.0, 0.0]);
    assert_eq!(env.obs().unwrap(), before);
    let e = env.step_rows(&a[1..]).unwrap_err().to_string();
    assert!(e.contains("row outputs"), "{e}");
}

/// The fixed-goal protocol (every episode replays episode 0's start) and
/// reseeding give the CPU runtime's episodes.
#[test]
fn fixed_goals_and_reseeding_match_the_cpu_runtime() {
    let mut p = Pair::new(&["ant_reach_4", "claw_push_2"], &EnvConfig::default(), 2, 4);
    p.cpu.set_fixed_goals(true);
    p.gpu.set_fixed_goals(true);
    let mut rng = Lcg(9);
    let mut seeds = Vec::new();
    for k in 0..6 {
        let a = p.actions(&mut rng);
        p.step(&a, &format!("fixed goals, step {k}"));
        seeds.extend(p.gpu.ended().iter().flatten().map(|e| e.seed));
    }
    assert_eq!(seeds.len(), 6, "three episodes of length 2 for each of two environments");
    assert!(seeds.chunks(2).all(|c| c == &seeds[..2]), "fixed goals replay the first start: {seeds:?}");
    p.cpu.reseed(21);
    p.gpu.reseed(21).unwrap();
    p.check_obs("after reseeding");
    let a = p.actions(&mut rng);
    p.step(&a, "after reseeding, step 0");
}
