//! The environment runtime on procedural scenes: shapes, history, goal
//! sampling, reward and success per task family on hand-made states, errors
//! and divergence reports, truncation. Nothing here depends on contacts.

use mxt_compiler::compose::compile_env;
use mxt_compiler::scene::Vec3;
use mxt_compiler::task::Sampler;
use mxt_env::{Env, EnvConfig};

fn env(name: &str) -> Env {
    Env::new(&compile_env(name).unwrap(), &EnvConfig::default()).unwrap()
}

fn xy(a: Vec3, b: Vec3) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn body(e: &Env, name: &str) -> usize {
    e.model().body_id(name).unwrap_or_else(|| panic!("{}: no body {name}", e.name()))
}

fn pos(e: &Env, name: &str) -> Vec3 {
    e.bodies()[body(e, name)].xipos
}

/// Moves mocap body `name` to `p` and refreshes the environment.
fn put_marker(e: &mut Env, name: &str, p: Vec3) {
    let k = e.model().body_mocapid[body(e, name)];
    assert!(k >= 0, "{name} is not a mocap body");
    let k = k as usize;
    e.data_mut().mocap_pos[3 * k..3 * k + 3].copy_from_slice(&p);
    e.sync();
}

/// Moves the free object `name` (joint `<name>_root`) to `p` at rest.
fn put_object(e: &mut Env, name: &str, p: Vec3) {
    let j = e.model().joint_id(&format!("{name}_root")).unwrap();
    let q = e.model().jnt_qposadr[j];
    e.data_mut().qpos[q..q + 3].copy_from_slice(&p);
    e.sync();
}

#[test]
fn observation_shape_is_the_mtg_layout_and_finite() {
    for (name, obs) in [("ant_reach_3", "mtg_v2_base_m"), ("claw_push_2", "mtg_v1_base_jv_rp_rr_m"), ("worm_touch_4", "amorpheus")] {
        let cfg = EnvConfig { obs: obs.to_string(), history: 1, frame_skip: 0 };
        let mut e = Env::new(&compile_env(name).unwrap(), &cfg).unwrap();
        let layout = e.mtg().layout(obs).unwrap().clone();
        assert_eq!(e.reset(3).len(), layout.obs_size, "{name} {obs}");
        assert_eq!((e.rows(), e.width()), (layout.row_count, layout.width));
        assert_eq!(e.action_dim(), e.mtg().action_dim);
        assert_eq!(e.frame_skip(), 10);
        assert_eq!(e.episode_length(), 1000);
        for _ in 0..3 {
            let s = e.step(&vec![0.3; e.action_dim()]).unwrap();
            assert!(s.reward.is_finite() && s.instability.is_none());
            assert!(e.obs().iter().all(|x| x.is_finite()));
            assert_eq!(e.flat_obs().len(), layout.obs_size);
        }
        // The observation is exactly what Mtg::observe gives for the state.
        let state = mxt_compiler::mtg::State { bodies: e.bodies(), qpos: &e.data().qpos, qvel: &e.data().qvel };
        assert_eq!(e.mtg().observe(obs, &state).unwrap(), e.obs());
    }
}

#[test]
fn history_frames_are_newest_first_per_row() {
    let cfg = EnvConfig { obs: "mtg_v2_base".into(), history: 3, frame_skip: 0 };
    let mut e = Env::new(&compile_env("ant_touch_3").unwrap(), &cfg).unwrap();
    let (w, rows) = (e.width(), e.rows());
    let first = e.reset(1).to_vec();
    assert_eq!(first.len(), rows * w * 3);
    for r in 0..rows {
        let row = &first[r * 3 * w..(r + 1) * 3 * w];
        assert_eq!(&row[..w], &row[w..2 * w]);
        assert_eq!(&row[..w], &row[2 * w..]);
    }
    e.step(&vec![1.0; e.action_dim()]).unwrap();
    let second = e.obs().to_vec();
    e.step(&vec![-1.0; e.action_dim()]).unwrap();
    let third = e.obs();
    for r in 0..rows {
        let (a, b, c) = (&first[r * 3 * w..], &second[r * 3 * w..], &third[r * 3 * w..]);
        assert_eq!(&c[w..2 * w], &b[..w], "row {r}: slot 1 is the previous newest frame");
        assert_eq!(&c[2 * w..3 * w], &a[..w], "row {r}: slot 2 is two frames back");
    }
    assert_ne!(&second[..3 * w], &first[..3 * w], "the root row moved");
}

