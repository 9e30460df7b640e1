//! Behaviour cloning on the synthetic dataset: every model fits it, masks
//! isolate padded rows, checkpoints resume bit for bit, inference maps rows
//! to actions. Model widths, layer counts and step counts are reduced from
//! the paper's so that the whole file runs in about a minute on two CPU
//! cores in a debug build; `paper_size_models_construct_and_run_forward`
//! covers the paper-size configs.

use burn::module::AutodiffModule;
use mxt_compiler::compose::compile_env;
use mxt_compiler::mtg::build_mtg;
use mxt_policy::batch::HostBatch;
use mxt_policy::checkpoint::{export_params, Checkpoint};
use mxt_policy::dataset::Dataset;
use mxt_policy::infer::Inference;
use mxt_policy::model::{Head, ModelConfig, ModelKind, PRESETS};
use mxt_policy::optim::Clip;
use mxt_policy::synthetic::{synthetic, StateSampler, SyntheticSpec, DEFAULT_ENVS};
use mxt_policy::train::{run, Evaluation, RunSpec, SizeOverrides, TrainOptions, Trainer};
use mxt_policy::{Cpu, CpuTrain};

fn data(model: &str, per_env: usize, held_out: usize) -> (Dataset, Dataset) {
    let (config, history) = ModelConfig::preset_data(model).unwrap();
    synthetic(&SyntheticSpec {
        envs: DEFAULT_ENVS.iter().map(|s| s.to_string()).collect(),
        config: config.into(),
        history,
        train_per_env: per_env,
        held_out_per_env: held_out,
        seed: 11,
    })
    .unwrap()
}

/// Small sizes: `d` for the transformers' d_model (ffn 2d), `hidden` for MLP/GNN.
fn small(model: &str, train: &Dataset, d: usize, hidden: usize, layers: usize, token_dim: usize) -> ModelConfig {
    let sizes = SizeOverrides {
        hidden: Some(hidden),
        layers: Some(layers),
        d_model: Some(d),
        ffn: Some(2 * d),
        heads: Some(2),
        token_dim: Some(token_dim),
        ..Default::default()
    };
    sizes.apply(ModelConfig::preset(model, train.feature_width(), train.max_rows()).unwrap())
}

struct Fit {
    initial: Evaluation,
    last: Evaluation,
    samples_per_s: f64,
}

fn fit(config: ModelConfig, train: &Dataset, held_out: &Dataset, lr: f64, batch: usize, steps: u64) -> Fit {
    let mut options = TrainOptions { steps, batch_size: batch, seed: 5, ..Default::default() };
    options.adam.lr = lr;
    let dev = Default::default();
    let mut t = Trainer::<CpuTrain>::new(config, options, &dev).unwrap();
    let initial = t.evaluate(held_out).unwrap();
    let t0 = std::time::Instant::now();
    for _ in 0..steps {
        t.train_step(train).unwrap();
    }
    let samples_per_s = (steps as usize * batch) as f64 / t0.elapsed().as_secs_f64();
    let last = t.evaluate(held_out).unwrap();
    println!(
        "{}: held-out R2 {:.4} (from {:.4}), loss {:.5}, {} rows, {:.0} train samples/s",
        t.config.name, last.r2, initial.r2, last.loss, last.rows, samples_per_s
    );
    Fit { initial, last, samples_per_s }
}

fn assert_fits(f: &Fit, min_r2: f64) {
    assert!(f.last.r2 > min_r2, "held-out R2 {} <= {min_r2} (initial {})", f.last.r2, f.initial.r2);
    assert!(f.last.loss < f.initial.loss);
    assert!(f.samples_per_s > 0.0);
}

#[test]
fn mlp_fits_synthetic_dataset() {
    let (train, held) = data("mlp", 1500, 100);
    let f = fit(small("mlp", &train, 32, 128, 2, 16), &train, &held, 1e-3, 64, 1500);
    assert_fits(&f, 0.95);
}

