//! Behaviour cloning (facts section 9.2): batches drawn uniformly with
//! replacement, Adam with clipping, the masked BC loss of [`Head::loss`],
//! held-out evaluation (loss and R^2 of actions on actuated rows),
//! resumable checkpoints, metrics CSV, loss-curve PNG and a progress bar.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::AutodiffModule;
use burn::tensor::backend::{AutodiffBackend, Backend};
use burn::tensor::ElementConversion;
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::batch::HostBatch;
use crate::checkpoint::{export_params, Checkpoint, Header, CHECKPOINT_FORMAT};
use crate::dataset::{DataSource, Dataset};
use crate::model::{ModelConfig, Policy};
use crate::optim::{Adam, AdamConfig};
use crate::plot::{smooth, window_for, write_line_chart, LineChart, Series, Style, TAB_BLUE, TAB_ORANGE};
use crate::rng::Rng;

/// Optimisation settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// Total gradient steps (a resumed run trains up to this count).
    pub steps: u64,
    /// Samples per step (the paper's 256).
    pub batch_size: usize,
    pub adam: AdamConfig,
    /// Seed of the model weights and of the batch stream.
    pub seed: u64,
    /// Held-out evaluation every this many steps (0: only at the end).
    pub eval_every: u64,
    /// Checkpoint, metrics and plot every this many steps (0: only at the end).
    pub checkpoint_every: u64,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions { steps: 100_000, batch_size: 256, adam: AdamConfig::default(), seed: 0, eval_every: 10_000, checkpoint_every: 10_000 }
    }
}

/// Loss and R^2 of a model on a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// The BC loss over the whole set.
    pub loss: f64,
    /// `1 - SS_res / SS_tot` of the actions over actuated rows.
    pub r2: f64,
    /// Actuated rows evaluated.
    pub rows: usize,
}

/// A model with its optimizer state and batch stream.
pub struct Trainer<B: AutodiffBackend> {
    pub model: Policy<B>,
    pub config: ModelConfig,
    pub options: TrainOptions,
    pub step: u64,
    /// The batch sampler's generator (checkpointed).
    pub rng: Rng,
    adam: Adam<B::InnerBackend>,
    device: B::Device,
}

/// The trainer's part of a checkpoint header.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct TrainingState {
    step: u64,
    rng: Rng,
    options: TrainOptions,
    /// What built the data (the run's [`RunSpec`]), to rebuild it on resume.
    run: Option<RunSpec>,
}

/// One training step's numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepRecord {
    pub step: u64,
    pub loss: f64,
    pub grad_norm: f64,
}

fn check_data(config: &ModelConfig, data: &Dataset) -> Result<()> {
    let ctx = || format!("model '{}' on dataset {}", config.name, data.config());
    if data.feature_width() != config.width || data.config() != config.obs_config {
        return Err(Error::invalid(
            ctx(),
            format!(
                "the model reads {} columns of {}, the data has {} of {}",
                config.width,
                config.obs_config,
                data.feature_width(),
                data.config()
            ),
        ));
    }
    if let Some(e) = data.envs.iter().find(|e| e.rows() > config.max_rows) {
        return Err(Error::invalid(
            ctx(),
            format!(
                "environment '{}' has {} rows, the model at most {} (train it with a larger max_rows)",
                e.env,
                e.rows(),
                config.max_rows
            ),
        ));
    }
    if data.samples.is_empty() {
        return Err(Error::invalid(ctx(), "the dataset is empty"));
    }
    Ok(())
}

impl<B: AutodiffBackend> Trainer<B> {
    /// A fresh model and optimizer.
    pub fn new(config: ModelConfig, options: TrainOptions, device: &B::Device) -> Result<Self> {
        let model = config.init::<B>(options.seed, device)?;
        Ok(Self::starting_from(model, config, options, device))
    }

    /// Fine-tuning: the weights (and model config) of `ck`, with a fresh
    /// optimizer, step 0 and the batch stream of `options.seed`.
    pub fn fine_tune(ck: &Checkpoint, options: TrainOptions, device: &B::Device, file: &str) -> Result<Self> {
        let model = ck.model::<B>(device, file)?;
        Ok(Self::starting_from(model, ck.header.model.clone(), options, device))
    }

    /// Step 0 of a run from `model`: a fresh optimizer and the batch stream of `options.seed`.
    fn starting_from(model: Policy<B>, config: ModelConfig, options: TrainOptions, device: &B::Device) -> Self {
        let rng = Rng::derived(options.seed, "batches");
        Trainer { model, config, adam: Adam::new(options.adam), options, step: 0, rng, device: device.clone() }
    }

