//! Checkpoints: one file holding the model config, the training state (step,
//! batch RNG, Adam moments) and every parameter as raw little-endian f32, so
//! a resumed run continues bit for bit.
//!
//! Layout: the magic line `MXTCKPT1\n`, the header length as u64 LE, the
//! header (JSON), then the payload: parameters in module visit order, then
//! Adam's first moments, then its second moments, each a flat f32 array
//! whose length the header lists.

use std::path::Path;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::backend::Backend;
use burn::tensor::{Tensor, TensorData};
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::model::{ModelConfig, Policy};
use crate::optim::AdamState;

const MAGIC: &[u8] = b"MXTCKPT1\n";
/// Version of the header's meaning.
pub const CHECKPOINT_FORMAT: u32 = 1;

/// The JSON header of a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub format: u32,
    pub model: ModelConfig,
    /// Free-form training state owned by the trainer (step, RNG, run options).
    pub training: serde_json::Value,
    /// Element count of each parameter, in payload order.
    pub params: Vec<usize>,
    /// Adam's step count; `null` without optimizer state.
    pub adam_t: Option<u64>,
}

/// A checkpoint in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    pub header: Header,
    pub params: Vec<Vec<f32>>,
    pub adam: Option<AdamState>,
}

struct Export {
    out: Vec<Vec<f32>>,
}

impl<B: Backend> ModuleVisitor<B> for Export {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<B, D>>) {
        self.out.push(param.val().to_data().convert::<f32>().to_vec::<f32>().unwrap_or_default());
    }
}

struct Import {
    values: std::vec::IntoIter<Vec<f32>>,
    error: Option<String>,
    index: usize,
}

impl<B: Backend> ModuleMapper<B> for Import {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<B, D>>) -> Param<Tensor<B, D>> {
        let (id, tensor, mapper) = param.consume();
        let i = self.index;
        self.index += 1;
        let dims = tensor.dims();
        let n: usize = dims.iter().product();
        match self.values.next() {
            Some(v) if v.len() == n => {
                let t = Tensor::from_data(TensorData::new(v, dims), &tensor.device());
                let t = if tensor.is_require_grad() { t.require_grad() } else { t };
                Param::from_mapped_value(id, t, mapper)
            }
            Some(v) => {
                self.error.get_or_insert(format!("parameter {i} has {} values, the model expects {n} ({dims:?})", v.len()));
                Param::from_mapped_value(id, tensor, mapper)
            }
            None => {
                self.error.get_or_insert(format!("the checkpoint has {i} parameters, the model more"));
                Param::from_mapped_value(id, tensor, mapper)
            }
        }
    }
}

/// Every float parameter of `module`, in visit order.
pub fn export_params<B: Backend, M: Module<B>>(module: &M) -> Vec<Vec<f32>> {
    let mut e = Export { out: Vec::new() };
    module.visit::<Export>(&mut e);
    e.out
}

/// `module` with its parameters replaced by `params` (visit order), checking counts.
pub fn import_params<B: Backend, M: Module<B>>(module: M, params: Vec<Vec<f32>>, file: &str) -> Result<M> {
    let total = params.len();
    let mut imp = Import { values: params.into_iter(), error: None, index: 0 };
    let module = module.map(&mut imp);
    if imp.error.is_none() && imp.index != total {
        imp.error = Some(format!("the checkpoint has {total} parameters, the model {}", imp.index));
    }
    match imp.error {
        Some(e) => Err(Error::data(file, "params", e)),
        None => Ok(module),
    }
}

impl Checkpoint {
    /// The model alone: no optimizer moments and no training state, so it
    /// loads for inference and fine-tuning (`--init`) but not for `--resume`.
    pub fn inference_only(&self) -> Checkpoint {
        Checkpoint {
            header: Header { training: serde_json::Value::Null, adam_t: None, ..self.header.clone() },
            params: self.params.clone(),
            adam: None,
        }
    }

