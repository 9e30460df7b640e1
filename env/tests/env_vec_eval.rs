//! VecEnv (parallel stepping, auto-reset, determinism across thread counts,
//! padded batches) and evaluation (the normalized final distance against a
//! hand computation on fixed rollouts).

use mxt_compiler::compose::compile_env;
use mxt_compiler::scene::Scene;
use mxt_env::eval::{self, DivisionEval};
use mxt_env::{episode_seed, goal_seed, Env, EnvConfig, VecEnv};
use mxt_sim::physics::Field;
use mxt_sim::rng::Rng;

const MIX: [&str; 6] = ["ant_reach_3", "claw_push_2", "centipede_touch_3", "worm_push_3", "ant_reach_handsup_3", "ant_reach2_handsup_3"];

fn scenes() -> Vec<Scene> {
    MIX.iter().map(|n| compile_env(n).unwrap()).collect()
}

/// Everything a run produces, bit for bit.
fn run(scenes: &[Scene], threads: usize) -> (Vec<u64>, usize) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let mut v = VecEnv::new(scenes, &EnvConfig::default(), 11).unwrap();
        for e in v.envs_mut() {
            e.set_episode_length(7);
        }
        v.reset();
        let mut rng = Rng::new(5);
        let mut trace = Vec::new();
        let mut ended = 0;
        for _ in 0..20 {
            let actions: Vec<Vec<f64>> = v.envs().iter().map(|e| (0..e.action_dim()).map(|_| rng.range(-1.0, 1.0)).collect()).collect();
            let steps = v.step(&actions).unwrap().to_vec();
            trace.extend(steps.iter().map(|s| s.reward.to_bits()));
            for i in 0..v.len() {
                trace.extend(v.obs(i).iter().map(|x| x.to_bits()));
            }
            for e in v.ended().iter().flatten() {
                ended += 1;
                trace.push(e.seed);
                trace.push(e.normalized_distance.to_bits());
            }
        }
        (trace, ended)
    })
}

#[test]
fn vec_env_is_deterministic_across_thread_counts() {
    let s = scenes();
    let (one, ended) = run(&s, 1);
    let (three, _) = run(&s, 3);
    assert_eq!(ended, 2 * MIX.len(), "every env ended at steps 7 and 14");
    assert!(one == three, "results differ between 1 and 3 threads");
}

#[test]
fn vec_env_matches_single_envs_and_auto_resets_with_the_next_seed() {
    let s = scenes();
    let mut v = VecEnv::new(&s, &EnvConfig::default(), 3).unwrap();
    for e in v.envs_mut() {
        e.set_episode_length(4);
    }
    v.reset();
    let mut singles: Vec<Env> = s.iter().map(|sc| Env::new(sc, &EnvConfig::default()).unwrap()).collect();
    for (i, e) in singles.iter_mut().enumerate() {
        e.set_episode_length(4);
        e.reset(episode_seed(3, i, 0));
    }
    for t in 0..6 {
        let actions: Vec<Vec<f64>> = v.envs().iter().map(|e| vec![0.2 * (t as f64 - 2.0); e.action_dim()]).collect();
        let steps = v.step(&actions).unwrap().to_vec();
        for (i, e) in singles.iter_mut().enumerate() {
            let s = e.step(&actions[i]).unwrap();
            assert_eq!(s, steps[i], "env {i} step {t}");
            if e.is_done() {
                let end = v.ended()[i].clone().expect("ended");
                assert_eq!((end.seed, end.length), (e.seed(), 4));
                assert_eq!(end.normalized_distance, e.normalized_distance());
                assert_eq!(end.distances, e.distances());
                e.reset(episode_seed(3, i, 1));
            } else {
                assert!(v.ended()[i].is_none());
            }
            assert_eq!(v.obs(i), e.obs(), "env {i} step {t}");
        }
    }
    assert!(v.step(&[vec![0.0; 3]]).unwrap_err().to_string().contains("environments"));
}