#[test]
fn goals_are_resampled_from_the_seed_at_every_reset() {
    let mut e = env("ant_push_3");
    let Sampler::Annulus { r_min, r_max, .. } = e.task().objects[0].sampler.clone() else { panic!("box annulus") };
    let Some(Sampler::Sector { r_min: t_rmin, r_max: t_rmax, t_max, .. }) = e.task().goals[0].sampler.clone() else { panic!("sector") };
    let mut seen = Vec::new();
    for seed in 0..20u64 {
        e.reset(seed);
        let (bx, tg) = (pos(&e, "Box"), pos(&e, "Target"));
        let rb = xy(bx, [0.0; 3]);
        let rt = xy(tg, [0.0; 3]);
        assert!(rb >= r_min - 1e-12 && rb <= r_max + 1e-12, "box radius {rb}");
        assert!(rt >= t_rmin - 1e-12 && rt <= t_rmax + 1e-12, "target radius {rt}");
        let mut dphi = tg[1].atan2(tg[0]) - bx[1].atan2(bx[0]);
        dphi = (dphi + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        assert!(dphi.abs() <= std::f64::consts::TAU * t_max + 1e-9, "target bearing off by {dphi}");
        assert!((bx[2] - 0.75).abs() < 1e-12 && tg[2] == 0.0);
        assert_eq!(e.goals(), vec![tg]);
        seen.push((bx, tg));
    }
    // Same seed, same draw; different seeds, different draws.
    e.reset(7);
    assert_eq!((pos(&e, "Box"), pos(&e, "Target")), seen[7]);
    assert!(seen.iter().enumerate().all(|(i, a)| seen[i + 1..].iter().all(|b| a != b)));

    // Hands-up: the z target is uniform in its range on the vertical axis.
    let mut h = env("ant_reach_handsup_3");
    for seed in 0..10 {
        h.reset(seed);
        let z = pos(&h, "Z_Target");
        assert!(z[0] == 0.0 && z[1] == 0.0 && (0.5..=0.6).contains(&z[2]), "{z:?}");
    }
}

#[test]
fn reach_reward_and_success_on_hand_made_states() {
    let mut e = env("ant_reach_3");
    e.reset(0);
    let feet: Vec<String> = e.task().goals[0].targets.clone();
    assert_eq!(feet.len(), 3);
    // Not reached: the ball 5 m out; reward = -(nearest foot's planar distance).
    put_marker(&mut e, "Ball", [5.0, 1.0, 0.0]);
    let d = feet.iter().map(|f| xy(pos(&e, f), [5.0, 1.0, 0.0])).fold(f64::INFINITY, f64::min);
    assert!((e.reward() - (-d)).abs() < 1e-12);
    assert_eq!(e.distances(), vec![d]);
    assert!(!e.success());
    assert!((e.normalized_distance() - (d - 0.1) / (8.75 - 0.1)).abs() < 1e-12);
    // Reached: the ball under foot 1 (5 cm off in the plane).
    let f = pos(&e, &feet[1]);
    put_marker(&mut e, "Ball", [f[0] + 0.05, f[1], 0.0]);
    assert!(e.success());
    assert!((e.reward() + 0.05).abs() < 1e-9, "{}", e.reward());
}

#[test]
fn touch_reward_and_success_on_hand_made_states() {
    let mut e = env("claw_touch_3");
    e.reset(0);
    let root = e.task().root.clone();
    put_object(&mut e, "Ball", [3.0, -1.0, 0.25]);
    let d = xy(pos(&e, &root), pos(&e, "Ball"));
    assert!(!e.success());
    assert!((e.reward() + d).abs() < 1e-12);
    let r = pos(&e, &root);
    put_object(&mut e, "Ball", [r[0] + 0.3, r[1] - 0.2, 0.25]);
    assert!(e.success(), "{:?}", e.distances());
    // A step from there succeeds and terminates (the ball and root only fall in z).
    let s = e.step(&vec![0.0; e.action_dim()]).unwrap();
    assert!(s.success && s.terminated && !s.truncated);
    assert!(e.is_done());
    assert!(e.step(&vec![0.0; e.action_dim()]).unwrap_err().to_string().contains("reset"));
}

#[test]
fn push_reward_terms_and_bonus_on_hand_made_states() {
    let mut e = env("ant_push_3");
    e.reset(2);
    let root = e.task().root.clone();
    // Box 2 m from the target: no success; at rest the moving terms vanish.
    let t = pos(&e, "Target");
    put_object(&mut e, "Box", [t[0] - 2.0, t[1], 0.75]);
    let terms = e.reward_terms();
    let close = 0.005 / (1e-6 + xy(pos(&e, &root), pos(&e, "Box")));
    assert_eq!(terms.len(), 4);
    assert_eq!(terms[0], 0.0, "distance term has scale 0");
    assert!(terms[1].abs() < 1e-12 && terms[3].abs() < 1e-12, "{terms:?}");
    assert!((terms[2] - close).abs() < 1e-12);
    assert!(!e.success());
    // Box moving towards the target at 1 m/s: moving_to_target = 0.15 * v . unit(target - box).
    let j = e.model().joint_id("Box_root").unwrap();
    let dof = e.model().jnt_dofadr[j];
    e.data_mut().qvel[dof] = 1.0;
    e.sync();
    let (b, t) = (pos(&e, "Box"), pos(&e, "Target"));
    let dv = [t[0] - b[0], t[1] - b[1], t[2] - b[2]];
    let n = (dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]).sqrt() + 1e-6;
    assert!((e.reward_terms()[3] - 0.15 * dv[0] / n).abs() < 1e-9);
    e.data_mut().qvel[dof] = 0.0;
    // Box on the target: the step succeeds and carries the +20 bonus.
    put_object(&mut e, "Box", [t[0] + 0.4, t[1], 0.75]);
    assert!(e.success());
    let s = e.step(&vec![0.0; e.action_dim()]).unwrap();
    assert!(s.success && s.terminated);
    assert!((s.reward - (e.reward() + 20.0)).abs() < 1e-9, "{} vs {}", s.reward, e.reward());
}

