//! Pipeline presets: every budget of a `mxt pipeline` run, as data
//! (`assets/pipeline/*.toml`, docs/pipeline.md). A preset names its
//! environments (a division or a list), the PPO budget per expert, the
//! dataset size, the distilled models and seeds, and the evaluation.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context};
use mxt_compiler::catalogue::Catalogue;
use mxt_policy::train::SizeOverrides;
use serde::{Deserialize, Serialize};

/// The presets built into the binary: (name, file text).
const BUILT_IN: &[(&str, &str)] = &[
    ("tiny", include_str!("../../assets/pipeline/tiny.toml")),
    ("proficient", include_str!("../../assets/pipeline/proficient.toml")),
    ("paper", include_str!("../../assets/pipeline/paper.toml")),
    ("zero_shot_morph", include_str!("../../assets/pipeline/zero_shot_morph.toml")),
    ("zero_shot_task", include_str!("../../assets/pipeline/zero_shot_task.toml")),
    ("ood", include_str!("../../assets/pipeline/ood.toml")),
    ("finetune_morph", include_str!("../../assets/pipeline/finetune_morph.toml")),
    ("position_embedding", include_str!("../../assets/pipeline/position_embedding.toml")),
    ("node_features", include_str!("../../assets/pipeline/node_features.toml")),
    ("tokenized", include_str!("../../assets/pipeline/tokenized.toml")),
    ("unimal", include_str!("../../assets/pipeline/unimal.toml")),
    ("push_task", include_str!("../../assets/pipeline/push_task.toml")),
    ("push_ood", include_str!("../../assets/pipeline/push_ood.toml")),
];

/// The names of the built-in presets.
pub fn built_in_names() -> Vec<&'static str> {
    BUILT_IN.iter().map(|(n, _)| *n).collect()
}

/// A whole pipeline run's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// A catalogue division (`mxt divisions`); or list `envs` instead.
    #[serde(default)]
    pub division: Option<String>,
    /// Environments when no division is given.
    #[serde(default)]
    pub envs: Vec<String>,
    /// The run's seed: PPO, goal draws of data collection and evaluation derive from it.
    #[serde(default)]
    pub seed: u64,
    /// Control steps per episode in every stage (default: the task's, 1000).
    #[serde(default)]
    pub episode_length: Option<u32>,
    pub expert: ExpertStage,
    pub collect: CollectStage,
    pub bc: BcStage,
    pub eval: EvalStage,
    /// The paper's numbers for this experiment, shown beside ours in the report.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper: Option<PaperNumbers>,
}

/// Numbers copied from the paper (Furuta et al., ICLR 2023) for the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperNumbers {
    /// Where they are: the table's label and row (e.g. `tab:distillation, row In-Distribution`).
    pub table: String,
    /// Per policy of the run (`bc.models` entry or baseline): the paper's
    /// normalized final distance (mean over its seeds).
    pub values: BTreeMap<String, f64>,
    /// The paper's std over seeds, where it gives one.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub std: BTreeMap<String, f64>,
}

/// PPO experts, one per environment (`mxt train-expert`'s settings).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertStage {
    /// A directory of kept experts (`KEPT/ENV/policy.mxtexp` or
    /// `KEPT/ENV/expert.mxtppo`, as `docs/experts/` holds them): the stage
    /// uses them as they are and trains nothing. A relative path is taken
    /// from the current directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kept: Option<String>,
    /// Environment steps per expert (ignored with `kept`).
    #[serde(default)]
    pub steps: u64,
    /// `cpu` or `brax` (`mxt train-expert --preset`).
    #[serde(default = "cpu")]
    pub preset: String,
    #[serde(default)]
    pub num_envs: Option<usize>,
    #[serde(default)]
    pub batch_size: Option<usize>,
    #[serde(default)]
    pub minibatches: Option<usize>,
    #[serde(default)]
    pub lr: Option<f64>,
    #[serde(default)]
    pub checkpoint_every: Option<u64>,
    #[serde(default)]
    pub eval_every: Option<u64>,
    /// `mxt train-expert --progress-reward`.
    #[serde(default)]
    pub progress_reward: Option<f64>,
    /// `mxt train-expert --heading-reward`.
    #[serde(default)]
    pub heading_reward: Option<f64>,
    /// `mxt train-expert --reward-scaling`.
    #[serde(default)]
    pub reward_scaling: Option<f64>,
    /// `mxt train-expert --normalize-advantage`.
    #[serde(default)]
    pub normalize_advantage: bool,
    /// `mxt train-expert --entropy-cost`.
    #[serde(default)]
    pub entropy_cost: Option<f64>,
    /// `mxt train-expert --discount`.
    #[serde(default)]
    pub discount: Option<f64>,
    /// `mxt train-expert --policy-hidden` (default: the original's 256, 256).
    #[serde(default)]
    pub policy_hidden: Option<Vec<usize>>,
    /// `mxt train-expert --value-hidden` (default: the original's 256, 256).
    #[serde(default)]
    pub value_hidden: Option<Vec<usize>>,
    /// `mxt train-expert --activation`: relu (the original's) or swish.
    #[serde(default)]
    pub activation: Option<String>,
    /// `mxt train-expert --fixed-goals`: every training environment keeps its first goal.
    #[serde(default)]
    pub fixed_goals: bool,
    /// Episodes of the expert evaluation stage (normalized final distance).
    pub eval_episodes: usize,
}

