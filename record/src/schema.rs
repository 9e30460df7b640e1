//! The messages of a rollout file, their JSON encoding and the JSON Schemas
//! written into the file (docs/rollouts.md describes every field).

use base64::Engine;
use serde::de::{self, Deserializer};
use serde::ser::Serializer;
use serde::{Deserialize, Serialize};

/// Topic of the body poses (`foxglove.FrameTransforms`).
pub const TOPIC_POSES: &str = "/poses";
/// Topic of the MTG observations.
pub const TOPIC_OBSERVATION: &str = "/observation";
/// Topic of the actions (ctrl order).
pub const TOPIC_ACTION: &str = "/action";
/// Topic of the step outcomes.
pub const TOPIC_REWARD: &str = "/reward";
/// Topic of episode starts: seed and goal positions.
pub const TOPIC_GOAL: &str = "/goal";

/// Name of the file-wide metadata record.
pub const META_RECORDING: &str = "mxt.recording";
/// Name of the per-environment metadata records.
pub const META_ENV: &str = "mxt.env";
/// Value of `format` in [`META_RECORDING`].
pub const FORMAT_NAME: &str = "mxt-rollout";
/// Version of the rollout format; bumped on any change of meaning or shape.
pub const FORMAT_VERSION: u32 = 1;

/// A float that survives JSON: finite values are JSON numbers (shortest
/// round-trip text, so they read back bit-exact), non-finite values the
/// strings `"NaN"`, `"inf"`, `"-inf"` (JSON has no such numbers; they only
/// appear when a simulation diverged).
#[derive(Clone, Copy, Debug)]
pub struct Num(pub f64);

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let x = self.0;
        if x.is_finite() {
            s.serialize_f64(x)
        } else if x.is_nan() {
            s.serialize_str("NaN")
        } else if x > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Num, D::Error> {
        struct V;
        impl de::Visitor<'_> for V {
            type Value = Num;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or one of \"NaN\", \"inf\", \"-inf\"")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Num, E> {
                Ok(Num(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Num, E> {
                match v {
                    "NaN" => Ok(Num(f64::NAN)),
                    "inf" => Ok(Num(f64::INFINITY)),
                    "-inf" => Ok(Num(f64::NEG_INFINITY)),
                    _ => Err(E::invalid_value(de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// `f64` slices as [`Num`] lists.
pub fn nums(xs: &[f64]) -> Vec<Num> {
    xs.iter().map(|&x| Num(x)).collect()
}

/// [`Num`] lists back to `f64`.
pub fn floats(xs: &[Num]) -> Vec<f64> {
    xs.iter().map(|n| n.0).collect()
}

/// How `/observation` carries its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ObsEncoding {
    /// `data` is a base64 string of the little-endian f64 bytes: about half
    /// the size of JSON numbers before compression, exact, but not plottable.
    #[default]
    Base64,
    /// `data` is a JSON array of numbers (Foxglove can plot single values).
    Json,
}

impl ObsEncoding {
    /// The name written in the message's `encoding` field.
    pub fn name(self) -> &'static str {
        match self {
            ObsEncoding::Base64 => "f64le-base64",
            ObsEncoding::Json => "json",
        }
    }

    /// Parses [`ObsEncoding::name`] (and `base64` for the CLI).
    pub fn parse(text: &str) -> Option<ObsEncoding> {
        match text {
            "f64le-base64" | "base64" => Some(ObsEncoding::Base64),
            "json" => Some(ObsEncoding::Json),
            _ => None,
        }
    }
}

/// Base64 (standard alphabet, padded) of the little-endian bytes of `xs`.
pub fn encode_f64le(xs: &[f64]) -> String {
    let mut bytes = Vec::with_capacity(8 * xs.len());
    for x in xs {
        bytes.extend_from_slice(&x.to_le_bytes());
    }
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// The inverse of [`encode_f64le`]; the error says what is wrong.
pub fn decode_f64le(text: &str) -> Result<Vec<f64>, String> {
    let bytes = base64::engine::general_purpose::STANDARD.decode(text).map_err(|e| format!("bad base64: {e}"))?;
    if bytes.len() % 8 != 0 {
        return Err(format!("{} bytes is not a whole number of f64 values", bytes.len()));
    }
    Ok(bytes.chunks_exact(8).map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])).collect())
}

/// `foxglove.Time`.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds (saturating at u32::MAX seconds).
    pub fn from_nanos(ns: u64) -> Time {
        Time { sec: u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX), nsec: (ns % 1_000_000_000) as u32 }
    }
}

/// `foxglove.Vector3`.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: Num,
    pub y: Num,
    pub z: Num,
}

