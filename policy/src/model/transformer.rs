//! The MTG transformer (facts section 8, `transformer_pe`): `Dense(F -> d)`
//! scaled by `sqrt(F)`, learned position embedding, post-norm layers, final
//! LayerNorm, decoder on `concat(encoding, raw row features) -> 1` per row.
//! tanh is applied outside (in the loss and when acting).

use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::backend::Backend;
use burn::tensor::Tensor;

use super::layers::{dense, rows, Encoder, Init};
use crate::batch::TensorBatch;
use crate::rng::Rng;

#[derive(Module, Debug)]
pub struct Transformer<B: Backend> {
    /// Kernel uniform on [0, 0.1), bias 0 (the original's).
    pub embed: Linear<B>,
    pub encoder: Encoder<B>,
    /// On `d + F` inputs; kernel uniform on [0, 0.1), bias 0.
    pub decode: Linear<B>,
    /// `sqrt(F)`.
    pub input_scale: f64,
}

impl<B: Backend> Transformer<B> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        rng: &mut Rng,
        max_rows: usize,
        position_embedding: bool,
        width: usize,
        d: usize,
        heads: usize,
        ffn: usize,
        layers: usize,
        device: &B::Device,
    ) -> Self {
        Transformer {
            embed: dense(rng, width, d, Init::Uniform(0.0, 0.1), device),
            encoder: Encoder::new(rng, max_rows, position_embedding, d, heads, ffn, layers, device),
            decode: dense(rng, d + width, 1, Init::Uniform(0.0, 0.1), device),
            input_scale: (width as f64).sqrt(),
        }
    }

    /// `[batch, rows, 1]` and each layer's attention weights.
    pub fn forward(&self, batch: &TensorBatch<B>) -> (Tensor<B, 3>, Vec<Tensor<B, 4>>) {
        let x = batch.masked_obs();
        let z0 = rows(&self.embed, x.clone()).mul_scalar(self.input_scale);
        let (z, weights) = self.encoder.forward(z0, batch.attention_blocked.clone());
        (rows(&self.decode, Tensor::cat(vec![z, x], 2)), weights)
    }
}