/// The expert datasets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollectStage {
    /// Transitions (recorded steps) per environment (the paper's 12k).
    pub transitions: u64,
    /// Observation configs to record (`CONFIG` or `CONFIG:HISTORY`); default: what `bc.models` read.
    #[serde(default)]
    pub obs: Vec<String>,
}

/// Distillation (behaviour cloning) runs: every model x every seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcStage {
    /// Model presets (`mxt train-bc --list-models`).
    pub models: Vec<String>,
    /// One run per seed (the paper averages 4).
    pub seeds: Vec<u64>,
    /// Gradient steps (the paper's 100k).
    pub steps: u64,
    #[serde(default = "batch")]
    pub batch: usize,
    #[serde(default = "lr")]
    pub lr: f64,
    #[serde(default)]
    pub eval_every: Option<u64>,
    #[serde(default)]
    pub checkpoint_every: Option<u64>,
    /// Held-out samples per environment (whole episodes from the end).
    #[serde(default = "held_out")]
    pub held_out_per_env: usize,
    /// Per model (preset or variant), size overrides (smaller models for quick runs).
    #[serde(default)]
    pub sizes: BTreeMap<String, SizeOverrides>,
    /// Named variants of a model preset, listed in `models` by their name:
    /// another observation config, no position embedding, fine-tuning.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub variants: BTreeMap<String, Variant>,
}

/// A model preset with other settings (`[bc.variants.NAME]`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// The model preset (`mxt train-bc --list-models`).
    pub model: String,
    /// Observation config other than the preset's (an MTG config of the same
    /// kind; the datasets then record it too).
    #[serde(default)]
    pub obs: Option<String>,
    /// `false`: no position embedding (transformers; the paper's "w/o PE").
    #[serde(default)]
    pub position_embedding: Option<bool>,
    /// Fine-tuning: the BC checkpoint each seed starts from; `{seed}` is
    /// replaced by the run's seed. A relative path is taken from the current directory.
    #[serde(default)]
    pub init: Option<String>,
    /// Training transitions per environment taken from the datasets (evenly
    /// spaced; at most `collect.transitions`): the paper's 4k / 8k / 12k data sizes.
    #[serde(default)]
    pub transitions: Option<u64>,
}

/// What one entry of `bc.models` trains.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelRun {
    /// The model preset.
    pub model: String,
    pub obs: ObsSpec,
    /// `Some` when the variant changes the preset's observation config.
    pub obs_config: Option<String>,
    pub sizes: SizeOverrides,
    pub init: Option<String>,
    /// Training transitions per environment.
    pub transitions: u64,
}

/// Evaluation of the distilled policies and the baselines on the environments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalStage {
    /// Episodes per environment.
    pub episodes: usize,
    /// Evaluate on this division instead of the training environments (zero-shot splits).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub division: Option<String>,
    /// Evaluate on these environments instead of the training environments.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub envs: Vec<String>,
    /// Baseline policies: `random` and/or `zero`.
    #[serde(default = "baselines")]
    pub baselines: Vec<String>,
}

fn cpu() -> String {
    "cpu".to_string()
}
fn batch() -> usize {
    256
}
fn lr() -> f64 {
    3e-4
}
fn held_out() -> usize {
    512
}
fn baselines() -> Vec<String> {
    vec!["random".to_string(), "zero".to_string()]
}

/// A division's environments, or the listed ones checked against the catalogue (`what` names the list in errors).
fn catalogue_names(catalogue: &Catalogue, division: &Option<String>, envs: &[String], what: &str) -> anyhow::Result<Vec<String>> {
    match division {
        Some(d) => Ok(catalogue.division(d)?.into_iter().map(String::from).collect()),
        None => {
            for n in envs {
                catalogue.entry(n).with_context(|| format!("{what}: '{n}'"))?;
            }
            Ok(envs.to_vec())
        }
    }
}

