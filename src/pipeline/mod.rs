//! `mxt pipeline`: the paper's whole protocol as resumable stages
//! (docs/pipeline.md): compile the preset's environments, train one PPO
//! expert per environment, evaluate the experts, collect expert datasets,
//! distill (behaviour cloning) every model x seed, evaluate the distilled
//! policies and the baselines, write `report.md` with tables and plots.
//!
//! Every stage leaves an artifact or marker under the run directory; a rerun
//! with `--resume` skips what is finished and continues what is not (PPO and
//! BC from their checkpoints, datasets per environment file).

pub mod collect;
pub mod evaluate;
pub mod expert;
pub mod preset;
pub mod report;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::scene::Scene;
use mxt_env::eval::EnvEval;
use mxt_env::{Env, EnvConfig};
use mxt_policy::train::{RunSpec, TrainOptions};
use mxt_policy::CpuTrain;
use mxt_unimal::EnvResolver;
use serde::{de::DeserializeOwned, Deserialize, Serialize};

use preset::{ObsSpec, Preset};

/// The stages in order (`--stop-after` names one).
pub const STAGES: [&str; 7] = ["compile", "experts", "expert-eval", "collect", "distill", "eval", "report"];

/// How to run a pipeline.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub out: PathBuf,
    /// Continue in an existing run directory.
    pub resume: bool,
    /// Stop once this stage is finished.
    pub stop_after: Option<String>,
    /// Progress bars on stderr.
    pub progress: bool,
}

/// The files of a run directory.
pub struct Layout {
    pub root: PathBuf,
}

impl Layout {
    pub fn preset(&self) -> PathBuf {
        self.root.join("preset.toml")
    }
    pub fn compiled(&self) -> PathBuf {
        self.root.join("compiled")
    }
    pub fn experts(&self) -> PathBuf {
        self.root.join("experts")
    }
    pub fn data(&self) -> PathBuf {
        self.root.join("data")
    }
    pub fn bc(&self) -> PathBuf {
        self.root.join("bc")
    }
    pub fn eval(&self) -> PathBuf {
        self.root.join("eval")
    }
    pub fn plots(&self) -> PathBuf {
        self.root.join("plots")
    }
    pub fn report(&self) -> PathBuf {
        self.root.join("report.md")
    }
    /// The marker of a finished stage (or of one item of it).
    pub fn marker(&self, stage: &str) -> PathBuf {
        self.root.join("stages").join(format!("{stage}.json"))
    }
    /// The BC run directory of `model` with `seed`.
    pub fn bc_run(&self, model: &str, seed: u64) -> PathBuf {
        self.bc().join(format!("{model}-s{seed}"))
    }
}

/// The expert stage's record of one environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExpertRecord {
    pub env: String,
    pub env_steps: u64,
    pub updates: u64,
    /// Wall seconds of the process that finished the training (a resumed run counts only its own part).
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_s: f64,
    /// Environment steps per second in rollouts (policy inference included), over all updates.
    #[serde(deserialize_with = "nan_if_null")]
    pub env_steps_per_s: f64,
    /// Seconds of gradient updates, over all updates.
    #[serde(deserialize_with = "nan_if_null")]
    pub sgd_s: f64,
    pub resumed: bool,
    /// Rollout and update seconds of every update, across resumes (learning.csv).
    #[serde(default, deserialize_with = "nan_if_null")]
    pub train_s: f64,
    /// The directory the expert was taken from (`expert.kept`); `None` when this run trained it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kept: Option<String>,
}

impl ExpertRecord {
    /// Fills the rollout speed, update seconds and training seconds from the
    /// learning curve `rows` (every update, across resumes); `rate` is the
    /// speed where the curve has no rollout times.
    fn timed(self, rows: &[mxt_policy::ppo::trainer::MetricRow], rate: f64) -> ExpertRecord {
        let (rollout_s, sgd_s) = mxt_policy::ppo::trainer::training_seconds(rows);
        let env_steps_per_s = if rollout_s > 0.0 { self.env_steps as f64 / rollout_s } else { rate };
        ExpertRecord { env_steps_per_s, sgd_s, train_s: rollout_s + sgd_s, ..self }
    }
}

/// An evaluated policy on the preset's environments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyEval {
    /// `expert`, `random`, `zero` or `MODEL-sSEED`.
    pub policy: String,
    pub episodes: usize,
    /// Per environment: (name, mean normalized final distance, success rate, mean return).
    pub envs: Vec<EnvScore>,
}

