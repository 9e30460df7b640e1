//! [`Recorder`]: writes a rollout file. The MCAP stream goes to
//! `FILE.tmp.<pid>` next to `FILE`; [`Recorder::finish`] completes it, syncs
//! it to disk and renames it to `FILE`. A recorder dropped without `finish`
//! removes its temporary file; a killed process leaves only the temporary,
//! so a file under the final name is always complete.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mxt_compiler::{Error, Result};
use serde::Serialize;

use super::schema::{self, *};
use super::{EnvInfo, Goal, Outcome, Pose, RecordingInfo};

/// Recorder options.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RecordOptions {
    /// How `/observation` carries its values.
    pub obs_encoding: ObsEncoding,
    /// Write chunks without compression (for files read by tools without zstd).
    pub uncompressed: bool,
}

/// Where an environment is in its episode.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// No episode open.
    Idle,
    /// An episode is open and the current step's observation is due.
    NeedObs,
    /// The observation of the current step is written; its action is due (or
    /// the episode ends, making it the final frame).
    NeedAct,
}

struct EnvState {
    info: EnvInfo,
    /// Channel ids in [`schema::TOPICS`] order.
    channels: [u16; 5],
    /// Frames written so far over all episodes: the MCAP sequence number and
    /// the time base of the next frame.
    frame: u32,
    episodes: u64,
    step: u64,
    phase: Phase,
}

impl EnvState {
    fn log_time(&self) -> u64 {
        (self.frame as f64 * self.info.control_dt * 1e9).round() as u64
    }
}

/// Writes environments' episodes to one rollout file.
///
/// Per environment the calls go: [`Recorder::begin_episode`], then per step
/// [`Recorder::observe`] and [`Recorder::act`], optionally a last `observe`
/// (the final frame), then [`Recorder::end_episode`].
pub struct Recorder {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    /// Schema ids in [`schema::TOPICS`] order.
    schemas: [u16; 5],
    envs: Vec<EnvState>,
    options: RecordOptions,
    /// Set once the file is under its final name.
    finished: bool,
}

/// The temporary file of a recording to `path`: `FILE.tmp.<pid>`.
pub fn temporary_path(path: &Path) -> Option<PathBuf> {
    let name = path.file_name()?;
    Some(path.with_file_name(format!("{}.tmp.{}", name.to_string_lossy(), std::process::id())))
}