    /// The trainer saved in `ck` (model, Adam moments, step and batch RNG).
    pub fn from_checkpoint(ck: &Checkpoint, device: &B::Device, file: &str) -> Result<Self> {
        let state: TrainingState =
            serde_json::from_value(ck.header.training.clone()).map_err(|e| Error::data(file, "training", e.to_string()))?;
        let model = ck.model::<B>(device, file)?;
        let adam = match &ck.adam {
            Some(a) => Adam::import(state.options.adam, a.clone(), device),
            None => return Err(Error::data(file, "adam_t", "the checkpoint has no optimizer state; it cannot be resumed")),
        };
        Ok(Trainer {
            model,
            config: ck.header.model.clone(),
            options: state.options,
            step: state.step,
            rng: state.rng,
            adam,
            device: device.clone(),
        })
    }

    /// The run spec stored with a checkpoint by [`run`], if any.
    pub fn run_spec_of(ck: &Checkpoint) -> Option<RunSpec> {
        serde_json::from_value::<TrainingState>(ck.header.training.clone()).ok().and_then(|s| s.run)
    }

    /// The current state as a checkpoint.
    pub fn checkpoint(&self, run: Option<&RunSpec>) -> Checkpoint {
        let params = export_params(&self.model.valid());
        let training = TrainingState { step: self.step, rng: self.rng.clone(), options: self.options.clone(), run: run.cloned() };
        let adam = self.adam.export();
        let adam = (adam.m.len() == params.len()).then_some(adam);
        Checkpoint {
            header: Header {
                format: CHECKPOINT_FORMAT,
                model: self.config.clone(),
                training: serde_json::to_value(training).unwrap_or(serde_json::Value::Null),
                params: params.iter().map(Vec::len).collect(),
                adam_t: adam.as_ref().map(|a| a.t),
            },
            params,
            adam,
        }
    }

    /// One gradient step on a batch drawn from `data`.
    pub fn train_step(&mut self, data: &Dataset) -> Result<StepRecord> {
        check_data(&self.config, data)?;
        let n = data.samples.len();
        let idx: Vec<usize> = (0..self.options.batch_size).map(|_| self.rng.below(n)).collect();
        let batch = HostBatch::collate(data, &idx, self.config.max_rows)?.to_device::<B>(&self.device);
        let out = self.model.forward(&batch);
        let loss = self.config.head.loss(out, &batch);
        let loss_value = f64::from(loss.clone().into_scalar().elem::<f32>());
        let grads = loss.backward();
        let (model, info) = self.adam.step(self.model.clone(), &grads);
        self.model = model;
        self.step += 1;
        Ok(StepRecord { step: self.step, loss: loss_value, grad_norm: info.grad_norm })
    }

    /// Loss and R^2 on `data` (no gradients).
    pub fn evaluate(&self, data: &Dataset) -> Result<Evaluation> {
        evaluate(&self.model.valid(), &self.config, data, &self.device)
    }
}

/// Loss and R^2 of `model` on `data`, in chunks of 256 samples.
pub fn evaluate<B: Backend>(model: &Policy<B>, config: &ModelConfig, data: &Dataset, device: &B::Device) -> Result<Evaluation> {
    check_data(config, data)?;
    let (mut loss_sum, mut weight) = (0.0, 0.0);
    let mut pairs: Vec<(f64, f64)> = Vec::new();
    let all: Vec<usize> = (0..data.samples.len()).collect();
    for chunk in all.chunks(256) {
        let hb = HostBatch::collate(data, chunk, config.max_rows)?;
        let tb = hb.to_device::<B>(device);
        let out = model.forward(&tb);
        let actuated: f64 = hb.action_mask.iter().map(|&m| f64::from(m)).sum();
        let loss = f64::from(config.head.loss(out.clone(), &tb).into_scalar().elem::<f32>());
        loss_sum += loss * actuated;
        weight += actuated;
        let acts = config.head.actions(out).into_data().convert::<f32>().to_vec::<f32>().unwrap_or_default();
        for (i, m) in hb.action_mask.iter().enumerate() {
            if *m > 0.0 {
                pairs.push((f64::from(acts[i]), f64::from(hb.actions[i])));
            }
        }
    }
    Ok(Evaluation { loss: loss_sum / weight.max(1.0), r2: r_squared(&pairs), rows: pairs.len() })
}