#[test]
fn gnn_fits_synthetic_dataset() {
    let (train, held) = data("gnn", 1500, 100);
    let f = fit(small("gnn", &train, 32, 64, 3, 16), &train, &held, 3e-3, 32, 500);
    assert_fits(&f, 0.95);
}

#[test]
fn transformer_v1_fits_synthetic_dataset() {
    let (train, held) = data("transformer-v1", 1500, 100);
    let f = fit(small("transformer-v1", &train, 32, 0, 1, 16), &train, &held, 1e-2, 32, 200);
    assert_fits(&f, 0.95);
}

#[test]
fn transformer_v2_fits_synthetic_dataset() {
    let (train, held) = data("transformer-v2", 1500, 100);
    let f = fit(small("transformer-v2", &train, 32, 0, 1, 16), &train, &held, 1e-2, 32, 200);
    assert_fits(&f, 0.95);
}

#[test]
fn transformer_v2_history_fits_synthetic_dataset() {
    let (train, held) = data("transformer-v2-h3", 1500, 100);
    assert_eq!(train.history, 3);
    assert_eq!(train.feature_width(), 3 * 32);
    let f = fit(small("transformer-v2-h3", &train, 32, 0, 1, 16), &train, &held, 1e-2, 32, 200);
    assert_fits(&f, 0.95);
}

#[test]
fn tokenized_v2_continuous_fits_synthetic_dataset() {
    let (train, held) = data("token-v2-c-ln", 1500, 100);
    let f = fit(small("token-v2-c-ln", &train, 32, 0, 1, 16), &train, &held, 5e-3, 32, 400);
    assert_fits(&f, 0.95);
}

#[test]
fn tokenized_v2_binned_heads_learn() {
    // The discrete and bin-average heads learn more slowly (1024-way outputs);
    // a short run must still reach a clearly positive R2.
    for model in ["token-v2-d", "token-v2-da"] {
        let (train, held) = data(model, 500, 50);
        let config = small(model, &train, 32, 0, 1, 16);
        assert_eq!(config.outputs(), 1024);
        let f = fit(config, &train, &held, 5e-3, 32, 150);
        assert!(f.last.r2 > 0.4 && f.last.loss < f.initial.loss, "{model}: R2 {} from {}", f.last.r2, f.initial.r2);
    }
}

#[test]
fn paper_size_models_construct_and_run_forward() {
    let dev = Default::default();
    for (name, _) in PRESETS {
        let (train, _) = data(name, 2, 0);
        let config = ModelConfig::preset(name, train.feature_width(), train.max_rows()).unwrap();
        match config.kind {
            ModelKind::Mlp => assert_eq!((config.hidden, config.layers), (1024, 2)),
            ModelKind::Gnn => assert_eq!((config.hidden, config.layers), (256, 3)),
            _ => assert_eq!((config.d_model, config.ffn, config.heads, config.layers), (256, 512, 2, 3)),
        }
        let model = config.init::<Cpu>(0, &dev).unwrap();
        let hb = HostBatch::collate(&train, &(0..train.samples.len()).collect::<Vec<_>>(), config.max_rows).unwrap();
        let (out, attention) = model.forward_with_attention(&hb.to_device::<Cpu>(&dev));
        assert_eq!(out.dims(), [hb.batch, config.max_rows, config.outputs()]);
        let acts = config.head.actions(out).into_data().to_vec::<f32>().unwrap();
        assert!(acts.iter().all(|a| a.is_finite() && a.abs() <= 1.0), "{name}");
        let layers = if matches!(config.kind, ModelKind::Transformer | ModelKind::Tokenized) { 3 } else { 0 };
        assert_eq!(attention.len(), layers, "{name}");
    }
}

