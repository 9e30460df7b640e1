//! Inference: a checkpoint and MTG observations in, actions (ctrl order, per
//! environment) out; and the attention weights of every layer.

use std::path::Path;

use burn::tensor::backend::Backend;
use mxt_compiler::mtg::Mtg;
use mxt_compiler::{Error, Result};

use crate::batch::HostBatch;
use crate::checkpoint::Checkpoint;
use crate::graph::EnvGraph;
use crate::model::{ModelConfig, Policy};

/// A loaded policy.
pub struct Inference<B: Backend> {
    pub model: Policy<B>,
    pub config: ModelConfig,
    device: B::Device,
}

/// Attention weights of one sample: `layers x heads x n x n` over its `n` real rows.
#[derive(Clone, Debug, PartialEq)]
pub struct AttentionMaps {
    pub rows: usize,
    /// `weights[layer][head][query * rows + key]`.
    pub weights: Vec<Vec<Vec<f32>>>,
}

/// The history observation of one environment from `frames` (newest first),
/// each a flat `rows x width` observation as `Mtg::observe` returns it.
pub fn stack_history(frames: &[&[f64]], rows: usize, width: usize) -> Result<Vec<f32>> {
    let h = frames.len();
    if let Some(f) = frames.iter().find(|f| f.len() != rows * width) {
        return Err(Error::invalid("history", format!("a frame of {} values; expected {rows} x {width}", f.len())));
    }
    let mut out = vec![0.0f32; rows * width * h];
    for (k, f) in frames.iter().enumerate() {
        for r in 0..rows {
            for c in 0..width {
                out[r * width * h + k * width + c] = f[r * width + c] as f32;
            }
        }
    }
    Ok(out)
}

impl<B: Backend> Inference<B> {
    /// The policy of checkpoint `path`.
    pub fn load(path: &Path, device: &B::Device) -> Result<Self> {
        let ck = Checkpoint::load(path)?;
        let model = ck.model::<B>(device, &path.display().to_string())?;
        Ok(Inference { model, config: ck.header.model, device: device.clone() })
    }

    /// A policy held in memory.
    pub fn new(model: Policy<B>, config: ModelConfig, device: &B::Device) -> Self {
        Inference { model, config, device: device.clone() }
    }

    /// The environment view this policy needs of `mtg`.
    pub fn graph(&self, mtg: &Mtg) -> Result<EnvGraph> {
        EnvGraph::new(mtg, &self.config.obs_config)
    }

    fn batch(&self, items: &[(&EnvGraph, &[f32])]) -> Result<HostBatch> {
        if let Some((g, _)) = items.iter().find(|(g, _)| g.config != self.config.obs_config) {
            return Err(Error::invalid(
                format!("policy '{}'", self.config.name),
                format!("observation of {} in config {}; the policy reads {}", g.env, g.config, self.config.obs_config),
            ));
        }
        let graphs: Vec<&EnvGraph> = items.iter().map(|i| i.0).collect();
        let obs: Vec<&[f32]> = items.iter().map(|i| i.1).collect();
        HostBatch::from_observations(&graphs, &obs, self.config.width, self.config.max_rows)
    }

    /// Actions (ctrl order) of each `(environment, observation)`; the
    /// observation is row-major `rows x width` (with history, each row's frames newest first).
    pub fn act(&self, items: &[(&EnvGraph, &[f32])]) -> Result<Vec<Vec<f32>>> {
        let hb = self.batch(items)?;
        let out = self.model.forward(&hb.to_device::<B>(&self.device));
        self.actions(items, hb.rows, out)
    }

    /// Each item's actions from the policy's per-row output over `rows` padded rows.
    fn actions(&self, items: &[(&EnvGraph, &[f32])], rows: usize, out: burn::tensor::Tensor<B, 3>) -> Result<Vec<Vec<f32>>> {
        let per_row = self.config.head.actions(out).into_data().convert::<f32>().to_vec::<f32>().unwrap_or_default();
        items.iter().enumerate().map(|(i, (g, _))| g.actions_from_rows(&per_row[i * rows..(i + 1) * rows])).collect()
    }

    /// Attention weights of each layer for each item (empty for the MLP and GNN).
    pub fn attention(&self, items: &[(&EnvGraph, &[f32])]) -> Result<Vec<AttentionMaps>> {
        Ok(self.act_with_attention(items)?.1)
    }

    /// [`act`](Self::act) and [`attention`](Self::attention) from one forward pass.
    pub fn act_with_attention(&self, items: &[(&EnvGraph, &[f32])]) -> Result<(Vec<Vec<f32>>, Vec<AttentionMaps>)> {
        let hb = self.batch(items)?;
        let (out, layers) = self.model.forward_with_attention(&hb.to_device::<B>(&self.device));
        let l = hb.rows;
        let actions = self.actions(items, l, out)?;
        let per_layer: Vec<(usize, Vec<f32>)> = layers
            .into_iter()
            .map(|w| {
                let heads = w.dims()[1];
                (heads, w.into_data().convert::<f32>().to_vec::<f32>().unwrap_or_default())
            })
            .collect();
        let maps = hb
            .real_rows
            .iter()
            .enumerate()
            .map(|(i, &n)| AttentionMaps {
                rows: n,
                weights: per_layer
                    .iter()
                    .map(|(heads, w)| {
                        (0..*heads)
                            .map(|h| {
                                let base = (i * heads + h) * l * l;
                                (0..n).flat_map(|q| w[base + q * l..base + q * l + n].iter().copied()).collect()
                            })
                            .collect()
                    })
                    .collect(),
            })
            .collect();
        Ok((actions, maps))
    }
}
