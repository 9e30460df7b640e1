"""mxt.evaluate, mxt.rollout, mxt.load_dataset, mxt.parity."""

import numpy as np
import pytest

import mxt

ENVS = ["ant_reach_3", "claw_reach_3"]


def zero(obs, info):
    return np.zeros(info.action_dim)


def test_evaluate_a_python_policy():
    res = mxt.evaluate(zero, ENVS, episodes=2, seed=1, episode_length=5)
    assert res["division"] == "(given environments)" and res["episodes"] == 4
    assert [e["env"] for e in res["envs"]] == ENVS
    for e in res["envs"]:
        assert len(e["episodes"]) == 2 and all(ep["length"] == 5 for ep in e["episodes"])
        assert e["normalized_distance"] == pytest.approx(np.mean([ep["normalized_distance"] for ep in e["episodes"]]))
    assert res["normalized_distance"] == pytest.approx(np.mean([e["normalized_distance"] for e in res["envs"]]))
    assert "normalized final distance" in res["table"] and "ant_reach_3" in res["table"]
    # Seeds fix the goals: the same call gives the same numbers; another seed others.
    assert mxt.evaluate(zero, ENVS, episodes=2, seed=1, episode_length=5)["envs"] == res["envs"]
    assert mxt.evaluate(zero, ENVS, episodes=2, seed=2, episode_length=5)["normalized_distance"] != res["normalized_distance"]


def test_batched_policy_gives_the_same_results():
    def pd(obs, info):
        return np.tanh(obs[info.action_rows, 0])

    def pd_batched(obs, infos):
        out = np.zeros((len(infos), max(i.action_dim for i in infos)))
        for k, info in enumerate(infos):
            out[k, : info.action_dim] = np.tanh(obs[k, info.action_rows, 0])
        return out

    one = mxt.evaluate(pd, ENVS, episodes=2, episode_length=6)
    many = mxt.evaluate(pd_batched, ENVS, episodes=2, episode_length=6, batched=True)
    assert one["envs"] == many["envs"]


def test_evaluate_a_division():
    res = mxt.evaluate(zero, "morph_test", episodes=1, episode_length=2)
    assert res["division"] == "morph_test" and len(res["envs"]) == 12


def test_policy_errors_come_back_as_raised():
    def broken(obs, info):
        raise ZeroDivisionError("policy bug")

    with pytest.raises(ZeroDivisionError, match="policy bug"):
        mxt.evaluate(broken, ENVS, episode_length=3)
    with pytest.raises(ValueError, match="takes 6 values"):
        mxt.evaluate(lambda o, i: np.zeros(3), ["ant_reach_3"], episode_length=3)
    with pytest.raises(ValueError, match="episodes must be at least 1"):
        mxt.evaluate(zero, ENVS, episodes=0)
    with pytest.raises(mxt.MxtError, match="unknown environment 'no_such_division'"):
        mxt.evaluate(zero, "no_such_division")


def test_rollout_and_load_dataset(tmp_path):
    actions = []

    def policy(obs, info):
        a = np.full(info.action_dim, 0.25)
        actions.append(a)
        return a

    out = mxt.rollout(ENVS, tmp_path / "data.mcap", policy, episodes=2, seed=4, episode_length=3)
    assert out["steps"] == 12 and out["path"].exists()
    mxt.rollout(["ant_reach_3"], tmp_path / "zero.mcap", episodes=1, episode_length=2)
    data = mxt.load_dataset(tmp_path / "data.mcap")
    assert [d["env"] for d in data] == ENVS
    for d in data:
        n, rows, cols = d["obs"].shape
        assert n == 6 and cols == 32 and rows == d["rows"]
        assert d["action"].shape == (6, d["action_dim"]) and np.all(d["action"] == 0.25)
        assert d["reward"].shape == (6,) and d["truncated"].sum() == 2
        assert list(d["episode"]) == [0, 0, 0, 1, 1, 1] and list(d["step"]) == [0, 1, 2] * 2
        assert d["episode_seed"].shape == (2,) and d["goals"].shape[0] == 2
        assert d["body_pos"].shape == (6, len(d["bodies"]), 3)
        assert d["mtg"]["env"] == d["env"] and d["policy"] == "python:policy"
    # The first observation is the environment's reset observation for its seed.
    env = mxt.Env(ENVS[0])
    first = env.reset(int(data[0]["episode_seed"][0]))
    np.testing.assert_allclose(data[0]["obs"][0], first, atol=1e-6)
    both = mxt.load_dataset(tmp_path)
    assert [d["env"] for d in both] == ENVS + ["ant_reach_3"]
    # A damaged file is refused, naming it.
    cut = tmp_path / "cut.mcap"
    cut.write_bytes((tmp_path / "data.mcap").read_bytes()[:-40])
    with pytest.raises(mxt.MxtError, match="cut.mcap"):
        mxt.load_dataset(cut)
    (tmp_path / "empty").mkdir()
    with pytest.raises(mxt.MxtError, match="no .mcap files"):
        mxt.load_dataset(tmp_path / "empty")


def test_parity_against_the_installed_mujoco(tmp_path):
    mjcf = mxt.compile("ant_reach_4")["mjcf"]
    rows = mxt.parity(mjcf, states=1)
    assert rows.passed, str(rows)
    stages = {r["stage"] for r in rows}
    assert {"kinematics", "forward"} <= stages, stages
    assert "max rel err" in str(rows)
    f = tmp_path / "ant.xml"
    f.write_text(mjcf)
    with_contacts = mxt.parity(f, states=1, with_constraints=True)
    assert with_contacts.passed and len(with_contacts) > len(rows)
    with pytest.raises(mxt.MxtError, match="colour"):
        mxt.parity('<mujoco><worldbody><geom size="1" colour="red"/></worldbody></mujoco>')
