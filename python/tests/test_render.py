"""mxt.render and render_mode="rgb_array" (mxt-render through wgpu: a GPU, or
Mesa's lavapipe; without a Vulkan device these fail with mxt.NoDeviceError)."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import RenderCollection

import mxt
import mxt.gym
from conftest import UNIMAL_ENV


def test_rgb_array_frames_of_the_current_state():
    env = mxt.gym.make("ant_reach_4", render_mode="rgb_array", render_width=96, render_height=64)
    assert env.metadata["render_modes"] == ["rgb_array"] and env.metadata["render_fps"] == pytest.approx(20.0)
    check_env(env)
    env.reset(seed=1)
    first = env.render()
    assert first.shape == (64, 96, 3) and first.dtype == np.uint8
    np.testing.assert_array_equal(env.render(), first)
    for _ in range(5):
        env.step(env.action_space.sample())
    assert (np.abs(env.render().astype(int) - first).max(axis=2) > 8).sum() > 20
    # Without a render mode Gymnasium's convention: a warning and None.
    with pytest.warns(UserWarning, match="render_mode"):
        assert mxt.gym.make("ant_reach_4").render() is None


def test_render_collection_records_an_episode():
    env = RenderCollection(mxt.gym.make("worm_touch_4", render_mode="rgb_array", render_width=48, render_height=32, episode_length=4))
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    frames = env.render()
    assert len(frames) == 5 and all(f.shape == (32, 48, 3) for f in frames)


def test_mxt_render_clips():
    frames = mxt.render("claw_reach_4", "random", seconds=0.5, width=64, height=48, seed=2)
    assert frames.shape == (11, 48, 64, 3) and frames.dtype == np.uint8
    assert (np.abs(frames[0].astype(int) - frames[-1]).max(axis=2) > 8).sum() > 20
    half = mxt.render("claw_reach_4", None, seconds=0.5, fps=10, width=64, height=48)
    assert half.shape[0] == 6
    # A Python policy sees each observation; zero actions draw the zero policy's frames.
    seen = []

    def zero(obs, info):
        seen.append(obs.shape)
        return np.zeros(info.action_dim)

    z = mxt.render("claw_reach_4", zero, seconds=0.25, width=64, height=48)
    assert len(seen) == 5
    np.testing.assert_array_equal(z, mxt.render("claw_reach_4", "zero", seconds=0.25, width=64, height=48))
    u = mxt.render(UNIMAL_ENV, seconds=0.0, width=64, height=48)
    assert u.shape == (1, 48, 64, 3)


def test_bad_render_input_raises():
    with pytest.raises(ValueError, match="width 0"):
        mxt.render("ant_reach_4", width=0)
    with pytest.raises(ValueError, match="camera='drone'"):
        mxt.render("ant_reach_4", camera="drone")
    with pytest.raises(ValueError, match="at most 20 per second"):
        mxt.render("ant_reach_4", fps=100)
    with pytest.raises(ValueError, match="-1 seconds"):
        mxt.render("ant_reach_4", seconds=-1)
    with pytest.raises(ValueError, match="policy_fn='expert'"):
        mxt.render("ant_reach_4", "expert")
    with pytest.raises(mxt.MxtError, match="unknown environment"):
        mxt.render("ant_reech_4")
    with pytest.raises(ValueError, match="more than 4 GiB"):
        mxt.render("ant_reach_4", seconds=3600, width=1024, height=1024)

    def boom(obs, info):
        raise KeyError("from the policy")

    with pytest.raises(KeyError, match="from the policy"):
        mxt.render("ant_reach_4", boom, seconds=0.1, width=16, height=16)
    env = mxt.Env("ant_reach_4")
    with pytest.raises(ValueError, match="height 5000"):
        env.render(64, 5000)
    assert isinstance(mxt.gym.make("ant_reach_4"), gymnasium.Env)
