//! The PPO loop (Brax v1's `ppo.train`): each update collects
//! `unrolls_per_update` unrolls of `unroll_length` steps from every
//! environment with the current policy, folds their observations into the
//! normalizer, then runs `update_epochs` passes of `num_minibatches`
//! minibatches of `batch_size` sequences (shuffled), one Adam step each.
//!
//! Bit-identical resume: a checkpoint holds the parameters, Adam's moments,
//! the normalizer (f64), the generator state and the counters. The
//! environments' state is not saved; instead the batch is reset (seed
//! derived from the run seed and the update index, or the run seed alone
//! with `fixed_goals`) at every multiple of
//! `checkpoint_every`, where an uninterrupted run resets too. So resuming
//! from any periodic checkpoint reproduces the uninterrupted run bit for bit.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::AutodiffModule;
use burn::tensor::backend::AutodiffBackend;
use burn::tensor::backend::Backend;
use burn::tensor::{Int, Tensor, TensorData};
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::{Error, Result};
use serde::{Deserialize, Serialize};

use super::dist::{entropy_t, log_prob, log_prob_t, scale_of, split};
use super::eval::{EvalResult, Expert};
use super::gae::gae;
use super::network::ActorCritic;
use super::normalizer::Normalizer;
use super::policy_file::{expert_from_policy_bytes, policy_info_of_bytes, save_policy_file, PolicyInfo, POLICY_MAGIC};
use super::{EnvStep, Envs, PpoConfig};
use crate::checkpoint::{export_params, import_params, read_framed};
use crate::optim::{Adam, AdamState};
use crate::plot::{smooth, window_for, write_line_chart, LineChart, Series, Style, TAB_BLUE, TAB_ORANGE};
use crate::rng::Rng;

const MAGIC: &[u8] = b"MXTPPO01\n";
/// Version of the PPO checkpoint header's meaning.
pub const PPO_CHECKPOINT_FORMAT: u32 = 1;
/// Batched steps an evaluation may take before it is an error.
pub const EVAL_MAX_STEPS: u64 = 1_000_000;

/// One update's data: sequences `s = unroll * num_envs + env`.
struct Rollout {
    seqs: usize,
    t: usize,
    /// `seqs x (t + 1) x obs_dim`, raw.
    obs: Vec<f64>,
    /// Pre-tanh actions, `seqs x t x action_dim`.
    raw: Vec<f64>,
    /// Behaviour log-probabilities, `seqs x t`.
    logp: Vec<f64>,
    reward: Vec<f64>,
    termination: Vec<bool>,
    truncation: Vec<bool>,
}

/// Episode statistics of one update's rollout.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    pub episodes: usize,
    pub mean_return: f64,
    pub mean_final_distance: f64,
    pub success_rate: f64,
}

/// Loss terms averaged over an update's minibatches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LossStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    /// Mean of `log pi_old - log pi_new` (a KL estimate).
    pub approx_kl: f64,
    /// Fraction of samples whose ratio was clipped.
    pub clip_fraction: f64,
}

/// What one update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateRecord {
    pub update: u64,
    pub env_steps: u64,
    pub episodes: EpisodeStats,
    pub loss: LossStats,
    pub rollout_s: f64,
    pub sgd_s: f64,
}

/// The trainer's part of a checkpoint (JSON header).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Header {
    format: u32,
    config: PpoConfig,
    obs_dim: usize,
    action_dim: usize,
    update: u64,
    env_steps: u64,
    rng: Rng,
    normalizer: Normalizer,
    /// What the caller trains on (environment name, ...), to rebuild it on resume.
    run: serde_json::Value,
    params: Vec<usize>,
    adam_t: u64,
}

/// A PPO learner: networks, optimizer, normalizer, generator, counters and
/// the training environments' current observations.
pub struct Ppo<B: AutodiffBackend> {
    pub net: ActorCritic<B>,
    pub config: PpoConfig,
    pub normalizer: Normalizer,
    pub obs_dim: usize,
    pub action_dim: usize,
    /// Updates done.
    pub update: u64,
    pub env_steps: u64,
    /// Action noise, minibatch shuffles and entropy noise.
    pub rng: Rng,
    /// Caller's description of the run, stored in checkpoints.
    pub run_info: serde_json::Value,
    adam: Adam<B::InnerBackend>,
    /// `None`: the environments are reset before the next rollout.
    obs: Option<Vec<f64>>,
    ep_return: Vec<f64>,
    device: B::Device,
}

fn check_step(s: &EnvStep, n: usize, d: usize) -> Result<()> {
    if s.obs.len() != n * d || s.reward.len() != n || s.done.len() != n || s.truncated.len() != n || s.distance.len() != n {
        return Err(Error::invalid(
            "environment step",
            format!(
                "expected {n} x {d} observations and {n} rewards/done/truncated/distances, got {}/{}/{}/{}/{}",
                s.obs.len(),
                s.reward.len(),
                s.done.len(),
                s.truncated.len(),
                s.distance.len()
            ),
        ));
    }
    Ok(())
}

/// The loss terms [`Ppo::sgd_step`] returns per step.
const STAT_TERMS: usize = 5;