/// The original's goal protocol (docs/fidelity.md): with fixed goals every auto-reset replays the
/// environment's first start, so n environments see n goals; by default each episode draws anew.
#[test]
fn fixed_goals_replay_each_environments_first_start() {
    let s: Vec<Scene> = ["ant_reach_3", "claw_push_2"].iter().map(|n| compile_env(n).unwrap()).collect();
    let starts = |fixed: bool| {
        let mut v = VecEnv::new(&s, &EnvConfig::default(), 9).unwrap();
        v.set_fixed_goals(fixed);
        assert_eq!(v.fixed_goals(), fixed);
        for e in v.envs_mut() {
            e.set_episode_length(3);
        }
        v.reset();
        let mut firsts: Vec<Vec<Vec<f64>>> = (0..v.len()).map(|i| vec![v.obs(i).to_vec()]).collect();
        let mut seeds = vec![Vec::new(); v.len()];
        for _ in 0..9 {
            let actions: Vec<Vec<f64>> = v.envs().iter().map(|e| vec![0.3; e.action_dim()]).collect();
            v.step(&actions).unwrap();
            for i in 0..v.len() {
                if let Some(end) = &v.ended()[i] {
                    seeds[i].push(end.seed);
                    firsts[i].push(v.obs(i).to_vec());
                }
            }
        }
        (firsts, seeds)
    };
    let (fixed, fixed_seeds) = starts(true);
    let (drawn, drawn_seeds) = starts(false);
    for i in 0..s.len() {
        assert_eq!(fixed[i].len(), 4, "three episodes ended and a fourth began");
        assert!(fixed[i].iter().all(|o| *o == fixed[i][0]), "env {i}: a fixed-goal episode started elsewhere");
        assert!(fixed_seeds[i].iter().all(|&x| x == episode_seed(9, i, 0)));
        // Episode 0 is the same draw either way; later ones differ when redrawn.
        assert_eq!(drawn[i][0], fixed[i][0]);
        assert!(drawn[i][1..].iter().all(|o| *o != drawn[i][0]), "env {i}: a redrawn episode repeated the first start");
        assert_eq!(drawn_seeds[i], (0..3).map(|k| episode_seed(9, i, k)).collect::<Vec<_>>());
    }
}

#[test]
fn batched_observations_are_padded_with_masks() {
    let s = scenes();
    let v = VecEnv::new(&s, &EnvConfig::default(), 0).unwrap();
    let b = v.batch_obs();
    let l = v.envs().iter().map(|e| e.rows()).max().unwrap();
    assert_eq!((b.batch, b.rows, b.width), (MIX.len(), l, 32));
    for (i, e) in v.envs().iter().enumerate() {
        let n = e.rows();
        assert_eq!(b.real_rows[i], n);
        let o = &b.obs[i * l * 32..(i + 1) * l * 32];
        assert!(o[..n * 32].iter().zip(e.obs()).all(|(a, &x)| *a == x as f32));
        assert!(o[n * 32..].iter().all(|&x| x == 0.0));
        assert_eq!(b.row_mask[i * l..(i + 1) * l].iter().sum::<f32>() as usize, n);
        assert_eq!(b.action_mask[i * l..(i + 1) * l].iter().sum::<f32>() as usize, e.action_dim());
    }
    // Per-row outputs padded to l map to each env's actions.
    let mut v = v;
    let per_row: Vec<f64> = (0..MIX.len() * l).map(|k| (k % l) as f64 * 0.01).collect();
    v.step_rows(&per_row).unwrap();
    let layout = v.physics().layout().clone();
    let mut ctrl = vec![0.0; layout.len(Field::Ctrl)];
    v.physics().read(Field::Ctrl, &mut ctrl).unwrap();
    for (i, e) in v.envs().iter().enumerate() {
        let want: Vec<f64> = e.action_rows().iter().map(|&r| r as f64 * 0.01).collect();
        let got: Vec<f64> = ctrl[layout.range(Field::Ctrl, i)].to_vec();
        assert_eq!(got, want, "env {i}");
    }
    // Mixed widths are refused.
    let other = Env::new(&s[0], &EnvConfig { obs: "mtg_v2_base".into(), ..EnvConfig::default() }).unwrap();
    let first = Env::new(&s[1], &EnvConfig::default()).unwrap();
    assert!(VecEnv::from_envs(vec![first, other], 0).err().unwrap().to_string().contains("columns per row"));
}

