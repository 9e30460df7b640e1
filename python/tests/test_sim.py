"""mxt.Model and mxt.Data: numpy views that alias the simulator's memory, and MuJoCo parity."""

import gc
import warnings

import numpy as np
import pytest

import mxt

BOX = """<mujoco><option timestep="0.002"/><worldbody>
  <geom type="plane" size="5 5 0.1"/>
  <body name="box" pos="0 0 0.5"><freejoint/><geom type="box" size="0.1 0.1 0.1" mass="1"/></body>
  <body name="arm" pos="1 0 1"><joint name="hinge" type="hinge" axis="0 1 0"/>
    <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05"/></body>
</worldbody><actuator><motor joint="hinge" ctrlrange="-1 1" ctrllimited="true"/></actuator></mujoco>"""


def test_model_from_text_and_path(tmp_path):
    m = mxt.Model.from_mjcf(BOX)
    assert (m.nq, m.nv, m.nu, m.nbody) == (8, 7, 1, 3)
    assert m.body_names[1:] == ["box", "arm"] and m.joint_names[1] == "hinge"
    assert m.timestep == 0.002
    f = tmp_path / "box.xml"
    f.write_text(BOX)
    assert mxt.Model.from_mjcf(f).nq == mxt.Model.from_mjcf(str(f)).nq == 8


def test_bad_mjcf_raises_never_crashes(tmp_path):
    with pytest.raises(mxt.MxtError, match="colour"):
        mxt.Model.from_mjcf('<mujoco><worldbody><geom size="1" colour="red"/></worldbody></mujoco>')
    with pytest.raises(mxt.MxtError):
        mxt.Model.from_mjcf("<mujoco><worldbody>")
    with pytest.raises(mxt.MxtError, match="missing.xml"):
        mxt.Model.from_mjcf(tmp_path / "missing.xml")
    with pytest.raises(ValueError, match="MJCF text or a path"):
        mxt.Model.from_mjcf(42)


def test_views_alias_the_simulators_memory():
    m = mxt.Model.from_mjcf(BOX)
    d = mxt.Data(m)
    assert d.qpos.shape == (8,) and d.qvel.shape == (7,) and d.ctrl.shape == (1,)
    assert d.xpos.shape == (3, 3) and d.xquat.shape == (3, 4) and d.qacc.shape == (7,)
    # The base of every view is the Data itself: no copy.
    assert d.qpos.base is d and d.xpos.base is d
    assert np.shares_memory(d.qpos, d.field("qpos"))
    q = d.qpos
    q[0] = 0.25  # write through the view: the box moves in x
    d.forward()
    assert d.xpos[1, 0] == pytest.approx(0.25)
    xpos = d.xpos
    q[0] = -0.5
    d.forward()
    assert xpos[1, 0] == pytest.approx(-0.5), "an old view sees the new kinematics"
    d.ctrl[0] = 1.0
    d.forward()
    assert d.qacc[6] != 0.0
    # A view keeps its Data alive.
    v = mxt.Data(m).qpos
    gc.collect()
    assert v[2] == pytest.approx(0.5)


def test_assignment_checks_shapes():
    d = mxt.Data(mxt.Model.from_mjcf(BOX))
    d.qvel = np.arange(7.0)
    assert d.qvel[6] == 6.0
    with pytest.raises(ValueError, match="qpos: expected 8 values"):
        d.qpos = np.zeros(3)
    with pytest.raises(ValueError, match="expected 1 values"):
        d.ctrl = np.zeros((2, 2))
    with pytest.raises(ValueError):
        d.ctrl[:] = np.zeros(5)
    with pytest.raises(AttributeError, match="no field 'nope'"):
        d.field("nope")


def test_forward_and_step_match_mujoco(mujoco):
    out = mxt.compile("ant_reach_4")
    mm = mujoco.MjModel.from_xml_string(out["mjcf"])
    md = mujoco.MjData(mm)
    d = mxt.Data(mxt.Model.from_mjcf(out["mjcf"]))
    rng = np.random.default_rng(0)
    d.qvel[:] = md.qvel[:] = rng.normal(0, 0.5, mm.nv)
    d.ctrl[:] = md.ctrl[:] = rng.uniform(-1, 1, mm.nu)
    d.forward()
    mujoco.mj_forward(mm, md)
    np.testing.assert_allclose(d.xpos, md.xpos, atol=1e-12)
    np.testing.assert_allclose(d.xquat, md.xquat, atol=1e-12)
    np.testing.assert_allclose(d.qacc, md.qacc, rtol=1e-7, atol=1e-7)
    assert d.step(100) == 0
    mujoco.mj_step(mm, md, 100)
    assert d.time == pytest.approx(md.time)
    np.testing.assert_allclose(d.qpos, md.qpos, atol=1e-9)
    np.testing.assert_allclose(d.qvel, md.qvel, atol=1e-7)


def test_divergence_warns_and_resets():
    m = mxt.Model.from_mjcf(BOX)
    d = mxt.Data(m)
    d.qvel[0] = np.nan
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        assert d.step(2) == 1
    assert any("qvel" in str(x.message) for x in w)
    assert np.isfinite(d.qvel).all()
    d.reset()
    assert d.time == 0.0 and d.qpos[2] == 0.5


def test_hostile_mjcf_never_takes_the_interpreter_down():
    text = mxt.compile("claw_push_3")["mjcf"]
    # Every prefix, and values no model should have: each raises or loads.
    cases = [text[:k] for k in range(0, len(text), max(1, len(text) // 60))]
    cases += [
        text.replace('timestep="0.005"', 'timestep="-1"'),
        text.replace('timestep="0.005"', 'timestep="nan"'),
        text.replace("<worldbody>", "<worldbody><body><joint type='ball'/><geom size='1e308'/></body>", 1),
        "<mujoco><size memory='1T'/><worldbody/></mujoco>",
        "\x00\xff<mujoco>",
    ]
    loaded = 0
    for xml in cases:
        try:
            d = mxt.Data(mxt.Model.from_mjcf(xml if xml.lstrip().startswith("<") else "<" + xml))
        except mxt.MxtError:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            d.step(5)
        loaded += 1
    assert loaded >= 1


def test_a_panic_is_an_mxt_error():
    with pytest.raises(mxt.MxtError, match="internal error in mxt: deliberate"):
        mxt._mxt._panic("deliberate")