impl Recorder {
    /// Starts a recording that will appear at `path` on [`Recorder::finish`].
    pub fn create(path: &Path, info: &RecordingInfo, options: RecordOptions) -> Result<Recorder> {
        let tmp = temporary_path(path).ok_or_else(|| Error::invalid(path.display().to_string(), "not a file path"))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        let mut opts = mcap::WriteOptions::new()
            .profile("")
            .library(format!("mxt/{} {}", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER))
            // One thread: the same rollout gives the same bytes on any machine.
            .compression_threads(0);
        if options.uncompressed {
            opts = opts.compression(None);
        }
        let mut rec = Recorder { path: path.to_path_buf(), tmp, writer: None, schemas: [0; 5], envs: Vec::new(), options, finished: false };
        let writer = opts.create(BufWriter::new(file)).map_err(|e| rec.mcap_error(e))?;
        rec.writer = Some(writer);
        for (i, topic) in TOPICS.iter().enumerate() {
            let (name, text) = schema::schema_of(topic).expect("every topic has a schema");
            let id = rec.writer()?.add_schema(name, "jsonschema", text.as_bytes());
            rec.schemas[i] = id.map_err(|e| rec.mcap_error(e))?;
        }
        let version = if info.mxt_version.is_empty() { env!("CARGO_PKG_VERSION").to_string() } else { info.mxt_version.clone() };
        let meta = BTreeMap::from([
            ("format".to_string(), FORMAT_NAME.to_string()),
            ("format_version".to_string(), FORMAT_VERSION.to_string()),
            ("mxt_version".to_string(), version),
            ("policy".to_string(), info.policy.clone()),
            ("seed".to_string(), info.seed.to_string()),
        ]);
        rec.write_metadata(META_RECORDING, meta)?;
        Ok(rec)
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Adds an environment; returns its index for the other calls.
    pub fn add_env(&mut self, info: &EnvInfo) -> Result<usize> {
        let ctx = || format!("recording {}: environment '{}'", self.path.display(), info.name);
        if info.history == 0 {
            return Err(Error::invalid(ctx(), "history must be at least 1"));
        }
        if !(info.control_dt.is_finite() && info.control_dt > 0.0) {
            return Err(Error::invalid(ctx(), format!("control_dt must be positive, got {}", info.control_dt)));
        }
        let index = self.envs.len();
        let meta = BTreeMap::from([
            ("index".to_string(), index.to_string()),
            ("env".to_string(), info.name.clone()),
            ("obs_config".to_string(), info.obs_config.clone()),
            ("history".to_string(), info.history.to_string()),
            ("frame_skip".to_string(), info.frame_skip.to_string()),
            // Shortest round-trip text: read back bit-exact.
            ("control_dt".to_string(), format!("{:?}", info.control_dt)),
            ("seed".to_string(), info.seed.to_string()),
            ("rows".to_string(), info.rows.to_string()),
            ("width".to_string(), info.width.to_string()),
            ("action_dim".to_string(), info.action_dim.to_string()),
            ("bodies".to_string(), serde_json::to_string(&info.bodies).expect("strings serialise")),
            ("mtg".to_string(), info.mtg_json.clone()),
        ]);
        self.write_metadata(META_ENV, meta)?;
        let chan_meta = BTreeMap::from([("env".to_string(), info.name.clone()), ("env_index".to_string(), index.to_string())]);
        let mut channels = [0u16; 5];
        for (i, topic) in TOPICS.iter().enumerate() {
            let schema = self.schemas[i];
            let id = self.writer()?.add_channel(schema, topic, "json", &chan_meta);
            channels[i] = id.map_err(|e| self.mcap_error(e))?;
        }
        self.envs.push(EnvState { info: info.clone(), channels, frame: 0, episodes: 0, step: 0, phase: Phase::Idle });
        Ok(index)
    }

    /// Opens the next episode of `env`, reset with `seed`, with its goals.
    pub fn begin_episode(&mut self, env: usize, seed: u64, goals: &[Goal]) -> Result<()> {
        let e = self.env(env)?;
        if e.phase != Phase::Idle {
            return Err(self.misuse(env, "begin_episode while an episode is open"));
        }
        let msg = GoalMsg {
            env: e.info.name.clone(),
            episode: e.episodes,
            step: 0,
            seed,
            goals: goals
                .iter()
                .map(|g| GoalEntry { name: g.name.clone(), position: Vector3 { x: Num(g.pos[0]), y: Num(g.pos[1]), z: Num(g.pos[2]) } })
                .collect(),
        };
        self.write(env, 4, &msg)?;
        let e = &mut self.envs[env];
        e.step = 0;
        e.phase = Phase::NeedObs;
        Ok(())
    }

    /// Records the observation and body poses of the current step (before its action).
    pub fn observe(&mut self, env: usize, obs: &[f64], poses: &[Pose]) -> Result<()> {
        let e = self.env(env)?;
        if e.phase != Phase::NeedObs {
            return Err(self.misuse(env, if e.phase == Phase::Idle { "observe outside an episode" } else { "observe twice in one step" }));
        }
        if obs.len() != e.info.obs_len() || poses.len() != e.info.bodies.len() {
            return Err(self.misuse(
                env,
                &format!(
                    "observation of {} values and {} poses; expected {} x {} x {} and {}",
                    obs.len(),
                    poses.len(),
                    e.info.rows,
                    e.info.history,
                    e.info.width,
                    e.info.bodies.len()
                ),
            ));
        }
        let stamp = Time::from_nanos(e.log_time());
        let transforms = FrameTransforms {
            transforms: e
                .info
                .bodies
                .iter()
                .zip(poses)
                .map(|(name, p)| FrameTransform {
                    timestamp: stamp,
                    parent_frame_id: "world".to_string(),
                    child_frame_id: name.clone(),
                    translation: Vector3 { x: Num(p.pos[0]), y: Num(p.pos[1]), z: Num(p.pos[2]) },
                    rotation: Quaternion { x: Num(p.quat[1]), y: Num(p.quat[2]), z: Num(p.quat[3]), w: Num(p.quat[0]) },
                })
                .collect(),
        };
        let data = match self.options.obs_encoding {
            ObsEncoding::Base64 => ObsData::Base64(encode_f64le(obs)),
            ObsEncoding::Json => ObsData::Json(nums(obs)),
        };
        let msg = ObservationMsg {
            env: e.info.name.clone(),
            episode: e.episodes,
            step: e.step,
            config: e.info.obs_config.clone(),
            rows: e.info.rows,
            width: e.info.width,
            history: e.info.history,
            encoding: self.options.obs_encoding.name().to_string(),
            data,
        };
        self.write(env, 0, &transforms)?;
        self.write(env, 1, &msg)?;
        self.envs[env].phase = Phase::NeedAct;
        Ok(())
    }

    /// Records the current step's action and what it did; the step ends.
    pub fn act(&mut self, env: usize, action: &[f64], outcome: &Outcome) -> Result<()> {
        let e = self.env(env)?;
        if e.phase != Phase::NeedAct {
            return Err(self.misuse(env, "act before the step's observe"));
        }
        if action.len() != e.info.action_dim {
            return Err(
                self.misuse(env, &format!("action of {} values; the environment has {} actuators", action.len(), e.info.action_dim))
            );
        }
        let (name, episode, step) = (e.info.name.clone(), e.episodes, e.step);
        self.write(env, 2, &ActionMsg { env: name.clone(), episode, step, action: nums(action) })?;
        let reward = RewardMsg {
            env: name,
            episode,
            step,
            reward: Num(outcome.reward),
            success: outcome.success,
            terminated: outcome.terminated,
            truncated: outcome.truncated,
        };
        self.write(env, 3, &reward)?;
        let e = &mut self.envs[env];
        e.frame = e.frame.checked_add(1).ok_or_else(|| Error::invalid("recording", "more than 2^32 frames in one environment"))?;
        e.step += 1;
        e.phase = Phase::NeedObs;
        Ok(())
    }

    /// Closes the open episode of `env`; an observation after its last
    /// action is its final frame.
    pub fn end_episode(&mut self, env: usize) -> Result<()> {
        match self.env(env)?.phase {
            Phase::Idle => return Err(self.misuse(env, "end_episode without an open episode")),
            Phase::NeedAct => {
                let e = &mut self.envs[env];
                e.frame = e.frame.checked_add(1).ok_or_else(|| Error::invalid("recording", "more than 2^32 frames in one environment"))?;
            }
            Phase::NeedObs => {}
        }
        let e = &mut self.envs[env];
        e.episodes += 1;
        e.phase = Phase::Idle;
        Ok(())
    }

    /// Episodes closed so far in `env`.
    pub fn episodes(&self, env: usize) -> u64 {
        self.envs.get(env).map_or(0, |e| e.episodes)
    }

    /// Closes open episodes, completes the file, syncs it and renames it to
    /// its final path, which it returns.
    pub fn finish(mut self) -> Result<PathBuf> {
        for env in 0..self.envs.len() {
            if self.envs[env].phase != Phase::Idle {
                self.end_episode(env)?;
            }
        }
        let mut writer = self.writer.take().ok_or_else(|| Error::invalid("recording", "already finished"))?;
        let result = writer.finish().map_err(|e| self.mcap_error(e)).and_then(|_| {
            let file = writer.into_inner().into_inner().map_err(|e| Error::io(&self.tmp, e.into_error()))?;
            file.sync_all().map_err(|e| Error::io(&self.tmp, e))?;
            drop(file);
            std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
            // The rename itself is durable once the directory is synced.
            if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) {
                if let Ok(d) = File::open(dir) {
                    let _ = d.sync_all();
                }
            }
            Ok(())
        });
        // On failure Drop removes the temporary file.
        result?;
        self.finished = true;
        Ok(self.path.clone())
    }