#[test]
fn padded_rows_do_not_change_real_rows() {
    let dev = Default::default();
    for model in ["mlp", "gnn", "transformer-v2", "token-v2-c", "token-v2-da"] {
        let (train, _) = data(model, 3, 0);
        let config = small(model, &train, 32, 64, 2, 8);
        let policy = config.init::<Cpu>(3, &dev).unwrap();
        // The smallest environment, padded with zeros, then with garbage in its padding.
        let i = (0..train.samples.len()).min_by_key(|&i| train.envs[train.samples[i].env].rows()).unwrap();
        let n = train.envs[train.samples[i].env].rows();
        assert!(n < config.max_rows);
        let clean = HostBatch::collate(&train, &[i], config.max_rows).unwrap();
        let mut dirty = clean.clone();
        let f = dirty.width;
        for (k, x) in dirty.obs[n * f..].iter_mut().enumerate() {
            *x = 100.0 * ((k as f32) * 0.37).sin();
        }
        let run = |hb: &HostBatch| config.head.actions(policy.forward(&hb.to_device::<Cpu>(&dev))).into_data().to_vec::<f32>().unwrap();
        let (a, b) = (run(&clean), run(&dirty));
        assert_eq!(a[..n], b[..n], "{model}: garbage in padded rows changed real rows");
        if config.kind != ModelKind::Mlp {
            // Fewer padded rows (the transformers slice their position embedding) give the same real rows.
            let tight = HostBatch::collate(&train, &[i], n).unwrap();
            let c = run(&tight);
            for r in 0..n {
                assert!((a[r] - c[r]).abs() < 1e-5, "{model}: row {r}: {} vs {}", a[r], c[r]);
            }
        }
    }
}

#[test]
fn checkpoint_resume_is_bit_identical() {
    let (train, _) = data("transformer-v2", 50, 0);
    let dev = Default::default();
    for (model, clip) in [("transformer-v2", Clip::Value(0.1)), ("token-v2-d-ln", Clip::GlobalNorm(1.0)), ("gnn", Clip::None)] {
        let (train, config) = if model == "gnn" {
            let (g, _) = data("gnn", 50, 0);
            let c = small("gnn", &g, 16, 32, 2, 8);
            (g, c)
        } else {
            let c = small(model, &train, 16, 0, 2, 8);
            (train.clone(), c)
        };
        let mut options = TrainOptions { steps: 8, batch_size: 8, seed: 2, ..Default::default() };
        options.adam.clip = clip;
        let mut straight = Trainer::<CpuTrain>::new(config.clone(), options.clone(), &dev).unwrap();
        for _ in 0..8 {
            straight.train_step(&train).unwrap();
        }
        let mut first = Trainer::<CpuTrain>::new(config.clone(), options.clone(), &dev).unwrap();
        for _ in 0..3 {
            first.train_step(&train).unwrap();
        }
        let path = std::env::temp_dir().join(format!("mxt-policy-resume-{model}-{}.mxtckpt", std::process::id()));
        first.checkpoint(None).save(&path).unwrap();
        drop(first);
        let ck = Checkpoint::load(&path).unwrap();
        let mut resumed = Trainer::<CpuTrain>::from_checkpoint(&ck, &dev, "test").unwrap();
        assert_eq!(resumed.step, 3);
        for _ in 0..5 {
            resumed.train_step(&train).unwrap();
        }
        let a = export_params(&straight.model.valid());
        let b = export_params(&resumed.model.valid());
        let bits = |v: &Vec<Vec<f32>>| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<u32>>();
        assert_eq!(bits(&a), bits(&b), "{model}: resumed parameters differ");
        assert_eq!(straight.checkpoint(None), resumed.checkpoint(None), "{model}: optimizer or RNG state differs");
        let _ = std::fs::remove_file(&path);
    }
}