/// One update's data on the learner's device (see [`Ppo::upload`]).
struct DeviceRollout<B: Backend> {
    /// Normalized observations, `seqs * (t + 1) x obs_dim`.
    obs: Tensor<B, 2>,
    /// Pre-tanh actions, `seqs * t x action_dim`.
    raw: Tensor<B, 2>,
    /// Behaviour log-probabilities, `seqs * t`.
    logp: Tensor<B, 1>,
}

/// The f32 bounds that count a ratio as clipped exactly as comparing it in
/// f64 with `1 -+ eps` does: `x < 1 - eps` iff `x <= lo`, `x > 1 + eps` iff `x >= hi`.
fn clip_bounds_f32(eps: f64) -> (f32, f32) {
    let (lo, hi) = (1.0 - eps, 1.0 + eps);
    let (l, h) = (lo as f32, hi as f32);
    (if f64::from(l) < lo { l } else { l.next_down() }, if f64::from(h) > hi { h } else { h.next_up() })
}

/// The update's mean loss terms from each step's [`STAT_TERMS`] values,
/// read from the device at once; `samples` per step for the clip fraction.
fn loss_stats<B: Backend>(steps: Vec<Tensor<B, 1>>, samples: usize) -> LossStats {
    if steps.is_empty() {
        return LossStats::default();
    }
    let k = steps.len() as f64;
    let all = Tensor::cat(steps, 0).into_data().convert::<f32>().to_vec::<f32>().unwrap_or_default();
    let mut sum = LossStats::default();
    for v in all.chunks_exact(STAT_TERMS).map(|v| v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>()) {
        sum.policy_loss += v[0];
        sum.value_loss += v[1];
        sum.entropy += v[2];
        sum.approx_kl += -v[3];
        sum.clip_fraction += v[4] / samples.max(1) as f64;
    }
    LossStats {
        policy_loss: sum.policy_loss / k,
        value_loss: sum.value_loss / k,
        entropy: sum.entropy / k,
        approx_kl: sum.approx_kl / k,
        clip_fraction: sum.clip_fraction / k,
    }
}

impl<B: AutodiffBackend> Ppo<B> {
    /// A fresh learner for environments with these dimensions.
    pub fn new(config: PpoConfig, obs_dim: usize, action_dim: usize, run_info: serde_json::Value, device: &B::Device) -> Result<Self> {
        config.validate()?;
        if obs_dim == 0 || action_dim == 0 {
            return Err(Error::invalid("PPO", format!("observation ({obs_dim}) and action ({action_dim}) sizes must be positive")));
        }
        let net =
            ActorCritic::new(config.seed, obs_dim, action_dim, &config.policy_hidden, &config.value_hidden, config.activation, device);
        Ok(Ppo {
            net,
            normalizer: Normalizer::new(obs_dim, config.normalize_observations),
            obs_dim,
            action_dim,
            update: 0,
            env_steps: 0,
            rng: Rng::derived(config.seed, "ppo"),
            run_info,
            adam: Adam::new(config.adam),
            obs: None,
            ep_return: Vec::new(),
            device: device.clone(),
            config,
        })
    }

    /// What [`Ppo::expert`]'s policy file records of this run.
    pub fn policy_info(&self) -> PolicyInfo {
        PolicyInfo { run: self.run_info.clone(), update: self.update, env_steps: self.env_steps }
    }

    /// The current policy for inference.
    pub fn expert(&self) -> Expert<B::InnerBackend> {
        Expert {
            policy: self.net.valid().policy,
            normalizer: self.normalizer.clone(),
            min_std: self.config.min_std,
            device: self.device.clone(),
        }
    }