/// One environment's scores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvScore {
    pub env: String,
    pub normalized_distance: f64,
    pub success_rate: f64,
    pub mean_return: f64,
    pub unstable: usize,
}

impl PolicyEval {
    fn from_evals(policy: &str, episodes: usize, evals: &[EnvEval]) -> PolicyEval {
        PolicyEval {
            policy: policy.to_string(),
            episodes,
            envs: evals
                .iter()
                .map(|e| EnvScore {
                    env: e.env.clone(),
                    normalized_distance: e.normalized_distance(),
                    success_rate: e.success_rate(),
                    mean_return: e.mean_return(),
                    unstable: e.episodes.iter().filter(|x| x.instability.is_some()).count(),
                })
                .collect(),
        }
    }

    /// The division's metric: the mean over environments.
    pub fn normalized_distance(&self) -> f64 {
        mean(self.envs.iter().map(|e| e.normalized_distance))
    }

    pub fn success_rate(&self) -> f64 {
        mean(self.envs.iter().map(|e| e.success_rate))
    }
}

/// The collect stage's record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollectRecord {
    pub obs: Vec<String>,
    /// Per environment: (name, episodes, transitions, successful episodes); zeros for environments recorded by an earlier run.
    pub envs: Vec<(String, u64, u64, u64)>,
    pub wall_s: f64,
}

/// The distill stage's record of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BcRecord {
    pub model: String,
    pub seed: u64,
    pub summary: mxt_policy::train::RunSummary,
    pub wall_s: f64,
}

/// JSON has no NaN: serde_json writes an unknown figure (a kept expert
/// without its training summary) as `null`, read back here as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// The goal seed of every evaluation of a run with seed `seed`: `mxt eval
/// --seed` with it plays the same goals (episodes 0 to K - 1 of each
/// environment's evaluation goal set).
pub fn eval_seed(seed: u64) -> u64 {
    mxt_sim::rng::Rng::derived(seed, "pipeline-eval").next_u64()
}

/// Reads a JSON artifact, `None` when it does not exist.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> anyhow::Result<Option<T>> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(Some(serde_json::from_str(&text).with_context(|| format!("{}: not a valid pipeline artifact", path.display()))?)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Writes a JSON artifact atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    write_atomic(path, format!("{text}\n").as_bytes())?;
    Ok(())
}

fn bar(len: u64, what: &str, progress: bool) -> ProgressBar {
    if !progress {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    if let Ok(style) =
        ProgressStyle::with_template(&format!("{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {what} ({{eta}} left) {{msg}}"))
    {
        b.set_style(style.progress_chars("=> "));
    }
    b
}

/// A pipeline run in progress.
struct Run<'a> {
    preset: &'a Preset,
    dir: Layout,
    /// The training environments (experts, datasets, BC).
    names: Vec<String>,
    scenes: Vec<Scene>,
    /// The evaluation environments of the distilled policies and baselines
    /// (`eval.division` / `eval.envs`; the training ones by default).
    eval_names: Vec<String>,
    eval_scenes: Vec<Scene>,
    opts: &'a RunOptions,
}

