//! Every catalogue environment (procedural and unimal, the unimals from the
//! shared fixtures) resets and plays one full episode under random actions
//! with finite observations of the MTG layout's shape; a VecEnv plays 1000
//! steps of one environment per (morphology, task family) pair with
//! auto-reset.

use std::collections::BTreeMap;
use std::path::PathBuf;

use mxt_compiler::catalogue::Catalogue;
use mxt_env::{Env, EnvConfig, VecEnv};
use mxt_sim::rng::Rng;
use rayon::prelude::*;

fn unimal_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/unimals")
}

fn scene(catalogue: &Catalogue, name: &str) -> mxt_compiler::scene::Scene {
    let dir = unimal_dir();
    mxt_unimal::EnvResolver::new(catalogue.clone(), Ok(dir)).scene(name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn every_catalogue_env_resets_and_steps() {
    let catalogue = Catalogue::load().unwrap();
    let names = catalogue.names();
    assert!(names.len() >= 800, "{}", names.len());
    let configs = ["mtg_v2_base_m", "mtg_v1_base", "amorpheus"];
    let failures: Vec<String> = names
        .par_iter()
        .enumerate()
        .filter_map(|(i, name)| {
            let cfg = EnvConfig { obs: configs[i % configs.len()].to_string(), history: 1 + i % 2, frame_skip: 0 };
            let check = || -> Result<(), String> {
                let mut env = Env::new(&scene(&catalogue, name), &cfg).map_err(|e| e.to_string())?;
                let layout = env.mtg().layout(&cfg.obs).map_err(|e| e.to_string())?.clone();
                let want = layout.obs_size * cfg.history;
                let mut rng = Rng::new(i as u64);
                if env.reset(i as u64).len() != want {
                    return Err(format!("reset obs has {} values, layout {} x history {}", env.obs().len(), layout.obs_size, cfg.history));
                }
                // One full episode: it ends by success or by truncation at the episode length.
                let mut t = 0;
                loop {
                    let a: Vec<f64> = (0..env.action_dim()).map(|_| rng.range(-1.0, 1.0)).collect();
                    let s = env.step(&a).map_err(|e| e.to_string())?;
                    if let Some(bad) = s.instability {
                        return Err(bad.to_string());
                    }
                    if env.obs().len() != want || env.obs().iter().any(|x| !x.is_finite()) || !s.reward.is_finite() {
                        return Err(format!("step {t}: bad observation or reward"));
                    }
                    t += 1;
                    if env.is_done() {
                        break;
                    }
                    if t > 1000 {
                        return Err("the episode did not end within 1000 steps".into());
                    }
                }
                Ok(())
            };
            check().err().map(|e| format!("{name}: {e}"))
        })
        .collect();
    assert!(failures.is_empty(), "{} environments failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn full_episodes_for_every_morphology_task_pair() {
    let catalogue = Catalogue::load().unwrap();
    let mut pick: BTreeMap<(String, String), String> = BTreeMap::new();
    for e in catalogue.entries() {
        pick.entry((e.spec.morphology.kind().to_string(), e.spec.task.clone())).or_insert_with(|| e.name().to_string());
    }
    assert!(pick.len() >= 20, "{pick:?}");
    let names: Vec<String> = pick.into_values().collect();
    let scenes: Vec<_> = names.iter().map(|n| scene(&catalogue, n)).collect();
    let mut v = VecEnv::new(&scenes, &EnvConfig::default(), 1).unwrap();
    let mut rng = Rng::new(2);
    let mut ends = vec![0u32; names.len()];
    let mut lengths = vec![Vec::new(); names.len()];
    for t in 1..=1000u32 {
        let actions: Vec<Vec<f64>> = v.envs().iter().map(|e| (0..e.action_dim()).map(|_| rng.range(-1.0, 1.0)).collect()).collect();
        let steps = v.step(&actions).unwrap().to_vec();
        for (i, s) in steps.iter().enumerate() {
            assert!(s.instability.is_none(), "{}: {:?}", names[i], s.instability);
            assert!(s.reward.is_finite(), "{}", names[i]);
            assert!(v.obs(i).iter().all(|x| x.is_finite()), "{} step {t}", names[i]);
            if let Some(end) = &v.ended()[i] {
                assert_eq!(s.terminated, end.success);
                assert_eq!(s.truncated, !end.success);
                assert!(end.normalized_distance.is_finite());
                lengths[i].push(end.length);
                ends[i] += 1;
            }
        }
    }
    for (i, n) in names.iter().enumerate() {
        // Every episode ended by success or at exactly 1000 steps; without success the first ends at step 1000.
        assert!(ends[i] >= 1, "{n}: no episode ended in 1000 steps");
        assert!(lengths[i].iter().all(|&l| (1..=1000).contains(&l)), "{n}: {:?}", lengths[i]);
        assert_eq!(lengths[i].iter().map(|&l| l as usize).sum::<usize>() + v.env(i).steps() as usize, 1000, "{n}");
    }
    assert!(v.warnings().is_empty());
}