/// `1 - SS_res / SS_tot` of `(prediction, target)` pairs.
pub fn r_squared(pairs: &[(f64, f64)]) -> f64 {
    let n = pairs.len().max(1) as f64;
    let mean = pairs.iter().map(|p| p.1).sum::<f64>() / n;
    let ss_tot: f64 = pairs.iter().map(|p| (p.1 - mean).powi(2)).sum();
    let ss_res: f64 = pairs.iter().map(|p| (p.0 - p.1).powi(2)).sum();
    1.0 - ss_res / ss_tot.max(1e-300)
}

/// Size overrides of a preset (tests and quick runs use smaller models).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SizeOverrides {
    pub hidden: Option<usize>,
    pub layers: Option<usize>,
    pub d_model: Option<usize>,
    pub ffn: Option<usize>,
    pub heads: Option<usize>,
    pub token_dim: Option<usize>,
    /// Rows the model is built for (the MLP's input and output size, the
    /// transformers' position table): at least the data's largest
    /// environment; more, so that a policy also runs on the larger bodies of
    /// an evaluation division it was not trained on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rows: Option<usize>,
    /// `false`: transformers without position embedding (the paper's "w/o PE").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_embedding: Option<bool>,
}

impl SizeOverrides {
    /// `config` with the overrides applied.
    pub fn apply(&self, mut config: ModelConfig) -> ModelConfig {
        let set = |dst: &mut usize, v: Option<usize>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut config.hidden, self.hidden);
        set(&mut config.layers, self.layers);
        set(&mut config.d_model, self.d_model);
        set(&mut config.ffn, self.ffn);
        set(&mut config.heads, self.heads);
        set(&mut config.token_dim, self.token_dim);
        set(&mut config.max_rows, self.max_rows);
        if let Some(pe) = self.position_embedding {
            config.position_embedding = pe;
        }
        config
    }
}

/// What a `mxt train-bc` run trains on and with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// The `--data` argument.
    pub data: String,
    /// The model preset.
    pub model: String,
    /// Observation config other than the preset's.
    pub obs_config: Option<String>,
    pub sizes: SizeOverrides,
    pub train_per_env: usize,
    pub held_out_per_env: usize,
    /// Seed of the synthetic data.
    pub data_seed: u64,
    /// Fine-tuning: the BC checkpoint whose weights the run starts from (its
    /// model config wins; optimizer and step start afresh).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<String>,
}

/// One line of metrics.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct MetricRow {
    pub step: u64,
    pub loss: f64,
    pub grad_norm: f64,
    /// Training throughput since the previous line.
    pub samples_per_s: f64,
    pub held_out_loss: Option<f64>,
    pub held_out_r2: Option<f64>,
}

const CSV_HEADER: &str = "step,loss,grad_norm,samples_per_s,held_out_loss,held_out_r2";

fn metrics_csv(rows: &[MetricRow]) -> String {
    let opt = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    for r in rows {
        s.push_str(&format!("{},{},{},{},{},{}\n", r.step, r.loss, r.grad_norm, r.samples_per_s, opt(r.held_out_loss), opt(r.held_out_r2)));
    }
    s
}

/// The BC learning curve: training loss per logged window (faint) and
/// smoothed, held-out loss at each evaluation, log scale.
pub fn loss_chart(metrics: &[MetricRow]) -> LineChart {
    let tr: Vec<(f64, f64)> = metrics.iter().map(|m| (m.step as f64, m.loss)).collect();
    let ho: Vec<(f64, f64)> = metrics.iter().filter_map(|m| m.held_out_loss.map(|l| (m.step as f64, l))).collect();
    LineChart {
        title: "Behaviour cloning".into(),
        x_label: "training step".into(),
        y_label: "loss (log scale)".into(),
        log_y: true,
        series: vec![
            Series { name: "training loss".into(), points: tr.clone(), color: TAB_BLUE, style: Style::Faint },
            Series {
                name: "training loss, smoothed".into(),
                points: smooth(&tr, window_for(tr.len())),
                color: TAB_BLUE,
                style: Style::Line,
            },
            Series { name: "held-out loss".into(), points: ho, color: TAB_ORANGE, style: Style::LinePoints },
        ],
    }
}

