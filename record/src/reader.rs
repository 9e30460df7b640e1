//! [`RolloutReader`]: reads a rollout file back into episodes.
//!
//! Before parsing, the whole file is checked: both MCAP magics, the footer,
//! the data-section CRC (every byte before the data-end record) and the
//! summary CRC (every byte after it up to the footer's CRC field). So a
//! truncated or altered file is an error naming the file and the part that
//! is wrong, never a panic and never a silently different value.

use std::collections::BTreeMap;
use std::path::Path;

use mxt_compiler::{Error, Result};
use serde::de::DeserializeOwned;

use super::schema::*;
use super::{EnvInfo, Goal, Outcome, Pose, RecordingInfo};

/// One recorded state: observation and body poses.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// `rows x (history x width)`, row-major, as the environment returned it.
    pub obs: Vec<f64>,
    /// One per [`EnvInfo::bodies`].
    pub poses: Vec<Pose>,
}

/// One step: the state before the action, the action and its outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRecord {
    pub step: u64,
    pub frame: Frame,
    pub action: Vec<f64>,
    pub outcome: Outcome,
}

/// One episode of one environment.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// Index into [`RolloutReader::envs`].
    pub env: usize,
    /// Episode index within its environment.
    pub index: u64,
    /// Seed of its reset.
    pub seed: u64,
    pub goals: Vec<Goal>,
    pub steps: Vec<StepRecord>,
    /// The state after the last step, when it was recorded.
    pub final_frame: Option<Frame>,
}

/// A rollout file read into memory.
#[derive(Clone, Debug)]
pub struct RolloutReader {
    file: String,
    recording: RecordingInfo,
    envs: Vec<EnvInfo>,
    episodes: Vec<Episode>,
}

/// Messages of one (episode, step) of one environment, as they arrive.
#[derive(Default)]
struct Partial {
    /// The observation and its frame (MCAP sequence number), which pairs it with its poses.
    obs: Option<(u32, ObservationMsg)>,
    action: Option<ActionMsg>,
    reward: Option<RewardMsg>,
}