    fn check_envs<E: Envs + ?Sized>(&self, envs: &E) -> Result<()> {
        if envs.num_envs() != self.config.num_envs || envs.obs_dim() != self.obs_dim || envs.action_dim() != self.action_dim {
            return Err(Error::invalid(
                "PPO environments",
                format!(
                    "the learner expects {} environments with {} observations and {} actions; got {}, {}, {}",
                    self.config.num_envs,
                    self.obs_dim,
                    self.action_dim,
                    envs.num_envs(),
                    envs.obs_dim(),
                    envs.action_dim()
                ),
            ));
        }
        // The batch is re-reset at every checkpoint (bit-identical resume), so
        // a shorter period would never train on the end of an episode, while
        // evaluation runs episodes to the end.
        if let (Some(between), Some(episode)) = (self.config.steps_between_resets(), envs.episode_length()) {
            if between < episode && self.config.total_steps / self.config.num_envs.max(1) as u64 > between {
                let per_update = self.config.steps_per_env_per_update();
                return Err(Error::invalid(
                    "PPO config",
                    format!(
                        "checkpoint_every {} re-resets the environments every {between} steps, before an episode of \
                         {episode} steps can end, so training would never see the end of an episode; use \
                         checkpoint_every >= {} ({per_update} steps per environment per update)",
                        self.config.checkpoint_every,
                        episode.div_ceil(per_update.max(1)),
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The seed of the environment reset before update `update`; with
    /// fixed goals always the first one, so every re-reset draws the same goals.
    pub fn reset_seed(&self, update: u64) -> u64 {
        let update = if self.config.fixed_goals { 0 } else { update };
        Rng::derived(self.config.seed, &format!("ppo-env-reset-{update}")).next_u64()
    }

    fn collect<E: Envs + ?Sized>(&mut self, envs: &mut E, stats: &mut EpisodeStats) -> Result<Rollout> {
        let (n, d, a, t_len) = (self.config.num_envs, self.obs_dim, self.action_dim, self.config.unroll_length);
        let every = self.config.checkpoint_every;
        if self.obs.is_none() || (every > 0 && self.update.is_multiple_of(every)) {
            let obs = envs.reset(self.reset_seed(self.update))?;
            if obs.len() != n * d {
                return Err(Error::invalid("environment reset", format!("{} observations, expected {n} x {d}", obs.len())));
            }
            self.obs = Some(obs);
            self.ep_return = vec![0.0; n];
        }
        let mut obs = self.obs.take().unwrap_or_default();
        let unrolls = self.config.unrolls_per_update();
        let seqs = unrolls * n;
        let mut r = Rollout {
            seqs,
            t: t_len,
            obs: vec![0.0; seqs * (t_len + 1) * d],
            raw: vec![0.0; seqs * t_len * a],
            logp: vec![0.0; seqs * t_len],
            reward: vec![0.0; seqs * t_len],
            termination: vec![false; seqs * t_len],
            truncation: vec![false; seqs * t_len],
        };
        let inner = self.net.valid();
        let (mut ret_sum, mut dist_sum, mut successes) = (0.0, 0.0, 0usize);
        let mut actions = vec![0.0; n * a];
        for u in 0..unrolls {
            for t in 0..=t_len {
                for e in 0..n {
                    let s = u * n + e;
                    let at = (s * (t_len + 1) + t) * d;
                    r.obs[at..at + d].copy_from_slice(&obs[e * d..(e + 1) * d]);
                }
                if t == t_len {
                    break;
                }
                let x = Tensor::<B::InnerBackend, 2>::from_data(TensorData::new(self.normalizer.apply(&obs), [n, d]), &self.device);
                let out = inner.policy_out(x).into_data().convert::<f32>().to_vec::<f32>().unwrap_or_default();
                for e in 0..n {
                    let row = &out[e * 2 * a..(e + 1) * 2 * a];
                    let loc: Vec<f64> = row[..a].iter().map(|&v| f64::from(v)).collect();
                    let scale: Vec<f64> = row[a..].iter().map(|&v| scale_of(f64::from(v), self.config.min_std)).collect();
                    let raw: Vec<f64> = (0..a).map(|k| loc[k] + scale[k] * self.rng.normal()).collect();
                    let i = (u * n + e) * t_len + t;
                    r.logp[i] = log_prob(&loc, &scale, &raw);
                    for k in 0..a {
                        actions[e * a + k] = raw[k].tanh();
                    }
                    r.raw[i * a..(i + 1) * a].copy_from_slice(&raw);
                }
                let step = envs.step(&actions)?;
                check_step(&step, n, d)?;
                for e in 0..n {
                    let i = (u * n + e) * t_len + t;
                    r.reward[i] = step.reward[e];
                    r.truncation[i] = step.truncated[e];
                    r.termination[i] = step.done[e] && !step.truncated[e];
                    self.ep_return[e] += step.reward[e];
                    if step.done[e] {
                        stats.episodes += 1;
                        ret_sum += self.ep_return[e];
                        dist_sum += step.distance[e];
                        successes += usize::from(!step.truncated[e]);
                        self.ep_return[e] = 0.0;
                    }
                }
                obs = step.obs;
            }
        }
        self.obs = Some(obs);
        if stats.episodes > 0 {
            let k = stats.episodes as f64;
            (stats.mean_return, stats.mean_final_distance, stats.success_rate) = (ret_sum / k, dist_sum / k, successes as f64 / k);
        } else {
            (stats.mean_return, stats.mean_final_distance, stats.success_rate) = (f64::NAN, f64::NAN, f64::NAN);
        }
        self.env_steps += (seqs * t_len) as u64;
        Ok(r)
    }

    /// The rollout on the learner's device, observations normalized once
    /// (the normalizer is fixed during an update's SGD, and normalizing is
    /// element-wise, so each minibatch's rows are the same bits as when it
    /// was normalized alone); minibatches are gathered there.
    fn upload(&self, r: &Rollout) -> DeviceRollout<B::InnerBackend> {
        let (d, a, t_len, dev) = (self.obs_dim, self.action_dim, r.t, &self.device);
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        DeviceRollout {
            obs: Tensor::from_data(TensorData::new(self.normalizer.apply(&r.obs), [r.seqs * (t_len + 1), d]), dev),
            raw: Tensor::from_data(TensorData::new(f32s(&r.raw), [r.seqs * t_len, a]), dev),
            logp: Tensor::from_data(TensorData::new(f32s(&r.logp), [r.seqs * t_len]), dev),
        }
    }

    /// One Adam step on sequences `idx` of `r` (`dr` on the device). Returns
    /// the step's loss terms on the device, to be read once per update
    /// ([`STAT_TERMS`] values: policy loss, value loss, entropy, mean log
    /// ratio, clipped samples).
    fn sgd_step(&mut self, r: &Rollout, dr: &DeviceRollout<B::InnerBackend>, idx: &[usize]) -> Tensor<B::InnerBackend, 1> {
        let (t_len, dev) = (r.t, &self.device);
        let b = idx.len();
        let c = self.config.clone();
        let rows = |per_seq: usize, take: usize| {
            let at: Vec<i64> = idx.iter().flat_map(|&s| (0..take).map(move |k| (s * per_seq + k) as i64)).collect();
            Tensor::<B::InnerBackend, 1, Int>::from_data(TensorData::new(at, [b * take]), dev)
        };
        let (all_rows, pol_rows, step_rows) = (rows(t_len + 1, t_len + 1), rows(t_len + 1, t_len), rows(t_len, t_len));
        let obs_all = Tensor::<B, 2>::from_inner(dr.obs.clone().select(0, all_rows));
        let obs_pol = Tensor::<B, 2>::from_inner(dr.obs.clone().select(0, pol_rows));
        let raw = Tensor::<B, 2>::from_inner(dr.raw.clone().select(0, step_rows.clone()));
        let old_t = Tensor::<B, 1>::from_inner(dr.logp.clone().select(0, step_rows));
        let eps: Vec<f32> = (0..b * t_len * self.action_dim).map(|_| self.rng.normal() as f32).collect();
        let eps = Tensor::<B, 2>::from_data(TensorData::new(eps, [b * t_len, self.action_dim]), dev);

        // GAE stays on the host, in f64, from the current value network's
        // outputs (the one read of the step).
        let values = self.net.value(obs_all);
        let host_values: Vec<f64> =
            values.clone().into_data().convert::<f32>().to_vec::<f32>().unwrap_or_default().into_iter().map(f64::from).collect();
        let mut vs = Vec::with_capacity(b * t_len);
        let mut adv = Vec::with_capacity(b * t_len);
        for (j, &s) in idx.iter().enumerate() {
            let span = s * t_len..(s + 1) * t_len;
            let rewards: Vec<f64> = r.reward[span.clone()].iter().map(|x| x * c.reward_scaling).collect();
            let v = &host_values[j * (t_len + 1)..(j + 1) * (t_len + 1)];
            let (vs_s, adv_s) = gae(&rewards, v, &r.termination[span.clone()], &r.truncation[span], c.discount, c.gae_lambda);
            vs.extend(vs_s.into_iter().map(|x| x as f32));
            adv.extend(adv_s);
        }
        if c.normalize_advantage {
            let k = adv.len() as f64;
            let mean = adv.iter().sum::<f64>() / k;
            let std = (adv.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / k).sqrt();
            adv.iter_mut().for_each(|x| *x = (*x - mean) / (std + 1e-8));
        }
        let adv: Vec<f32> = adv.into_iter().map(|x| x as f32).collect();
        let vs = Tensor::<B, 1>::from_data(TensorData::new(vs, [b * t_len]), dev);
        let adv_t = Tensor::<B, 1>::from_data(TensorData::new(adv, [b * t_len]), dev);
        let baseline = values.reshape([b, t_len + 1]).slice([0..b, 0..t_len]).reshape([b * t_len]);

        let (loc, scale) = split(self.net.policy_out(obs_pol), c.min_std);
        let logp = log_prob_t(loc.clone(), scale.clone(), raw);
        let entropy = entropy_t(loc, scale, eps).mean();
        let log_ratio = logp - old_t;
        let rho = log_ratio.clone().exp();
        let s1 = rho.clone() * adv_t.clone();
        let s2 = rho.clone().clamp(1.0 - c.clip_epsilon, 1.0 + c.clip_epsilon) * adv_t;
        let policy_loss = s1.min_pair(s2).mean().neg();
        let value_loss = (vs - baseline).powi_scalar(2).mean().mul_scalar(c.value_cost);
        let loss = policy_loss.clone() + value_loss.clone() - entropy.clone().mul_scalar(c.entropy_cost);

        let (lo, hi) = clip_bounds_f32(c.clip_epsilon);
        let rho = rho.inner();
        let clipped = rho.clone().lower_equal_elem(lo).float().sum() + rho.greater_equal_elem(hi).float().sum();
        let stats = Tensor::cat(vec![policy_loss.inner(), value_loss.inner(), entropy.inner(), log_ratio.inner().mean(), clipped], 0);
        let grads = loss.backward();
        let (net, _) = self.adam.step(self.net.clone(), &grads);
        self.net = net;
        stats
    }

    /// One update: rollout, normalizer update, epochs of minibatch steps.
    pub fn train_update<E: Envs + ?Sized>(&mut self, envs: &mut E) -> Result<UpdateRecord> {
        self.check_envs(envs)?;
        let t0 = Instant::now();
        let mut episodes = EpisodeStats::default();
        let r = self.collect(envs, &mut episodes)?;
        let rollout_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        if self.config.normalize_observations {
            let d = self.obs_dim;
            let acting: Vec<f64> = r.obs.chunks_exact((r.t + 1) * d).flat_map(|seq| seq[..r.t * d].iter().copied()).collect();
            self.normalizer.update(&acting);
        }
        let dr = self.upload(&r);
        let bsz = self.config.batch_size;
        let mut steps = Vec::new();
        for _ in 0..self.config.update_epochs {
            let mut perm: Vec<usize> = (0..r.seqs).collect();
            for i in (1..perm.len()).rev() {
                perm.swap(i, self.rng.below(i + 1));
            }
            for mb in perm.chunks_exact(bsz) {
                steps.push(self.sgd_step(&r, &dr, mb));
            }
        }
        let loss = loss_stats(steps, bsz * r.t);
        self.update += 1;
        Ok(UpdateRecord { update: self.update, env_steps: self.env_steps, episodes, loss, rollout_s, sgd_s: t1.elapsed().as_secs_f64() })
    }

    /// The checkpoint bytes (magic, header length, JSON header, f32 payload:
    /// parameters in module order, then Adam's first and second moments).
    pub fn checkpoint_bytes(&self) -> Result<Vec<u8>> {
        let params = export_params(&self.net.valid());
        let adam = self.adam.export();
        let adam = if adam.m.len() == params.len() {
            adam
        } else {
            AdamState {
                t: 0,
                m: params.iter().map(|p| vec![0.0; p.len()]).collect(),
                v: params.iter().map(|p| vec![0.0; p.len()]).collect(),
            }
        };
        let header = Header {
            format: PPO_CHECKPOINT_FORMAT,
            config: self.config.clone(),
            obs_dim: self.obs_dim,
            action_dim: self.action_dim,
            update: self.update,
            env_steps: self.env_steps,
            rng: self.rng.clone(),
            normalizer: self.normalizer.clone(),
            run: self.run_info.clone(),
            params: params.iter().map(Vec::len).collect(),
            adam_t: adam.t,
        };
        let json = serde_json::to_vec(&header).map_err(|e| Error::invalid("PPO checkpoint", e.to_string()))?;
        let mut bytes = Vec::with_capacity(MAGIC.len() + 8 + json.len() + 12 * header.params.iter().sum::<usize>());
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&(json.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&json);
        for v in params.iter().chain(&adam.m).chain(&adam.v) {
            for x in v {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
        }
        Ok(bytes)
    }

    /// Writes the checkpoint atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        write_atomic(path, &self.checkpoint_bytes()?)
    }

    /// The config and run description stored in a checkpoint file (to
    /// rebuild its environments before resuming).
    pub fn info_of(path: &Path) -> Result<(PpoConfig, serde_json::Value)> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let h = parse_header(&bytes, &path.display().to_string())?.0;
        Ok((h.config, h.run))
    }

    /// A learner from [`Ppo::save`] output; the environments are reset before its next rollout.
    pub fn load(path: &Path, device: &B::Device) -> Result<Self> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(&bytes, &file, device)
    }

    /// Parses checkpoint bytes; `file` names them in errors.
    pub fn from_bytes(bytes: &[u8], file: &str, device: &B::Device) -> Result<Self> {
        let (h, mut payload) = parse_header(bytes, file)?;
        let bad = |field: &str, msg: String| Error::data(file, field, msg);
        h.config.validate().map_err(|e| bad("config", e.to_string()))?;
        if h.normalizer.dim() != h.obs_dim {
            return Err(bad("normalizer", format!("{} dimensions for {} observations", h.normalizer.dim(), h.obs_dim)));
        }
        let total = h.params.iter().try_fold(0usize, |acc, &k| acc.checked_add(k)).and_then(|n| n.checked_mul(12));
        if total != Some(payload.len()) {
            return Err(bad("payload", format!("{} bytes; the header describes {total:?}", payload.len())));
        }
        let mut take = |sizes: &[usize]| crate::checkpoint::take_f32_arrays(&mut payload, sizes);
        let params = take(&h.params);
        let m = take(&h.params);
        let v = take(&h.params);
        let mut ppo =
            Ppo::new(h.config.clone(), h.obs_dim, h.action_dim, h.run.clone(), device).map_err(|e| bad("config", e.to_string()))?;
        ppo.net = import_params(ppo.net, params, file)?;
        ppo.adam =
            if h.adam_t == 0 { Adam::new(h.config.adam) } else { Adam::import(h.config.adam, AdamState { t: h.adam_t, m, v }, device) };
        ppo.update = h.update;
        ppo.env_steps = h.env_steps;
        ppo.rng = h.rng;
        ppo.normalizer = h.normalizer;
        Ok(ppo)
    }
}

fn parse_header<'a>(bytes: &'a [u8], file: &str) -> Result<(Header, &'a [u8])> {
    let (h, payload): (Header, &[u8]) = read_framed(bytes, MAGIC, "PPO checkpoint", file)?;
    if h.format != PPO_CHECKPOINT_FORMAT {
        return Err(Error::data(
            file,
            "format",
            format!("PPO checkpoint format {} is not the supported {PPO_CHECKPOINT_FORMAT}", h.format),
        ));
    }
    Ok((h, payload))
}

/// Whether `path` starts like a PPO checkpoint or an expert policy file (to
/// tell them from other checkpoints).
pub fn is_ppo_checkpoint(path: &Path) -> bool {
    use std::io::Read;
    debug_assert_eq!(MAGIC.len(), POLICY_MAGIC.len());
    let mut head = [0u8; MAGIC.len()];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok() && (head == MAGIC || head == POLICY_MAGIC)
}

/// The run description stored in a PPO checkpoint or an expert policy file.
pub fn expert_run_info(path: &Path) -> Result<serde_json::Value> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let file = path.display().to_string();
    if bytes.starts_with(POLICY_MAGIC) {
        return Ok(policy_info_of_bytes(&bytes, &file)?.run);
    }
    Ok(parse_header(&bytes, &file)?.0.run)
}

/// Loads the inference part of a PPO checkpoint (policy network and
/// normalizer), or an expert policy file (`policy.mxtexp`).
pub fn load_expert<B: AutodiffBackend>(path: &Path, device: &B::Device) -> Result<Expert<B::InnerBackend>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let file = path.display().to_string();
    if bytes.starts_with(POLICY_MAGIC) {
        return Ok(expert_from_policy_bytes(&bytes, &file, device)?.0);
    }
    Ok(Ppo::<B>::from_bytes(&bytes, &file, device)?.expert())
}

/// The files of a run directory.
pub struct RunFiles {
    pub checkpoint: PathBuf,
    pub metrics: PathBuf,
    pub plot: PathBuf,
    pub summary: PathBuf,
    /// The inference-only policy file, written with every checkpoint.
    pub policy: PathBuf,
}

impl RunFiles {
    pub fn in_dir(dir: &Path) -> RunFiles {
        RunFiles {
            checkpoint: dir.join("expert.mxtppo"),
            metrics: dir.join("learning.csv"),
            plot: dir.join("learning.png"),
            summary: dir.join("summary.json"),
            policy: dir.join("policy.mxtexp"),
        }
    }
}

/// One line of learning.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct MetricRow {
    pub update: u64,
    pub env_steps: u64,
    pub episodes: usize,
    pub episode_return: f64,
    pub final_distance: f64,
    pub success_rate: f64,
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    pub env_steps_per_s: f64,
    pub sgd_s: f64,
    pub eval: Option<EvalResult>,
}

