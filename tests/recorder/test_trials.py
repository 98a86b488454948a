"""Task-trial files: real MCAP, stand alone, atomic, resumable, damage reported clearly."""

from __future__ import annotations

import numpy as np
import pytest
from grasplog.recorder.trials import record_trials
from grasplog.schemas import topics
from grasplog.schemas.ground.errors import DataError, RecordingError
from grasplog.schemas.ground.inhand import action_error
from grasplog.schemas.recording.trials import (
    TrialSpec,
    read_trial,
    read_trials,
    trial_arrays,
    trial_path,
)
from helpers import assert_refuses_non_mcap_and_missing, rerun_mcap_check


def _specs(n: int = 3, task: str = "drop") -> list[TrialSpec]:
    rng = np.random.default_rng(0)
    return [
        TrialSpec(
            trial_id=i,
            task=task,
            kind="perturbed",
            state=tuple(float(v) for v in rng.normal(0, 0.01, 3) + [0, 0, 1.0]),
            action=tuple(float(v) for v in rng.normal(0, 0.01, 3) + [0, 0, 1.0]),
            seed=i,
            source_session="abc",
            source_grasp=10 + i,
        )
        for i in range(n)
    ]


def test_trial_files_hold_spec_outcome_and_motion(tmp_path):
    specs = _specs()
    outcomes = record_trials(tmp_path, specs, workers=1)
    records = read_trials(tmp_path)
    assert [r.spec.to_json() for r in records] == [s.to_json() for s in specs]  # exact
    for r in records:
        assert r.success == outcomes[r.spec.trial_id]
        np.testing.assert_allclose(r.error, action_error(r.spec.state, r.spec.action))
        t = r.trajectory[:, 0]
        assert len(t) > 50 and np.allclose(np.diff(t), 0.01)  # 100 Hz from the release
        assert r.metadata["file_kind"] == "task_trial" and "mujoco" in r.metadata["versions"]
    arrays = trial_arrays(records)
    assert arrays["states"].shape == (3, 3) and arrays["outcomes"].dtype == bool
    assert not list((tmp_path / ".partial").iterdir())


def test_rerun_mcap_check_accepts_trial_files(tmp_path):
    record_trials(tmp_path, _specs(1), workers=1)
    out = rerun_mcap_check(trial_path(tmp_path, 0))
    assert out.returncode == 0, out.stdout + out.stderr
    for topic in topics.TRIAL_TOPICS:
        assert topic.name in out.stdout
    assert "error" not in out.stdout.lower()


def test_truncated_trial_file_is_a_clear_error_and_is_recorded_again(tmp_path):
    specs = _specs(2)
    record_trials(tmp_path, specs, workers=1)
    path = trial_path(tmp_path, 1)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(RecordingError, match="trial_000001.mcap"):
        read_trial(path)
    redone = record_trials(tmp_path, specs, workers=1)
    assert list(redone) == [1]  # only the damaged one ran again
    assert read_trial(path).spec.to_json() == specs[1].to_json()


def test_not_a_trial_file(tmp_path):
    assert_refuses_non_mcap_and_missing(
        read_trial, tmp_path, "trial_000000.mcap", "not a grasplog task-trial file"
    )


def test_other_runs_trials_are_never_overwritten(tmp_path):
    specs = _specs(2)
    record_trials(tmp_path, specs, workers=1)
    before = trial_path(tmp_path, 0).read_bytes()
    changed = [TrialSpec(**{**specs[0].__dict__, "seed": 99}), specs[1]]
    with pytest.raises(DataError, match="another run"):
        record_trials(tmp_path, changed, workers=1)
    assert trial_path(tmp_path, 0).read_bytes() == before


def test_worker_pool_gives_the_same_outcomes_as_one_process(tmp_path):
    from grasplog.schemas.ground.pool import LocalBackend

    specs = _specs(48, task="place")
    one = record_trials(tmp_path / "one", specs, workers=1)
    two = record_trials(tmp_path / "two", specs, backend=LocalBackend(2))
    assert one == two