impl RolloutReader {
    /// Reads and checks `path`.
    pub fn open(path: &Path) -> Result<RolloutReader> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        RolloutReader::from_bytes(&bytes, &path.display().to_string())
    }

    /// Reads a rollout from memory; `file` names it in errors.
    pub fn from_bytes(bytes: &[u8], file: &str) -> Result<RolloutReader> {
        check_integrity(bytes, file)?;
        let (recording, envs) = read_metadata(bytes, file)?;
        let n_envs = envs.len();
        let mut partial: Vec<BTreeMap<(u64, u64), Partial>> = (0..n_envs).map(|_| BTreeMap::new()).collect();
        let mut poses: Vec<BTreeMap<u32, FrameTransforms>> = (0..n_envs).map(|_| BTreeMap::new()).collect();
        let mut starts: Vec<BTreeMap<u64, GoalMsg>> = (0..n_envs).map(|_| BTreeMap::new()).collect();
        let stream = mcap::MessageStream::new_with_options(bytes, mcap::read::Options::ValidateChunkCrcs.into())
            .map_err(|e| Error::data(file, "messages", e.to_string()))?;
        for (n, message) in stream.enumerate() {
            let message = message.map_err(|e| Error::data(file, format!("message {n}"), e.to_string()))?;
            let topic = message.channel.topic.as_str();
            if schema_of(topic).is_none() {
                // Other tools may add their own topics; they are not ours to read.
                continue;
            }
            let field = || format!("{topic} message {n}");
            if message.channel.message_encoding != "json" {
                return Err(Error::data(file, field(), format!("message encoding '{}'; expected json", message.channel.message_encoding)));
            }
            let env = message
                .channel
                .metadata
                .get("env_index")
                .and_then(|i| i.parse::<usize>().ok())
                .filter(|&i| i < n_envs)
                .ok_or_else(|| Error::data(file, field(), format!("channel {} has no valid env_index", message.channel.id)))?;
            let name = envs[env].name.as_str();
            let check_env = |e: &str| -> Result<()> {
                if e == name {
                    Ok(())
                } else {
                    Err(Error::data(file, field(), format!("names environment '{e}' on a channel of '{name}'")))
                }
            };
            let dup = |what: &str, episode: u64, step: u64| {
                Error::data(file, field(), format!("a second {what} for environment '{name}' episode {episode} step {step}"))
            };
            let seq = message.sequence;
            match topic {
                TOPIC_GOAL => {
                    let m: GoalMsg = parse(&message.data, file, &field)?;
                    check_env(&m.env)?;
                    let episode = m.episode;
                    if starts[env].insert(episode, m).is_some() {
                        return Err(dup("/goal", episode, 0));
                    }
                }
                TOPIC_POSES => {
                    // Poses carry no episode and step: the frame number pairs
                    // them with their observation.
                    let m: FrameTransforms = parse(&message.data, file, &field)?;
                    if poses[env].insert(seq, m).is_some() {
                        return Err(Error::data(file, field(), format!("a second /poses for environment '{name}' frame {seq}")));
                    }
                }
                TOPIC_OBSERVATION => {
                    let m: ObservationMsg = parse(&message.data, file, &field)?;
                    check_env(&m.env)?;
                    let (episode, step) = (m.episode, m.step);
                    if partial[env].entry((episode, step)).or_default().obs.replace((seq, m)).is_some() {
                        return Err(dup("/observation", episode, step));
                    }
                }
                TOPIC_ACTION => {
                    let m: ActionMsg = parse(&message.data, file, &field)?;
                    check_env(&m.env)?;
                    let (episode, step) = (m.episode, m.step);
                    if partial[env].entry((episode, step)).or_default().action.replace(m).is_some() {
                        return Err(dup("/action", episode, step));
                    }
                }
                _ => {
                    let m: RewardMsg = parse(&message.data, file, &field)?;
                    check_env(&m.env)?;
                    let (episode, step) = (m.episode, m.step);
                    if partial[env].entry((episode, step)).or_default().reward.replace(m).is_some() {
                        return Err(dup("/reward", episode, step));
                    }
                }
            }
        }
        let mut episodes = Vec::new();
        for (env, ((parts, poses), starts)) in partial.into_iter().zip(poses).zip(starts).enumerate() {
            episodes.extend(assemble(file, env, &envs[env], parts, poses, starts)?);
        }
        Ok(RolloutReader { file: file.to_string(), recording, envs, episodes })
    }

    /// Only the file-wide and environment metadata of `path` (the whole file
    /// is still checked, but no message is parsed).
    pub fn open_metadata(path: &Path) -> Result<(RecordingInfo, Vec<EnvInfo>)> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let file = path.display().to_string();
        check_integrity(&bytes, &file)?;
        read_metadata(&bytes, &file)
    }

    /// The file this was read from.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// File-wide metadata.
    pub fn recording(&self) -> &RecordingInfo {
        &self.recording
    }

    /// The environments, by index.
    pub fn envs(&self) -> &[EnvInfo] {
        &self.envs
    }

    /// Episodes, environment by environment, in episode order.
    pub fn episodes(&self) -> std::slice::Iter<'_, Episode> {
        self.episodes.iter()
    }

    /// Every step of every episode with its episode.
    pub fn steps(&self) -> impl Iterator<Item = (&Episode, &StepRecord)> {
        self.episodes.iter().flat_map(|e| e.steps.iter().map(move |s| (e, s)))
    }

    /// The episodes, by value.
    pub fn into_episodes(self) -> Vec<Episode> {
        self.episodes
    }
}

fn parse<T: DeserializeOwned>(data: &[u8], file: &str, field: &dyn Fn() -> String) -> Result<T> {
    serde_json::from_slice(data).map_err(|e| Error::data(file, field(), format!("bad JSON: {e}")))
}

