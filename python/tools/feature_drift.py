"""Lists the shared crates whose features differ between `cargo test
--workspace` and a build of mxt-python alone (what maturin runs).

Each such crate, and everything built on it, is compiled twice: once for the
tests and once for `pip install .` in scripts/test. python/Cargo.toml lists
the workspace's features for the crates that differed when it was written;
this tells which lines to add or change after dependencies move.

    python python/tools/feature_drift.py      # exit 1 when something differs
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def features(*args: str) -> dict[str, set[str]]:
    out = subprocess.run(
        ["cargo", "tree", *args, "-f", "{p} {f}", "--prefix", "none"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout
    crates: dict[str, set[str]] = {}
    for line in out.splitlines():
        parts = line.replace(" (*)", "").split(" ")
        if len(parts) < 2 or not parts[1].startswith("v"):
            continue
        feats = parts[2] if len(parts) > 2 and not parts[2].startswith("(") else ""
        crates.setdefault(f"{parts[0]} {parts[1]}", set()).add(feats)
    return crates


def main() -> int:
    alone = features("-p", "mxt-python", "-e", "features,normal,build")
    tests = features("--workspace", "-e", "features,normal,build,dev")
    # Every build of a crate for mxt-python must be one the tests made too.
    differ = [k for k in sorted(alone) if k in tests and alone[k] - tests[k]]
    for k in differ:
        print(f"{k}: mxt-python alone {sorted(alone[k])}, cargo test --workspace {sorted(tests[k])}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
