//! PPO on the toy point mass: it learns (the deterministic policy's final
//! distance ends far below a random policy's and the untrained one's), a
//! resumed run continues bit for bit, the inference-only policy file acts
//! exactly like its checkpoint, and the tanh-Gaussian log-density
//! matches a numeric derivative of its distribution function. Networks and
//! the schedule are reduced from Brax's so the file runs in well under a
//! minute on two CPU cores in a debug build.

use mxt_policy::ppo::dist::{density, entropy_t, log_prob, log_prob_t, scale_of, split, tanh_log_det_jacobian};
use mxt_policy::ppo::toy::PointMass;
use mxt_policy::ppo::trainer::{expert_run_info, is_ppo_checkpoint, load_expert};
use mxt_policy::ppo::{evaluate_with, run, Envs, Ppo, PpoConfig, RunFiles, RunOptions};
use mxt_policy::rng::Rng;
use mxt_policy::{Cpu, CpuTrain};

use burn::tensor::{Tensor, TensorData};

const HORIZON: u32 = 50;

fn toy_config(seed: u64) -> PpoConfig {
    let mut c = PpoConfig::brax();
    c.num_envs = 32;
    c.batch_size = 64;
    c.num_minibatches = 4;
    c.policy_hidden = vec![32; 2];
    c.value_hidden = vec![64; 2];
    c.adam.lr = 1e-3;
    c.seed = seed;
    c.checkpoint_every = 2;
    c.eval_every = 0;
    c.eval_episodes = 64;
    c
}

fn random_policy_distance(episodes: usize) -> f64 {
    let mut envs = PointMass::new(32, HORIZON);
    let mut rng = Rng::new(99);
    let r = evaluate_with(&mut envs, episodes, 1234, 100_000, |obs| Ok((0..obs.len() / 4 * 2).map(|_| rng.range(-1.0, 1.0)).collect()))
        .unwrap();
    r.mean_final_distance
}

#[test]
fn ppo_learns_to_reach_point_mass_goals() {
    let mut config = toy_config(3);
    config.total_steps = 120 * config.steps_per_update();
    let dev = Default::default();
    let mut envs = PointMass::new(config.num_envs, HORIZON);
    let mut eval_envs = PointMass::new(32, HORIZON);
    let mut ppo = Ppo::<CpuTrain>::new(config.clone(), envs.obs_dim(), envs.action_dim(), serde_json::json!("toy"), &dev).unwrap();
    let untrained = ppo.expert().evaluate(&mut eval_envs, 128, 1234, true, 100_000).unwrap();
    let (mut rollout_s, mut sgd_s) = (0.0, 0.0);
    let mut first_train_distance = f64::NAN;
    while ppo.update < config.total_updates() {
        let rec = ppo.train_update(&mut envs).unwrap();
        rollout_s += rec.rollout_s;
        sgd_s += rec.sgd_s;
        if rec.update == 1 {
            first_train_distance = rec.episodes.mean_final_distance;
        }
    }
    let learned = ppo.expert().evaluate(&mut eval_envs, 128, 1234, true, 100_000).unwrap();
    let random = random_policy_distance(128);
    println!(
        "point mass after {} env steps: deterministic final distance {:.3} (success {:.2}, length {:.1}); untrained {:.3}; random {:.3}; \
         first update's training episodes {:.3}; rollout {:.0} env steps/s, {:.1} s SGD",
        ppo.env_steps,
        learned.mean_final_distance,
        learned.success_rate,
        learned.mean_length,
        untrained.mean_final_distance,
        random,
        first_train_distance,
        ppo.env_steps as f64 / rollout_s,
        sgd_s
    );
    assert_eq!(learned.episodes, 128);
    assert!(learned.mean_final_distance < 0.4 * random, "learned {} vs random {random}", learned.mean_final_distance);
    assert!(
        learned.mean_final_distance < 0.4 * untrained.mean_final_distance,
        "learned {} vs untrained {}",
        learned.mean_final_distance,
        untrained.mean_final_distance
    );
    assert!(learned.success_rate > 0.3, "success rate {}", learned.success_rate);
}