const CSV_HEADER: &str = "update,env_steps,episodes,episode_return,final_distance,success_rate,policy_loss,value_loss,entropy,approx_kl,env_steps_per_s,sgd_s,eval_episodes,eval_final_distance,eval_return,eval_success_rate";
const CSV_FIELDS: usize = 16;

/// The PPO learning curve: the mean final distance of the episodes that
/// ended in each update's rollout (faint) and smoothed, and the
/// deterministic evaluations, against environment steps.
pub fn learning_chart(run: &serde_json::Value, metrics: &[MetricRow]) -> LineChart {
    let tr: Vec<(f64, f64)> =
        metrics.iter().filter(|m| m.final_distance.is_finite()).map(|m| (m.env_steps as f64, m.final_distance)).collect();
    let ev: Vec<(f64, f64)> = metrics.iter().filter_map(|m| m.eval.map(|e| (m.env_steps as f64, e.mean_final_distance))).collect();
    let title = match run.get("env").and_then(|e| e.as_str()) {
        Some(env) => format!("PPO expert: {env}"),
        None => "PPO expert".to_string(),
    };
    LineChart {
        title,
        x_label: "environment steps".into(),
        y_label: "normalized final distance".into(),
        log_y: false,
        series: vec![
            Series { name: "training episodes, per update".into(), points: tr.clone(), color: TAB_BLUE, style: Style::Faint },
            Series {
                name: "training episodes, smoothed".into(),
                points: smooth(&tr, window_for(tr.len())),
                color: TAB_BLUE,
                style: Style::Line,
            },
            Series { name: "deterministic evaluation".into(), points: ev, color: TAB_ORANGE, style: Style::LinePoints },
        ],
    }
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        String::new()
    }
}