#[test]
fn train_bc_run_writes_outputs_and_resumes() {
    let dir = std::env::temp_dir().join(format!("mxt-policy-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let spec = RunSpec {
        data: "synthetic:ant_reach_4,worm_touch_4".into(),
        model: "transformer-v2".into(),
        obs_config: None,
        sizes: SizeOverrides { d_model: Some(16), ffn: Some(32), layers: Some(1), ..Default::default() },
        train_per_env: 40,
        held_out_per_env: 10,
        data_seed: 4,
        init: None,
    };
    let options = TrainOptions { steps: 4, batch_size: 8, eval_every: 2, checkpoint_every: 2, ..Default::default() };
    let dev = Default::default();
    let first = run::<CpuTrain>(&spec, &options, &dir, false, false, &dev).unwrap();
    assert_eq!(first.steps, 4);
    for f in ["checkpoint.mxtckpt", "policy.mxtckpt", "metrics.csv", "loss.png", "summary.json"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert!(csv.starts_with("step,loss,grad_norm,samples_per_s,held_out_loss,held_out_r2\n"));
    assert_eq!(csv.lines().count(), 1 + 4);
    let png = std::fs::read(dir.join("loss.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    // Resume to 8 steps; a straight 8-step run in another directory ends in the same state.
    let more = TrainOptions { steps: 8, ..options.clone() };
    let resumed = run::<CpuTrain>(&spec, &more, &dir, true, false, &dev).unwrap();
    assert_eq!(resumed.steps, 8);
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let steps: Vec<u64> = csv.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(steps, (1..=8).collect::<Vec<_>>());
    let dir2 = dir.with_extension("straight");
    let _ = std::fs::remove_dir_all(&dir2);
    run::<CpuTrain>(&spec, &more, &dir2, false, false, &dev).unwrap();
    let a = Checkpoint::load(&dir.join("checkpoint.mxtckpt")).unwrap();
    let b = Checkpoint::load(&dir2.join("checkpoint.mxtckpt")).unwrap();
    assert_eq!(a.params, b.params);
    assert_eq!(a.adam, b.adam);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&dir2);
}

#[test]
fn inference_maps_rows_to_actions_and_exports_attention() {
    let (train, _) = data("transformer-v2", 2, 0);
    let dev = Default::default();
    let config = small("transformer-v2", &train, 16, 0, 2, 8);
    let policy = config.init::<Cpu>(1, &dev).unwrap();
    let inf = Inference::new(policy, config.clone(), &dev);
    // Observations straight from Mtg::observe on simulator states of two environments.
    let mut items = Vec::new();
    let mut graphs = Vec::new();
    for name in ["claw_reach_handsup_3", "ant_push_3"] {
        let scene = compile_env(name).unwrap();
        let mtg = build_mtg(&scene).unwrap();
        let frame = StateSampler::new(&scene).unwrap().sample(&mut mxt_policy::rng::Rng::new(1), 1).remove(0);
        let obs: Vec<f32> = mtg.observe(&config.obs_config, &frame.state()).unwrap().iter().map(|&x| x as f32).collect();
        graphs.push((inf.graph(&mtg).unwrap(), mtg.action_dim));
        items.push(obs);
    }
    let pairs: Vec<_> = graphs.iter().zip(&items).map(|((g, _), o)| (g, o.as_slice())).collect();
    let actions = inf.act(&pairs).unwrap();
    // Per environment, one action per actuator, equal to that actuator's row output.
    let hb = HostBatch::from_observations(&[pairs[0].0, pairs[1].0], &[pairs[0].1, pairs[1].1], config.width, config.max_rows).unwrap();
    let rows = config.head.actions(inf.model.forward(&hb.to_device::<Cpu>(&dev))).into_data().to_vec::<f32>().unwrap();
    for (i, ((g, nu), a)) in graphs.iter().zip(&actions).enumerate() {
        assert_eq!(a.len(), *nu);
        for (k, &r) in g.action_rows.iter().enumerate() {
            assert_eq!(a[k], rows[i * config.max_rows + r]);
        }
    }
    let maps = inf.attention(&pairs).unwrap();
    assert_eq!(maps.len(), 2);
    for (m, (g, _)) in maps.iter().zip(&graphs) {
        assert_eq!(m.rows, g.rows());
        assert_eq!(m.weights.len(), 2);
        for layer in &m.weights {
            assert_eq!(layer.len(), 2);
            for head in layer {
                // Each real query's weights over real keys sum to 1: padding gets none.
                for q in 0..m.rows {
                    let s: f32 = head[q * m.rows..(q + 1) * m.rows].iter().sum();
                    assert!((s - 1.0).abs() < 1e-5, "row sum {s}");
                }
            }
        }
    }
    // A checkpoint round trip gives the same actions.
    let path = std::env::temp_dir().join(format!("mxt-policy-infer-{}.mxtckpt", std::process::id()));
    let t = Trainer::<CpuTrain>::new(config.clone(), TrainOptions::default(), &dev).unwrap();
    t.checkpoint(None).save(&path).unwrap();
    let loaded = Inference::<Cpu>::load(&path, &dev).unwrap();
    let direct = Inference::new(t.model.valid(), config.clone(), &dev);
    assert_eq!(loaded.act(&pairs).unwrap(), direct.act(&pairs).unwrap());
    let _ = std::fs::remove_file(&path);
    assert_eq!(config.head, Head::Continuous);
}

/// `RunSpec::init` (fine-tuning) starts from the checkpoint's weights with a
/// fresh optimizer, refuses another model or a resize, and names the
/// environment whose rows do not fit; `max_rows` sizes a model beyond its data.
#[test]
fn fine_tuning_starts_from_a_checkpoint_and_max_rows_sizes_the_model() {
    let dir = std::env::temp_dir().join(format!("mxt-policy-init-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let base = RunSpec {
        data: "synthetic:ant_reach_4,worm_touch_4".into(),
        model: "transformer-v2".into(),
        obs_config: None,
        sizes: SizeOverrides { d_model: Some(16), ffn: Some(32), layers: Some(1), max_rows: Some(40), ..Default::default() },
        train_per_env: 30,
        held_out_per_env: 10,
        data_seed: 4,
        init: None,
    };
    let options = TrainOptions { steps: 6, batch_size: 8, eval_every: 0, checkpoint_every: 0, ..Default::default() };
    let dev = Default::default();
    let pre = dir.join("pre");
    run::<CpuTrain>(&base, &options, &pre, false, false, &dev).unwrap();
    let pre_ck = Checkpoint::load(&pre.join("checkpoint.mxtckpt")).unwrap();
    assert_eq!(pre_ck.header.model.max_rows, 40, "max_rows did not size the model");

    // Fine-tuning on other environments (claw_reach_4 has more rows than ant_reach_4, fewer than 40).
    // From the inference-only file: the same model and weights, no optimizer state.
    let ck_path = pre.join("policy.mxtckpt").display().to_string();
    let inference_only = Checkpoint::load(&pre.join("policy.mxtckpt")).unwrap();
    assert_eq!((&inference_only.header.model, &inference_only.params), (&pre_ck.header.model, &pre_ck.params));
    assert!(inference_only.adam.is_none() && inference_only.header.adam_t.is_none());
    let tune =
        RunSpec { data: "synthetic:claw_reach_4".into(), sizes: SizeOverrides::default(), init: Some(ck_path.clone()), ..base.clone() };
    let t = Trainer::<CpuTrain>::fine_tune(&inference_only, options.clone(), &dev, &ck_path).unwrap();
    assert_eq!(t.step, 0);
    assert_eq!(export_params(&t.model.valid()), pre_ck.params, "fine-tuning does not start from the checkpoint's weights");
    let tuned = run::<CpuTrain>(&tune, &TrainOptions { steps: 3, ..options.clone() }, &dir.join("tune"), false, false, &dev).unwrap();
    assert_eq!(tuned.steps, 3);
    let tuned_ck = Checkpoint::load(&dir.join("tune/checkpoint.mxtckpt")).unwrap();
    assert_eq!(tuned_ck.header.model, pre_ck.header.model);
    assert_ne!(tuned_ck.params, pre_ck.params, "fine-tuning did not train");
    assert_eq!(tuned_ck.header.adam_t, Some(3), "the optimizer did not start afresh");

    // Refusals: another preset, a resize, rows beyond the checkpoint's.
    let err = |spec: &RunSpec| run::<CpuTrain>(spec, &options, &dir.join("bad"), false, false, &dev).unwrap_err().to_string();
    let e = err(&RunSpec { model: "transformer-v1".into(), ..tune.clone() });
    assert!(e.contains("transformer-v2") && e.contains("transformer-v1"), "{e}");
    let e = err(&RunSpec { sizes: SizeOverrides { d_model: Some(32), ..Default::default() }, ..tune.clone() });
    assert!(e.contains("size overrides"), "{e}");
    let small =
        RunSpec { sizes: SizeOverrides { max_rows: None, ..base.sizes.clone() }, data: "synthetic:ant_reach_4".into(), ..base.clone() };
    run::<CpuTrain>(&small, &options, &dir.join("small"), false, false, &dev).unwrap();
    let small_ck = dir.join("small/checkpoint.mxtckpt").display().to_string();
    let e = err(&RunSpec {
        data: "synthetic:centipede_touch_7".into(),
        init: Some(small_ck),
        sizes: SizeOverrides::default(),
        ..small.clone()
    });
    assert!(e.contains("centipede_touch_7") && e.contains("rows"), "{e}");
    let e = err(&RunSpec {
        data: "synthetic:centipede_touch_7".into(),
        sizes: SizeOverrides { max_rows: Some(3), ..Default::default() },
        ..base.clone()
    });
    assert!(e.contains("max_rows 3"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without position embedding (the paper's "w/o PE") the transformers have
/// no position table and still train; the switch is stored in checkpoints,
/// and headers written before it existed read as "with".
#[test]
fn transformers_train_without_position_embedding() {
    let (train, held_out) = data("transformer-v2", 4, 2);
    let with = small("transformer-v2", &train, 16, 0, 1, 8);
    let without = ModelConfig { position_embedding: false, ..with.clone() };
    let dev = Default::default();
    let count = |c: &ModelConfig| export_params(&c.init::<Cpu>(0, &dev).unwrap()).iter().map(Vec::len).sum::<usize>();
    assert_eq!(count(&with) - count(&without), with.max_rows * with.d_model);
    let f = fit(without.clone(), &train, &held_out, 1e-3, 16, 20);
    assert!(f.last.loss < f.initial.loss, "no learning without position embedding: {} -> {}", f.initial.loss, f.last.loss);
    let path = std::env::temp_dir().join(format!("mxt-policy-nope-{}.mxtckpt", std::process::id()));
    for name in ["transformer-v2", "token-v2-c"] {
        let (train, _) = data(name, 1, 0);
        let c = ModelConfig { position_embedding: false, ..small(name, &train, 16, 0, 1, 8) };
        let t = Trainer::<CpuTrain>::new(c.clone(), TrainOptions::default(), &dev).unwrap();
        t.checkpoint(None).save(&path).unwrap();
        let back = Checkpoint::load(&path).unwrap();
        assert!(!back.header.model.position_embedding, "{name}: the switch is not stored");
        back.model::<Cpu>(&dev, "nope").unwrap();
    }
    let _ = std::fs::remove_file(&path);
    // A header written before the switch existed reads as "with position embedding".
    let mut json = serde_json::to_value(&with).unwrap();
    json.as_object_mut().unwrap().remove("position_embedding");
    let old: ModelConfig = serde_json::from_value(json).unwrap();
    assert!(old.position_embedding);
}