#[test]
fn handsup_needs_every_goal_at_once() {
    let mut e = env("ant_reach_handsup_3");
    e.reset(4);
    let g = e.task().goals.clone();
    assert_eq!(g.len(), 2);
    let raised = g[1].targets[0].clone();
    let other = g[0].targets[0].clone();
    let f = pos(&e, &other);
    put_marker(&mut e, "Ball", [f[0], f[1] + 0.02, 0.0]);
    // Ball reached, z target far above the raised foot: no success.
    let zf = pos(&e, &raised)[2];
    put_marker(&mut e, "Z_Target", [0.0, 0.0, zf + 0.5]);
    assert!(!e.success());
    let d = e.distances();
    assert!((d[0] - 0.02).abs() < 1e-9 && (d[1] - 0.5).abs() < 1e-9, "{d:?}");
    // Reward = nearest term + height term.
    assert!((e.reward() - (-0.02 - 0.5)).abs() < 1e-9, "{}", e.reward());
    // Both within 0.1: success.
    put_marker(&mut e, "Z_Target", [0.0, 0.0, zf + 0.05]);
    assert!(e.success());
    let nd = (0.02 - 0.1) / (g[0].d_max - 0.1) + (0.05 - 0.1) / (g[1].d_max - 0.1);
    assert!((e.normalized_distance() - nd).abs() < 1e-9);
}

