"""Gymnasium environments over mxt's simulator.

- :func:`make` -> :class:`MxtEnv`, a ``gymnasium.Env`` of one catalogue
  environment (procedural or unimal); it passes
  ``gymnasium.utils.env_checker.check_env``.
- :func:`make_vec` -> :class:`MxtVectorEnv`, a ``gymnasium.vector.VectorEnv``
  over mxt's batched simulator: many worlds, mixed morphologies (observations
  padded to the largest row count, actions to the largest action dimension,
  masks in ``info``), stepped in Rust with the interpreter released, on the
  CPU (mxt-sim, f64) or the GPU (mxt-gpu, f32).

Observations are the MTG layout of ``obs`` (docs/mtg.md): float32 arrays of
``rows x cols`` per environment, ``cols = width * history``. Actions are in
ctrl order and clipped to each actuator's ``ctrlrange``. An episode ends on
success (``terminated``) or after ``episode_length`` control steps
(``truncated``, default 1000); at its end ``info`` carries the paper's
normalized final distance and the success flag.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from . import _mxt, resolve_names

__all__ = ["MxtEnv", "MxtVectorEnv", "make", "make_vec", "RENDER_MODES"]

#: The render modes of :class:`MxtEnv` and :class:`MxtVectorEnv`: frames as
#: ``(height, width, 3)`` uint8 arrays (a tuple of them, one per world, for the vector env).
RENDER_MODES = ["rgb_array"]


def _check_render_mode(render_mode: str | None) -> None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode={render_mode!r}: mxt renders {RENDER_MODES} (or None)")


def _bounds(low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return low.astype(np.float32), high.astype(np.float32)


class MxtEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """One MxT-Bench environment as a ``gymnasium.Env``.

    ``reset(seed=s)`` seeds the episode-seed generator (``self.np_random``);
    each reset draws the episode's goals and objects from a seed taken from
    it, so a seeded reset gives the same episode every time. ``info``:
    ``success``, ``normalized_distance`` and ``distances`` (per goal) at every
    step; at an episode's end also ``episode_return`` and ``episode_length``;
    ``instability`` (a message) when the simulation diverged, which ends the
    episode as truncated."""

    metadata: dict[str, Any] = {"render_modes": RENDER_MODES}

    def __init__(
        self,
        name: str,
        obs: str = "mtg_v2",
        *,
        history: int = 1,
        episode_length: int | None = None,
        render_mode: str | None = None,
        render_width: int = 320,
        render_height: int = 240,
        camera: str = "track",
    ) -> None:
        _check_render_mode(render_mode)
        self._env = _mxt.Env(name, obs, history, episode_length)
        self.env_info: _mxt.EnvInfo = self._env.info
        info = self.env_info
        self.name = name
        self.render_mode = render_mode
        self._render_args = (int(render_width), int(render_height), camera)
        self.metadata = {"render_modes": list(RENDER_MODES), "render_fps": 1.0 / info.control_dt}
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(info.rows, info.cols), dtype=np.float32)
        low, high = _bounds(info.ctrl_low, info.ctrl_high)
        self.action_space = spaces.Box(low, high, dtype=np.float32)

    @property
    def model(self) -> _mxt.Model:
        """The simulator model of this environment."""
        return self._env.model

    def _info(self) -> dict[str, Any]:
        e = self._env
        return {"success": e.success, "normalized_distance": e.normalized_distance, "distances": e.distances}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs = self._env.reset(episode_seed)
        return obs, self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, success, bad = self._env.step(np.asarray(action, dtype=np.float64))
        info = self._info()
        if terminated or truncated:
            info["episode_return"] = self._env.episode_return
            info["episode_length"] = self._env.steps
        if bad is not None:
            info["instability"] = bad
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The current state as a ``(height, width, 3)`` uint8 array
        (``render_mode="rgb_array"``); None, with a warning, without a render mode."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                f"{self.name}: render() without a render mode; make the environment with render_mode='rgb_array'"
            )
            return None
        width, height, camera = self._render_args
        return self._env.render(width, height, camera)

    def __repr__(self) -> str:
        return f"<MxtEnv {self.name}>"


class MxtVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """Many MxT-Bench environments over one batched simulator, as a
    ``gymnasium.vector.VectorEnv`` (autoreset mode ``SAME_STEP``: an ended
    environment is reset in the step that ends it, so the returned
    observation is the next episode's first; ``info["final_obs"]`` holds the
    last one).

    Shapes: observations ``(num_envs, rows, cols)`` float32, padded with zero
    rows to the largest row count; actions ``(num_envs, max_action_dim)``
    (``action="ctrl"``, environment i reads its first ``action_dims[i]``
    values) or ``(num_envs, rows)`` per-row outputs (``action="rows"``, a graph
    policy's: each environment takes the values of its action rows).

    ``info`` at every step: ``success`` (num_envs,), ``row_mask`` and
    ``action_row_mask`` (num_envs, rows), ``action_mask`` (the entries of the
    action array that are read). At episode ends, with Gymnasium's ``_key``
    masks: ``normalized_distance``, ``episode_success``, ``episode_return``,
    ``episode_length``, ``final_obs``, ``instability`` (divergence messages),
    and the same under ``final_info``."""

    def __init__(
        self,
        names: Sequence[str],
        *,
        obs: str = "mtg_v2",
        history: int = 1,
        seed: int = 0,
        sim: str = "cpu",
        gpu_runtime: str = "wgpu",
        num_threads: int | None = None,
        episode_length: int | None = None,
        action: str = "ctrl",
        render_mode: str | None = None,
        render_width: int = 320,
        render_height: int = 240,
        camera: str = "track",
    ) -> None:
        _check_render_mode(render_mode)
        if action not in ("ctrl", "rows"):
            raise ValueError(f"action={action!r}: use 'ctrl' (ctrl order, padded) or 'rows' (one value per observation row)")
        self._venv = _mxt.VecEnv(list(names), obs, history, seed, sim, gpu_runtime, num_threads, episode_length)
        v = self._venv
        self.names = list(names)
        self.num_envs = v.num_envs
        self.sim = v.sim
        self.env_infos: list[_mxt.EnvInfo] = v.infos
        self.action_dims: list[int] = v.action_dims
        self.render_mode = render_mode
        self._render_args = (int(render_width), int(render_height), camera)
        self._rows_mode = action == "rows"
        self.row_mask, self.action_row_mask, self.ctrl_mask = v.masks()
        for m in (self.row_mask, self.action_row_mask, self.ctrl_mask):
            m.flags.writeable = False
        dt = self.env_infos[0].control_dt
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": list(RENDER_MODES), "render_fps": 1.0 / dt}
        n, rows, cols = v.num_envs, v.rows, v.cols
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(rows, cols), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n, rows, cols), dtype=np.float32)
        if self._rows_mode:
            self.action_mask = self.action_row_mask
            self.single_action_space = spaces.Box(-np.inf, np.inf, shape=(rows,), dtype=np.float32)
            self.action_space = spaces.Box(-np.inf, np.inf, shape=(n, rows), dtype=np.float32)
        else:
            self.action_mask = self.ctrl_mask
            a = v.max_action_dim
            # Padded entries are read by no one: bounds [0, 0], so samples are 0.
            low = np.zeros((n, a), dtype=np.float32)
            high = np.zeros((n, a), dtype=np.float32)
            for i, info in enumerate(self.env_infos):
                lo, hi = _bounds(info.ctrl_low, info.ctrl_high)
                low[i, : info.action_dim] = lo
                high[i, : info.action_dim] = hi
            single_low = np.where(self.ctrl_mask, low, np.inf).min(axis=0)
            single_high = np.where(self.ctrl_mask, high, -np.inf).max(axis=0)
            self.single_action_space = spaces.Box(single_low, single_high, dtype=np.float32)
            self.action_space = spaces.Box(low, high, dtype=np.float32)
        self._static = {"row_mask": self.row_mask, "action_row_mask": self.action_row_mask, "action_mask": self.action_mask}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed must be an int or None (one seed; environment i follows episode_seed(seed, i, k)), got {seed!r}")
        super().reset(seed=seed)
        obs = self._venv.reset(None if seed is None else int(seed))
        return obs, dict(self._static)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = np.asarray(actions, dtype=np.float64)
        if self._rows_mode:
            obs, reward, terminated, truncated, success, ends = self._venv.step_rows(a)
        else:
            obs, reward, terminated, truncated, success, ends = self._venv.step(a)
        info: dict[str, Any] = dict(self._static)
        info["success"] = success
        if ends:
            self._add_ends(info, obs, ends)
        return obs, reward, terminated, truncated, info

    def _add_ends(self, info: dict[str, Any], obs: np.ndarray, ends: list[tuple]) -> None:
        n = self.num_envs
        mask = np.zeros(n, dtype=bool)
        dist = np.full(n, np.nan)
        ret = np.zeros(n)
        length = np.zeros(n, dtype=np.int64)
        ok = np.zeros(n, dtype=bool)
        final = np.zeros_like(obs)
        bad = np.full(n, None, dtype=object)
        bad_mask = np.zeros(n, dtype=bool)
        for i, steps, episode_return, success, normalized, final_obs, instability in ends:
            mask[i] = True
            dist[i] = normalized
            ret[i] = episode_return
            length[i] = steps
            ok[i] = success
            final[i] = final_obs
            if instability is not None:
                bad[i] = instability
                bad_mask[i] = True
        ended = {
            "normalized_distance": dist,
            "_normalized_distance": mask,
            "episode_success": ok,
            "_episode_success": mask,
            "episode_return": ret,
            "_episode_return": mask,
            "episode_length": length,
            "_episode_length": mask,
        }
        if bad_mask.any():
            ended["instability"] = bad
            ended["_instability"] = bad_mask
        info.update(ended)
        info["final_obs"] = final
        info["_final_obs"] = mask
        info["final_info"] = dict(ended)
        info["_final_info"] = mask

    @property
    def warnings(self) -> list[str]:
        """Every divergence so far (world, model, time, field)."""
        return self._venv.warnings

    def render(self) -> tuple[np.ndarray, ...] | None:  # type: ignore[override]
        """Every world's current state as ``(height, width, 3)`` uint8 frames, in
        world order, as :meth:`MxtEnv.render` draws one (``render_mode="rgb_array"``);
        None, with a warning, without a render mode (as ``SyncVectorEnv.render``
        returns its environments' frames)."""
        if self.render_mode is None:
            gymnasium.logger.warn("MxtVectorEnv: render() without a render mode; make it with render_mode='rgb_array'")
            return None
        width, height, camera = self._render_args
        return tuple(self._venv.render(width, height, camera))

    def close_extras(self, **kwargs: Any) -> None:
        self._venv = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        kinds = sorted(set(self.names))
        return f"<MxtVectorEnv {self.num_envs} envs of {len(kinds)} kinds on {self.sim}>"


def make(
    name: str,
    obs: str = "mtg_v2",
    *,
    history: int = 1,
    episode_length: int | None = None,
    render_mode: str | None = None,
    render_width: int = 320,
    render_height: int = 240,
    camera: str = "track",
) -> MxtEnv:
    """The ``gymnasium.Env`` of catalogue environment ``name`` (``mxt.list()``),
    observed with MTG layout ``obs`` (``mtg_v2`` = ``mtg_v2_base_m``, the
    paper's; ``mtg_v1``; or any layout name of docs/mtg.md).
    ``render_mode="rgb_array"`` makes :meth:`MxtEnv.render` return frames."""
    render = {"render_mode": render_mode, "render_width": render_width, "render_height": render_height, "camera": camera}
    return MxtEnv(name, obs, history=history, episode_length=episode_length, **render)


def make_vec(
    names_or_division: str | Sequence[str],
    num_envs: int | None = None,
    obs: str = "mtg_v2",
    *,
    seed: int = 0,
    sim: str = "cpu",
    gpu_runtime: str = "wgpu",
    num_threads: int | None = None,
    history: int = 1,
    episode_length: int | None = None,
    action: str = "ctrl",
    render_mode: str | None = None,
    render_width: int = 320,
    render_height: int = 240,
    camera: str = "track",
) -> MxtVectorEnv:
    """A ``gymnasium.vector.VectorEnv`` of ``num_envs`` worlds (default: one
    per name) assigned round-robin over the environments of
    ``names_or_division`` (a division, one name, or a list of names):
    world i is environment ``names[i % len(names)]``.

    ``sim="gpu"`` steps the worlds on mxt-gpu (f32; ``gpu_runtime`` "wgpu"
    or "cuda"); without a device it raises :class:`mxt.NoDeviceError`.
    ``num_threads`` sizes the CPU thread pool (default: every core).
    ``render_mode="rgb_array"`` makes :meth:`MxtVectorEnv.render` return one
    frame per world."""
    names = resolve_names(names_or_division)
    n = len(names) if num_envs is None else int(num_envs)
    if n < 1:
        raise ValueError(f"num_envs must be at least 1, got {num_envs}")
    worlds = [names[i % len(names)] for i in range(n)]
    return MxtVectorEnv(
        worlds,
        obs=obs,
        history=history,
        seed=seed,
        sim=sim,
        gpu_runtime=gpu_runtime,
        num_threads=num_threads,
        episode_length=episode_length,
        action=action,
        render_mode=render_mode,
        render_width=render_width,
        render_height=render_height,
        camera=camera,
    )
