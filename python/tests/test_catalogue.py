"""mxt.list, mxt.divisions, mxt.compile, mxt.import_mjcf, mxt.import_unimal."""

import pytest

import mxt
from conftest import UNIMAL_ENV, UNIMAL_FILE


def test_list_and_divisions_match_the_cli():
    names = mxt.list()
    assert names[0] == "ant_reach_2" and len(names) == len(set(names))
    test = mxt.list("morph_test")
    assert len(test) == 12 and set(test) <= set(names)
    assert "unimal_60" in mxt.divisions()
    with pytest.raises(mxt.MxtError, match="unknown division 'no_such_division'") as e:
        mxt.list("no_such_division")
    assert "morph_train" in str(e.value)


def test_compile_gives_three_outputs_that_load_in_mujoco(mujoco):
    out = mxt.compile("ant_reach_4")
    assert set(out) == {"mjcf", "urdf", "mtg"}
    m = mujoco.MjModel.from_xml_string(out["mjcf"])
    ours = mxt.Model.from_mjcf(out["mjcf"])
    assert (m.nq, m.nv, m.nu, m.nbody) == (ours.nq, ours.nv, ours.nu, ours.nbody)
    assert "<robot" in out["urdf"]
    assert out["mtg"]["env"] == "ant_reach_4" and out["mtg"]["action_dim"] == m.nu
    # Same bytes every time (the CLI writes these files).
    assert mxt.compile("ant_reach_4") == out


def test_compile_a_unimal_environment(mujoco):
    out = mxt.compile(UNIMAL_ENV)
    m = mujoco.MjModel.from_xml_string(out["mjcf"])
    assert m.nu == out["mtg"]["action_dim"] > 0


def test_unknown_names_suggest_the_closest():
    with pytest.raises(mxt.MxtError, match="unknown environment 'ant_reech_4'") as e:
        mxt.compile("ant_reech_4")
    assert "ant_reach_4" in str(e.value)


def test_import_mjcf_reemits_a_model(tmp_path, mujoco):
    out = mxt.import_mjcf(UNIMAL_FILE)
    assert mxt.Model.from_mjcf(out["mjcf"]).nu == out["mtg"]["action_dim"]
    mujoco.MjModel.from_xml_string(out["mjcf"])
    f = tmp_path / "again.xml"
    f.write_text(out["mjcf"])
    assert mxt.import_mjcf(str(f))["mjcf"] == out["mjcf"]


def test_import_unimal_applies_the_conventions():
    out = mxt.import_unimal(UNIMAL_FILE)
    assert out["mtg"]["action_dim"] == mxt.Model.from_mjcf(out["mjcf"]).nu > 0
    assert out["mjcf"] != mxt.import_mjcf(UNIMAL_FILE)["mjcf"]


def test_malformed_and_missing_files_name_the_problem(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text('<mujoco><worldbody><geom size="0.1" colour="red"/></worldbody></mujoco>')
    with pytest.raises(mxt.MxtError, match="colour") as e:
        mxt.import_mjcf(bad)
    assert "bad.xml" in str(e.value)
    with pytest.raises(mxt.MxtError, match="nothere.xml"):
        mxt.import_mjcf(tmp_path / "nothere.xml")
    with pytest.raises(mxt.MxtError, match="nothere.xml"):
        mxt.import_unimal(tmp_path / "nothere.xml")
    truncated = tmp_path / "cut.xml"
    truncated.write_text("<mujoco><worldbody><body name='a'>")
    with pytest.raises(mxt.MxtError, match="cut.xml"):
        mxt.import_unimal(truncated)
