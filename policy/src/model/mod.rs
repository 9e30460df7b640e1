//! The policy models behind one [`Policy`] enum, so the trainer and the
//! inference API do not care which one they hold. Every model maps a batch
//! of MTG observations to per-row outputs `[batch, rows, k]`; [`Head`] says
//! how outputs become actions and what the behaviour-cloning loss is.

pub mod gnn;
pub mod layers;
pub mod mlp;
pub mod tokenized;
pub mod transformer;

use burn::module::Module;
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::backend::Backend;
use burn::tensor::{Int, Tensor, TensorData};
use mxt_compiler::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::batch::TensorBatch;
use crate::rng::Rng;

/// Which architecture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    Mlp,
    Gnn,
    Transformer,
    Tokenized,
}

/// How per-row outputs become actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Head {
    /// One value per row; action = tanh(out); loss 0.5 (tanh(out) - a)^2.
    Continuous,
    /// Logits over action bins; action = centre of the arg-max bin; loss = cross-entropy to the target's bin (D).
    Discrete,
    /// Logits over action bins; action = probability-weighted bin centre; loss 0.5 (avg - a)^2 (DA).
    BinAverage,
}

/// Everything needed to rebuild a model (stored in checkpoints).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    /// The preset name (`transformer-v2`, ...).
    pub name: String,
    pub kind: ModelKind,
    pub head: Head,
    /// Observation config the model reads.
    pub obs_config: String,
    /// Frames per row.
    pub history: usize,
    /// Input columns per row (`history x` the layout's width).
    pub width: usize,
    /// Fixed row count: the MLP's input and output size, the transformers'
    /// position-embedding length.
    pub max_rows: usize,
    /// MLP / GNN hidden width.
    pub hidden: usize,
    /// MLP hidden layers, GNN message-passing layers, transformer layers.
    pub layers: usize,
    /// Transformer embedding size.
    pub d_model: usize,
    /// Transformer feed-forward size ("attention hidden size").
    pub ffn: usize,
    pub heads: usize,
    /// Tokenized: embedding size of one token.
    pub token_dim: usize,
    /// Tokenized: number of bins (observation and action tokens).
    pub bins: usize,
    /// Tokenized: LayerNorm after the embedding.
    pub token_layer_norm: bool,
    /// Transformers: a learned position embedding added to the rows (the
    /// paper's default; off for its "w/o PE" ablation). Checkpoints written
    /// before this switch have one.
    #[serde(default = "yes")]
    pub position_embedding: bool,
}

fn yes() -> bool {
    true
}

/// The presets `mxt train-bc --model` accepts, with what they are.
pub const PRESETS: [(&str, &str); 12] = [
    ("mlp", "MLP 2 x 1024 on the flat mtg_v2_base_m view"),
    ("gnn", "GNN, 3 message-passing layers of 256, on mtg_v1_base_m"),
    ("transformer-v1", "MTG transformer on mtg_v1_base_m"),
    ("transformer-v2", "MTG transformer on mtg_v2_base_m (the paper's proposal, the original's BC default)"),
    ("transformer-v2-h3", "MTG transformer on mtg_v2_base_m with history H = 3 (frames stacked per row)"),
    ("mlp-v1", "MLP 2 x 1024 on the flat mtg_v1_base_m view"),
    ("token-v2-c", "tokenized MTG v2, continuous output (the paper's Token-MTG)"),
    ("token-v2-c-ln", "tokenized MTG v2, continuous output, LayerNorm after the embedding"),
    ("token-v2-d", "tokenized MTG v2, discrete output (cross-entropy over bins)"),
    ("token-v2-d-ln", "tokenized MTG v2, discrete output, LayerNorm"),
    ("token-v2-da", "tokenized MTG v2, bin-average output"),
    ("token-v2-da-ln", "tokenized MTG v2, bin-average output, LayerNorm"),
];