/// `foxglove.Quaternion` (x, y, z, w order of fields; MuJoCo's is w, x, y, z).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: Num,
    pub y: Num,
    pub z: Num,
    pub w: Num,
}

/// `foxglove.FrameTransform`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `foxglove.FrameTransforms`: the `/poses` message.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

/// Values of `/observation` as written: numbers or one base64 string.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ObsData {
    Json(Vec<Num>),
    Base64(String),
}

/// The `/observation` message.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationMsg {
    pub env: String,
    pub episode: u64,
    pub step: u64,
    /// Observation config (MTG layout name).
    pub config: String,
    pub rows: usize,
    /// Columns of one frame of one row.
    pub width: usize,
    /// Frames per row; `data` holds `rows x (history x width)` values.
    pub history: usize,
    /// [`ObsEncoding::name`].
    pub encoding: String,
    pub data: ObsData,
}

/// The `/action` message.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionMsg {
    pub env: String,
    pub episode: u64,
    pub step: u64,
    pub action: Vec<Num>,
}

/// The `/reward` message: the outcome of applying the step's action.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardMsg {
    pub env: String,
    pub episode: u64,
    pub step: u64,
    pub reward: Num,
    pub success: bool,
    pub terminated: bool,
    pub truncated: bool,
}

/// One goal of `/goal`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalEntry {
    pub name: String,
    pub position: Vector3,
}

/// The `/goal` message, one per episode, at its first frame.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalMsg {
    pub env: String,
    pub episode: u64,
    pub step: u64,
    /// Seed of the episode's reset.
    pub seed: u64,
    pub goals: Vec<GoalEntry>,
}

/// Schema name and JSON Schema text of each topic.
pub fn schema_of(topic: &str) -> Option<(&'static str, &'static str)> {
    match topic {
        TOPIC_POSES => Some(("foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA)),
        TOPIC_OBSERVATION => Some(("mxt.Observation", OBSERVATION_SCHEMA)),
        TOPIC_ACTION => Some(("mxt.Action", ACTION_SCHEMA)),
        TOPIC_REWARD => Some(("mxt.Reward", REWARD_SCHEMA)),
        TOPIC_GOAL => Some(("mxt.Goal", GOAL_SCHEMA)),
        _ => None,
    }
}

/// The topics of every environment, in the order their channels are added.
pub const TOPICS: [&str; 5] = [TOPIC_POSES, TOPIC_OBSERVATION, TOPIC_ACTION, TOPIC_REWARD, TOPIC_GOAL];

/// Foxglove's documented `foxglove.FrameTransforms` JSON Schema.
pub const FRAME_TRANSFORMS_SCHEMA: &str = r##"{
  "title": "foxglove.FrameTransforms",
  "description": "An array of FrameTransform messages",
  "$comment": "Generated by mxt from Foxglove's documented message schema",
  "type": "object",
  "properties": {
    "transforms": {
      "type": "array",
      "items": {
        "title": "foxglove.FrameTransform",
        "description": "A transform between two reference frames in 3D space",
        "type": "object",
        "properties": {
          "timestamp": {
            "type": "object",
            "title": "time",
            "properties": {
              "sec": { "type": "integer", "minimum": 0 },
              "nsec": { "type": "integer", "minimum": 0, "maximum": 999999999 }
            },
            "description": "Timestamp of transform"
          },
          "parent_frame_id": { "type": "string", "description": "Name of the parent frame" },
          "child_frame_id": { "type": "string", "description": "Name of the child frame" },
          "translation": {
            "title": "foxglove.Vector3",
            "description": "Translation component of the transform",
            "type": "object",
            "properties": {
              "x": { "type": "number", "description": "x coordinate length" },
              "y": { "type": "number", "description": "y coordinate length" },
              "z": { "type": "number", "description": "z coordinate length" }
            }
          },
          "rotation": {
            "title": "foxglove.Quaternion",
            "description": "Rotation component of the transform",
            "type": "object",
            "properties": {
              "x": { "type": "number", "description": "x value" },
              "y": { "type": "number", "description": "y value" },
              "z": { "type": "number", "description": "z value" },
              "w": { "type": "number", "description": "w value" }
            }
          }
        }
      },
      "description": "Array of transforms"
    }
  }
}
"##;

/// JSON Schema of [`ObservationMsg`].
pub const OBSERVATION_SCHEMA: &str = r##"{
  "title": "mxt.Observation",
  "description": "The MTG observation of one environment at one step, before the step's action",
  "type": "object",
  "$defs": {
    "num": { "oneOf": [{ "type": "number" }, { "enum": ["NaN", "inf", "-inf"] }] }
  },
  "properties": {
    "env": { "type": "string", "description": "Environment name" },
    "episode": { "type": "integer", "minimum": 0, "description": "Episode index within the environment" },
    "step": { "type": "integer", "minimum": 0, "description": "Step within the episode" },
    "config": { "type": "string", "description": "Observation config (MTG layout name)" },
    "rows": { "type": "integer", "minimum": 0, "description": "Observation rows (MTG layout order)" },
    "width": { "type": "integer", "minimum": 0, "description": "Columns of one frame of one row" },
    "history": { "type": "integer", "minimum": 1, "description": "Frames per row, newest first" },
    "encoding": { "enum": ["json", "f64le-base64"], "description": "How data is written" },
    "data": {
      "description": "rows x (history x width) values, row-major: an array of numbers (json) or base64 of little-endian f64 (f64le-base64)",
      "oneOf": [{ "type": "array", "items": { "$ref": "#/$defs/num" } }, { "type": "string", "contentEncoding": "base64" }]
    }
  },
  "required": ["env", "episode", "step", "config", "rows", "width", "history", "encoding", "data"]
}
"##;

