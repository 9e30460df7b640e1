"""Reads an mxt rollout file with the reference `mcap` Python package (as a
third-party tool would) and prints one JSON object describing it.

Usage: read_rollout.py FILE.mcap

Checks, failing with a message on stderr and exit status 1:
- every CRC (validate_crcs), the schema of every channel (jsonschema, its
  title equal to the schema name), message encoding json;
- every message is JSON with the fields its schema requires; /poses holds one
  transform per body with parent frame "world";
- observations decode (base64 of little-endian f64, or a number list) to
  rows x history x width values.

Prints: per-topic message counts (also the summary's statistics), schema
names and encodings per topic, the metadata records, and the first
observation, pose and action of each environment (floats printed with repr,
so the Rust side can compare bits).
"""

import base64
import json
import struct
import sys

from mcap.reader import make_reader

SCHEMAS = {
    "/poses": "foxglove.FrameTransforms",
    "/observation": "mxt.Observation",
    "/action": "mxt.Action",
    "/reward": "mxt.Reward",
    "/goal": "mxt.Goal",
}


def fail(msg):
    print(f"read_rollout.py: {msg}", file=sys.stderr)
    sys.exit(1)


def number(x):
    if isinstance(x, str):
        return {"NaN": float("nan"), "inf": float("inf"), "-inf": float("-inf")}[x]
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        fail(f"not a number: {x!r}")
    return float(x)


def main(path):
    out = {"counts": {}, "schemas": {}, "metadata": {}, "first": {}, "summary_counts": {}}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        out["library"] = header.library
        for m in reader.iter_metadata():
            out["metadata"].setdefault(m.name, []).append(dict(m.metadata))
        envs = {int(e["index"]): e for e in out["metadata"].get("mxt.env", [])}
        summary = reader.get_summary()
        for cid, n in summary.statistics.channel_message_counts.items():
            topic = summary.channels[cid].topic
            out["summary_counts"][topic] = out["summary_counts"].get(topic, 0) + n
        for schema, channel, message in reader.iter_messages():
            topic = channel.topic
            if topic not in SCHEMAS:
                fail(f"unexpected topic {topic}")
            if schema is None or schema.name != SCHEMAS[topic] or schema.encoding != "jsonschema":
                fail(f"{topic}: schema {schema and schema.name} / {schema and schema.encoding}")
            sdoc = json.loads(schema.data)
            if sdoc.get("title") != schema.name:
                fail(f"{topic}: schema title {sdoc.get('title')!r}")
            if channel.message_encoding != "json":
                fail(f"{topic}: message encoding {channel.message_encoding}")
            out["schemas"][topic] = [schema.name, schema.encoding]
            out["counts"][topic] = out["counts"].get(topic, 0) + 1
            msg = json.loads(message.data)
            for field in sdoc.get("required", []):
                if field not in msg:
                    fail(f"{topic} sequence {message.sequence}: missing field {field}")
            env = envs[int(channel.metadata["env_index"])]
            first = out["first"].setdefault(env["env"], {})
            if topic == "/poses":
                bodies = json.loads(env["bodies"])
                ts = msg["transforms"]
                if [t["child_frame_id"] for t in ts] != bodies or any(t["parent_frame_id"] != "world" for t in ts):
                    fail(f"/poses sequence {message.sequence}: frames do not match the bodies")
                for t in ts:
                    sec, nsec = t["timestamp"]["sec"], t["timestamp"]["nsec"]
                    if sec * 10**9 + nsec != message.log_time:
                        fail(f"/poses timestamp {sec}.{nsec} is not the log time {message.log_time}")
                if "pose" not in first and ts:
                    tr, q = ts[0]["translation"], ts[0]["rotation"]
                    first["pose"] = [number(tr[k]) for k in "xyz"] + [number(q[k]) for k in "wxyz"]
            elif topic == "/observation":
                n = msg["rows"] * msg["history"] * msg["width"]
                if msg["encoding"] == "f64le-base64":
                    raw = base64.b64decode(msg["data"], validate=True)
                    values = list(struct.unpack(f"<{len(raw) // 8}d", raw))
                elif msg["encoding"] == "json":
                    values = [number(x) for x in msg["data"]]
                else:
                    fail(f"/observation encoding {msg['encoding']}")
                if len(values) != n or n != int(env["rows"]) * int(env["history"]) * int(env["width"]):
                    fail(f"/observation: {len(values)} values, expected {n}")
                first.setdefault("obs", values)
            elif topic == "/action":
                if len(msg["action"]) != int(env["action_dim"]):
                    fail("/action: wrong length")
                first.setdefault("action", [number(x) for x in msg["action"]])
            elif topic == "/reward":
                first.setdefault("reward", number(msg["reward"]))
    print(json.dumps(out))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        fail("usage: read_rollout.py FILE.mcap")
    main(sys.argv[1])