fn le_u32(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

fn le_u64(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// Checks magics, footer and both section CRCs of an MCAP file.
pub fn check_integrity(bytes: &[u8], file: &str) -> Result<()> {
    let magic = mcap::MAGIC;
    // Footer record: opcode, length, summary_start, summary_offset_start, summary_crc.
    const FOOTER: usize = 1 + 8 + 8 + 8 + 4;
    // Data-end record: opcode, length, data_section_crc.
    const DATA_END: usize = 1 + 8 + 4;
    let bad = |field: &str, msg: String| Err(Error::data(file, field, msg));
    if !bytes.starts_with(magic) {
        return bad("magic", "not an MCAP file (it does not start with the MCAP magic)".into());
    }
    if bytes.len() < 2 * magic.len() + FOOTER + DATA_END || !bytes.ends_with(magic) {
        return bad(
            "footer",
            format!("truncated: {} bytes with no MCAP end magic (the file is incomplete, e.g. its writer was killed)", bytes.len()),
        );
    }
    let footer = bytes.len() - magic.len() - FOOTER;
    if bytes[footer] != 0x02 || le_u64(bytes, footer + 1) != Some((FOOTER - 9) as u64) {
        return bad("footer", format!("no footer record at byte {footer}"));
    }
    let summary_start = le_u64(bytes, footer + 9).unwrap_or(0);
    let summary_crc = le_u32(bytes, footer + 25).unwrap_or(0);
    let summary = if summary_start == 0 { footer as u64 } else { summary_start };
    if summary < (magic.len() + DATA_END) as u64 || summary > footer as u64 {
        return bad("footer", format!("summary start {summary_start} outside the file's {} bytes", bytes.len()));
    }
    let summary = summary as usize;
    if summary_crc != 0 {
        let got = crc32fast::hash(&bytes[summary..footer + 25]);
        if got != summary_crc {
            return bad("summary", format!("CRC mismatch (stored {summary_crc:#010x}, computed {got:#010x}): the file is damaged"));
        }
    }
    let data_end = summary - DATA_END;
    if bytes[data_end] != 0x0F || le_u64(bytes, data_end + 1) != Some(4) {
        return bad("data end", format!("no data-end record before the summary at byte {data_end}"));
    }
    let data_crc = le_u32(bytes, data_end + 9).unwrap_or(0);
    if data_crc != 0 {
        let got = crc32fast::hash(&bytes[..data_end]);
        if got != data_crc {
            return bad("data section", format!("CRC mismatch (stored {data_crc:#010x}, computed {got:#010x}): the file is damaged"));
        }
    }
    Ok(())
}

fn read_metadata(bytes: &[u8], file: &str) -> Result<(RecordingInfo, Vec<EnvInfo>)> {
    let mut recording = None;
    let mut envs: BTreeMap<usize, EnvInfo> = BTreeMap::new();
    let reader = mcap::read::LinearReader::new(bytes).map_err(|e| Error::data(file, "records", e.to_string()))?;
    for record in reader {
        let record = record.map_err(|e| Error::data(file, "records", e.to_string()))?;
        let mcap::records::Record::Metadata(m) = record else { continue };
        match m.name.as_str() {
            META_RECORDING => {
                if recording.is_some() {
                    return Err(Error::data(file, META_RECORDING, "two recording metadata records"));
                }
                recording = Some(recording_info(&m.metadata, file)?);
            }
            META_ENV => {
                let (index, info) = env_info(&m.metadata, file)?;
                if envs.insert(index, info).is_some() {
                    return Err(Error::data(file, META_ENV, format!("two records of environment index {index}")));
                }
            }
            _ => {}
        }
    }
    let recording = recording.ok_or_else(|| Error::data(file, META_RECORDING, "missing: not an mxt rollout file"))?;
    if let Some((i, _)) = envs.iter().enumerate().find(|(i, (k, _))| i != *k) {
        return Err(Error::data(file, META_ENV, format!("environment indices skip {i}")));
    }
    Ok((recording, envs.into_values().collect()))
}

fn get<'a>(m: &'a BTreeMap<String, String>, key: &str, file: &str, record: &str) -> Result<&'a str> {
    m.get(key).map(String::as_str).ok_or_else(|| Error::data(file, format!("{record}.{key}"), "missing"))
}

