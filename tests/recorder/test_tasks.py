"""Post-grasp task physics: perfect actions succeed, gross errors fail, runs are repeatable."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from grasplog.recorder.config import TASKS
from grasplog.recorder.tasks import (
    TASKS_XML,
    TaskParams,
    build_task_model,
    release_errors,
    run_trial,
    station_geoms,
)
from grasplog.schemas.ground.errors import ConfigError, DataError
from grasplog.schemas.ground.inhand import wrap_axis

STATES = [
    np.array([0.0, 0.0, 0.0]),
    np.array([0.012, -0.02, 1.1]),
    np.array([-0.025, 0.008, 2.9]),
]


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("k", range(len(STATES)))
def test_perfect_action_succeeds(task: str, k: int) -> None:
    x = STATES[k]
    result = run_trial(task, x, x.copy(), seed=k)
    assert result.success, result.details
    assert result.details["warnings"] == {}


TILT_25DEG = np.array([0.0, 0.0, np.deg2rad(25.0)])
ACROSS_30MM = np.array([0.0, 0.03, 0.0])  # palm y: across an axis along palm x


@pytest.mark.parametrize(
    ("task", "error"),
    [
        ("place", TILT_25DEG),  # placing on a table ignores sideways shifts by design
        ("drop", TILT_25DEG),
        ("drop", ACROSS_30MM),
        ("insert", TILT_25DEG),
        ("insert", ACROSS_30MM),
        ("insert", np.array([0.0, 0.006, 0.0])),  # close fit: 6 mm off does not go in
        ("insert", np.array([0.0, 0.0, np.deg2rad(8.0)])),
        ("drop", np.array([0.0, 0.018, 0.0])),  # 18 mm marker, 40 mm hole
    ],
    ids=[
        "place-tilt",
        "drop-tilt",
        "drop-across",
        "insert-tilt",
        "insert-across",
        "insert-6mm",
        "insert-8deg",
        "drop-18mm",
    ],  # fmt: skip
)
def test_gross_error_fails(task: str, error: np.ndarray) -> None:
    x = np.array([0.01, 0.0, 0.0])  # axis along palm x
    assert not run_trial(task, x, x - error, seed=3).success


def test_place_lateral_error_still_succeeds_but_small_tilt_matters() -> None:
    x = np.array([0.0, 0.0, 0.5])
    assert run_trial("place", x, x - np.array([0.0, 0.02, 0.0]), seed=1).success
    assert not run_trial("place", x, x - np.array([0.0, 0.0, np.deg2rad(15.0)]), seed=1).success


@pytest.mark.parametrize("task", TASKS)
def test_deterministic(task: str) -> None:
    x, p = np.array([0.01, 0.0, 0.4]), np.array([0.004, 0.006, 0.5])
    a, b = run_trial(task, x, p, seed=7), run_trial(task, x, p, seed=7)
    assert a.success == b.success
    np.testing.assert_array_equal(a.final_pose, b.final_pose)


def test_seed_changes_release_noise() -> None:
    x = np.zeros(3)
    a, b = run_trial("drop", x, x, seed=1), run_trial("drop", x, x, seed=2)
    assert not np.array_equal(a.final_pose, b.final_pose)


def test_asset_steps_without_warnings() -> None:
    model = mujoco.MjModel.from_xml_path(str(TASKS_XML))
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=500)
    assert not any(int(w.number) for w in data.warning)
    assert np.all(np.isfinite(data.qpos))


def test_asset_matches_default_params() -> None:
    """The numbers written in tasks.xml are what station_geoms computes by default."""
    from_xml = mujoco.MjModel.from_xml_path(str(TASKS_XML))
    built = build_task_model(TaskParams())
    for name in station_geoms(TaskParams()):
        gx, gb = from_xml.geom(name), built.geom(name)
        np.testing.assert_allclose(gx.size, gb.size, atol=1e-5, err_msg=name)
        np.testing.assert_allclose(gx.pos, gb.pos, atol=1e-5, err_msg=name)
        np.testing.assert_allclose(np.abs(gx.quat @ gb.quat), 1.0, atol=1e-5, err_msg=name)


def test_params_change_geometry() -> None:
    model = build_task_model(TaskParams(table_height=0.2, drop_hole=0.06))
    assert model.geom("table_top").size[2] == pytest.approx(0.1)
    assert model.geom("plate_py").size[0] == pytest.approx(0.03)


def test_release_errors_map_palm_errors_to_world() -> None:
    p = np.array([0.0, 0.0, 0.0])  # believed axis along palm x -> world down
    lateral, down, tilt = release_errors(np.array([0.002, 0.005, 0.1]), p)
    assert (lateral, down, tilt) == pytest.approx((0.005, 0.002, 0.1))
    assert wrap_axis(np.pi - 0.05) == pytest.approx(-0.05)  # axis angle period pi


def test_release_errors_are_the_in_hand_action_error() -> None:
    """The release computes :func:`action_error` in scalar arithmetic (CPU-independent);
    the two agree (to rounding) on random states and actions."""
    from grasplog.schemas.ground.inhand import action_error

    rng = np.random.default_rng(4)
    for _ in range(50):
        x = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, np.pi])
        p = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, np.pi])
        axial, lateral, tilt = action_error(x, p)
        np.testing.assert_allclose(release_errors(x, p), (lateral, axial, tilt), atol=1e-15)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ConfigError, match="unknown task"):
        run_trial("throw", np.zeros(3), np.zeros(3), seed=0)
    with pytest.raises(DataError, match="shape"):
        run_trial("place", np.zeros(2), np.zeros(3), seed=0)
    with pytest.raises(DataError, match="action"):
        run_trial("drop", np.zeros(3), np.array([0.0, np.nan, 0.0]), seed=0)
    with pytest.raises(ValueError, match="drop_hole"):
        TaskParams(drop_hole=0.01)


def test_insertion_is_stricter_than_dropping() -> None:
    """A 4 mm error still drops through the 40 mm hole but jams the 1.5 mm-clearance bore
    instead of being forced through it (the push is force-limited)."""
    x = np.array([0.0, 0.0, 0.0])
    p = x - np.array([0.0, 0.004, 0.0])
    assert run_trial("drop", x, p, seed=2).success
    assert not run_trial("insert", x, p, seed=2).success


def test_trajectory_is_sampled_from_the_release_when_asked() -> None:
    x = np.array([0.0, 0.0, 0.3])
    plain = run_trial("place", x, x, seed=0)
    sampled = run_trial("place", x, x, seed=0, sample_rate=100.0)
    assert plain.trajectory.shape == (0, 8)
    assert sampled.success == plain.success
    np.testing.assert_array_equal(sampled.final_pose, plain.final_pose)
    t = sampled.trajectory[:, 0]
    assert t[0] == 0.0 and np.allclose(np.diff(t), 0.01)
    np.testing.assert_allclose(sampled.trajectory[-1, 1:], plain.final_pose)


def test_one_task_list_and_one_unknown_task_check():
    """The simulator's TASKS are the evaluation's default tasks and the keys of its
    perturbation widths; every layer refuses an unknown task with the one ConfigError."""
    from grasplog.analytics.postgrasp.config import DEFAULT_EPS, EvalConfig, task_eps
    from grasplog.recorder.config import TASKS, check_task

    assert EvalConfig().tasks == TASKS and tuple(DEFAULT_EPS) == TASKS
    assert [check_task(t) for t in TASKS] == list(TASKS)
    for refuse in (lambda: check_task("fly"), lambda: task_eps(DEFAULT_EPS, "fly")):
        with pytest.raises(ConfigError, match="unknown task 'fly'; choose from place, drop"):
            refuse()