/// One observation config to record: its name and history.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct ObsSpec {
    pub config: String,
    pub history: usize,
}

impl ObsSpec {
    /// `CONFIG` (history 1) or `CONFIG:HISTORY`; the config must be an MTG layout.
    pub fn parse(text: &str) -> anyhow::Result<ObsSpec> {
        let (config, history) = match text.trim().split_once(':') {
            Some((c, h)) => {
                (c.trim(), h.trim().parse::<usize>().with_context(|| format!("observation '{text}': history must be a number"))?)
            }
            None => (text.trim(), 1),
        };
        if history == 0 {
            bail!("observation '{text}': history must be at least 1");
        }
        if !mxt_compiler::mtg::layout::CONFIGS.iter().any(|c| c.name == config) {
            let known: Vec<&str> = mxt_compiler::mtg::layout::CONFIGS.iter().map(|c| c.name).collect();
            bail!("observation '{text}': unknown config '{config}'; known: {}", known.join(", "));
        }
        Ok(ObsSpec { config: config.to_string(), history })
    }

    /// The dataset directory name: the config, with `_hH` for a history above 1.
    pub fn dir_name(&self) -> String {
        if self.history == 1 {
            self.config.clone()
        } else {
            format!("{}_h{}", self.config, self.history)
        }
    }

    /// What a BC model preset reads.
    pub fn of_model(model: &str) -> anyhow::Result<ObsSpec> {
        let (config, history) = mxt_policy::model::ModelConfig::preset_data(model)?;
        Ok(ObsSpec { config: config.to_string(), history })
    }
}

impl Preset {
    /// A built-in preset by name, or a preset file by path.
    pub fn load(name_or_path: &str) -> anyhow::Result<Preset> {
        if let Some((_, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            let text = match std::env::var_os("MXT_ASSETS") {
                Some(dir) => {
                    let p = Path::new(&dir).join(format!("pipeline/{name_or_path}.toml"));
                    std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?
                }
                None => text.to_string(),
            };
            return Preset::parse(&text, &format!("assets/pipeline/{name_or_path}.toml"));
        }
        let path = Path::new(name_or_path);
        if !path.is_file() {
            bail!("--preset '{name_or_path}': neither a built-in preset ({}) nor a preset file", built_in_names().join(", "));
        }
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Preset::parse(&text, &path.display().to_string())
    }

    /// Parses and checks a preset's TOML text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> anyhow::Result<Preset> {
        let p: Preset = toml::from_str(text).with_context(|| format!("{file}: not a valid pipeline preset"))?;
        p.check().with_context(|| format!("{file}: preset '{}'", p.name))?;
        Ok(p)
    }

    fn check(&self) -> anyhow::Result<()> {
        if self.division.is_some() != self.envs.is_empty() {
            bail!("give exactly one of `division` or `envs`");
        }
        if (self.expert.kept.is_none() && self.expert.steps == 0) || self.expert.eval_episodes == 0 {
            bail!("expert.steps (unless expert.kept names kept experts) and expert.eval_episodes must be positive");
        }
        if self.expert.kept.as_deref().is_some_and(|k| k.trim().is_empty()) {
            bail!("expert.kept must name a directory");
        }
        if self.collect.transitions == 0 {
            bail!("collect.transitions must be positive");
        }
        if self.bc.models.is_empty() || self.bc.seeds.is_empty() || self.bc.steps == 0 || self.bc.batch == 0 {
            bail!("bc needs models, seeds, and positive steps and batch");
        }
        if !(self.bc.lr > 0.0 && self.bc.lr.is_finite()) {
            bail!("bc.lr must be a positive number");
        }
        for m in &self.bc.models {
            self.model_run(m)?;
        }
        if let Some(m) = self.bc.sizes.keys().find(|m| !self.bc.models.contains(m)) {
            bail!("bc.sizes names model '{m}', which bc.models does not train");
        }
        if let Some(m) = self.bc.variants.keys().find(|m| !self.bc.models.contains(m)) {
            bail!("bc.variants defines '{m}', which bc.models does not train");
        }
        if self.eval.division.is_some() && !self.eval.envs.is_empty() {
            bail!("eval: give at most one of `division` or `envs`");
        }
        if let Some(p) = &self.paper {
            let known = |k: &String| self.bc.models.contains(k) || self.eval.baselines.contains(k);
            if let Some(k) = p.values.keys().chain(p.std.keys()).find(|k| !known(k)) {
                bail!("paper.values names '{k}', which is neither in bc.models nor in eval.baselines");
            }
            if let Some((k, v)) = p.values.iter().chain(&p.std).find(|(_, v)| !v.is_finite() || **v < 0.0) {
                bail!("paper.values.{k} = {v}: expected a non-negative number");
            }
        }
        if self.eval.episodes == 0 {
            bail!("eval.episodes must be positive");
        }
        if let Some(b) = self.eval.baselines.iter().find(|b| !matches!(b.as_str(), "random" | "zero")) {
            bail!("eval.baselines: '{b}' is not random or zero");
        }
        if self.episode_length == Some(0) {
            bail!("episode_length must be positive");
        }
        for o in &self.collect.obs {
            ObsSpec::parse(o)?;
        }
        Ok(())
    }