impl ModelConfig {
    /// The observation config and history of preset `name`.
    pub fn preset_data(name: &str) -> Result<(&'static str, usize)> {
        Ok(match name {
            "mlp" | "transformer-v2" => ("mtg_v2_base_m", 1),
            "mlp-v1" | "gnn" | "transformer-v1" => ("mtg_v1_base_m", 1),
            "transformer-v2-h3" => ("mtg_v2_base_m", 3),
            n if n.starts_with("token-v2-") && PRESETS.iter().any(|(p, _)| *p == n) => ("mtg_v2_base_m", 1),
            _ => {
                let known: Vec<&str> = PRESETS.iter().map(|(p, _)| *p).collect();
                return Err(Error::invalid(format!("model '{name}'"), format!("unknown model; known: {}", known.join(", "))));
            }
        })
    }

    /// Preset `name` with the paper's sizes (appendix table; facts section 8)
    /// for inputs of `width` columns and at most `max_rows` rows.
    pub fn preset(name: &str, width: usize, max_rows: usize) -> Result<ModelConfig> {
        let (obs_config, history) = Self::preset_data(name)?;
        let (kind, head, ln) = match name {
            "mlp" | "mlp-v1" => (ModelKind::Mlp, Head::Continuous, false),
            "gnn" => (ModelKind::Gnn, Head::Continuous, false),
            "transformer-v1" | "transformer-v2" | "transformer-v2-h3" => (ModelKind::Transformer, Head::Continuous, false),
            _ => {
                let ln = name.ends_with("-ln");
                let head = match name.trim_end_matches("-ln") {
                    "token-v2-c" => Head::Continuous,
                    "token-v2-d" => Head::Discrete,
                    _ => Head::BinAverage,
                };
                (ModelKind::Tokenized, head, ln)
            }
        };
        let (hidden, layers) = match kind {
            ModelKind::Mlp => (1024, 2),
            ModelKind::Gnn => (256, 3),
            _ => (0, 3),
        };
        if width == 0 || max_rows == 0 {
            return Err(Error::invalid(format!("model '{name}'"), "width and row count must be positive"));
        }
        Ok(ModelConfig {
            name: name.to_string(),
            kind,
            head,
            obs_config: obs_config.to_string(),
            history,
            width,
            max_rows,
            hidden,
            layers,
            d_model: 256,
            ffn: 512,
            heads: 2,
            token_dim: 64,
            bins: crate::mulaw::BINS,
            token_layer_norm: ln,
            position_embedding: true,
        })
    }

    /// Number of per-row outputs.
    pub fn outputs(&self) -> usize {
        match self.head {
            Head::Continuous => 1,
            Head::Discrete | Head::BinAverage => self.bins,
        }
    }

    /// Checks sizes that would otherwise fail inside tensor code.
    pub fn validate(&self) -> Result<()> {
        let ctx = || format!("model '{}'", self.name);
        if self.width == 0 || self.max_rows == 0 || self.layers == 0 {
            return Err(Error::invalid(ctx(), "width, row count and layer count must be positive"));
        }
        match self.kind {
            ModelKind::Mlp | ModelKind::Gnn if self.hidden == 0 => Err(Error::invalid(ctx(), "hidden width must be positive")),
            ModelKind::Transformer | ModelKind::Tokenized
                if self.heads == 0 || self.d_model == 0 || !self.d_model.is_multiple_of(self.heads) =>
            {
                Err(Error::invalid(ctx(), format!("d_model {} must be a positive multiple of heads {}", self.d_model, self.heads)))
            }
            ModelKind::Tokenized if self.bins < 2 || self.token_dim == 0 => {
                Err(Error::invalid(ctx(), "bins >= 2 and token_dim > 0 needed"))
            }
            _ => Ok(()),
        }
    }