impl Run<'_> {
    fn say(&self, stage: usize, what: &str) {
        if self.opts.progress {
            eprintln!("[{}/{}] {} — {what}", stage + 1, STAGES.len(), STAGES[stage]);
        }
    }

    fn compile(&self, envs: &EnvResolver) -> anyhow::Result<()> {
        let marker = self.dir.marker("compile");
        if marker.is_file() {
            return Ok(());
        }
        let mut all = self.names.clone();
        all.extend(self.eval_names.iter().filter(|n| !self.names.contains(n)).cloned());
        let s = crate::cmd::compile::compile_envs(envs, &all, false, &self.dir.compiled())?;
        if let Some((name, err)) = s.failed.first() {
            bail!("compiling {name}: {err}");
        }
        write_json(&marker, &s.compiled)
    }

    fn experts(&self) -> anyhow::Result<Vec<ExpertRecord>> {
        let p = self.preset;
        let mut records = Vec::with_capacity(self.scenes.len());
        for (i, scene) in self.scenes.iter().enumerate() {
            let name = &scene.model;
            let marker = self.dir.marker(&format!("expert-{name}"));
            if let Some(r) = read_json::<ExpertRecord>(&marker)? {
                records.push(r);
                continue;
            }
            if self.opts.progress {
                eprintln!("  expert {}/{}: {name}", i + 1, self.scenes.len());
            }
            let dir = self.dir.experts().join(name);
            if let Some(kept) = &p.expert.kept {
                let r = expert::adopt_kept(kept, name, &dir)?;
                write_json(&marker, &r)?;
                records.push(r);
                continue;
            }
            let resumed = mxt_policy::ppo::RunFiles::in_dir(&dir).checkpoint.exists();
            let t0 = Instant::now();
            let s = expert::train(scene, &p.expert, p.seed, p.episode_length, &dir, self.opts.progress)
                .with_context(|| format!("training the expert of '{name}'"))?;
            let metrics = mxt_policy::ppo::RunFiles::in_dir(&dir).metrics;
            let r = ExpertRecord {
                env: name.clone(),
                env_steps: s.env_steps,
                updates: s.updates,
                wall_s: t0.elapsed().as_secs_f64(),
                env_steps_per_s: 0.0,
                sgd_s: 0.0,
                resumed,
                train_s: 0.0,
                kept: None,
            }
            .timed(&mxt_policy::ppo::trainer::read_metrics(&metrics, s.updates)?, s.rollout_steps_per_s);
            write_json(&marker, &r)?;
            records.push(r);
        }
        Ok(records)
    }

    fn envs_for(&self, scenes: &[Scene], cfg: &EnvConfig) -> anyhow::Result<Vec<Env>> {
        scenes
            .iter()
            .map(|s| {
                let mut e = Env::new(s, cfg).with_context(|| format!("environment '{}'", s.model))?;
                if let Some(n) = self.preset.episode_length {
                    e.set_episode_length(n);
                }
                Ok(e)
            })
            .collect()
    }

    fn eval_seed(&self) -> u64 {
        eval_seed(self.preset.seed)
    }

    fn expert_eval(&self) -> anyhow::Result<PolicyEval> {
        let path = self.dir.eval().join("expert.json");
        if let Some(r) = read_json::<PolicyEval>(&path)? {
            return Ok(r);
        }
        let mut experts = HashMap::new();
        for n in &self.names {
            experts.insert(n.clone(), expert::load(&self.dir.experts(), n)?);
        }
        let envs = self.envs_for(&self.scenes, &expert::expert_env_config())?;
        let k = self.preset.expert.eval_episodes;
        let b = bar((k * envs.len()) as u64, "expert episodes", self.opts.progress);
        let mut act = |view: &[&Env]| expert::expert_actions(&experts, view);
        let evals = evaluate::evaluate_envs(&envs, k, self.eval_seed(), &mut act, &mut |n| b.inc(n as u64))?;
        b.finish_and_clear();
        let r = PolicyEval::from_evals("expert", k, &evals);
        write_json(&path, &r)?;
        Ok(r)
    }

    fn obs_specs(&self) -> anyhow::Result<Vec<ObsSpec>> {
        self.preset.obs_specs()
    }

    fn collect(&self) -> anyhow::Result<CollectRecord> {
        let marker = self.dir.marker("collect");
        if let Some(r) = read_json::<CollectRecord>(&marker)? {
            return Ok(r);
        }
        let obs = self.obs_specs()?;
        let opts = collect::CollectOptions {
            transitions: self.preset.collect.transitions,
            obs: obs.clone(),
            seed: self.preset.seed,
            episode_length: self.preset.episode_length,
        };
        let b = bar(opts.transitions * self.scenes.len() as u64, "transitions", self.opts.progress);
        let t0 = Instant::now();
        let done = collect::collect_all(&self.scenes, &self.dir.experts(), &opts, &self.dir.data(), &b)?;
        b.finish_and_clear();
        let r = CollectRecord {
            obs: obs.iter().map(ObsSpec::dir_name).collect(),
            envs: done.iter().map(|c| (c.env.clone(), c.episodes, c.transitions, c.successes)).collect(),
            wall_s: t0.elapsed().as_secs_f64(),
        };
        write_json(&marker, &r)?;
        Ok(r)
    }

    /// Rows the model `run` must be built for: the largest of the training
    /// and evaluation environments in its observation config (a model that
    /// would not run on an evaluation body is sized for it up front).
    fn rows_needed(&self, run: &preset::ModelRun) -> anyhow::Result<usize> {
        let mut rows = 0;
        for s in self.scenes.iter().chain(&self.eval_scenes) {
            let mtg = mxt_compiler::mtg::build_mtg(s).with_context(|| format!("the MTG of '{}'", s.model))?;
            let g = mxt_policy::graph::EnvGraph::new(&mtg, &run.obs.config).with_context(|| format!("environment '{}'", s.model))?;
            rows = rows.max(g.rows());
        }
        Ok(rows)
    }

    fn distill(&self) -> anyhow::Result<Vec<BcRecord>> {
        let bc = &self.preset.bc;
        let mut out = Vec::new();
        for name in &bc.models {
            let run = self.preset.model_run(name)?;
            let mut sizes = run.sizes.clone();
            if sizes.max_rows.is_none() && run.init.is_none() && self.eval_names != self.names {
                sizes.max_rows = Some(self.rows_needed(&run)?);
            }
            for &seed in &bc.seeds {
                let dir = self.dir.bc_run(name, seed);
                let marker = self.dir.marker(&format!("distill-{name}-s{seed}"));
                if let Some(r) = read_json::<BcRecord>(&marker)? {
                    out.push(r);
                    continue;
                }
                if self.opts.progress {
                    eprintln!("  distill {name} seed {seed}");
                }
                let init = run.init.as_ref().map(|p| p.replace("{seed}", &seed.to_string()));
                if let Some(p) = &init {
                    if !Path::new(p).is_file() {
                        bail!("bc.variants.{name}.init: no checkpoint {p} (for seed {seed}; relative paths are taken from the current directory)");
                    }
                }
                let spec = RunSpec {
                    data: format!("mcap:{}", self.dir.data().join(run.obs.dir_name()).display()),
                    model: run.model.clone(),
                    obs_config: run.obs_config.clone(),
                    sizes: sizes.clone(),
                    train_per_env: usize::try_from(run.transitions).unwrap_or(usize::MAX),
                    held_out_per_env: bc.held_out_per_env,
                    data_seed: 0,
                    init,
                };
                let mut options = TrainOptions {
                    steps: bc.steps,
                    batch_size: bc.batch,
                    seed,
                    eval_every: bc.eval_every.unwrap_or((bc.steps / 10).max(1)),
                    checkpoint_every: bc.checkpoint_every.unwrap_or((bc.steps / 10).max(1)),
                    ..Default::default()
                };
                options.adam.lr = bc.lr;
                let resume = mxt_policy::train::RunFiles::in_dir(&dir).checkpoint.exists();
                let t0 = Instant::now();
                let summary = mxt_policy::train::run::<CpuTrain>(&spec, &options, &dir, resume, self.opts.progress, &Default::default())
                    .with_context(|| format!("distilling {name} (seed {seed})"))?;
                let r = BcRecord { model: name.clone(), seed, summary, wall_s: t0.elapsed().as_secs_f64() };
                write_json(&marker, &r)?;
                out.push(r);
            }
        }
        Ok(out)
    }

    fn eval_policy(&self, label: &str, policy: &str, seed: u64) -> anyhow::Result<PolicyEval> {
        let path = self.dir.eval().join(format!("{label}.json"));
        if let Some(r) = read_json::<PolicyEval>(&path)? {
            return Ok(r);
        }
        let mut pol = evaluate::Policy::named(policy, seed)?;
        let cfg = pol.env_config(&expert::expert_env_config());
        let envs = self.envs_for(&self.eval_scenes, &cfg)?;
        let k = self.preset.eval.episodes;
        let b = bar((k * envs.len()) as u64, &format!("{label} episodes"), self.opts.progress);
        let mut act = |view: &[&Env]| pol.act(view);
        let evals = evaluate::evaluate_envs(&envs, k, self.eval_seed(), &mut act, &mut |n| b.inc(n as u64))?;
        b.finish_and_clear();
        let r = PolicyEval::from_evals(label, k, &evals);
        write_json(&path, &r)?;
        Ok(r)
    }

    fn eval(&self) -> anyhow::Result<Vec<PolicyEval>> {
        let mut out = Vec::new();
        for model in &self.preset.bc.models {
            for &seed in &self.preset.bc.seeds {
                let ck = mxt_policy::train::RunFiles::in_dir(&self.dir.bc_run(model, seed)).checkpoint;
                out.push(self.eval_policy(&format!("{model}-s{seed}"), &ck.display().to_string(), seed)?);
            }
        }
        for b in &self.preset.eval.baselines {
            out.push(self.eval_policy(b, b, self.preset.seed)?);
        }
        Ok(out)
    }
}

