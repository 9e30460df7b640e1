#!/usr/bin/env python3
"""MuJoCo's side of `mxt bench compile`: times MjModel.from_xml_string.

Reads one JSON object on stdin, {"xmls": [MJCF text, ...], "repeat": R},
compiles every XML once to warm up (and to check that all load), then R
timed rounds over all of them, and writes one JSON object on stdout:
{"mujoco": version, "rounds": [seconds per round, ...], "count": N}.
A model MuJoCo rejects ends the run with {"error": ...} and exit status 1.
"""

import json
import sys
import time

import mujoco


def main():
    req = json.load(sys.stdin)
    xmls = req["xmls"]
    repeat = int(req.get("repeat", 5))
    for i, xml in enumerate(xmls):
        try:
            mujoco.MjModel.from_xml_string(xml)
        except ValueError as e:
            json.dump({"error": f"model {i}: MuJoCo rejects it: {e}"}, sys.stdout)
            return 1
    rounds = []
    for _ in range(repeat):
        start = time.perf_counter()
        for xml in xmls:
            mujoco.MjModel.from_xml_string(xml)
        rounds.append(time.perf_counter() - start)
    json.dump({"mujoco": mujoco.__version__, "rounds": rounds, "count": len(xmls)}, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
