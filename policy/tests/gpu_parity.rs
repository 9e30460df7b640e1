//! The wgpu backend against ndarray on the same weights: forward outputs,
//! BC loss and every parameter's gradient for each model kind, and a few
//! Adam steps of the trainer. Needs the `gpu` feature and a Vulkan device
//! (on CI: Mesa's lavapipe, a CPU Vulkan driver), so sizes are small.

#![cfg(feature = "gpu")]

use mxt_policy::backend::{gpu_device, run_data};
use mxt_policy::batch::HostBatch;
use mxt_policy::checkpoint::export_params;
use mxt_policy::dataset::Dataset;
use mxt_policy::model::ModelConfig;
use mxt_policy::parity::{forward_backward, Diff, Parity, DEFAULT_TOLERANCE};
use mxt_policy::train::{RunSpec, SizeOverrides, TrainOptions, Trainer};
use mxt_policy::{Cpu, CpuTrain, GpuTrain};

fn small(model: &str) -> (ModelConfig, Dataset) {
    let spec = RunSpec {
        data: "synthetic".into(),
        model: model.into(),
        obs_config: None,
        sizes: SizeOverrides {
            hidden: Some(64),
            layers: Some(2),
            d_model: Some(32),
            ffn: Some(64),
            heads: Some(2),
            token_dim: Some(8),
            ..Default::default()
        },
        train_per_env: 4,
        held_out_per_env: 0,
        data_seed: 7,
        init: None,
    };
    run_data(&spec).unwrap()
}

#[test]
fn forward_and_backward_match_ndarray() {
    let (device, label) = gpu_device().unwrap();
    println!("wgpu device: {label}");
    for model in ["mlp", "gnn", "transformer-v1", "transformer-v2", "transformer-v2-h3", "token-v2-c-ln", "token-v2-d", "token-v2-da"] {
        let (config, data) = small(model);
        let idx: Vec<usize> = (0..data.samples.len()).collect();
        let batch = HostBatch::collate(&data, &idx, config.max_rows).unwrap();
        let params = export_params(&config.init::<Cpu>(3, &Default::default()).unwrap());
        let reference = forward_backward::<CpuTrain>(&config, &params, &batch, &Default::default()).unwrap();
        let candidate = forward_backward::<GpuTrain>(&config, &params, &batch, &device).unwrap();
        let p = Parity::compare(&candidate, &reference, DEFAULT_TOLERANCE).unwrap();
        let (worst, _, rel) = p.worst_grad(p.grad_floor);
        println!("{model}: outputs rel {:.2e}, loss rel {:.2e}, worst gradient {worst} rel {rel:.2e}", p.outputs.rel, p.loss.rel);
        assert!(reference.loss.is_finite() && reference.loss > 0.0, "{model}: loss {}", reference.loss);
        // Gradients that are all zero would compare equal without testing anything.
        let reached = reference.grads.iter().filter(|g| g.iter().any(|&x| x != 0.0)).count();
        assert!(reached * 2 > reference.grads.len(), "{model}: {reached} of {} gradients non-zero", reference.grads.len());
        assert!(p.passes(), "{model}: {p:?}");
    }
}

#[test]
fn adam_steps_match_ndarray() {
    let (device, _) = gpu_device().unwrap();
    let (config, data) = small("transformer-v2");
    let options = TrainOptions { batch_size: 16, seed: 1, ..Default::default() };
    let mut cpu = Trainer::<CpuTrain>::new(config.clone(), options.clone(), &Default::default()).unwrap();
    let mut gpu = Trainer::<GpuTrain>::new(config, options, &device).unwrap();
    for step in 0..3 {
        let (a, b) = (cpu.train_step(&data).unwrap(), gpu.train_step(&data).unwrap());
        assert!((a.loss - b.loss).abs() <= DEFAULT_TOLERANCE * a.loss.abs(), "step {step}: loss {} on ndarray, {} on wgpu", a.loss, b.loss);
        assert!(
            (a.grad_norm - b.grad_norm).abs() <= DEFAULT_TOLERANCE * a.grad_norm,
            "step {step}: grad norm {} vs {}",
            a.grad_norm,
            b.grad_norm
        );
    }
    // Adam's first steps move each weight by about lr whatever its gradient's
    // size, so a gradient near zero whose sign differs between backends moves
    // that weight in opposite directions: a few such weights are expected; a
    // wrong update on one backend moves most of them.
    let lr = 3e-4;
    let (pc, pg) = (cpu.checkpoint(None).params, gpu.checkpoint(None).params);
    let (mut apart, mut total) = (0usize, 0usize);
    for (i, (a, b)) in pg.iter().zip(&pc).enumerate() {
        let d = Diff::of(a, b).unwrap();
        assert!(d.max_abs <= 2.0 * 3.0 * lr + 1e-6, "parameter {i}: {d:?}");
        apart += a.iter().zip(b).filter(|(x, y)| (*x - *y).abs() > 0.1 * lr as f32).count();
        total += a.len();
    }
    assert!(apart * 1000 <= total, "{apart} of {total} weights differ by more than lr/10 after 3 steps");
}
