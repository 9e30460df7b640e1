//! Building blocks with the original's initialisers, drawn from the
//! project's own seeded generator so a model is the same on every backend.

use burn::module::{Module, Param};
use burn::nn::{LayerNorm, LayerNormConfig, Linear};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::backend::Backend;
use burn::tensor::{Bool, Tensor, TensorData};

use crate::rng::Rng;

/// Flax's LayerNorm epsilon (the original's).
pub const LN_EPSILON: f64 = 1e-6;

/// How a kernel is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// Flax `lecun_normal`: truncated normal (+-2 sigma), variance 1/fan_in.
    LecunNormal,
    /// Flax `lecun_uniform`: uniform, variance 1/fan_in.
    LecunUniform,
    /// Uniform on [lo, hi).
    Uniform(f64, f64),
    /// Normal with this standard deviation.
    Normal(f64),
}

/// `n` values of `init` for a kernel with fan-in `fan_in`.
pub fn draw(rng: &mut Rng, n: usize, fan_in: usize, init: Init) -> Vec<f32> {
    let fan_in = fan_in.max(1) as f64;
    (0..n)
        .map(|_| match init {
            Init::LecunNormal => {
                // Flax divides by the std of a standard normal truncated at 2.
                let std = (1.0 / fan_in).sqrt() / 0.879_625_661_034_239_8;
                loop {
                    let z = rng.normal();
                    if z.abs() <= 2.0 {
                        break (z * std) as f32;
                    }
                }
            }
            Init::LecunUniform => {
                let a = (3.0 / fan_in).sqrt();
                rng.range(-a, a) as f32
            }
            Init::Uniform(lo, hi) => rng.range(lo, hi) as f32,
            Init::Normal(std) => (rng.normal() * std) as f32,
        })
        .collect()
}

/// A learned parameter `[a, b]` drawn from `init` (fan-in `a`).
pub fn param2<B: Backend>(rng: &mut Rng, a: usize, b: usize, init: Init, device: &B::Device) -> Param<Tensor<B, 2>> {
    Param::from_tensor(Tensor::from_data(TensorData::new(draw(rng, a * b, a, init), [a, b]), device))
}

/// A dense layer `d_in -> d_out` with kernel `init` and zero bias.
pub fn dense<B: Backend>(rng: &mut Rng, d_in: usize, d_out: usize, init: Init, device: &B::Device) -> Linear<B> {
    Linear { weight: param2(rng, d_in, d_out, init, device), bias: Some(Param::from_tensor(Tensor::zeros([d_out], device))) }
}

/// `layer` on `[batch, rows, d]` as one `[batch * rows, d]` matrix product
/// (a rank-3 input would be multiplied sample by sample, re-packing the kernel each time).
pub fn rows<B: Backend>(layer: &Linear<B>, x: Tensor<B, 3>) -> Tensor<B, 3> {
    let [b, l, d] = x.dims();
    let y = layer.forward(x.reshape([b * l, d]));
    let [_, k] = y.dims();
    y.reshape([b, l, k])
}

/// Flax-default LayerNorm (scale 1, bias 0, epsilon 1e-6).
pub fn layer_norm<B: Backend>(d: usize, device: &B::Device) -> LayerNorm<B> {
    LayerNormConfig::new(d).with_epsilon(LN_EPSILON).init(device)
}

/// Multi-head self-attention with biased Q/K/V/out projections (the original's).
#[derive(Module, Debug)]
pub struct SelfAttention<B: Backend> {
    pub query: Linear<B>,
    pub key: Linear<B>,
    pub value: Linear<B>,
    pub output: Linear<B>,
    pub heads: usize,
}

impl<B: Backend> SelfAttention<B> {
    /// Lecun-normal projections `d -> d`.
    pub fn new(rng: &mut Rng, d: usize, heads: usize, device: &B::Device) -> Self {
        SelfAttention {
            query: dense(rng, d, d, Init::LecunNormal, device),
            key: dense(rng, d, d, Init::LecunNormal, device),
            value: dense(rng, d, d, Init::LecunNormal, device),
            output: dense(rng, d, d, Init::LecunNormal, device),
            heads,
        }
    }