#[test]
fn normalized_final_distance_equals_a_hand_computation() {
    let names = ["ant_reach_3", "ant_touch_2", "ant_reach_handsup_2"];
    let mut envs: Vec<Env> = names.iter().map(|n| Env::new(&compile_env(n).unwrap(), &EnvConfig::default()).unwrap()).collect();
    for e in &mut envs {
        e.set_episode_length(12);
    }
    // A fixed open-loop rollout: action k at step t is sin(t + k).
    let mut policy = |e: &Env| -> Vec<f64> { (0..e.action_dim()).map(|k| ((e.steps() + k as u32) as f64).sin()).collect() };
    let res = eval::evaluate(&mut envs, &mut policy, 2, 9).unwrap();

    // By hand: replay each episode and compute sum_i (d_i - d_min_i) / (d_max_i - d_min_i) at its last state.
    for (i, name) in names.iter().enumerate() {
        let mut e = Env::new(&compile_env(name).unwrap(), &EnvConfig::default()).unwrap();
        e.set_episode_length(12);
        let mut sum = 0.0;
        for k in 0..2 {
            e.reset(goal_seed(9, name, k));
            loop {
                let a: Vec<f64> = (0..e.action_dim()).map(|j| ((e.steps() + j as u32) as f64).sin()).collect();
                e.step(&a).unwrap();
                if e.is_done() {
                    break;
                }
            }
            let goals = e.task().goals.clone();
            let mut nd = 0.0;
            for (g, spec) in goals.iter().enumerate() {
                let gp = e.bodies()[e.model().body_id(&spec.body).unwrap()].xipos;
                let d = spec
                    .targets
                    .iter()
                    .map(|t| {
                        let p = e.bodies()[e.model().body_id(t).unwrap()].xipos;
                        match spec.metric {
                            mxt_compiler::task::Metric::Xy => ((p[0] - gp[0]).powi(2) + (p[1] - gp[1]).powi(2)).sqrt(),
                            mxt_compiler::task::Metric::Z => (p[2] - gp[2]).abs(),
                        }
                    })
                    .fold(f64::INFINITY, f64::min);
                assert!((res[i].episodes[k as usize].final_distances[g] - d).abs() < 1e-12);
                nd += (d - spec.d_min) / (spec.d_max - spec.d_min);
            }
            let got = res[i].episodes[k as usize].normalized_distance;
            assert!((got - nd).abs() < 1e-12, "{name} episode {k}: {got} vs {nd}");
            assert_eq!(res[i].episodes[k as usize].length, 12);
            sum += nd;
        }
        assert!((res[i].normalized_distance() - sum / 2.0).abs() < 1e-12);
        assert_eq!(res[i].success_rate(), 0.0);
    }
    let div = DivisionEval { name: "t".into(), envs: res.clone() };
    let mean = res.iter().map(|r| r.normalized_distance()).sum::<f64>() / 3.0;
    assert!((div.normalized_distance() - mean).abs() < 1e-12);
    assert_eq!(div.episodes(), 6);

    // The lockstep (batched) evaluation gives the same results.
    let mut counted = 0;
    let mut batched = |view: &[&Env]| -> mxt_compiler::Result<Vec<Vec<f64>>> { Ok(view.iter().map(|e| policy(e)).collect()) };
    let again = eval::evaluate_batched(&mut envs, &mut batched, 2, 9, &mut |k| counted += k).unwrap();
    assert_eq!(again, res);
    assert_eq!(counted, 6);
}

/// The evaluation protocol (docs/fidelity.md "Goals"): an environment's goals are a fixed set of its
/// name and the seed, the same alone or at any position of a division, and different per name.
#[test]
fn evaluation_goals_are_a_fixed_set_per_environment() {
    let env = |n: &str| {
        let mut e = Env::new(&compile_env(n).unwrap(), &EnvConfig::default()).unwrap();
        e.set_episode_length(2);
        e
    };
    let mut zero = |e: &Env| vec![0.0; e.action_dim()];
    let alone = eval::evaluate(&mut [env("ant_reach_3")], &mut zero, 3, 4).unwrap();
    let mut mixed = [env("claw_reach_2"), env("ant_touch_2"), env("ant_reach_3")];
    let among = eval::evaluate(&mut mixed, &mut zero, 3, 4).unwrap();
    assert_eq!(among[2], alone[0], "ant_reach_3 saw other goals as the third environment of a list");
    let seeds: Vec<u64> = alone[0].episodes.iter().map(|e| e.seed).collect();
    assert_eq!(seeds, (0..3).map(|k| goal_seed(4, "ant_reach_3", k)).collect::<Vec<_>>());
    assert_ne!(goal_seed(4, "ant_reach_3", 0), goal_seed(4, "ant_reach_4", 0));
    assert_ne!(goal_seed(4, "ant_reach_3", 0), goal_seed(5, "ant_reach_3", 0));
    // The draws of the set are the episodes' starts: distinct goals.
    let finals: Vec<f64> = alone[0].episodes.iter().map(|e| e.final_distances[0]).collect();
    assert!(finals[0] != finals[1] && finals[1] != finals[2], "{finals:?}");
}
