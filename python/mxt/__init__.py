"""mxt: MxT-Bench environments, a MuJoCo-compatible simulator and the paper's
evaluation, from Python.

The functions call the same library code as the ``mxt`` command and fail with
the same messages (as :class:`MxtError`). See ``docs/python.md``.

>>> import mxt
>>> mxt.list("morph_test")[:2]
['ant_reach_3', ...]
>>> out = mxt.compile("ant_reach_4")        # {"mjcf": str, "urdf": str, "mtg": dict}
>>> model = mxt.Model.from_mjcf(out["mjcf"])
>>> data = mxt.Data(model)
>>> data.step(100)
>>> env = mxt.gym.make("ant_reach_4")       # a gymnasium.Env
"""

from __future__ import annotations

import builtins
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence, Union

import numpy as np

from . import _mxt
from ._mxt import Data, Env, EnvInfo, Model, MxtError, NoDeviceError, VecEnv

if TYPE_CHECKING:
    from . import gym as gym

__version__: str = _mxt.__version__

__all__ = [
    "MxtError",
    "NoDeviceError",
    "Model",
    "Data",
    "EnvInfo",
    "Env",
    "VecEnv",
    "list",
    "divisions",
    "compile",
    "import_mjcf",
    "import_unimal",
    "parity",
    "evaluate",
    "rollout",
    "render",
    "load_dataset",
    "resolve_names",
    "ParityTable",
    "gym",
]

PathLike = Union[str, "os.PathLike[str]"]


def list(division: str | None = None) -> builtins.list[str]:  # noqa: A001 - the CLI's name
    """Environment names: the whole catalogue, or the environments of ``division``
    (``mxt list [--division NAME]``)."""
    return _mxt.list(division)


def divisions() -> builtins.list[str]:
    """The division names (``mxt divisions``)."""
    return _mxt.divisions()


def compile(name: str) -> dict[str, Any]:  # noqa: A001 - the CLI's name
    """The three outputs of ``mxt compile NAME``: ``{"mjcf": str, "urdf": str, "mtg": dict}``.

    The MJCF loads in MuJoCo as is (``mujoco.MjModel.from_xml_string``)."""
    mjcf, urdf, mtg = _mxt.compile(name)
    return {"mjcf": mjcf, "urdf": urdf, "mtg": json.loads(mtg)}


def import_mjcf(path: PathLike) -> dict[str, Any]:
    """Any MJCF model of the supported subset, re-emitted (``mxt import FILE``):
    ``{"mjcf": str, "mtg": dict}``."""
    mjcf, mtg = _mxt.import_mjcf(os.fspath(path))
    return {"mjcf": mjcf, "mtg": json.loads(mtg)}


def import_unimal(path: PathLike) -> dict[str, Any]:
    """A MetaMorph unimal MJCF with the unimal conventions applied
    (``mxt import-unimal FILE``): ``{"mjcf": str, "mtg": dict}``."""
    mjcf, mtg = _mxt.import_unimal(os.fspath(path))
    return {"mjcf": mjcf, "mtg": json.loads(mtg)}


class ParityTable(builtins.list):  # type: ignore[type-arg]
    """The rows of :func:`parity` (dicts ``{"stage", "field", "max_rel_err",
    "passed"}``, in pipeline order); ``str()`` of it is the table ``mxt
    parity`` prints, and ``passed`` says whether every row passed."""

    table: str

    def __init__(self, rows: builtins.list[dict[str, Any]], table: str) -> None:
        super().__init__(rows)
        self.table = table

    @property
    def passed(self) -> bool:
        return all(r["passed"] for r in self)

    def __str__(self) -> str:
        return self.table


def parity(
    mjcf: PathLike,
    *,
    states: int = 3,
    seed: int = 0,
    tol: float = 1e-9,
    with_constraints: bool = False,
    python: PathLike | None = None,
) -> ParityTable:
    """Every simulator stage against MuJoCo (``mxt parity MODEL.xml``): one row
    per (stage, field) with its worst relative error over ``states`` random
    states. Contacts, limits and friction loss are off in both simulators
    unless ``with_constraints``, which compares contacts and constraint rows too.

    ``mjcf`` is MJCF text or a path. MuJoCo is the ``mujoco`` package of
    ``python`` (default: this interpreter); it must be the pinned 4.0.1."""
    rows, table = _mxt.parity(
        mjcf if isinstance(mjcf, str) else os.fspath(mjcf),
        os.fspath(python) if python is not None else sys.executable,
        states,
        seed,
        tol,
        with_constraints,
    )
    return ParityTable(rows, table)


def resolve_names(names_or_division: str | Sequence[str]) -> builtins.list[str]:
    """A division name, one environment name, or a list of environment names,
    as a list of environment names (an unknown name raises :class:`MxtError`
    with the closest names, as the CLI does)."""
    if isinstance(names_or_division, str):
        if names_or_division in _mxt.divisions():
            return _mxt.list(names_or_division)
        names = [names_or_division]
    else:
        names = [str(n) for n in names_or_division]
        if not names:
            raise ValueError("no environment names given")
    _mxt.check_names(names)
    return names


Policy = Callable[[np.ndarray, EnvInfo], Any]
BatchedPolicy = Callable[[np.ndarray, "builtins.list[EnvInfo]"], Any]