    /// `x`: `[batch, rows, d]`; `blocked`: `[batch, rows, rows]`, true where a
    /// query may not see a key. Blocked scores become the float32 minimum
    /// before the softmax (as the original), so a fully blocked query row
    /// attends uniformly. Returns the output and the weights `[batch, heads, rows, rows]`.
    pub fn forward(&self, x: Tensor<B, 3>, blocked: Tensor<B, 3, Bool>) -> (Tensor<B, 3>, Tensor<B, 4>) {
        let [b, l, d] = x.dims();
        let h = self.heads;
        let dk = d / h;
        let split = |t: Tensor<B, 3>| t.reshape([b, l, h, dk]).swap_dims(1, 2);
        let q = split(rows(&self.query, x.clone()));
        let k = split(rows(&self.key, x.clone()));
        let v = split(rows(&self.value, x));
        let scores = q.matmul(k.swap_dims(2, 3)).div_scalar((dk as f64).sqrt());
        let blocked = blocked.unsqueeze_dim::<4>(1).repeat_dim(1, h);
        let weights = softmax(scores.mask_fill(blocked, f32::MIN), 3);
        let ctx = weights.clone().matmul(v).swap_dims(1, 2).reshape([b, l, d]);
        (rows(&self.output, ctx), weights)
    }
}

/// Post-norm encoder layer: `x = LN(x + MHA(x)); x = LN(x + W2 relu(W1 x))`.
#[derive(Module, Debug)]
pub struct EncoderLayer<B: Backend> {
    pub attention: SelfAttention<B>,
    pub norm1: LayerNorm<B>,
    pub ff1: Linear<B>,
    pub ff2: Linear<B>,
    pub norm2: LayerNorm<B>,
}

impl<B: Backend> EncoderLayer<B> {
    pub fn new(rng: &mut Rng, d: usize, heads: usize, ffn: usize, device: &B::Device) -> Self {
        EncoderLayer {
            attention: SelfAttention::new(rng, d, heads, device),
            norm1: layer_norm(d, device),
            ff1: dense(rng, d, ffn, Init::LecunNormal, device),
            ff2: dense(rng, ffn, d, Init::LecunNormal, device),
            norm2: layer_norm(d, device),
        }
    }

    pub fn forward(&self, x: Tensor<B, 3>, blocked: Tensor<B, 3, Bool>) -> (Tensor<B, 3>, Tensor<B, 4>) {
        let (a, w) = self.attention.forward(x.clone(), blocked);
        let x = self.norm1.forward(x + a);
        let f = rows(&self.ff2, relu(rows(&self.ff1, x.clone())));
        (self.norm2.forward(x + f), w)
    }
}

/// The row encoder shared by every transformer model: learned position
/// embedding (fixed row count; absent in the paper's "w/o PE" ablation),
/// post-norm layers, final LayerNorm.
#[derive(Module, Debug)]
pub struct Encoder<B: Backend> {
    /// `[max_rows, d]`, standard normal at init; `None` without position embedding.
    pub position: Option<Param<Tensor<B, 2>>>,
    pub layers: Vec<EncoderLayer<B>>,
    pub norm: LayerNorm<B>,
}

impl<B: Backend> Encoder<B> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        rng: &mut Rng,
        max_rows: usize,
        position_embedding: bool,
        d: usize,
        heads: usize,
        ffn: usize,
        layers: usize,
        device: &B::Device,
    ) -> Self {
        Encoder {
            position: position_embedding.then(|| param2(rng, max_rows, d, Init::Normal(1.0), device)),
            layers: (0..layers).map(|_| EncoderLayer::new(rng, d, heads, ffn, device)).collect(),
            norm: layer_norm(d, device),
        }
    }

    /// `z0`: embedded rows `[batch, rows, d]` with rows <= max_rows.
    /// Returns the encoding and each layer's attention weights.
    pub fn forward(&self, z0: Tensor<B, 3>, blocked: Tensor<B, 3, Bool>) -> (Tensor<B, 3>, Vec<Tensor<B, 4>>) {
        let [_, l, d] = z0.dims();
        let mut x = match &self.position {
            Some(p) => z0 + p.val().slice([0..l, 0..d]).unsqueeze_dim::<3>(0),
            None => z0,
        };
        let mut weights = Vec::with_capacity(self.layers.len());
        for layer in &self.layers {
            let (y, w) = layer.forward(x, blocked.clone());
            x = y;
            weights.push(w);
        }
        (self.norm.forward(x), weights)
    }
}
