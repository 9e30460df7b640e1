"""mxt.gym.make (check_env on every family and a unimal) and mxt.gym.make_vec (mixed morphologies)."""

import os
import subprocess
import sys
import threading
import time

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mxt
import mxt.gym
from conftest import FAMILIES, UNIMAL_ENV


@pytest.mark.parametrize("name", FAMILIES + [UNIMAL_ENV])
def test_check_env(name):
    env = mxt.gym.make(name)
    assert isinstance(env, gymnasium.Env)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    assert env.observation_space.shape == (env.env_info.rows, 32)
    assert env.action_space.shape == (env.env_info.action_dim,)


def test_obs_configs_and_aliases():
    assert mxt.gym.make("ant_reach_4", "mtg_v2").env_info.obs_config == "mtg_v2_base_m"
    v1 = mxt.gym.make("ant_reach_4", "mtg_v1")
    assert v1.env_info.obs_config == "mtg_v1_base_m"
    amorpheus = mxt.gym.make("ant_reach_4", "amorpheus", history=2)
    assert amorpheus.observation_space.shape[1] == 2 * 19
    with pytest.raises(mxt.MxtError, match="unknown observation config 'mtg_v3'"):
        mxt.gym.make("ant_reach_4", "mtg_v3")


def test_episode_end_carries_the_metric():
    env = mxt.gym.make("ant_reach_4", episode_length=3)
    obs, info = env.reset(seed=0)
    assert set(info) >= {"success", "normalized_distance", "distances"}
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(np.zeros(8))
    assert truncated and not terminated
    assert info["episode_length"] == 3 and np.isfinite(info["normalized_distance"])
    assert info["success"] is False
    with pytest.raises(mxt.MxtError, match="episode is over"):
        env.step(np.zeros(8))
    env.reset()
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    np.testing.assert_array_equal(a, b)


