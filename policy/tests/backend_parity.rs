//! The parity machinery of `mxt policy-parity` on the CPU alone: the same
//! weights imported twice give identical outputs and gradients, and a
//! perturbed weight is caught. (burn 0.21 makes the float type a per-device
//! setting, so an f64 ndarray run cannot sit beside an f32 one in a process.)
//! The wgpu comparison is tests/gpu_parity.rs.

use mxt_policy::backend::run_data;
use mxt_policy::batch::HostBatch;
use mxt_policy::checkpoint::export_params;
use mxt_policy::parity::{forward_backward, Parity, DEFAULT_TOLERANCE};
use mxt_policy::train::{RunSpec, SizeOverrides};
use mxt_policy::{Cpu, CpuTrain};

#[test]
fn same_weights_agree_and_a_perturbed_weight_does_not() {
    for model in ["gnn", "transformer-v2", "token-v2-da"] {
        let spec = RunSpec {
            data: "synthetic".into(),
            model: model.into(),
            obs_config: None,
            sizes: SizeOverrides {
                hidden: Some(32),
                layers: Some(2),
                d_model: Some(16),
                ffn: Some(32),
                heads: Some(2),
                token_dim: Some(8),
                ..Default::default()
            },
            train_per_env: 3,
            held_out_per_env: 0,
            data_seed: 2,
            init: None,
        };
        let (config, data) = run_data(&spec).unwrap();
        let idx: Vec<usize> = (0..data.samples.len()).collect();
        let batch = HostBatch::collate(&data, &idx, config.max_rows).unwrap();
        let params = export_params(&config.init::<Cpu>(4, &Default::default()).unwrap());
        let dev = Default::default();
        let f32_run = forward_backward::<CpuTrain>(&config, &params, &batch, &dev).unwrap();
        let again = forward_backward::<CpuTrain>(&config, &params, &batch, &dev).unwrap();
        assert_eq!(f32_run.outputs.len(), batch.batch * batch.rows * config.outputs());
        let p = Parity::compare(&f32_run, &again, DEFAULT_TOLERANCE).unwrap();
        assert!(p.passes(), "{model}: {p:?}");
        assert!(p.outputs.max_abs == 0.0 && p.grads.iter().all(|d| d.max_abs == 0.0), "{model}: a rerun differs: {p:?}");
        assert!(p.grads.iter().any(|d| d.scale > 0.0), "{model}: every gradient is zero, so nothing was compared");

        // One weight of the first layer moved by 5%: outputs and gradients must notice.
        let mut moved = params.clone();
        let w = moved.iter_mut().find(|v| v.len() > 1).unwrap();
        let k = w.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).unwrap().0;
        w[k] *= 1.05;
        let off = forward_backward::<CpuTrain>(&config, &moved, &batch, &dev).unwrap();
        let q = Parity::compare(&off, &again, DEFAULT_TOLERANCE).unwrap();
        assert!(!q.passes(), "{model}: a 5% weight change passed: {q:?}");
    }
}