/// The rows of an existing metrics.csv up to step `up_to`.
pub fn read_metrics(path: &Path, up_to: u64) -> Result<Vec<MetricRow>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(path, e)),
    };
    let file = path.display().to_string();
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || Error::data(&file, format!("line {}", i + 1), format!("expected {CSV_HEADER}"));
        if f.len() != 6 {
            return Err(bad());
        }
        let num = |s: &str| s.parse::<f64>().map_err(|_| bad());
        let opt = |s: &str| if s.is_empty() { Ok(None) } else { num(s).map(Some) };
        let row = MetricRow {
            step: f[0].parse().map_err(|_| bad())?,
            loss: num(f[1])?,
            grad_norm: num(f[2])?,
            samples_per_s: num(f[3])?,
            held_out_loss: opt(f[4])?,
            held_out_r2: opt(f[5])?,
        };
        if row.step <= up_to {
            rows.push(row);
        }
    }
    Ok(rows)
}

/// What a run reports at the end (also written to `summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub model: ModelConfig,
    pub steps: u64,
    pub parameters: usize,
    pub final_train_loss: f64,
    pub held_out: Evaluation,
    /// Training samples per second over this process's steps (CPU/GPU wall time of the steps only).
    pub train_samples_per_s: f64,
    pub checkpoint: PathBuf,
}

/// The files of a run directory.
pub struct RunFiles {
    pub checkpoint: PathBuf,
    /// The inference-only policy (`policy.mxtckpt`: the checkpoint's format
    /// without optimizer and batch state, a third of its size), written with
    /// every checkpoint; what `mxt eval --policy` and kept results need.
    pub policy: PathBuf,
    pub metrics: PathBuf,
    pub plot: PathBuf,
    pub summary: PathBuf,
}

impl RunFiles {
    pub fn in_dir(dir: &Path) -> RunFiles {
        RunFiles {
            checkpoint: dir.join("checkpoint.mxtckpt"),
            policy: dir.join("policy.mxtckpt"),
            metrics: dir.join("metrics.csv"),
            plot: dir.join("loss.png"),
            summary: dir.join("summary.json"),
        }
    }
}

/// Trains `spec` to `options.steps` in `out_dir`. With `resume` and a
/// checkpoint in `out_dir`, the run continues from it (its stored spec and
/// options win, except the step count); the metrics lines after the
/// checkpoint's step are dropped. `progress` shows a bar on stderr.
pub fn run<B: AutodiffBackend>(
    spec: &RunSpec,
    options: &TrainOptions,
    out_dir: &Path,
    resume: bool,
    progress: bool,
    device: &B::Device,
) -> Result<RunSummary> {
    let files = RunFiles::in_dir(out_dir);
    let ck_file = files.checkpoint.display().to_string();
    let (mut trainer, spec) = if resume && files.checkpoint.exists() {
        let ck = Checkpoint::load(&files.checkpoint)?;
        let stored = Trainer::<B>::run_spec_of(&ck).ok_or_else(|| Error::data(&ck_file, "training.run", "no run spec to resume from"))?;
        let mut t = Trainer::<B>::from_checkpoint(&ck, device, &ck_file)?;
        t.options.steps = options.steps;
        (t, stored)
    } else if let Some(init) = &spec.init {
        (Trainer::<B>::fine_tune(&init_checkpoint(spec, init)?, options.clone(), device, init)?, spec.clone())
    } else {
        (Trainer::<B>::new(model_config(spec)?, options.clone(), device)?, spec.clone())
    };
    let (obs_config, history) = data_shape(&spec)?;
    let source = DataSource::parse(&spec.data)?;
    let (train, held_out) = source.load(&obs_config, history, spec.train_per_env, spec.held_out_per_env, spec.data_seed)?;
    check_data(&trainer.config, &train)?;
    let mut metrics = read_metrics(&files.metrics, trainer.step)?;
    let bar = if progress { indicatif::ProgressBar::new(trainer.options.steps) } else { indicatif::ProgressBar::hidden() };
    bar.set_position(trainer.step);
    let every = |n: u64, step: u64| n > 0 && step.is_multiple_of(n);
    let mut train_time = 0.0;
    let mut trained = 0u64;
    let mut last_loss = f64::NAN;
    let log_every = (trainer.options.steps / 200).max(1);
    let (mut window_loss, mut window_norm, mut window_n, mut window_time) = (0.0, 0.0, 0u64, 0.0);
    let save = |trainer: &Trainer<B>, metrics: &[MetricRow]| -> Result<()> {
        let ck = trainer.checkpoint(Some(&spec));
        ck.inference_only().save(&files.policy)?;
        ck.save(&files.checkpoint)?;
        write_atomic(&files.metrics, metrics_csv(metrics).as_bytes())?;
        write_line_chart(&files.plot, &loss_chart(metrics))
    };
    while trainer.step < trainer.options.steps {
        let t0 = Instant::now();
        let rec = trainer.train_step(&train)?;
        let dt = t0.elapsed().as_secs_f64();
        train_time += dt;
        trained += 1;
        last_loss = rec.loss;
        window_loss += rec.loss;
        window_norm += rec.grad_norm;
        window_n += 1;
        window_time += dt;
        let eval_now = every(trainer.options.eval_every, rec.step) || rec.step == trainer.options.steps;
        if every(log_every, rec.step) || eval_now {
            let ev = if eval_now { Some(trainer.evaluate(&held_out)?) } else { None };
            metrics.push(MetricRow {
                step: rec.step,
                loss: window_loss / window_n as f64,
                grad_norm: window_norm / window_n as f64,
                samples_per_s: (window_n as f64 * trainer.options.batch_size as f64) / window_time.max(1e-9),
                held_out_loss: ev.map(|e| e.loss),
                held_out_r2: ev.map(|e| e.r2),
            });
            if let Some(e) = ev {
                bar.set_message(format!("held-out R2 {:.4}", e.r2));
            }
            (window_loss, window_norm, window_n, window_time) = (0.0, 0.0, 0, 0.0);
        }
        if every(trainer.options.checkpoint_every, rec.step) && rec.step != trainer.options.steps {
            save(&trainer, &metrics)?;
        }
        bar.set_position(rec.step);
    }
    bar.finish_and_clear();
    let held = trainer.evaluate(&held_out)?;
    save(&trainer, &metrics)?;
    let summary = RunSummary {
        model: trainer.config.clone(),
        steps: trainer.step,
        parameters: export_params(&trainer.model.valid()).iter().map(Vec::len).sum(),
        final_train_loss: last_loss,
        held_out: held,
        train_samples_per_s: trained as f64 * trainer.options.batch_size as f64 / train_time.max(1e-9),
        checkpoint: files.checkpoint.clone(),
    };
    let json = serde_json::to_string_pretty(&summary).map_err(|e| Error::invalid("summary", e.to_string()))?;
    write_atomic(&files.summary, format!("{json}\n").as_bytes())?;
    Ok(summary)
}