    /// Writes the checkpoint atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let header = serde_json::to_vec(&self.header).map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
        let mut bytes = Vec::with_capacity(MAGIC.len() + 8 + header.len() + 4 * self.params.iter().map(Vec::len).sum::<usize>() * 3);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&(header.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&header);
        let mut put = |vs: &[Vec<f32>]| {
            for v in vs {
                for x in v {
                    bytes.extend_from_slice(&x.to_le_bytes());
                }
            }
        };
        put(&self.params);
        if let Some(a) = &self.adam {
            put(&a.m);
            put(&a.v);
        }
        write_atomic(path, &bytes)
    }

    /// Reads a checkpoint written by [`Checkpoint::save`].
    pub fn load(path: &Path) -> Result<Checkpoint> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(&bytes, &file)
    }

    /// Parses checkpoint bytes; `file` names them in errors.
    pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Checkpoint> {
        let bad = |field: &str, msg: String| Error::data(file, field, msg);
        let (header, rest): (Header, &[u8]) = read_framed(bytes, MAGIC, "checkpoint", file)?;
        if header.format != CHECKPOINT_FORMAT {
            return Err(bad("format", format!("checkpoint format {} is not the supported {CHECKPOINT_FORMAT}", header.format)));
        }
        let mut payload = rest;
        let copies = if header.adam_t.is_some() { 3 } else { 1 };
        let expected = header
            .params
            .iter()
            .try_fold(0usize, |a, &b| a.checked_add(b))
            .and_then(|n| n.checked_mul(4 * copies))
            .ok_or_else(|| bad("params", "parameter sizes overflow".into()))?;
        if payload.len() != expected {
            return Err(bad("payload", format!("{} bytes; the header describes {expected}", payload.len())));
        }
        let mut take = |sizes: &[usize]| take_f32_arrays(&mut payload, sizes);
        let params = take(&header.params);
        let adam = header.adam_t.map(|t| {
            let m = take(&header.params);
            let v = take(&header.params);
            AdamState { t, m, v }
        });
        Ok(Checkpoint { header, params, adam })
    }

    /// The model of this checkpoint on `device`.
    pub fn model<B: Backend>(&self, device: &B::Device, file: &str) -> Result<Policy<B>> {
        let model = self.header.model.init::<B>(0, device)?;
        import_params(model, self.params.clone(), file)
    }
}

/// The JSON header and the payload of a file framed as `magic`, the header
/// length (u64 LE), the JSON header, the payload: the layout every mxt
/// checkpoint kind shares. `kind` names the file kind in errors.
pub(crate) fn read_framed<'a, H: serde::de::DeserializeOwned>(
    bytes: &'a [u8],
    magic: &[u8],
    kind: &str,
    file: &str,
) -> Result<(H, &'a [u8])> {
    let bad = |field: &str, msg: String| Error::data(file, field, msg);
    let Some(rest) = bytes.strip_prefix(magic) else {
        let name = String::from_utf8_lossy(magic);
        return Err(bad("magic", format!("not an mxt {kind} (missing {} header)", name.trim_end())));
    };
    let len: [u8; 8] = rest.get(..8).and_then(|s| s.try_into().ok()).ok_or_else(|| bad("header", "truncated".into()))?;
    let hlen = usize::try_from(u64::from_le_bytes(len)).map_err(|_| bad("header", "length out of range".into()))?;
    let json = rest.get(8..8usize.saturating_add(hlen)).ok_or_else(|| bad("header", "truncated".into()))?;
    let header = serde_json::from_slice(json).map_err(|e| bad("header", e.to_string()))?;
    Ok((header, &rest[8 + hlen..]))
}

/// Reads one little-endian f32 array per size from the front of `payload`
/// and advances it (the caller has checked that the sizes fit).
pub(crate) fn take_f32_arrays(payload: &mut &[u8], sizes: &[usize]) -> Vec<Vec<f32>> {
    sizes
        .iter()
        .map(|&k| {
            let (head, tail) = payload.split_at(4 * k);
            *payload = tail;
            head.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
        })
        .collect()
}
