//! The inference-only expert file (`policy.mxtexp`): what acting needs and
//! nothing more (the observation normalizer and the policy network), about
//! 1% of a training checkpoint, which also holds the 5 x 256 value network and
//! Adam's moments. Small enough to keep in the repository, so datasets can be
//! regenerated from it (`mxt collect --experts DIR` reads `DIR/ENV/policy.mxtexp`
//! when no `expert.mxtppo` is there).
//!
//! Layout: `MXTEXP01\n`, the JSON header length (u64 LE), the JSON header,
//! then the policy parameters as f32 LE in module order (layer by layer:
//! weight, bias). Training cannot resume from it.

use std::path::Path;

use burn::tensor::backend::Backend;
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::{Error, Result};
use serde::{Deserialize, Serialize};

use super::eval::Expert;
use super::network::{Activation, Mlp};
use super::normalizer::Normalizer;
use crate::checkpoint::{export_params, import_params, read_framed, take_f32_arrays};
use crate::rng::Rng;

pub(crate) const POLICY_MAGIC: &[u8] = b"MXTEXP01\n";
/// Version of the policy file header's meaning.
pub const POLICY_FILE_FORMAT: u32 = 1;

#[derive(Serialize, Deserialize)]
struct PolicyHeader {
    format: u32,
    obs_dim: usize,
    action_dim: usize,
    policy_hidden: Vec<usize>,
    /// Absent in files written before it was recorded, which all used swish.
    #[serde(default = "Activation::legacy")]
    activation: Activation,
    min_std: f64,
    normalizer: Normalizer,
    /// The training run's description (`{"env": NAME}`), checked by loaders.
    run: serde_json::Value,
    /// The training checkpoint's counters, for the record.
    update: u64,
    env_steps: u64,
    params: Vec<usize>,
}

/// What a policy file was trained on and for how long.
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyInfo {
    pub run: serde_json::Value,
    pub update: u64,
    pub env_steps: u64,
}

/// The bytes of `expert`'s policy file.
pub fn policy_file_bytes<B: Backend>(expert: &Expert<B>, info: &PolicyInfo) -> Result<Vec<u8>> {
    let params = export_params(&expert.policy);
    let policy_hidden = expert.policy.layers.iter().skip(1).map(|l| l.weight.dims()[0]).collect();
    let header = PolicyHeader {
        format: POLICY_FILE_FORMAT,
        obs_dim: expert.obs_dim(),
        action_dim: expert.action_dim(),
        policy_hidden,
        activation: expert.policy.activation,
        min_std: expert.min_std,
        normalizer: expert.normalizer.clone(),
        run: info.run.clone(),
        update: info.update,
        env_steps: info.env_steps,
        params: params.iter().map(Vec::len).collect(),
    };
    let json = serde_json::to_vec(&header).map_err(|e| Error::invalid("expert policy file", e.to_string()))?;
    let mut bytes = Vec::with_capacity(POLICY_MAGIC.len() + 8 + json.len() + 4 * header.params.iter().sum::<usize>());
    bytes.extend_from_slice(POLICY_MAGIC);
    bytes.extend_from_slice(&(json.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&json);
    for x in params.iter().flatten() {
        bytes.extend_from_slice(&x.to_le_bytes());
    }
    Ok(bytes)
}

/// Writes `expert`'s policy file atomically.
pub fn save_policy_file<B: Backend>(expert: &Expert<B>, info: &PolicyInfo, path: &Path) -> Result<()> {
    write_atomic(path, &policy_file_bytes(expert, info)?)
}

fn parse(bytes: &[u8], file: &str) -> Result<(PolicyHeader, Vec<Vec<f32>>)> {
    let bad = |field: &str, msg: String| Error::data(file, field, msg);
    let (h, mut payload): (PolicyHeader, &[u8]) = read_framed(bytes, POLICY_MAGIC, "expert policy file", file)?;
    if h.format != POLICY_FILE_FORMAT {
        return Err(bad("format", format!("expert policy file format {} is not the supported {POLICY_FILE_FORMAT}", h.format)));
    }
    if h.normalizer.dim() != h.obs_dim {
        return Err(bad("normalizer", format!("{} dimensions for {} observations", h.normalizer.dim(), h.obs_dim)));
    }
    if !(h.min_std.is_finite() && h.min_std >= 0.0) {
        return Err(bad("min_std", format!("{} is not a finite non-negative number", h.min_std)));
    }
    let total = h.params.iter().try_fold(0usize, |acc, &k| acc.checked_add(k)).and_then(|n| n.checked_mul(4));
    if total != Some(payload.len()) {
        return Err(bad("payload", format!("{} bytes; the header describes {total:?}", payload.len())));
    }
    let params = take_f32_arrays(&mut payload, &h.params);
    Ok((h, params))
}

/// The run description and counters of policy file bytes.
pub fn policy_info_of_bytes(bytes: &[u8], file: &str) -> Result<PolicyInfo> {
    let (h, _) = parse(bytes, file)?;
    Ok(PolicyInfo { run: h.run, update: h.update, env_steps: h.env_steps })
}

/// Parses policy file bytes; `file` names them in errors.
pub fn expert_from_policy_bytes<B: Backend>(bytes: &[u8], file: &str, device: &B::Device) -> Result<(Expert<B>, PolicyInfo)> {
    let (h, params) = parse(bytes, file)?;
    // The initial weights are replaced; the generator only shapes the layers.
    let shape = Mlp::new(&mut Rng::new(0), h.obs_dim, &h.policy_hidden, 2 * h.action_dim, h.activation, device);
    let policy = import_params(shape, params, file)?;
    let expert = Expert { policy, normalizer: h.normalizer, min_std: h.min_std, device: device.clone() };
    Ok((expert, PolicyInfo { run: h.run, update: h.update, env_steps: h.env_steps }))
}

/// Loads a policy file.
pub fn load_policy_file<B: Backend>(path: &Path, device: &B::Device) -> Result<(Expert<B>, PolicyInfo)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    expert_from_policy_bytes(&bytes, &path.display().to_string(), device)
}
