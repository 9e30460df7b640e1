"""Shared set-up of the `mxt` package's tests (run by scripts/test after `pip install .`)."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
# The unimal fixtures the Rust tests read too (crate mxt-unimal's default directory).
UNIMALS = REPO.parent / "shared" / "fixtures" / "unimals"
os.environ.setdefault("MXT_UNIMAL_DIR", str(UNIMALS))

# One unimal environment of the catalogue and its agent file.
UNIMAL_ENV = "unimal_reach_handsup_5506-3-10-01-14-19-06"
UNIMAL_FILE = UNIMALS / "floor-5506-3-10-01-14-19-06.xml"

# One environment per morphology family, together covering every task family.
FAMILIES = ["ant_reach_4", "claw_push_3", "centipede_touch_4", "worm_push_4", "ant_reach_handsup_4"]


@pytest.fixture(scope="session")
def mujoco():
    import mujoco

    return mujoco