fn metrics_csv(rows: &[MetricRow]) -> String {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    for r in rows {
        let (ee, ed, er, es) = match r.eval {
            Some(e) => (e.episodes.to_string(), num(e.mean_final_distance), num(e.mean_return), num(e.success_rate)),
            None => Default::default(),
        };
        let cells = [
            r.update.to_string(),
            r.env_steps.to_string(),
            r.episodes.to_string(),
            num(r.episode_return),
            num(r.final_distance),
            num(r.success_rate),
            num(r.policy_loss),
            num(r.value_loss),
            num(r.entropy),
            num(r.approx_kl),
            num(r.env_steps_per_s),
            num(r.sgd_s),
            ee,
            ed,
            er,
            es,
        ];
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

/// The rows of an existing learning.csv up to update `up_to` (a resumed run
/// drops the lines written after its checkpoint).
pub fn read_metrics(path: &Path, up_to: u64) -> Result<Vec<MetricRow>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(path, e)),
    };
    let file = path.display().to_string();
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || Error::data(&file, format!("line {}", i + 1), format!("expected {CSV_FIELDS} fields: {CSV_HEADER}"));
        if f.len() != CSV_FIELDS {
            return Err(bad());
        }
        let x = |s: &str| if s.is_empty() { Ok(f64::NAN) } else { s.parse::<f64>().map_err(|_| bad()) };
        let int = |s: &str| s.parse::<u64>().map_err(|_| bad());
        let eval = if f[12].is_empty() {
            None
        } else {
            Some(EvalResult {
                episodes: int(f[12])? as usize,
                mean_final_distance: x(f[13])?,
                mean_return: x(f[14])?,
                success_rate: x(f[15])?,
                mean_length: f64::NAN,
            })
        };
        let row = MetricRow {
            update: int(f[0])?,
            env_steps: int(f[1])?,
            episodes: int(f[2])? as usize,
            episode_return: x(f[3])?,
            final_distance: x(f[4])?,
            success_rate: x(f[5])?,
            policy_loss: x(f[6])?,
            value_loss: x(f[7])?,
            entropy: x(f[8])?,
            approx_kl: x(f[9])?,
            env_steps_per_s: x(f[10])?,
            sgd_s: x(f[11])?,
            eval,
        };
        if row.update <= up_to {
            rows.push(row);
        }
    }
    Ok(rows)
}

