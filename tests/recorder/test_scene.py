"""The MJCF assets load, step cleanly, and the hand behaves like P2."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from grasplog.recorder.config import SceneParams
from grasplog.recorder.scene import ModelIndex, build_model, settle_bin_pool
from grasplog.schemas.ground.geometry import HAND_XML, SCENE_XML


def _step_and_check(model: mujoco.MjModel, n: int = 400) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=n)
    warnings = {
        mujoco.mjtWarning(i).name: int(data.warning[i].number) for i in range(len(data.warning))
    }
    assert not any(warnings.values()), warnings
    assert np.all(np.isfinite(data.qpos))
    return data


@pytest.mark.parametrize("xml", [HAND_XML, SCENE_XML], ids=lambda p: p.name)
def test_asset_steps_without_warnings(xml):
    _step_and_check(mujoco.MjModel.from_xml_path(str(xml)))


def test_scene_with_markers_steps_without_warnings():
    model = build_model(SceneParams(n_markers=12))
    _step_and_check(model)
    assert model.nbody > 12


def test_settled_bins_keep_every_marker_inside_and_are_deterministic():
    params = SceneParams(n_markers=20, bin_pool=2, settle_time=0.8)
    a = settle_bin_pool(params, seed=5)
    b = settle_bin_pool(params, seed=5)
    np.testing.assert_array_equal(a, b)
    c = settle_bin_pool(params, seed=6)
    assert not np.array_equal(a, c)
    index = ModelIndex.of(build_model(params))
    xy = a[:, index.marker_qpos[:, :2]]
    assert np.all(np.abs(xy) < 0.1)


def test_compliant_coupling_blocked_finger_stops_while_motor_keeps_going():
    """One motor drives four fingers through springs: block a finger, the others close."""
    model = mujoco.MjModel.from_xml_path(str(HAND_XML))

    def jid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    model.jnt_range[jid("finger_0")] = [-0.1, 0.3]  # an obstacle stops finger 0 at 0.3 rad
    data = mujoco.MjData(model)
    data.ctrl[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "motor")] = 1.2
    mujoco.mj_step(model, data, nstep=400)
    q = {n: data.qpos[model.jnt_qposadr[jid(n)]] for n in ("motor", "finger_0", "finger_1")}
    assert q["motor"] > 1.0  # the motor kept going
    assert q["finger_1"] > 1.0  # free fingers followed it
    assert q["finger_0"] < 0.36  # the blocked finger stays at its (soft) stop
    tendon = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, "couple_0")
    assert data.ten_length[tendon] > 0.6  # its spring is stretched: it still pushes


def test_signature_spans_the_whole_motion_and_old_sessions_keep_their_T():
    """Scene version 2: T runs to the imaging instant; a version-1 session (no key in its
    session.json) keeps writing and reading T = descend + close + lift."""
    import json
    from types import SimpleNamespace

    from grasplog.recorder.config import SCENE_VERSION, SceneParams, session_scene_version
    from grasplog.recorder.grasp_file import grasp_metadata

    p = SceneParams()
    assert SCENE_VERSION == 5
    assert p.grasp_duration == p.total_duration == pytest.approx(3.4)
    assert p.signature_duration(1) == pytest.approx(2.5)
    trace = SimpleNamespace(grasp_id=3, approach={}, bin=None)  # a fresh-bin grasp
    session = {"session_id": "x", "seed": 1, "scene": p.to_dict(), "versions": {}}
    old = grasp_metadata(trace, session)
    assert old["scene_version"] == "1" and float(old["grasp_duration"]) == pytest.approx(2.5)
    new = grasp_metadata(trace, {**session, "scene_version": 2})
    assert new["scene_version"] == "2" and float(new["grasp_duration"]) == pytest.approx(3.4)
    v3 = grasp_metadata(trace, {**session, "scene_version": 3})
    assert v3["scene_version"] == "3" and float(v3["grasp_duration"]) == pytest.approx(3.4)
    assert session_scene_version(session) == 1
    assert json.loads(new["scene"]) == p.to_dict()
