//! Environment observations are what the policy crate consumes: for a sample
//! of catalogue environments (every morphology and task family, procedural
//! and unimal) and observation configs, `EnvGraph` agrees with the
//! environment's rows, widths and action rows, and `HostBatch::from_observations`
//! takes the observation. (Every catalogue environment is stepped in
//! `sim/tests/env_catalogue.rs`.)

use std::collections::BTreeMap;
use std::path::PathBuf;

use mxt_compiler::catalogue::Catalogue;
use mxt_env::{Env, EnvConfig};
use mxt_policy::batch::HostBatch;
use mxt_policy::graph::EnvGraph;
use mxt_policy::infer::stack_history;

#[test]
fn env_observations_feed_the_policy_batching() {
    let catalogue = Catalogue::load().unwrap();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/unimals");
    let mut pick: BTreeMap<(String, String), String> = BTreeMap::new();
    for e in catalogue.entries() {
        pick.entry((e.spec.morphology.kind().to_string(), e.spec.task.clone())).or_insert_with(|| e.name().to_string());
    }
    let configs = ["mtg_v2_base_m", "mtg_v1_base_jv_rp_rr_m", "amorpheus"];
    for (k, name) in pick.values().enumerate() {
        let scene = mxt_unimal::EnvResolver::new(catalogue.clone(), Ok(dir.clone())).scene(name).unwrap();
        let cfg = EnvConfig { obs: configs[k % 3].to_string(), history: 1 + k % 3, frame_skip: 0 };
        let mut env = Env::new(&scene, &cfg).unwrap();
        env.reset(k as u64);
        let first: Vec<f64> = env.obs().to_vec();
        env.step(&vec![0.1; env.action_dim()]).unwrap();
        let g = EnvGraph::new(env.mtg(), &cfg.obs).unwrap();
        assert_eq!((g.rows(), g.width, &g.action_rows[..]), (env.rows(), env.width(), env.action_rows()), "{name}");
        let mut obs = Vec::new();
        env.obs_f32_into(&mut obs);
        let hb = HostBatch::from_observations(&[&g], &[&obs], env.row_width(), env.rows() + 1).unwrap();
        assert_eq!(hb.real_rows, vec![env.rows()], "{name}");
        // The history layout is stack_history's: newest frame first in each row.
        if cfg.history >= 2 {
            let (w, h) = (env.width(), cfg.history);
            let frame = |o: &[f64], slot: usize| -> Vec<f64> {
                (0..env.rows()).flat_map(|r| o[r * w * h + slot * w..r * w * h + (slot + 1) * w].to_vec()).collect()
            };
            let (now, before) = (frame(env.obs(), 0), frame(&first, 0));
            let mut frames: Vec<&[f64]> = vec![&now, &before];
            frames.extend(std::iter::repeat_n(before.as_slice(), h - 2));
            let stacked = stack_history(&frames, env.rows(), w).unwrap();
            assert_eq!(stacked, obs, "{name}");
        }
    }
}
