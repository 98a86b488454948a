"""Scene version 5: a bin at rest before the hand arrives (recorder/physics.py).

A settled bin is settled until the rest criterion holds; every grasp starts with the pile
asleep where it lies, so it does not move until the hand touches it; a sequential bin
comes to rest between two grasps; ``record --scene-version`` records the earlier scene.
"""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from grasplog.recorder.bin import RefillRule, SequentialBin
from grasplog.recorder.config import SceneParams
from grasplog.recorder.grasp import GraspSimulator
from grasplog.recorder.physics import physics_of, settle_to_rest
from grasplog.recorder.scene import (
    ModelIndex,
    _drop_markers,
    build_model,
    marker_centres,
    park_hand,
    settle_bin_pool,
)
from grasplog.schemas.recording.reader import read_grasp
from helpers import run_cli

SMALL = SceneParams(n_markers=12, bin_pool=2)


def test_a_settled_bin_is_at_rest_by_the_criterion():
    """Settling stops at the first window of ``rest_window`` in which no marker centre
    moved faster than ``rest_speed``, after at least the minimum settle time; the positions
    it measured are watched from outside."""
    physics = physics_of(5)
    model = build_model(SMALL, 5)
    index = ModelIndex.of(model)
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    park_hand(model, data, index)
    _drop_markers(model, data, index, np.random.default_rng([5, 0xB1, 0, 0]))
    mujoco.mj_forward(model, data)
    seen: list[tuple[float, np.ndarray]] = []
    centres = marker_centres(index)

    def watched(d):
        seen.append((d.time, centres(d).copy()))
        return centres(d)

    assert settle_to_rest(model, data, watched, physics, SMALL.settle_time)
    assert seen[0][0] == pytest.approx(SMALL.settle_time)
    speeds = [
        np.linalg.norm(b - a, axis=1).max() / (tb - ta)
        for (ta, a), (tb, b) in zip(seen, seen[1:], strict=False)
    ]
    assert all(
        tb - ta == pytest.approx(physics.rest_window)
        for (ta, _), (tb, _) in zip(seen, seen[1:], strict=False)
    )
    assert speeds[-1] < physics.rest_speed  # at rest in the last window...
    assert all(v >= physics.rest_speed for v in speeds[:-1])  # ...and in no window before
    assert model.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP)  # restored after


def test_the_pool_of_version_5_differs_from_version_4_and_keeps_its_markers_in():
    a = settle_bin_pool(SMALL, 5, version=5)
    np.testing.assert_array_equal(a, settle_bin_pool(SMALL, 5, version=5))
    assert not np.array_equal(a, settle_bin_pool(SMALL, 5, version=4))
    index = ModelIndex.of(build_model(SMALL, 5))
    assert np.all(np.abs(a[:, index.marker_qpos[:, :2]]) < 0.1)


def _start_moves(trace) -> float:
    """The largest distance a marker moved between the grasp's first two pose snapshots
    (0.01 s and 0.11 s, the hand still 0.2 m above the pile)."""
    poses = trace.marker_poses[:, :, :3]
    return float(np.linalg.norm(poses[1] - poses[0], axis=1).max())


@pytest.mark.parametrize("version", [5, 4])
def test_a_grasp_starts_from_a_pile_at_rest_and_the_hand_wakes_it(version):
    """Version 5: not a marker moves before the hand arrives, not by a bit, and the hand
    moves them once it is in the pile; version 4's pile is still sliding (the contrast
    that shows this test can tell the two apart)."""
    pool = settle_bin_pool(SMALL, 7, version=version)
    sim = GraspSimulator(SMALL, 7, pool, render=False, scene_version=version)
    traces = [sim.run(g) for g in range(3)]
    if version == 5:
        assert all(_start_moves(t) == 0.0 for t in traces)
    else:
        assert all(_start_moves(t) > 1e-5 for t in traces)  # over 0.1 mm/s
    for t in traces:  # the hand reaches the pile: the markers move
        assert np.abs(np.diff(t.marker_poses[:, :, :3], axis=0)).max() > 1e-3


def test_a_sequential_bin_comes_to_rest_between_grasps():
    """After a grasp the bin settles (hand parked) before the next grasp starts from it,
    asleep: that grasp's pile lies still until the hand arrives."""
    pool = settle_bin_pool(SMALL, 9, version=5)
    sim = GraspSimulator(SMALL, 9, pool, render=False, scene_version=5)
    chain = SequentialBin(sim, RefillRule.parse("every:50"), 9, chain=0)
    for g in range(3):
        trace = sim.run(g, keep_bin=True)
        assert _start_moves(trace) == 0.0, f"grasp {g} started in a moving pile"
        chain.after_grasp(g)


def test_record_scene_version_picks_the_simulation_and_resume_keeps_it(tmp_path):
    """``--scene-version 4`` records the earlier scene, and its session resumes as version
    4; a version this grasplog does not simulate, or another one on resume, is one line."""
    out = tmp_path / "v4"
    small = ["--markers", "8", "--workers", "1", "--quiet", "--seed", "3"]
    res = run_cli("record", "--out", str(out), "--grasps", "1", "--scene-version", "4", *small)
    assert res.returncode == 0, res.stderr
    session = json.loads((out / "session.json").read_text())
    assert session["scene_version"] == 4
    first = read_grasp(out / "grasps" / "grasp_000000.mcap")
    assert first.metadata["scene_version"] == "4"
    res = run_cli("record", "--out", str(out), "--grasps", "2", "--resume", "--quiet")
    assert res.returncode == 0, res.stderr
    assert read_grasp(out / "grasps" / "grasp_000001.mcap").metadata["scene_version"] == "4"
    again = run_cli("record", "--out", str(out), "--resume", "--scene-version", "5", "--quiet")
    assert again.returncode == 1 and "scene version 4" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1 and "Traceback" not in again.stderr
    bad = run_cli("record", "--out", str(tmp_path / "v3"), "--scene-version", "3", *small)
    assert bad.returncode == 1 and "--scene-version" in bad.stderr and "4 and 5" in bad.stderr
    assert "MuJoCo 4.0.1" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "v3").exists()


def test_sleeping_is_off_in_version_4_and_on_in_version_5():
    v4, v5 = build_model(SMALL, 4), build_model(SMALL, 5)
    sleep = int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    assert not v4.opt.enableflags & sleep and v5.opt.enableflags & sleep
    marker = mujoco.mj_name2id(v5, mujoco.mjtObj.mjOBJ_GEOM, "marker_0")
    np.testing.assert_array_equal(v5.geom_solref[marker], physics_of(5).marker_solref)
    np.testing.assert_array_equal(v4.geom_solref[marker], [0.02, 1.0])