fn get_parsed<T: std::str::FromStr>(m: &BTreeMap<String, String>, key: &str, file: &str, record: &str) -> Result<T>
where
    T::Err: std::fmt::Display,
{
    let text = get(m, key, file, record)?;
    text.parse().map_err(|e| Error::data(file, format!("{record}.{key}"), format!("'{text}': {e}")))
}

fn recording_info(m: &BTreeMap<String, String>, file: &str) -> Result<RecordingInfo> {
    let r = META_RECORDING;
    let format = get(m, "format", file, r)?;
    if format != FORMAT_NAME {
        return Err(Error::data(file, format!("{r}.format"), format!("'{format}'; expected '{FORMAT_NAME}'")));
    }
    let version: u32 = get_parsed(m, "format_version", file, r)?;
    if version != FORMAT_VERSION {
        return Err(Error::data(
            file,
            format!("{r}.format_version"),
            format!("version {version}; this mxt reads version {FORMAT_VERSION}"),
        ));
    }
    Ok(RecordingInfo {
        policy: get(m, "policy", file, r)?.to_string(),
        seed: get_parsed(m, "seed", file, r)?,
        mxt_version: get(m, "mxt_version", file, r)?.to_string(),
    })
}

fn env_info(m: &BTreeMap<String, String>, file: &str) -> Result<(usize, EnvInfo)> {
    let r = META_ENV;
    let bodies_text = get(m, "bodies", file, r)?;
    let bodies: Vec<String> = serde_json::from_str(bodies_text)
        .map_err(|e| Error::data(file, format!("{r}.bodies"), format!("not a JSON list of names: {e}")))?;
    let info = EnvInfo {
        name: get(m, "env", file, r)?.to_string(),
        mtg_json: get(m, "mtg", file, r)?.to_string(),
        obs_config: get(m, "obs_config", file, r)?.to_string(),
        history: get_parsed(m, "history", file, r)?,
        frame_skip: get_parsed(m, "frame_skip", file, r)?,
        control_dt: get_parsed(m, "control_dt", file, r)?,
        seed: get_parsed(m, "seed", file, r)?,
        rows: get_parsed(m, "rows", file, r)?,
        width: get_parsed(m, "width", file, r)?,
        action_dim: get_parsed(m, "action_dim", file, r)?,
        bodies,
    };
    Ok((get_parsed(m, "index", file, r)?, info))
}