def evaluate(
    policy_fn: Policy | BatchedPolicy,
    division: str | Sequence[str],
    episodes: int = 1,
    seed: int = 0,
    *,
    obs: str = "mtg_v2",
    history: int = 1,
    episode_length: int | None = None,
    batched: bool = False,
) -> dict[str, Any]:
    """The paper's evaluation of a Python policy (``mxt eval``): ``episodes``
    episodes per environment of ``division`` (a division name, or environment
    names), episode k of environment i from ``episode_seed(seed, i, k)``.

    ``policy_fn(obs, info)`` gets one environment's observation (float32,
    ``info.rows x info.cols``) and its :class:`EnvInfo`, and returns
    ``info.action_dim`` actions in ctrl order. With ``batched=True`` it gets
    every unfinished environment at once: ``policy_fn(obs, infos)`` with
    ``obs`` of shape ``(k, rows, cols)`` (padded with zero rows) and returns
    ``(k, A)`` actions, environment j reading its first ``action_dim`` values.

    Returns ``{"division", "normalized_distance", "success_rate", "episodes",
    "envs": [...], "table"}``; ``table`` is what ``mxt eval`` prints."""
    names = resolve_names(division)
    label = division if isinstance(division, str) and division in _mxt.divisions() else "(given environments)"
    return _mxt.evaluate(policy_fn, names, label, episodes, seed, obs, history, episode_length, batched)


def rollout(
    envs: str | Sequence[str],
    out: PathLike,
    policy_fn: Policy | None = None,
    *,
    episodes: int = 1,
    seed: int = 0,
    obs: str = "mtg_v2",
    history: int = 1,
    episode_length: int | None = None,
    obs_encoding: str = "base64",
) -> dict[str, Any]:
    """Records episodes of a Python policy (``None``: zero actions) to an MCAP
    file, as ``mxt rollout`` does (Foxglove opens it; ``mxt train-bc --data
    mcap:FILE`` and :func:`load_dataset` read it). The file appears only
    when every episode is written."""
    names = resolve_names(envs)
    path, steps, successes, diverged = _mxt.rollout(
        names, os.fspath(out), policy_fn, episodes, seed, obs, history, episode_length, obs_encoding
    )
    return {"path": Path(path), "steps": steps, "successes": successes, "diverged": diverged}


def render(
    name: str,
    policy_fn: Policy | str | None = None,
    seconds: float = 4.0,
    *,
    width: int = 320,
    height: int = 240,
    fps: float | None = None,
    seed: int = 0,
    camera: str = "track",
    distance: float | None = None,
    azimuth: float = 135.0,
    elevation: float = -25.0,
    obs: str = "mtg_v2",
    history: int = 1,
    episode_length: int | None = None,
) -> np.ndarray:
    """``seconds`` of environment ``name`` under a policy, drawn as ``mxt
    render`` draws it (docs/render.md): a ``(frames, height, width, 3)``
    uint8 array, the start state first, then one frame per control step (or
    at ``fps``, at most the control rate). Episode k starts from
    ``episode_seed(seed, 0, k)``; an ended episode is followed by the next.

    ``policy_fn`` is ``policy_fn(obs, info)`` as in :func:`evaluate`,
    ``None`` or ``"zero"`` (zero actions), or ``"random"`` (uniform in each
    actuator's ctrlrange, [-1, 1] where unlimited, from numpy's generator of
    ``seed``: not the stream of ``mxt render --policy random``). The camera
    tracks the agent (``camera="track"``) or looks where it starts
    (``"fixed"``). Without a Vulkan device it raises :class:`NoDeviceError`."""
    if isinstance(policy_fn, str):
        if policy_fn == "zero":
            policy_fn = None
        elif policy_fn == "random":
            rng = np.random.default_rng(seed)

            def random(obs: np.ndarray, info: EnvInfo) -> np.ndarray:
                low = np.where(np.isfinite(info.ctrl_low), info.ctrl_low, -1.0)
                high = np.where(np.isfinite(info.ctrl_high), info.ctrl_high, 1.0)
                return rng.uniform(low, high)

            policy_fn = random
        else:
            raise ValueError(f"policy_fn={policy_fn!r}: a callable, None, 'zero' or 'random'")
    resolve_names(name)
    return _mxt.render(
        name, policy_fn, float(seconds), int(width), int(height), fps, int(seed), camera, distance,
        float(azimuth), float(elevation), obs, int(history), episode_length,
    )


def load_dataset(path: PathLike) -> builtins.list[dict[str, Any]]:
    """A rollout or dataset (MCAP) as numpy arrays: one dict per environment
    of the file, or of every ``*.mcap`` file of a directory (in name order).

    Each dict holds the environment's metadata (``env``, ``obs_config``,
    ``history``, ``rows``, ``width``, ``action_dim``, ``frame_skip``,
    ``control_dt``, ``bodies``, ``mtg``, ``file``, ``policy``) and per
    recorded step ``obs`` (N, rows, history*width), ``action`` (N, action_dim),
    ``reward``, ``success``, ``terminated``, ``truncated``, ``episode``,
    ``step`` (N,), ``body_pos`` (N, bodies, 3), ``body_quat`` (N, bodies, 4,
    w x y z); per episode ``episode_seed`` (E,) and ``goals`` (E, goals, 3)."""
    p = Path(path)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.is_file() and f.suffix == ".mcap")
        if not files:
            raise MxtError(f"{p}: no .mcap files there")
    else:
        files = [p]
    out: builtins.list[dict[str, Any]] = []
    for f in files:
        meta, envs = _mxt.read_rollout(os.fspath(f))
        for e in envs:
            e["mtg"] = json.loads(e.pop("mtg_json"))
            e["file"] = meta["file"]
            e["policy"] = meta["policy"]
            out.append(e)
    return out


def __getattr__(name: str) -> Any:
    # `mxt.gym` imports gymnasium; only load it when asked for.
    if name == "gym":
        from . import gym

        return gym
    raise AttributeError(f"module 'mxt' has no attribute '{name}'")