/// How [`run`] runs (not part of the training: a resumed run may change them).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunOptions {
    /// Continue from the checkpoint in the output directory, if there is one.
    pub resume: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// Stop at the first checkpoint boundary (`checkpoint_every`) past this
    /// wall time, with checkpoint, evaluation and summary, for batch jobs
    /// with a time limit; rerunning with `resume` continues towards
    /// `total_steps`, bit-identically to an uninterrupted run.
    pub time_limit: Option<std::time::Duration>,
    /// On resume, train on with this Adam learning rate instead of the
    /// stored one (a fine-tuning phase; Adam's moments are kept). The
    /// checkpoint stores the new rate, so later resumes keep it; the run is
    /// no longer identical to an uninterrupted one. Ignored on a fresh run.
    pub resume_lr: Option<f64>,
    /// On resume, train on with this heading bonus weight
    /// (`PpoConfig::heading_reward`) instead of the stored one, stored in
    /// the checkpoint from then on; the caller's environments must apply
    /// the same weight. Ignored on a fresh run.
    pub resume_heading_reward: Option<f64>,
}

/// Seconds of rollouts and of gradient updates over every update in `rows`
/// (learning.csv), whichever processes ran them: a run's training time
/// across resumes, evaluations excluded.
pub fn training_seconds(rows: &[MetricRow]) -> (f64, f64) {
    let mut prev = 0;
    rows.iter().fold((0.0, 0.0), |(rollout, sgd), r| {
        let steps = r.env_steps.saturating_sub(prev) as f64;
        prev = r.env_steps;
        let dr = if r.env_steps_per_s > 0.0 { steps / r.env_steps_per_s } else { 0.0 };
        (rollout + dr, sgd + if r.sgd_s.is_finite() { r.sgd_s } else { 0.0 })
    })
}