    fn env(&self, env: usize) -> Result<&EnvState> {
        self.envs.get(env).ok_or_else(|| {
            Error::invalid(format!("recording {}", self.path.display()), format!("environment index {env} of {}", self.envs.len()))
        })
    }

    fn misuse(&self, env: usize, what: &str) -> Error {
        let e = &self.envs[env];
        Error::invalid(
            format!("recording {}: environment '{}' episode {} step {}", self.path.display(), e.info.name, e.episodes, e.step),
            what.to_string(),
        )
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        let path = self.path.display().to_string();
        self.writer.as_mut().ok_or_else(|| Error::invalid(path, "recording already finished"))
    }

    fn mcap_error(&self, e: mcap::McapError) -> Error {
        match e {
            mcap::McapError::Io(io) => Error::io(&self.tmp, io),
            other => Error::invalid(format!("recording {}", self.path.display()), other.to_string()),
        }
    }

    fn write_metadata(&mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<()> {
        let r = self.writer()?.write_metadata(&mcap::records::Metadata { name: name.to_string(), metadata });
        r.map_err(|e| self.mcap_error(e))
    }

    /// Writes `msg` on topic `topic` (index into TOPICS) of `env` at its current frame.
    fn write<T: Serialize>(&mut self, env: usize, topic: usize, msg: &T) -> Result<()> {
        let e = &self.envs[env];
        let header = mcap::records::MessageHeader {
            channel_id: e.channels[topic],
            sequence: e.frame,
            log_time: e.log_time(),
            publish_time: e.log_time(),
        };
        let data = serde_json::to_vec(msg).expect("messages serialise");
        let r = self.writer()?.write_to_known_channel(&header, &data);
        r.map_err(|e| self.mcap_error(e))
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if !self.finished {
            // The MCAP writer completes its stream when dropped; the
            // temporary it wrote to is then removed, never renamed.
            drop(self.writer.take());
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