/// Builds the episodes of one environment from its messages.
fn assemble(
    file: &str,
    env: usize,
    info: &EnvInfo,
    mut parts: BTreeMap<(u64, u64), Partial>,
    mut poses: BTreeMap<u32, FrameTransforms>,
    starts: BTreeMap<u64, GoalMsg>,
) -> Result<Vec<Episode>> {
    let name = &info.name;
    let mut episodes = Vec::new();
    for (i, (&index, start)) in starts.iter().enumerate() {
        if index != i as u64 {
            return Err(Error::data(file, TOPIC_GOAL, format!("environment '{name}': episode {i} has no start message")));
        }
        let ctx = |step: u64| format!("environment '{name}' episode {index} step {step}");
        let mut steps = Vec::new();
        let mut final_frame = None;
        let keys: Vec<(u64, u64)> = parts.range((index, 0)..=(index, u64::MAX)).map(|(k, _)| *k).collect();
        for (k, key) in keys.iter().enumerate() {
            let step = key.1;
            if step != k as u64 {
                return Err(Error::data(file, TOPIC_OBSERVATION, format!("{}: missing (the next recorded step is {step})", ctx(k as u64))));
            }
            let p = parts.remove(key).unwrap_or_default();
            let (seq, obs) = p.obs.ok_or_else(|| Error::data(file, TOPIC_OBSERVATION, format!("{}: missing", ctx(step))))?;
            let frame = frame(file, info, &obs, poses.remove(&seq), &ctx(step))?;
            match (p.action, p.reward) {
                (Some(a), Some(r)) => {
                    if a.action.len() != info.action_dim {
                        return Err(Error::data(
                            file,
                            TOPIC_ACTION,
                            format!("{}: {} values for {} actuators", ctx(step), a.action.len(), info.action_dim),
                        ));
                    }
                    let outcome = Outcome { reward: r.reward.0, success: r.success, terminated: r.terminated, truncated: r.truncated };
                    steps.push(StepRecord { step, frame, action: floats(&a.action), outcome });
                }
                (None, None) if k + 1 == keys.len() => final_frame = Some(frame),
                (a, _) => {
                    let missing = if a.is_none() { TOPIC_ACTION } else { TOPIC_REWARD };
                    return Err(Error::data(file, missing, format!("{}: missing", ctx(step))));
                }
            }
        }
        let goals =
            start.goals.iter().map(|g| Goal { name: g.name.clone(), pos: [g.position.x.0, g.position.y.0, g.position.z.0] }).collect();
        episodes.push(Episode { env, index, seed: start.seed, goals, steps, final_frame });
    }
    if let Some(((episode, step), p)) = parts.iter().next() {
        let topic = if p.obs.is_some() {
            TOPIC_OBSERVATION
        } else if p.action.is_some() {
            TOPIC_ACTION
        } else {
            TOPIC_REWARD
        };
        return Err(Error::data(
            file,
            topic,
            format!("environment '{name}' episode {episode} step {step}: the episode has no /goal start"),
        ));
    }
    if let Some(seq) = poses.keys().next() {
        return Err(Error::data(file, TOPIC_POSES, format!("environment '{name}': frame {seq} has poses but no observation")));
    }
    Ok(episodes)
}

fn frame(file: &str, info: &EnvInfo, obs: &ObservationMsg, poses: Option<FrameTransforms>, ctx: &str) -> Result<Frame> {
    let bad = |msg: String| Error::data(file, TOPIC_OBSERVATION, format!("{ctx}: {msg}"));
    if obs.config != info.obs_config || obs.rows != info.rows || obs.width != info.width || obs.history != info.history {
        return Err(bad(format!(
            "config {} rows {} width {} history {}; the environment records {} rows {} width {} history {}",
            obs.config, obs.rows, obs.width, obs.history, info.obs_config, info.rows, info.width, info.history
        )));
    }
    let values = match (ObsEncoding::parse(&obs.encoding), &obs.data) {
        (Some(ObsEncoding::Json), ObsData::Json(v)) => floats(v),
        (Some(ObsEncoding::Base64), ObsData::Base64(s)) => decode_f64le(s).map_err(bad)?,
        _ => return Err(bad(format!("data does not match encoding '{}'", obs.encoding))),
    };
    if values.len() != info.obs_len() {
        return Err(bad(format!("{} values; expected {}", values.len(), info.obs_len())));
    }
    let poses = poses.ok_or_else(|| Error::data(file, TOPIC_POSES, format!("{ctx}: missing")))?;
    if poses.transforms.len() != info.bodies.len() {
        return Err(Error::data(
            file,
            TOPIC_POSES,
            format!("{ctx}: {} transforms for {} bodies", poses.transforms.len(), info.bodies.len()),
        ));
    }
    let poses = poses
        .transforms
        .iter()
        .zip(&info.bodies)
        .map(|(t, body)| {
            if &t.child_frame_id != body {
                return Err(Error::data(
                    file,
                    TOPIC_POSES,
                    format!("{ctx}: frame '{}' where body '{body}' was expected", t.child_frame_id),
                ));
            }
            let (p, q) = (&t.translation, &t.rotation);
            Ok(Pose { pos: [p.x.0, p.y.0, p.z.0], quat: [q.w.0, q.x.0, q.y.0, q.z.0] })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Frame { obs: values, poses })
}