/// The checkpoint a fine-tuning run starts from, checked against the spec:
/// the same model preset, observation config and history, and no size
/// override that would change the trained model (a `max_rows` or
/// `position_embedding` equal to the checkpoint's is accepted).
fn init_checkpoint(spec: &RunSpec, init: &str) -> Result<Checkpoint> {
    let ck = Checkpoint::load(Path::new(init))?;
    let c = &ck.header.model;
    let (obs_config, history) = data_shape(spec)?;
    if c.name != spec.model || c.obs_config != obs_config || c.history != history {
        return Err(Error::invalid(
            format!("--init {init}"),
            format!(
                "the checkpoint holds model '{}' on {} (history {}); this run trains '{}' on {obs_config} (history {history})",
                c.name, c.obs_config, c.history, spec.model
            ),
        ));
    }
    let s = &spec.sizes;
    let resized = [s.hidden, s.layers, s.d_model, s.ffn, s.heads, s.token_dim].iter().any(Option::is_some)
        || s.position_embedding.is_some_and(|pe| pe != c.position_embedding)
        || s.max_rows.is_some_and(|r| r != c.max_rows);
    if resized {
        return Err(Error::invalid(
            format!("--init {init}"),
            "size overrides cannot change a trained model; the checkpoint's config is used as it is",
        ));
    }
    Ok(ck)
}

/// The observation config and history a spec's model reads.
pub fn data_shape(spec: &RunSpec) -> Result<(String, usize)> {
    let (config, history) = ModelConfig::preset_data(&spec.model)?;
    Ok((spec.obs_config.clone().unwrap_or_else(|| config.to_string()), history))
}

/// The model config of a spec; the data decides width and row count, so
/// this builds the environment graphs (not the samples).
pub fn model_config(spec: &RunSpec) -> Result<ModelConfig> {
    let (obs_config, history) = data_shape(spec)?;
    let mut width = 0;
    let mut max_rows = 0;
    for g in DataSource::parse(&spec.data)?.graphs(&obs_config, history)? {
        width = g.width * history;
        max_rows = max_rows.max(g.rows());
    }
    let mut config = spec.sizes.apply(ModelConfig::preset(&spec.model, width, max_rows)?);
    if config.max_rows < max_rows {
        return Err(Error::invalid(
            format!("model '{}'", spec.model),
            format!("max_rows {} is below the {max_rows} rows of the data's largest environment", config.max_rows),
        ));
    }
    config.obs_config = obs_config;
    Ok(config)
}