#[test]
fn bad_actions_are_errors_naming_the_env() {
    let mut e = env("worm_push_3");
    let n = e.action_dim();
    let err = e.step(&vec![0.0; n + 1]).unwrap_err().to_string();
    assert!(err.contains("worm_push_3") && err.contains("actuators"), "{err}");
    let mut a = vec![0.0; n];
    a[0] = f64::NAN;
    assert!(e.step(&a).unwrap_err().to_string().contains("action[0]"));
    assert!(e.step_rows(&[0.0; 2]).unwrap_err().to_string().contains("rows"));
    // Out-of-range actions are clipped to ctrlrange.
    e.step(&vec![50.0; n]).unwrap();
    for (i, r) in e.ctrl_range().iter().enumerate() {
        if let Some([_, hi]) = r {
            assert_eq!(e.data().ctrl[i], *hi);
        }
    }
}

#[test]
fn divergence_is_reported_and_ends_the_episode() {
    let mut e = env("ant_reach_2");
    e.data_mut().qvel[0] = 1e12;
    let s = e.step(&vec![0.0; e.action_dim()]).unwrap();
    let bad = s.instability.expect("reported");
    assert_eq!(bad.model, "ant_reach_2");
    assert!(["qpos", "qvel", "qacc"].contains(&bad.field.name()));
    assert!(bad.to_string().contains("ant_reach_2") && bad.to_string().contains("diverged"));
    assert!(s.truncated && !s.terminated && !s.success);
    assert!(e.step(&vec![0.0; e.action_dim()]).is_err(), "no silent stepping on");
    e.reset(0);
    assert!(e.step(&vec![0.0; e.action_dim()]).unwrap().instability.is_none());
}

#[test]
fn episodes_truncate_at_their_length() {
    let mut e = env("centipede_touch_3");
    e.set_episode_length(3);
    e.reset(5);
    let a = vec![0.0; e.action_dim()];
    let s1 = e.step(&a).unwrap();
    let s2 = e.step(&a).unwrap();
    assert!(!s1.truncated && !s2.truncated && !s1.terminated);
    let s3 = e.step(&a).unwrap();
    assert!(s3.truncated && !s3.terminated);
    assert_eq!(e.steps(), 3);
    let ret = s1.reward + s2.reward + s3.reward;
    assert!((e.episode_return() - ret).abs() < 1e-12);
    // Reset restores the start state exactly.
    let o = e.reset(5).to_vec();
    let mut f = env("centipede_touch_3");
    assert_eq!(f.reset(5), &o[..]);
}

#[test]
fn row_outputs_map_to_actions_through_the_mtg() {
    let e = env("claw_reach_2");
    let rows: Vec<f64> = (0..e.rows()).map(|r| r as f64).collect();
    let a = e.actions_from_rows(&rows).unwrap();
    assert_eq!(a.len(), e.action_dim());
    // claw_reach_2: rows 1..=8 carry the 8 actions, in order; the root and the ball carry none.
    assert_eq!(a, (1..=8).map(f64::from).collect::<Vec<_>>());
    assert_eq!(e.action_mask().iter().map(|&m| m as usize).sum::<usize>(), 8);
    assert_eq!(e.action_mask()[0], 0);
}

#[test]
fn every_observation_config_and_history() {
    let scene = compile_env("ant_reach_handsup_3").unwrap();
    let mtg = mxt_compiler::mtg::build_mtg(&scene).unwrap();
    assert_eq!(mtg.layouts.len(), 18);
    for layout in &mtg.layouts {
        for history in [1, 2] {
            let cfg = EnvConfig { obs: layout.config.clone(), history, frame_skip: 2 };
            let mut e = Env::new(&scene, &cfg).unwrap();
            assert_eq!(e.frame_skip(), 2);
            assert_eq!(e.reset(8).len(), layout.obs_size * history, "{}", layout.config);
            e.step(&vec![0.5; e.action_dim()]).unwrap();
            assert!(e.obs().iter().all(|x| x.is_finite()), "{}", layout.config);
            assert_eq!(e.row_width(), layout.width * history);
        }
    }
    let bad = EnvConfig { obs: "mtg_v3".into(), ..EnvConfig::default() };
    assert!(Env::new(&scene, &bad).unwrap_err().to_string().contains("unknown observation config"));
    let none = EnvConfig { history: 0, ..EnvConfig::default() };
    assert!(Env::new(&scene, &none).unwrap_err().to_string().contains("history"));
}