#[test]
fn resumed_run_continues_bit_for_bit() {
    let dir = std::env::temp_dir().join(format!("mxt-ppo-resume-{}", std::process::id()));
    let (a, b) = (dir.join("straight"), dir.join("resumed"));
    let _ = std::fs::remove_dir_all(&dir);
    let mut config = toy_config(8);
    config.eval_every = 2;
    config.eval_episodes = 16;
    let per_update = config.steps_per_update();
    let dev = Default::default();
    let go_with = |out: &std::path::Path, updates: u64, opts: RunOptions| {
        let mut c = config.clone();
        c.total_steps = updates * per_update;
        let mut envs = PointMass::new(c.num_envs, HORIZON);
        let mut eval_envs = PointMass::new(16, HORIZON);
        run::<CpuTrain, _, _>(&mut envs, Some(&mut eval_envs), &c, serde_json::json!({"env": "toy"}), out, &opts, &dev).unwrap()
    };
    let go = |out: &std::path::Path, updates: u64, resume: bool| go_with(out, updates, RunOptions { resume, ..Default::default() });
    let straight = go(&a, 4, false);
    // learning.csv adds up to the run's own rollout and update times.
    let rows = mxt_policy::ppo::trainer::read_metrics(&RunFiles::in_dir(&a).metrics, u64::MAX).unwrap();
    let (rollout_s, sgd_s) = mxt_policy::ppo::trainer::training_seconds(&rows);
    let expect_rollout = straight.env_steps as f64 / straight.rollout_steps_per_s;
    assert!((sgd_s - straight.sgd_s).abs() < 1e-6 * straight.sgd_s.max(1.0), "{sgd_s} vs {}", straight.sgd_s);
    assert!((rollout_s - expect_rollout).abs() < 1e-3 * expect_rollout, "{rollout_s} vs {expect_rollout}");
    let first = go(&b, 2, false);
    assert_eq!(first.updates, 2);
    let resumed = go(&b, 4, true);
    assert_eq!((straight.updates, resumed.updates), (4, 4));
    assert_eq!(straight.env_steps, resumed.env_steps);
    assert_eq!(straight.eval, resumed.eval);
    let (fa, fb) = (RunFiles::in_dir(&a), RunFiles::in_dir(&b));
    let (ca, cb) = (std::fs::read(&fa.checkpoint).unwrap(), std::fs::read(&fb.checkpoint).unwrap());
    assert!(ca == cb, "checkpoints differ after resume");
    // Resuming a finished run trains nothing and keeps its summary; without
    // one (a killed run) it evaluates the final policy for the new summary.
    let kept = std::fs::read(&fa.summary).unwrap();
    let again = go(&a, 4, true);
    assert!(std::fs::read(&fa.summary).unwrap() == kept, "resuming a finished run rewrote its summary");
    assert_eq!((again.updates, again.env_steps, again.stopped_early), (4, straight.env_steps, false));
    assert!((again.wall_s - straight.wall_s).abs() <= 1e-9 * straight.wall_s, "not the run's own summary");
    std::fs::remove_file(&fa.summary).unwrap();
    let rewritten = go(&a, 4, true);
    assert_eq!((rewritten.updates, rewritten.eval), (4, straight.eval), "the summary of a finished run lost its evaluation");
    assert!(std::fs::read(&fa.checkpoint).unwrap() == ca, "resuming a finished run changed its checkpoint");
    // A run out of time stops at its first checkpoint (every 2 updates) and resumes bit for bit.
    let limited = dir.join("limited");
    let zero = RunOptions { time_limit: Some(std::time::Duration::ZERO), ..Default::default() };
    let stopped = go_with(&limited, 4, zero);
    assert!(stopped.stopped_early && stopped.updates == 2, "stopped after {} updates (early: {})", stopped.updates, stopped.stopped_early);
    let finished = go_with(&limited, 4, RunOptions { resume: true, ..Default::default() });
    assert!(!finished.stopped_early && finished.updates == 4);
    assert!(std::fs::read(RunFiles::in_dir(&limited).checkpoint).unwrap() == ca, "a time-limited run resumed differently");
    // A resume with a new learning rate trains on with it and stores it.
    let tuned = dir.join("tuned");
    go(&tuned, 2, false);
    let lr = config.adam.lr / 4.0;
    go_with(&tuned, 4, RunOptions { resume: true, resume_lr: Some(lr), ..Default::default() });
    let tuned_ckpt = RunFiles::in_dir(&tuned).checkpoint;
    assert_eq!(Ppo::<CpuTrain>::info_of(&tuned_ckpt).unwrap().0.adam.lr, lr);
    assert!(std::fs::read(&tuned_ckpt).unwrap() != ca, "the new learning rate changed nothing");
    // A resume with a new heading weight stores it (the toy has no heading; the weight is the caller's to apply).
    let turned = dir.join("turned");
    go(&turned, 2, false);
    go_with(&turned, 4, RunOptions { resume: true, resume_heading_reward: Some(30.0), ..Default::default() });
    let turned_ckpt = Ppo::<CpuTrain>::info_of(&RunFiles::in_dir(&turned).checkpoint).unwrap().0;
    assert_eq!((turned_ckpt.heading_reward, turned_ckpt.adam.lr), (30.0, config.adam.lr));
    // The learning curves agree except for the timing columns (10: env steps/s, 11: SGD seconds).
    let strip = |p: &std::path::Path| -> Vec<Vec<String>> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != 10 && *i != 11).map(|(_, s)| s.to_string()).collect())
            .collect()
    };
    let (ma, mb) = (strip(&fa.metrics), strip(&fb.metrics));
    assert_eq!(ma.len(), 5);
    assert_eq!(ma, mb);
    // A different seed gives a different run (the comparison above can fail).
    let mut other = config.clone();
    other.seed = 9;
    other.total_steps = per_update;
    let mut envs = PointMass::new(other.num_envs, HORIZON);
    let mut p = Ppo::<CpuTrain>::new(other, 4, 2, serde_json::json!({"env": "toy"}), &dev).unwrap();
    p.train_update(&mut envs).unwrap();
    assert!(p.checkpoint_bytes().unwrap() != ca);
    // A checkpoint of the wrong kind is an error, not a panic.
    assert!(Ppo::<CpuTrain>::from_bytes(b"MXTCKPT1\nxx", "bad", &dev).is_err());
    assert!(Ppo::<CpuTrain>::from_bytes(&ca[..ca.len() - 4], "short", &dev).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `P(tanh(U) <= a)` for `U ~ N(loc, scale)`, by Simpson's rule on the normal density.
fn cdf(a: f64, loc: f64, scale: f64) -> f64 {
    let (lo, hi) = (loc - 12.0 * scale, a.atanh());
    if hi <= lo {
        return 0.0;
    }
    let n = 4000;
    let h = (hi - lo) / n as f64;
    let pdf = |u: f64| (-0.5 * ((u - loc) / scale).powi(2)).exp() / (scale * (2.0 * std::f64::consts::PI).sqrt());
    let mut s = pdf(lo) + pdf(hi);
    for i in 1..n {
        s += pdf(lo + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

#[test]
fn checkpoint_period_shorter_than_an_episode_is_refused() {
    // toy_config: 40 steps per environment per update; episodes last up to 50.
    let dir = std::env::temp_dir().join(format!("mxt-ppo-period-{}", std::process::id()));
    let mut config = toy_config(1);
    config.checkpoint_every = 1;
    config.total_steps = 4 * config.steps_per_update();
    assert_eq!(config.steps_between_resets(), Some(40));
    let dev = Default::default();
    let mut envs = PointMass::new(config.num_envs, HORIZON);
    let go = |c: &PpoConfig, envs: &mut PointMass| {
        run::<CpuTrain, _, PointMass>(envs, None, c, serde_json::json!("toy"), &dir, &RunOptions::default(), &dev)
    };
    let err = go(&config, &mut envs).unwrap_err().to_string();
    assert!(err.contains("checkpoint_every 1") && err.contains("checkpoint_every >= 2"), "{err}");
    // Two updates between re-resets hold a whole episode.
    config.checkpoint_every = 2;
    assert!(go(&config, &mut envs).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn tanh_gaussian_log_prob_matches_numeric_density() {
    for &(loc, scale) in &[(0.0, 1.0), (0.7, 0.3), (-1.5, 0.8), (2.0, 1.5)] {
        for &a in &[-0.95, -0.5, -0.1, 0.0, 0.3, 0.8, 0.97] {
            let h = 1e-5;
            let numeric = (cdf(a + h, loc, scale) - cdf(a - h, loc, scale)) / (2.0 * h);
            let analytic = density(a, loc, scale);
            assert!((numeric - analytic).abs() < 1e-5 * (1.0 + analytic), "loc {loc} scale {scale} a {a}: {numeric} vs {analytic}");
        }
    }
    // The Jacobian term is ln(1 - tanh^2) without overflow.
    for &u in &[-3.0, -0.2, 0.0, 1.0, 4.0] {
        let direct = (1.0 - f64::tanh(u).powi(2)).ln();
        assert!((tanh_log_det_jacobian(u) - direct).abs() < 1e-9);
    }
    assert!(tanh_log_det_jacobian(40.0).is_finite());

    // The tensor log-prob (f32, used in the loss) equals the host one (used in rollouts),
    // and the entropy estimate averages to -E[log p].
    let dev = Default::default();
    let raw_out = [0.3f32, -1.2, 0.5, -0.4, 1.0, 2.0];
    let (loc, scale) = split(Tensor::<Cpu, 2>::from_data(TensorData::new(raw_out.to_vec(), [1, 6]), &dev), 1e-3);
    let (l, s): (Vec<f32>, Vec<f32>) = (loc.to_data().to_vec().unwrap(), scale.to_data().to_vec().unwrap());
    let (l64, s64): (Vec<f64>, Vec<f64>) = (l.iter().map(|&x| f64::from(x)).collect(), s.iter().map(|&x| f64::from(x)).collect());
    for k in 0..3 {
        assert!((s64[k] - scale_of(f64::from(raw_out[3 + k]), 1e-3)).abs() < 1e-6);
    }
    let mut rng = Rng::new(4);
    let n = 20_000;
    let mut us = Vec::with_capacity(n * 3);
    let mut host = Vec::with_capacity(n);
    for _ in 0..n {
        let u: Vec<f64> = (0..3).map(|k| l64[k] + s64[k] * rng.normal()).collect();
        host.push(log_prob(&l64, &s64, &u));
        us.extend(u.iter().map(|&x| x as f32));
    }
    let rep = |t: Tensor<Cpu, 2>| t.repeat_dim(0, n);
    let u_t = Tensor::<Cpu, 2>::from_data(TensorData::new(us, [n, 3]), &dev);
    let lp: Vec<f32> = log_prob_t(rep(loc.clone()), rep(scale.clone()), u_t).to_data().to_vec().unwrap();
    for (a, b) in lp.iter().zip(&host).take(200) {
        assert!((f64::from(*a) - b).abs() < 1e-4 * (1.0 + b.abs()), "{a} vs {b}");
    }
    let eps: Vec<f32> = (0..n * 3).map(|_| rng.normal() as f32).collect();
    let ent: Vec<f32> =
        entropy_t(rep(loc), rep(scale), Tensor::<Cpu, 2>::from_data(TensorData::new(eps, [n, 3]), &dev)).to_data().to_vec().unwrap();
    let ent_mean = ent.iter().map(|&x| f64::from(x)).sum::<f64>() / n as f64;
    let neg_logp_mean = -host.iter().sum::<f64>() / n as f64;
    assert!((ent_mean - neg_logp_mean).abs() < 0.05, "entropy estimate {ent_mean} vs -E[log p] {neg_logp_mean}");
}

#[test]
fn policy_file_acts_like_its_checkpoint() {
    let dir = std::env::temp_dir().join(format!("mxt-ppo-policy-file-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut config = toy_config(3);
    config.total_steps = 2 * config.steps_per_update();
    let dev = Default::default();
    let mut envs = PointMass::new(config.num_envs, HORIZON);
    let info = serde_json::json!({"env": "toy"});
    run::<CpuTrain, _, PointMass>(&mut envs, None, &config, info.clone(), &dir, &RunOptions::default(), &dev).unwrap();
    let files = RunFiles::in_dir(&dir);
    let full = load_expert::<CpuTrain>(&files.checkpoint, &dev).unwrap();
    let small = load_expert::<CpuTrain>(&files.policy, &dev).unwrap();
    let (ckpt_len, policy_len) = (std::fs::metadata(&files.checkpoint).unwrap().len(), std::fs::metadata(&files.policy).unwrap().len());
    assert!(policy_len * 4 < ckpt_len, "policy file {policy_len} bytes, checkpoint {ckpt_len}");
    assert_eq!(expert_run_info(&files.policy).unwrap(), info);
    assert!(is_ppo_checkpoint(&files.policy) && is_ppo_checkpoint(&files.checkpoint));
    // Same actions, deterministic and sampled, and the same evaluation.
    let obs: Vec<f64> = (0..40).map(|i| (i as f64 * 0.37).sin() * 3.0).collect();
    assert_eq!(full.act(&obs, None).unwrap(), small.act(&obs, None).unwrap());
    let (mut r1, mut r2) = (Rng::new(5), Rng::new(5));
    assert_eq!(full.act(&obs, Some(&mut r1)).unwrap(), small.act(&obs, Some(&mut r2)).unwrap());
    let mut eval_envs = PointMass::new(16, HORIZON);
    let a = full.evaluate(&mut eval_envs, 16, 7, true, 100_000).unwrap();
    let b = small.evaluate(&mut eval_envs, 16, 7, true, 100_000).unwrap();
    assert_eq!(a, b);
    // Training cannot resume from it, and a damaged file is an error naming the file.
    assert!(Ppo::<CpuTrain>::load(&files.policy, &dev).is_err());
    let bytes = std::fs::read(&files.policy).unwrap();
    let cut = dir.join("cut.mxtexp");
    std::fs::write(&cut, &bytes[..bytes.len() - 4]).unwrap();
    let err = load_expert::<CpuTrain>(&cut, &dev).expect_err("a truncated policy file loaded").to_string();
    assert!(err.contains("cut.mxtexp") && err.contains("payload"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Fidelity (docs/fidelity.md): both presets build the original's networks (`ppo_mlp.py`: policy
/// and value MLPs of 256, 256 with ReLU), not Brax's default 4 x 32 / 5 x 256 swish.
#[test]
fn presets_use_the_originals_networks() {
    use mxt_policy::ppo::Activation;
    for c in [PpoConfig::brax(), PpoConfig::cpu()] {
        assert_eq!(
            (c.policy_hidden.as_slice(), c.value_hidden.as_slice(), c.activation),
            (&[256, 256][..], &[256, 256][..], Activation::Relu)
        );
        assert!(!c.fixed_goals, "goals are redrawn by default");
    }
    // A checkpoint config written before the fields existed was trained with swish and redrawn goals.
    let mut old = serde_json::to_value(PpoConfig::cpu()).unwrap();
    old.as_object_mut().unwrap().remove("activation");
    old.as_object_mut().unwrap().remove("fixed_goals");
    let old: PpoConfig = serde_json::from_value(old).unwrap();
    assert_eq!((old.activation, old.fixed_goals), (Activation::Swish, false));
}

/// The experts kept in docs/experts/ were trained with swish networks and keep acting as such.
#[test]
fn kept_expert_files_load_with_their_activation() {
    use mxt_policy::ppo::Activation;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/experts/ant_touch_4/policy.mxtexp");
    let expert = load_expert::<CpuTrain>(&path, &Default::default()).unwrap();
    assert_eq!(expert.policy.activation, Activation::Swish);
    assert_eq!(expert.policy.layers.len(), 5, "4 x 32 hidden layers and the output");
}

/// With fixed goals every re-reset of the training batch uses the first seed, so the whole run
/// sees `num_envs` goals, as the original's; otherwise each checkpoint period draws new ones.
#[test]
fn fixed_goals_keep_the_reset_seed() {
    let dev = Default::default();
    let learner = |fixed: bool| {
        let mut c = toy_config(4);
        c.fixed_goals = fixed;
        Ppo::<CpuTrain>::new(c, 4, 2, serde_json::json!("toy"), &dev).unwrap()
    };
    let (fixed, drawn) = (learner(true), learner(false));
    assert_eq!(fixed.reset_seed(0), fixed.reset_seed(40));
    assert_eq!(fixed.reset_seed(0), drawn.reset_seed(0));
    assert_ne!(drawn.reset_seed(0), drawn.reset_seed(40));
}

#[test]
fn timed_updates_are_deterministic_and_seeded() {
    use mxt_policy::ppo::bench::time_updates;
    let run = |seed| {
        let mut c = toy_config(seed);
        (c.num_envs, c.batch_size, c.num_minibatches) = (8, 8, 2);
        time_updates::<CpuTrain>(c, 6, 2, 1, 1, &Default::default()).unwrap()
    };
    let (a, b, other) = (run(3), run(3), run(4));
    assert_eq!(a.digest, b.digest);
    assert_eq!(a.loss, b.loss);
    assert_ne!(a.digest, other.digest);
    assert!(a.sgd_samples_per_s > 0.0 && (0.0..=1.0).contains(&a.loss.clip_fraction) && a.loss.value_loss.is_finite());
}