/// JSON Schema of [`ActionMsg`].
pub const ACTION_SCHEMA: &str = r##"{
  "title": "mxt.Action",
  "description": "The action applied at one step, in ctrl (actuator) order",
  "type": "object",
  "$defs": {
    "num": { "oneOf": [{ "type": "number" }, { "enum": ["NaN", "inf", "-inf"] }] }
  },
  "properties": {
    "env": { "type": "string" },
    "episode": { "type": "integer", "minimum": 0 },
    "step": { "type": "integer", "minimum": 0 },
    "action": { "type": "array", "items": { "$ref": "#/$defs/num" }, "description": "One value per actuator" }
  },
  "required": ["env", "episode", "step", "action"]
}
"##;

/// JSON Schema of [`RewardMsg`].
pub const REWARD_SCHEMA: &str = r##"{
  "title": "mxt.Reward",
  "description": "The outcome of applying the step's action",
  "type": "object",
  "properties": {
    "env": { "type": "string" },
    "episode": { "type": "integer", "minimum": 0 },
    "step": { "type": "integer", "minimum": 0 },
    "reward": { "oneOf": [{ "type": "number" }, { "enum": ["NaN", "inf", "-inf"] }] },
    "success": { "type": "boolean", "description": "Every goal within its threshold after the step" },
    "terminated": { "type": "boolean", "description": "The episode ended by the task's rules" },
    "truncated": { "type": "boolean", "description": "The episode ended at the time limit" }
  },
  "required": ["env", "episode", "step", "reward", "success", "terminated", "truncated"]
}
"##;

/// JSON Schema of [`GoalMsg`].
pub const GOAL_SCHEMA: &str = r##"{
  "title": "mxt.Goal",
  "description": "Episode start: the reset seed and the goal positions (world frame)",
  "type": "object",
  "properties": {
    "env": { "type": "string" },
    "episode": { "type": "integer", "minimum": 0 },
    "step": { "type": "integer", "minimum": 0 },
    "seed": { "type": "integer", "minimum": 0 },
    "goals": {
      "type": "array",
      "items": {
        "type": "object",
        "properties": {
          "name": { "type": "string" },
          "position": {
            "type": "object",
            "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } },
            "required": ["x", "y", "z"]
          }
        },
        "required": ["name", "position"]
      }
    }
  },
  "required": ["env", "episode", "step", "seed", "goals"]
}
"##;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_are_json_and_name_their_topic() {
        for t in TOPICS {
            let (name, text) = schema_of(t).unwrap();
            let v: serde_json::Value = serde_json::from_str(text).unwrap_or_else(|e| panic!("{t}: {e}"));
            assert_eq!(v["title"], name);
        }
    }

    #[test]
    fn floats_round_trip_through_json_and_base64() {
        let xs = [0.1, -2.5e-310, 1.0 / 3.0, f64::MAX, f64::MIN_POSITIVE, -0.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        let text = serde_json::to_string(&nums(&xs)).unwrap();
        let back: Vec<Num> = serde_json::from_str(&text).unwrap();
        let b64 = decode_f64le(&encode_f64le(&xs)).unwrap();
        for (i, x) in xs.iter().enumerate() {
            assert_eq!(back[i].0.to_bits(), x.to_bits(), "json {i}: {text}");
            assert_eq!(b64[i].to_bits(), x.to_bits(), "base64 {i}");
        }
        assert!(decode_f64le("AAAA").unwrap_err().contains("whole number"));
        assert!(decode_f64le("!!").unwrap_err().contains("base64"));
        assert!(serde_json::from_str::<Num>("\"nan\"").is_err());
    }
}