def test_bad_input_raises():
    with pytest.raises(mxt.MxtError, match="unknown environment 'ant_reech_4'") as e:
        mxt.gym.make("ant_reech_4")
    assert "ant_reach_4" in str(e.value)
    env = mxt.gym.make("ant_reach_4")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="expected 8 values"):
        env.step(np.zeros(3))
    with pytest.raises(mxt.MxtError, match=r"action\[1\] is NaN"):
        env.step(np.array([0, np.nan, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="render_mode='human'"):
        mxt.gym.make("ant_reach_4", render_mode="human")
    with pytest.raises(ValueError, match="render_mode='human'"):
        mxt.gym.make_vec("ant_reach_4", 2, render_mode="human")


MIXED = ["ant_reach_4", "claw_push_3", "centipede_touch_4", "worm_push_4", UNIMAL_ENV]


def test_make_vec_mixed_morphologies():
    venv = mxt.gym.make_vec(MIXED, 7, episode_length=4, num_threads=2)
    assert isinstance(venv, gymnasium.vector.VectorEnv)
    assert venv.names == [MIXED[i % 5] for i in range(7)]
    rows = [i.rows for i in venv.env_infos]
    dims = [i.action_dim for i in venv.env_infos]
    obs, info = venv.reset(seed=1)
    assert obs.shape == (7, max(rows), 32) == venv.observation_space.shape
    assert venv.action_space.shape == (7, max(dims))
    np.testing.assert_array_equal(info["row_mask"].sum(axis=1), rows)
    np.testing.assert_array_equal(info["action_mask"].sum(axis=1), dims)
    np.testing.assert_array_equal(info["action_row_mask"].sum(axis=1), dims)
    for i, r in enumerate(rows):
        assert not obs[i, r:].any(), "padded rows are zero"
    venv.action_space.seed(0)
    for step in range(4):
        obs, reward, terminated, truncated, info = venv.step(venv.action_space.sample())
        assert reward.shape == terminated.shape == truncated.shape == (7,)
    assert truncated.all() or (terminated | truncated).all()
    assert info["_normalized_distance"].all() and np.isfinite(info["normalized_distance"]).all()
    assert info["final_obs"].shape == obs.shape and info["_final_obs"].all()
    assert (info["episode_length"] <= 4).all()


def test_make_vec_is_deterministic_for_any_thread_count():
    def run(threads):
        venv = mxt.gym.make_vec(MIXED[:4], 6, seed=5, num_threads=threads)
        venv.action_space.seed(1)
        out = [venv.reset(seed=5)[0]]
        for _ in range(3):
            out.append(venv.step(venv.action_space.sample())[0])
        return np.stack(out)

    np.testing.assert_array_equal(run(1), run(2))


def test_make_vec_rows_mode_and_divisions():
    venv = mxt.gym.make_vec("morph_test", action="rows", episode_length=2)
    assert venv.num_envs == len(mxt.list("morph_test"))
    obs, info = venv.reset()
    obs, *_ = venv.step(np.full((venv.num_envs, obs.shape[1]), 0.1))
    assert np.isfinite(obs).all()


def test_make_vec_bad_input():
    venv = mxt.gym.make_vec(MIXED[:2], 2)
    venv.reset()
    with pytest.raises(ValueError, match=r"expected shape \(2, "):
        venv.step(np.zeros((3, 8)))
    a = np.zeros(venv.action_space.shape)
    a[1, 0] = np.nan
    with pytest.raises(mxt.MxtError, match=r"action\[0\] is NaN"):
        venv.step(a)
    with pytest.raises(mxt.MxtError, match="unknown environment"):
        mxt.gym.make_vec(["ant_reach_4", "antt_reach_4"], 2)
    with pytest.raises(mxt.MxtError, match="is a division"):
        mxt.gym.make_vec(["ant_reach_4", "morph_test"], 2)
    with pytest.raises(ValueError, match="sim 'tpu'"):
        mxt.gym.make_vec("ant_reach_4", 1, sim="tpu")
    with pytest.raises(ValueError, match="num_envs"):
        mxt.gym.make_vec("ant_reach_4", 0)


def test_stepping_releases_the_interpreter():
    venv = mxt.gym.make_vec(MIXED[:4], 16, num_threads=1)
    venv.reset()
    actions = np.zeros(venv.action_space.shape)
    count = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        time.sleep(0.05)
        before, start = count[0], time.perf_counter()
        while time.perf_counter() - start < 0.5:
            venv.step(actions)
        during = count[0] - before
    finally:
        stop.set()
        t.join()
    # With the interpreter held through each step, the spinning thread would
    # only run between steps; released, it counts all along.
    assert during > 10_000, during


def test_gpu_without_a_device_is_a_clear_error():
    env = dict(os.environ, VK_ICD_FILENAMES="/nonexistent.json", VK_DRIVER_FILES="/nonexistent.json", WGPU_BACKEND="vulkan")
    code = (
        "import mxt, mxt.gym\n"
        "try:\n"
        "    mxt.gym.make_vec('ant_reach_4', 2, sim='gpu')\n"
        "except mxt.NoDeviceError as e:\n"
        "    print('NoDeviceError:', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert "NoDeviceError: gpu physics: no compute device" in out.stdout, out.stdout + out.stderr


def test_gpu_simulator_through_the_same_seam():
    # Ant and worm trajectories agree with the CPU to f32 over a few control
    # steps; the claw's resting contacts do not (f32 Newton, docs/python.md).
    names = ["ant_reach_4", "worm_touch_4"]
    cpu = mxt.gym.make_vec(names, 4, seed=2, episode_length=3)
    try:
        gpu = mxt.gym.make_vec(names, 4, seed=2, episode_length=3, sim="gpu")
    except mxt.NoDeviceError as e:
        pytest.fail(f"scripts/test provides lavapipe; {e}")
    assert gpu.sim.startswith("gpu") and cpu.sim == "cpu"
    a, _ = cpu.reset(seed=2)
    b, _ = gpu.reset(seed=2)
    np.testing.assert_allclose(a, b, atol=1e-5)
    act = np.zeros(cpu.action_space.shape)
    act[:, :2] = 0.5
    for _ in range(3):
        a, ra, ta, tra, ia = cpu.step(act)
        b, rb, tb, trb, ib = gpu.step(act)
        np.testing.assert_allclose(a, b, atol=1e-4)
        np.testing.assert_allclose(ra, rb, atol=1e-4)
    assert tra.all() and trb.all(), "both end the episodes at the same step"
    np.testing.assert_allclose(ia["final_obs"], ib["final_obs"], atol=1e-4)
    np.testing.assert_allclose(ia["normalized_distance"], ib["normalized_distance"], atol=1e-4)
