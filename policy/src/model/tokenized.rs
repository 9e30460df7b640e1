//! Tokenized MTG v2 (paper appendix, after Gato): every observation value of
//! a row becomes a token (mu-law, [`BINS`](crate::mulaw::BINS) bins); tokens
//! share one embedding table; a row's token embeddings, concatenated in column
//! order, are projected to the row embedding (optionally LayerNorm-ed), and
//! the rows go through the same encoder as the MTG transformer. Outputs per
//! row: continuous (C, one value, tanh outside), or logits over action bins,
//! read as the arg-max bin (D) or the probability-weighted bin average (DA).

use burn::module::{Module, Param};
use burn::nn::{LayerNorm, Linear};
use burn::tensor::backend::Backend;
use burn::tensor::{Int, Tensor};

use super::layers::{dense, layer_norm, param2, rows, Encoder, Init};
use crate::batch::TensorBatch;
use crate::mulaw::{M, MU};
use crate::rng::Rng;

/// Standard deviation of the token embedding at init (the GPT/BERT
/// convention). With unit-variance embeddings the projection's wide fan-in
/// (`F x token_dim`) made the first Adam steps swing the outputs into tanh
/// saturation; at 0.02 the reduced-size test model reaches R^2 0.99 instead of 0.96.
pub const TOKEN_INIT_STD: f64 = 0.02;

#[derive(Module, Debug)]
pub struct Tokenized<B: Backend> {
    /// `[bins, token_dim]`, normal with std [`TOKEN_INIT_STD`] at init.
    pub tokens: Param<Tensor<B, 2>>,
    /// `F * token_dim -> d`.
    pub project: Linear<B>,
    /// The optional LayerNorm after the embedding (the paper's "LN" variants).
    pub norm: Option<LayerNorm<B>>,
    pub encoder: Encoder<B>,
    /// `2 d -> outputs` (1 or the number of bins), on `concat(encoding, row embedding)`;
    /// kernel uniform on [0, 0.1) as the MTG transformer's decoder.
    pub decode: Linear<B>,
    pub bins: usize,
}

impl<B: Backend> Tokenized<B> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        rng: &mut Rng,
        max_rows: usize,
        position_embedding: bool,
        width: usize,
        token_dim: usize,
        bins: usize,
        layer_norm_after_embedding: bool,
        d: usize,
        heads: usize,
        ffn: usize,
        layers: usize,
        outputs: usize,
        device: &B::Device,
    ) -> Self {
        Tokenized {
            tokens: param2(rng, bins, token_dim, Init::Normal(TOKEN_INIT_STD), device),
            project: dense(rng, width * token_dim, d, Init::LecunNormal, device),
            norm: layer_norm_after_embedding.then(|| layer_norm(d, device)),
            encoder: Encoder::new(rng, max_rows, position_embedding, d, heads, ffn, layers, device),
            decode: dense(rng, 2 * d, outputs, Init::Uniform(0.0, 0.1), device),
            bins,
        }
    }

    /// The tokens `[batch, rows, width]` of an observation.
    pub fn tokenize(&self, x: Tensor<B, 3>) -> Tensor<B, 3, Int> {
        let mu = x.clone().sign() * x.abs().mul_scalar(MU).add_scalar(1.0).log().div_scalar((M * MU).ln_1p());
        let bins = self.bins as f64;
        mu.clamp(-1.0, 1.0).add_scalar(1.0).mul_scalar(0.5 * bins).floor().clamp(0.0, bins - 1.0).int()
    }

    /// `[batch, rows, outputs]` and each layer's attention weights.
    pub fn forward(&self, batch: &TensorBatch<B>) -> (Tensor<B, 3>, Vec<Tensor<B, 4>>) {
        let [b, l, f] = batch.obs.dims();
        let ids = self.tokenize(batch.masked_obs()).reshape([b, l * f]);
        let [_, td] = self.tokens.dims();
        let e = burn::tensor::module::embedding(self.tokens.val(), ids).reshape([b, l, f * td]);
        let mut z0 = rows(&self.project, e);
        if let Some(norm) = &self.norm {
            z0 = norm.forward(z0);
        }
        let (z, weights) = self.encoder.forward(z0.clone(), batch.attention_blocked.clone());
        (rows(&self.decode, Tensor::cat(vec![z, z0], 2)), weights)
    }
}
