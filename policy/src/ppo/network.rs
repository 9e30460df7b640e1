//! PPO's actor-critic: two separate MLPs on the normalized observation,
//! lecun-uniform kernels and zero biases, an activation between layers; the
//! policy outputs `2 x action_dim` (loc, raw scale), the value one number.
//! The original's `ppo_mlp.py` uses ReLU and (256, 256) for both networks
//! (`PpoConfig::brax`); Brax's own PPO default, which the first kept experts
//! were trained with, is swish with 4 x 32 and 5 x 256 (docs/fidelity.md).

use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::activation::{relu, silu};
use burn::tensor::backend::Backend;
use burn::tensor::Tensor;
use serde::{Deserialize, Serialize};

use crate::model::layers::{dense, Init};
use crate::rng::Rng;

/// The nonlinearity between an MLP's layers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `max(x, 0)`: the original's `linen.relu`.
    #[default]
    Relu,
    /// `x sigmoid(x)` (silu): Brax's default, and what files written
    /// before the activation was recorded used.
    Swish,
}

impl Activation {
    /// What checkpoints and policy files without an `activation` field were trained with.
    pub fn legacy() -> Activation {
        Activation::Swish
    }

    pub fn parse(name: &str) -> Option<Activation> {
        match name {
            "relu" => Some(Activation::Relu),
            "swish" | "silu" => Some(Activation::Swish),
            _ => None,
        }
    }

    pub fn apply<B: Backend>(self, x: Tensor<B, 2>) -> Tensor<B, 2> {
        match self {
            Activation::Relu => relu(x),
            Activation::Swish => silu(x),
        }
    }
}

/// Dense layers with the activation between them (none after the last).
#[derive(Module, Debug)]
pub struct Mlp<B: Backend> {
    pub layers: Vec<Linear<B>>,
    /// Not a parameter: shapes the forward pass only.
    pub activation: Activation,
}

impl<B: Backend> Mlp<B> {
    /// `d_in -> hidden... -> d_out`.
    pub fn new(rng: &mut Rng, d_in: usize, hidden: &[usize], d_out: usize, activation: Activation, device: &B::Device) -> Self {
        let mut sizes = vec![d_in];
        sizes.extend_from_slice(hidden);
        sizes.push(d_out);
        Mlp { layers: sizes.windows(2).map(|w| dense(rng, w[0], w[1], Init::LecunUniform, device)).collect(), activation }
    }

    pub fn forward(&self, mut x: Tensor<B, 2>) -> Tensor<B, 2> {
        let last = self.layers.len().saturating_sub(1);
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i < last {
                x = self.activation.apply(x);
            }
        }
        x
    }
}

/// The policy and value networks, trained by one optimizer (as Brax).
#[derive(Module, Debug)]
pub struct ActorCritic<B: Backend> {
    pub policy: Mlp<B>,
    pub value: Mlp<B>,
}

impl<B: Backend> ActorCritic<B> {
    /// Weights drawn from `seed` (policy first, then value).
    pub fn new(
        seed: u64,
        obs_dim: usize,
        action_dim: usize,
        policy_hidden: &[usize],
        value_hidden: &[usize],
        activation: Activation,
        device: &B::Device,
    ) -> Self {
        let mut rng = Rng::derived(seed, "ppo-weights");
        let policy = Mlp::new(&mut rng, obs_dim, policy_hidden, 2 * action_dim, activation, device);
        let value = Mlp::new(&mut rng, obs_dim, value_hidden, 1, activation, device);
        ActorCritic { policy, value }
    }

    /// Policy outputs `[n, 2 x action_dim]` for normalized observations `[n, obs_dim]`.
    pub fn policy_out(&self, obs: Tensor<B, 2>) -> Tensor<B, 2> {
        self.policy.forward(obs)
    }

    /// Values `[n]`.
    pub fn value(&self, obs: Tensor<B, 2>) -> Tensor<B, 1> {
        self.value.forward(obs).squeeze_dim::<1>(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    type Cpu = burn::backend::NdArray<f32>;

    /// One hidden layer with known weights: the output is `sum_j act(x w_j)`.
    fn two_layer(activation: Activation) -> Mlp<Cpu> {
        let dev = Default::default();
        let mut m = Mlp::<Cpu>::new(&mut Rng::new(1), 1, &[2], 1, activation, &dev);
        let w = |v: Vec<f32>, shape: [usize; 2]| burn::module::Param::from_tensor(Tensor::from_data(TensorData::new(v, shape), &dev));
        let b = |v: Vec<f32>| burn::module::Param::from_tensor(Tensor::from_data(TensorData::new(v.clone(), [v.len()]), &dev));
        m.layers[0].weight = w(vec![1.0, -1.0], [1, 2]);
        m.layers[0].bias = Some(b(vec![0.0, 0.0]));
        m.layers[1].weight = w(vec![1.0, 1.0], [2, 1]);
        m.layers[1].bias = Some(b(vec![0.0]));
        m
    }

    fn out(m: &Mlp<Cpu>, x: f32) -> f32 {
        let t = Tensor::<Cpu, 2>::from_data(TensorData::new(vec![x], [1, 1]), &Default::default());
        m.forward(t).into_data().to_vec::<f32>().unwrap()[0]
    }

    #[test]
    fn activation_is_the_configured_one() {
        // relu(2) + relu(-2) = 2; silu(2) + silu(-2) = 2 (tanh(1)) = 1.5232.
        assert_eq!(out(&two_layer(Activation::Relu), 2.0), 2.0);
        assert!((out(&two_layer(Activation::Swish), 2.0) - 2.0 * 1f32.tanh()).abs() < 1e-5);
        assert_eq!(Activation::parse("relu"), Some(Activation::Relu));
        assert_eq!(Activation::parse("swish"), Some(Activation::Swish));
        assert_eq!(Activation::parse("tanh"), None);
    }
}
