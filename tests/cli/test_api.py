"""The public API (grasplog/__init__.py, grasplog/api.py): light to import, typed results,
the same tables as ``grasplog export``, and library errors instead of exits."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import polars as pl
import pytest
from grasplog.schemas.recording.reader import read_grasp, read_session
from helpers import QUICK_SCENE, TINY_SEED, run_cli

import grasplog

HEAVY = ("numpy", "mujoco", "polars", "sklearn", "rerun", "cv2", "matplotlib")


def test_import_grasplog_and_its_configs_imports_nothing_heavy():
    code = (
        "import sys, grasplog\n"
        "grasplog.RecordConfig, grasplog.ReplayConfig, grasplog.GrasplogError\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_every_public_name_resolves_and_is_listed_once():
    names = [n for n in grasplog.__all__ if n != "__version__"]
    assert len(set(names)) == len(names) and set(names) == set(grasplog._EXPORTS)
    for name in names:
        assert getattr(grasplog, name) is not None, name
    assert grasplog.__version__
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = grasplog.nope


def test_a_session_reads_as_the_reader_and_the_export_do(tiny_session, tmp_path):
    session = grasplog.open_session(tiny_session)
    data = read_session(tiny_session)
    assert len(session) == 6 and session.seed == TINY_SEED and session.id == data.session_ids[0]
    assert session.engine.startswith("MuJoCo ") and not session.is_run
    outcomes = session.outcomes()
    assert outcomes["grasp_id"].to_list() == data.grasp_ids.tolist()
    assert outcomes["n_markers"].to_list() == data.n_markers.tolist()
    assert outcomes["success"].to_list() == data.success.tolist()
    signatures = session.signatures()
    S, C = data.signature.shape[1:]
    assert signatures.height == 6 * S
    motor = signatures.filter(pl.col("grasp_id") == 2)[data.channels[0]].to_numpy()
    np.testing.assert_array_equal(motor, data.signature[2, :, 0])
    res = run_cli("export", str(tiny_session), "--out", str(tmp_path / "t"))
    assert res.returncode == 0, res.stderr
    exported = pl.read_parquet(tmp_path / "t" / "outcomes.parquet")
    assert exported.equals(outcomes)
    grasp = session.grasp(3, images=False)
    reference = read_grasp(tiny_session / "grasps" / "grasp_000003.mcap", images=False)
    np.testing.assert_array_equal(grasp.encoder_position, reference.encoder_position)
    info = session.info()
    assert info.complete == 6 and sum(info.histogram.values()) == 6


def test_library_errors_are_grasplog_errors_not_exits(tiny_session, tmp_path):
    with pytest.raises(grasplog.SessionError, match="no such directory|not a session"):
        grasplog.open_session(tmp_path / "absent")
    with pytest.raises(grasplog.SessionError, match="no grasp 99"):
        grasplog.open_session(tiny_session).grasp(99)
    with pytest.raises(grasplog.GrasplogError):  # six grasps are too few for Section V
        grasplog.replay_sessions(tiny_session, grasplog.ReplayConfig(abort_points=(1, 2)))
    with pytest.raises(grasplog.ConfigError):
        grasplog.RecordConfig(out=tmp_path / "s", grasps=0)


def test_record_then_resume_through_the_api(tmp_path):
    config = grasplog.RecordConfig(out=tmp_path / "s", grasps=2, seed=TINY_SEED, workers=1,
                                   scene=QUICK_SCENE)  # fmt: skip
    seen = []
    first = grasplog.record(config, on_grasp=lambda g, n: seen.append(g))
    assert first.recorded == 2 and first.skipped == 0 and sorted(seen) == [0, 1]
    assert isinstance(first.session, grasplog.Session) and len(first.session) == 2
    (tmp_path / "s" / "grasps" / "grasp_000001.mcap").unlink()
    again = grasplog.record(config, resume=True)
    assert again.recorded == 1 and again.skipped == 1 and again.notes == []
