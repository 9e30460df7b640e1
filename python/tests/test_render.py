"""mxt.render and render_mode="rgb_array" (mxt-render through wgpu: a GPU, or
Mesa's lavapipe; without a Vulkan device these fail with mxt.NoDeviceError)."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import RecordVideo, RenderCollection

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


def test_record_video_writes_each_step_of_an_episode(tmp_path):
    import imageio_ffmpeg

    env = mxt.gym.make("ant_reach_4", render_mode="rgb_array", render_width=64, render_height=48, episode_length=8)
    env = RecordVideo(env, str(tmp_path), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    videos = sorted(tmp_path.glob("*.mp4"))
    assert len(videos) == 1, videos
    reader = imageio_ffmpeg.read_frames(str(videos[0]))
    meta = next(reader)
    assert tuple(meta["size"]) == (64, 48)
    frames = [np.frombuffer(f, dtype=np.uint8).reshape(48, 64, 3) for f in reader]
    # The reset frame and one per step; the ant moves between the first and the last.
    assert len(frames) == 9
    assert (np.abs(frames[-1].astype(int) - frames[0]).max(axis=2) > 16).sum() > 10


def test_vector_env_renders_every_world():
    names = ["ant_reach_4", "claw_push_3", UNIMAL_ENV]
    venv = mxt.gym.make_vec(names, 4, render_mode="rgb_array", render_width=64, render_height=48, seed=3)
    assert venv.metadata["render_modes"] == ["rgb_array"]
    venv.reset(seed=3)
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == 4
    assert all(f.shape == (48, 64, 3) and f.dtype == np.uint8 for f in frames)
    # World 0 starts episode_seed(3, 0, 0), as the first frame of mxt.render(seed=3) does.
    alone = mxt.render("ant_reach_4", None, seconds=0.0, width=64, height=48, seed=3)[0]
    assert (np.abs(frames[0].astype(int) - alone).max(axis=2) > 8).mean() < 0.01
    # Worlds 1 and 2 are other bodies (world 3, ant_reach_4 again, starts in the same pose as world 0).
    for a, b in [(0, 1), (0, 2), (1, 2)]:
        assert (np.abs(frames[a].astype(int) - frames[b]).max(axis=2) > 8).sum() > 20, (a, b)
    for _ in range(5):
        venv.step(venv.action_space.sample())
    moved = venv.render()
    assert (np.abs(moved[0].astype(int) - frames[0]).max(axis=2) > 8).sum() > 20
    assert len(venv._venv.render(32, 32, worlds=[2])) == 1
    with pytest.raises(IndexError, match="world 4 does not exist"):
        venv._venv.render(32, 32, worlds=[4])
    with pytest.warns(UserWarning, match="render_mode"):
        assert mxt.gym.make_vec("ant_reach_4", 2).render() is None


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