    /// Builds the model with weights drawn from `seed`.
    pub fn init<B: Backend>(&self, seed: u64, device: &B::Device) -> Result<Policy<B>> {
        self.validate()?;
        let rng = &mut Rng::derived(seed, "model-init");
        let c = self;
        Ok(match c.kind {
            ModelKind::Mlp => Policy::Mlp(mlp::Mlp::new(rng, c.max_rows, c.width, c.hidden, c.layers, device)),
            ModelKind::Gnn => Policy::Gnn(gnn::Gnn::new(rng, c.width, c.hidden, c.layers, device)),
            ModelKind::Transformer => Policy::Transformer(transformer::Transformer::new(
                rng,
                c.max_rows,
                c.position_embedding,
                c.width,
                c.d_model,
                c.heads,
                c.ffn,
                c.layers,
                device,
            )),
            ModelKind::Tokenized => Policy::Tokenized(tokenized::Tokenized::new(
                rng,
                c.max_rows,
                c.position_embedding,
                c.width,
                c.token_dim,
                c.bins,
                c.token_layer_norm,
                c.d_model,
                c.heads,
                c.ffn,
                c.layers,
                c.outputs(),
                device,
            )),
        })
    }
}

/// Any of the models. The variants differ in size, but a policy is held
/// once per run and burn's `Module` derive needs the modules inline.
#[derive(Module, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Policy<B: Backend> {
    Mlp(mlp::Mlp<B>),
    Gnn(gnn::Gnn<B>),
    Transformer(transformer::Transformer<B>),
    Tokenized(tokenized::Tokenized<B>),
}

impl<B: Backend> Policy<B> {
    /// Per-row outputs `[batch, rows, k]` and, for the transformers, each
    /// layer's attention weights `[batch, heads, rows, rows]`.
    pub fn forward_with_attention(&self, batch: &TensorBatch<B>) -> (Tensor<B, 3>, Vec<Tensor<B, 4>>) {
        match self {
            Policy::Mlp(m) => (m.forward(batch), Vec::new()),
            Policy::Gnn(m) => (m.forward(batch), Vec::new()),
            Policy::Transformer(m) => m.forward(batch),
            Policy::Tokenized(m) => m.forward(batch),
        }
    }

    /// Per-row outputs `[batch, rows, k]`.
    pub fn forward(&self, batch: &TensorBatch<B>) -> Tensor<B, 3> {
        self.forward_with_attention(batch).0
    }
}

/// Bin centres `[bins]` in [-1, 1].
fn bin_centres<B: Backend>(bins: usize, device: &B::Device) -> Tensor<B, 1> {
    let c: Vec<f32> = (0..bins).map(|k| crate::mulaw::bin_centre(k, bins) as f32).collect();
    Tensor::from_data(TensorData::new(c, [bins]), device)
}

impl Head {
    /// Actions `[batch, rows]` in [-1, 1] from outputs `[batch, rows, k]`.
    pub fn actions<B: Backend>(self, out: Tensor<B, 3>) -> Tensor<B, 2> {
        let [b, l, k] = out.dims();
        match self {
            Head::Continuous => out.reshape([b, l]).tanh(),
            Head::Discrete => {
                let idx = out.argmax(2).reshape([b * l]);
                bin_centres::<B>(k, &idx.device()).select(0, idx).reshape([b, l])
            }
            Head::BinAverage => {
                let c = bin_centres::<B>(k, &out.device()).reshape([1, 1, k]);
                (softmax(out, 2) * c).sum_dim(2).reshape([b, l])
            }
        }
    }

    /// The behaviour-cloning loss over actuated rows only: the masked sum
    /// divided by the number of actuated rows in the batch.
    pub fn loss<B: Backend>(self, out: Tensor<B, 3>, batch: &TensorBatch<B>) -> Tensor<B, 1> {
        let mask = batch.action_mask.clone();
        let count = mask.clone().sum().clamp_min(1.0);
        let per_row = match self {
            Head::Continuous | Head::BinAverage => (self.actions(out) - batch.actions.clone()).powi_scalar(2).mul_scalar(0.5),
            Head::Discrete => {
                let [b, l, k] = out.dims();
                let target: Tensor<B, 3, Int> = batch
                    .actions
                    .clone()
                    .clamp(-1.0, 1.0)
                    .add_scalar(1.0)
                    .mul_scalar(0.5 * k as f64)
                    .floor()
                    .clamp(0.0, (k - 1) as f64)
                    .int()
                    .reshape([b, l, 1]);
                log_softmax(out, 2).gather(2, target).reshape([b, l]).neg()
            }
        };
        (per_row * mask).sum() / count
    }
}