    /// The environment names, checked against the catalogue.
    pub fn env_names(&self, catalogue: &Catalogue) -> anyhow::Result<Vec<String>> {
        catalogue_names(catalogue, &self.division, &self.envs, "envs")
    }

    /// The evaluation environments: `eval.division` or `eval.envs`, else the training environments.
    pub fn eval_names(&self, catalogue: &Catalogue) -> anyhow::Result<Vec<String>> {
        if self.eval.division.is_none() && self.eval.envs.is_empty() {
            return self.env_names(catalogue);
        }
        catalogue_names(catalogue, &self.eval.division, &self.eval.envs, "eval.envs")
    }

    /// What the entry `name` of `bc.models` trains: a model preset as it is,
    /// or a `[bc.variants.NAME]`.
    pub fn model_run(&self, name: &str) -> anyhow::Result<ModelRun> {
        let sizes = self.bc.sizes.get(name).cloned().unwrap_or_default();
        let Some(v) = self.bc.variants.get(name) else {
            return Ok(ModelRun {
                model: name.to_string(),
                obs: ObsSpec::of_model(name)?,
                obs_config: None,
                sizes,
                init: None,
                transitions: self.collect.transitions,
            });
        };
        if mxt_policy::model::PRESETS.iter().any(|(p, _)| *p == name) {
            bail!("bc.variants.{name}: a variant cannot take a model preset's name");
        }
        let base = ObsSpec::of_model(&v.model).with_context(|| format!("bc.variants.{name}"))?;
        let obs = match &v.obs {
            Some(o) => ObsSpec::parse(o).with_context(|| format!("bc.variants.{name}"))?,
            None => base.clone(),
        };
        if obs.history != 1 {
            bail!("bc.variants.{name}: `obs` is a config name; the history comes from the model preset");
        }
        let obs = ObsSpec { history: base.history, ..obs };
        let mut sizes = sizes;
        if v.position_embedding.is_some() {
            sizes.position_embedding = v.position_embedding;
        }
        if v.init.as_deref().is_some_and(|p| p.trim().is_empty()) {
            bail!("bc.variants.{name}: init must name a checkpoint");
        }
        let transitions = v.transitions.unwrap_or(self.collect.transitions);
        if transitions == 0 || transitions > self.collect.transitions {
            bail!("bc.variants.{name}: transitions {transitions} must be between 1 and collect.transitions ({})", self.collect.transitions);
        }
        Ok(ModelRun {
            model: v.model.clone(),
            obs_config: (obs != base).then(|| obs.config.clone()),
            obs,
            sizes,
            init: v.init.clone(),
            transitions,
        })
    }

    /// The observation configs the datasets hold: `collect.obs`, plus
    /// whatever the BC models read, sorted, without repeats.
    pub fn obs_specs(&self) -> anyhow::Result<Vec<ObsSpec>> {
        let mut v: Vec<ObsSpec> = self.collect.obs.iter().map(|o| ObsSpec::parse(o)).collect::<anyhow::Result<_>>()?;
        for m in &self.bc.models {
            v.push(self.model_run(m)?.obs);
        }
        v.sort();
        v.dedup();
        Ok(v)
    }