/// The summary.json in `path`, if there is a readable one.
fn read_summary(path: &Path) -> Option<RunSummary> {
    serde_json::from_slice(&std::fs::read(path).ok()?).ok()
}

/// What a run reports at the end (also written to summary.json).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub config: PpoConfig,
    pub run: serde_json::Value,
    pub updates: u64,
    pub env_steps: u64,
    /// Deterministic evaluation at the end (when evaluation environments were given).
    pub eval: Option<EvalResult>,
    /// Environment steps per second of this process's rollouts (policy inference included).
    pub rollout_steps_per_s: f64,
    /// Wall seconds of this process's gradient updates.
    pub sgd_s: f64,
    /// Wall seconds of this process's training loop (evaluations included).
    #[serde(default)]
    pub wall_s: f64,
    /// The run stopped at `RunOptions::time_limit` before `total_steps`.
    #[serde(default)]
    pub stopped_early: bool,
    pub checkpoint: PathBuf,
}

/// Trains in `out_dir` to `config.total_steps` environment steps: the
/// checkpoint (`expert.mxtppo`) every `checkpoint_every` updates and at the
/// end, `learning.csv` and `learning.png` (final distance of training
/// episodes in blue and of deterministic evaluations in red, log scale,
/// against environment steps), `summary.json`.
///
/// With `opts.resume` and a checkpoint in `out_dir` the run continues from it:
/// its stored config wins except `total_steps`; `run_info` must match the
/// stored one. A resumed run that trains nothing returns the summary.json
/// of the run when it matches, else evaluates the final policy for a new
/// one. `eval_envs` (any batch size) runs the deterministic
/// evaluations; without it none are made.
#[allow(clippy::too_many_arguments)]
pub fn run<B: AutodiffBackend, E: Envs + ?Sized, F: Envs + ?Sized>(
    envs: &mut E,
    mut eval_envs: Option<&mut F>,
    config: &PpoConfig,
    run_info: serde_json::Value,
    out_dir: &Path,
    opts: &RunOptions,
    device: &B::Device,
) -> Result<RunSummary> {
    let started = Instant::now();
    let resume = opts.resume;
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let files = RunFiles::in_dir(out_dir);
    let mut ppo = if resume && files.checkpoint.exists() {
        let mut p = Ppo::<B>::load(&files.checkpoint, device)?;
        if p.run_info != run_info {
            return Err(Error::data(
                files.checkpoint.display().to_string(),
                "run",
                format!("the checkpoint trains {}, this run {}", p.run_info, run_info),
            ));
        }
        p.config.total_steps = config.total_steps;
        if let Some(lr) = opts.resume_lr {
            p.config.adam.lr = lr;
            p.adam.config.lr = lr;
        }
        if let Some(w) = opts.resume_heading_reward {
            p.config.heading_reward = w;
        }
        p
    } else {
        Ppo::<B>::new(config.clone(), envs.obs_dim(), envs.action_dim(), run_info, device)?
    };
    ppo.check_envs(envs)?;
    let mut metrics = read_metrics(&files.metrics, ppo.update)?;
    if !resume {
        metrics.clear();
    }
    let total_updates = ppo.config.total_updates();
    let bar = if opts.progress {
        indicatif::ProgressBar::new(total_updates * ppo.config.steps_per_update())
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_position(ppo.env_steps);
    let eval_seed = Rng::derived(ppo.config.seed, "ppo-eval").next_u64();
    let save = |ppo: &Ppo<B>, metrics: &[MetricRow]| -> Result<()> {
        ppo.save(&files.checkpoint)?;
        save_policy_file(&ppo.expert(), &ppo.policy_info(), &files.policy)?;
        write_atomic(&files.metrics, metrics_csv(metrics).as_bytes())?;
        write_line_chart(&files.plot, &learning_chart(&ppo.run_info, metrics))
    };
    let every = |n: u64, k: u64| n > 0 && k.is_multiple_of(n);
    let (mut rollout_s, mut rollout_steps, mut sgd_s) = (0.0, 0u64, 0.0);
    let mut last_eval = None;
    let mut stopped_early = false;
    while ppo.update < total_updates {
        let rec = ppo.train_update(envs)?;
        rollout_s += rec.rollout_s;
        rollout_steps += ppo.config.steps_per_update();
        sgd_s += rec.sgd_s;
        // Stopping only at checkpoint boundaries keeps a resumed run bit-identical
        // to an uninterrupted one (the environments are re-reset there).
        stopped_early = rec.update < total_updates
            && opts.time_limit.is_some_and(|t| started.elapsed() >= t)
            && (ppo.config.checkpoint_every == 0 || every(ppo.config.checkpoint_every, rec.update));
        let last = rec.update == total_updates || stopped_early;
        let eval = match eval_envs.as_deref_mut() {
            Some(ev) if every(ppo.config.eval_every, rec.update) || last => {
                Some(ppo.expert().evaluate(ev, ppo.config.eval_episodes, eval_seed, true, EVAL_MAX_STEPS)?)
            }
            _ => None,
        };
        if eval.is_some() {
            last_eval = eval;
        }
        metrics.push(MetricRow {
            update: rec.update,
            env_steps: rec.env_steps,
            episodes: rec.episodes.episodes,
            episode_return: rec.episodes.mean_return,
            final_distance: rec.episodes.mean_final_distance,
            success_rate: rec.episodes.success_rate,
            policy_loss: rec.loss.policy_loss,
            value_loss: rec.loss.value_loss,
            entropy: rec.loss.entropy,
            approx_kl: rec.loss.approx_kl,
            env_steps_per_s: ppo.config.steps_per_update() as f64 / rec.rollout_s.max(1e-9),
            sgd_s: rec.sgd_s,
            eval,
        });
        bar.set_position(rec.env_steps);
        bar.set_message(format!("final distance {:.3}", rec.episodes.mean_final_distance));
        if every(ppo.config.checkpoint_every, rec.update) || last {
            save(&ppo, &metrics)?;
        }
        if stopped_early {
            break;
        }
    }
    bar.finish_and_clear();
    // A resumed finished run writes what is missing, e.g. a policy file its older program did not write.
    if metrics.last().map(|m| m.update) != Some(ppo.update) || !files.checkpoint.exists() || !files.policy.exists() {
        save(&ppo, &metrics)?;
    }
    if rollout_steps == 0 {
        // Nothing was trained: the summary of the process that finished the
        // run still holds, unless the run was killed before writing one (or
        // resumed with other settings); then the final policy is evaluated so
        // the new summary is not missing its result.
        if let Some(done) = read_summary(&files.summary).filter(|s| s.updates == ppo.update && s.config == ppo.config) {
            return Ok(done);
        }
        if let Some(ev) = eval_envs.filter(|_| last_eval.is_none()) {
            last_eval = Some(ppo.expert().evaluate(ev, ppo.config.eval_episodes, eval_seed, true, EVAL_MAX_STEPS)?);
        }
    }
    let summary = RunSummary {
        config: ppo.config.clone(),
        run: ppo.run_info.clone(),
        updates: ppo.update,
        env_steps: ppo.env_steps,
        eval: last_eval,
        rollout_steps_per_s: rollout_steps as f64 / f64::max(rollout_s, 1e-9),
        sgd_s,
        wall_s: started.elapsed().as_secs_f64(),
        stopped_early,
        checkpoint: files.checkpoint.clone(),
    };
    let json = serde_json::to_string_pretty(&summary).map_err(|e| Error::invalid("summary", e.to_string()))?;
    write_atomic(&files.summary, format!("{json}\n").as_bytes())?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::clip_bounds_f32;

    #[test]
    fn clip_bounds_count_ratios_as_the_f64_comparison_does() {
        for eps in [0.3, 0.2, 0.1, 0.25, 1e-3, 0.5] {
            let (lo, hi) = (1.0 - eps, 1.0 + eps);
            let (l, h) = clip_bounds_f32(eps);
            for centre in [lo as f32, hi as f32, l, h] {
                let mut x = centre;
                for _ in 0..4 {
                    x = x.next_down();
                }
                for _ in 0..9 {
                    assert_eq!(f64::from(x) < lo, x <= l, "eps {eps}, x {x:e} against 1 - eps");
                    assert_eq!(f64::from(x) > hi, x >= h, "eps {eps}, x {x:e} against 1 + eps");
                    x = x.next_up();
                }
            }
        }
    }
}