/// What a finished (or stopped) run produced.
pub struct Outcome {
    /// The last stage finished.
    pub stopped_after: &'static str,
    /// The summary table (after the eval stage).
    pub table: Option<String>,
    pub report: Option<PathBuf>,
}

/// Runs (or resumes) `preset` in `opts.out`.
pub fn run(preset: &Preset, opts: &RunOptions) -> anyhow::Result<Outcome> {
    if let Some(s) = &opts.stop_after {
        if !STAGES.contains(&s.as_str()) {
            bail!("--stop-after '{s}': expected one of {}", STAGES.join(", "));
        }
    }
    let dir = Layout { root: opts.out.clone() };
    let text = preset.to_toml()?;
    match std::fs::read_to_string(dir.preset()) {
        Ok(stored) if opts.resume => {
            let stored = Preset::parse(&stored, &dir.preset().display().to_string())?;
            if stored != *preset {
                bail!(
                    "{} holds preset '{}' with other settings; use another --out or the same preset",
                    dir.preset().display(),
                    stored.name
                );
            }
        }
        Ok(_) => bail!("{} already holds a pipeline run; pass --resume to continue it, or choose another --out", opts.out.display()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            write_atomic(&dir.preset(), text.as_bytes())?;
        }
        Err(e) => return Err(e).with_context(|| format!("reading {}", dir.preset().display())),
    }
    let envs = EnvResolver::load()?;
    let scenes_of = |names: &[String]| {
        names.iter().map(|n| envs.scene(n).with_context(|| format!("environment '{n}'"))).collect::<anyhow::Result<Vec<_>>>()
    };
    let names = preset.env_names(envs.catalogue())?;
    let scenes = scenes_of(&names)?;
    let eval_names = preset.eval_names(envs.catalogue())?;
    let eval_scenes = if eval_names == names { scenes.clone() } else { scenes_of(&eval_names)? };
    let r = Run { preset, dir, names, scenes, eval_names, eval_scenes, opts };
    let stop = |i: usize| opts.stop_after.as_deref() == Some(STAGES[i]);
    let stopped = |i: usize| Outcome { stopped_after: STAGES[i], table: None, report: None };

    r.say(0, &format!("{} environments into {}", r.names.len(), r.dir.compiled().display()));
    r.compile(&envs)?;
    if stop(0) {
        return Ok(stopped(0));
    }
    match &preset.expert.kept {
        Some(k) => r.say(1, &format!("kept experts from {k}")),
        None => r.say(1, &format!("PPO, {} env steps each", preset.expert.steps)),
    }
    let experts = r.experts()?;
    if stop(1) {
        return Ok(stopped(1));
    }
    r.say(2, &format!("{} deterministic episodes per environment", preset.expert.eval_episodes));
    let expert_eval = r.expert_eval()?;
    if stop(2) {
        return Ok(stopped(2));
    }
    r.say(3, &format!("{} transitions per environment", preset.collect.transitions));
    let collected = r.collect()?;
    if stop(3) {
        return Ok(stopped(3));
    }
    r.say(4, &format!("{} models x {} seeds, {} steps", preset.bc.models.len(), preset.bc.seeds.len(), preset.bc.steps));
    let bc = r.distill()?;
    if stop(4) {
        return Ok(stopped(4));
    }
    r.say(5, &format!("{} episodes per environment", preset.eval.episodes));
    let evals = r.eval()?;
    let table = report::summary_table(preset, &expert_eval, &evals);
    if stop(5) {
        return Ok(Outcome { stopped_after: STAGES[5], table: Some(table), report: None });
    }
    r.say(6, &r.dir.report().display().to_string());
    let inputs = report::Inputs {
        preset,
        names: &r.names,
        eval_names: &r.eval_names,
        experts: &experts,
        expert_eval: &expert_eval,
        collected: &collected,
        bc: &bc,
        evals: &evals,
    };
    report::write(&r.dir, &inputs)?;
    Ok(Outcome { stopped_after: STAGES[6], table: Some(table), report: Some(r.dir.report()) })
}