    /// The preset as TOML (stored in the run directory).
    pub fn to_toml(&self) -> anyhow::Result<String> {
        Ok(toml::to_string(self)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_presets_parse_and_name_catalogue_envs() {
        let catalogue = Catalogue::load().unwrap();
        for (name, _) in BUILT_IN {
            let p = Preset::load(name).unwrap();
            assert_eq!(p.name, *name);
            assert!(!p.env_names(&catalogue).unwrap().is_empty());
            let back = Preset::parse(&p.to_toml().unwrap(), "round trip").unwrap();
            assert_eq!(back, p);
        }
        let paper = Preset::load("paper").unwrap();
        assert_eq!(paper.env_names(&catalogue).unwrap().len(), 50);
        assert_eq!(paper.collect.transitions, 12_000);
        assert_eq!(paper.bc.seeds.len(), 4);
        assert_eq!(paper.expert.eval_episodes, 64);
        // The experiments' splits, their paper numbers and their variants.
        let p = Preset::load("zero_shot_morph").unwrap();
        let (train, test) = (p.env_names(&catalogue).unwrap(), p.eval_names(&catalogue).unwrap());
        assert_eq!((train.len(), test.len()), (38, 12));
        assert!(
            train.iter().all(|n| !test.contains(n)) && train.iter().chain(&test).all(|n| paper.env_names(&catalogue).unwrap().contains(n))
        );
        assert_eq!(p.paper.as_ref().unwrap().values["transformer-v2"], 0.4066);
        let nf = Preset::load("node_features").unwrap();
        let specs = nf.obs_specs().unwrap();
        assert_eq!(specs.len(), 8);
        assert!(specs.iter().all(|s| s.config.starts_with("mtg_v2_base") && s.history == 1), "{specs:?}");
        let pe = Preset::load("position_embedding").unwrap().model_run("transformer-v2-nope").unwrap();
        assert_eq!(pe.sizes.position_embedding, Some(false));
        let ft = Preset::load("finetune_morph").unwrap();
        let r = ft.model_run("transformer-v2-4k-ft").unwrap();
        assert_eq!(r.transitions, 4000);
        assert_eq!(r.init.as_deref(), Some("out/pipeline-zero_shot_morph/bc/transformer-v2-s{seed}/checkpoint.mxtckpt"));
        assert!(ft.model_run("mlp-12k-scratch").unwrap().init.is_none());
        assert_eq!(ft.bc.models.len(), 12);
        assert_eq!(Preset::load("unimal").unwrap().env_names(&catalogue).unwrap().len(), 60);
        assert_eq!(Preset::load("tokenized").unwrap().bc.models.len(), 7);
        for (name, test) in [("push_task", "push_task_test"), ("push_ood", "push_ood_test")] {
            assert_eq!(Preset::load(name).unwrap().eval.division.as_deref(), Some(test));
        }
    }

    #[test]
    fn bad_presets_say_what_is_wrong() {
        let good = include_str!("../../assets/pipeline/tiny.toml");
        let e = format!("{:#}", Preset::parse(&good.replace("models = [", "models = [\"no-such-model\", "), "x.toml").unwrap_err());
        assert!(e.contains("x.toml") && e.contains("no-such-model"), "{e}");
        let e = format!("{:#}", Preset::parse(&format!("{good}\nbogus = 1\n"), "y.toml").unwrap_err());
        assert!(e.contains("y.toml") && e.contains("bogus"), "{e}");
        assert!(ObsSpec::parse("mtg_v2_base_m:0").is_err());
        assert!(ObsSpec::parse("mtg_v9").unwrap_err().to_string().contains("unknown config"));
        assert_eq!(ObsSpec::parse("mtg_v2_base_m:3").unwrap().dir_name(), "mtg_v2_base_m_h3");
        // Variants, evaluation splits and paper numbers are checked when the preset is read.
        let variant = |body: &str| {
            let text = good.replace(r#"models = ["#, r#"models = ["v", "#) + "\n[bc.variants.v]\n" + body;
            Preset::parse(&text, "v.toml").map(|_| ()).map_err(|e| format!("{e:#}"))
        };
        assert!(variant("model = \"transformer-v2\"\nposition_embedding = false\n").is_ok());
        assert!(variant("model = \"no-such\"\n").unwrap_err().contains("no-such"));
        assert!(variant("model = \"transformer-v2\"\nobs = \"mtg_v9\"\n").unwrap_err().contains("unknown config"));
        assert!(variant("model = \"transformer-v2\"\ntransitions = 999999999\n").unwrap_err().contains("collect.transitions"));
        assert!(variant("model = \"transformer-v2\"\nbogus = 1\n").unwrap_err().contains("bogus"));
        let e = format!("{:#}", Preset::parse(&format!("{good}\n[bc.variants.w]\nmodel = \"mlp\"\n"), "w.toml").unwrap_err());
        assert!(e.contains("'w'") && e.contains("bc.models"), "{e}");
        let e = format!(
            "{:#}",
            Preset::parse(&good.replace("[eval]\n", "[eval]\ndivision = \"x\"\nenvs = [\"ant_reach_2\"]\n"), "e.toml").unwrap_err()
        );
        assert!(e.contains("at most one"), "{e}");
        let e =
            format!("{:#}", Preset::parse(&format!("{good}\n[paper]\ntable = \"t\"\n[paper.values]\ngnn = 0.4\n"), "p.toml").unwrap_err());
        assert!(e.contains("'gnn'"), "{e}");
    }
}
