"""The command line: help, one-line errors with non-zero exit, info on a real session."""

from __future__ import annotations

import pytest
from grasplog.schemas.recording.layout import grasp_files
from grasplog.schemas.recording.reader import read_grasp
from helpers import run_cli


def test_help_lists_the_commands():
    out = run_cli("--help")
    assert out.returncode == 0
    for cmd in ("record", "info"):
        assert cmd in out.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["info", "/nonexistent/session"], "no such directory"),
        (
            ["record", "--grasps", "0", "--out", "/tmp/grasplog-never"],
            "--grasps must be at least 1",
        ),
        (["record", "--out", "/tmp/x", "--bogus"], "No such option '--bogus'"),
        (["record"], "Missing option '--out'"),
        (["frobnicate"], "No such command"),
    ],
)
def test_bad_arguments_give_one_line_error_and_nonzero_exit(args, needle):
    out = run_cli(*args)
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("grasplog: error:") and needle in lines[0]
    assert "Traceback" not in out.stderr


def test_info_on_a_directory_that_is_not_a_session(tmp_path):
    out = run_cli("info", str(tmp_path))
    assert out.returncode != 0
    assert "not a grasplog session" in out.stderr


def test_info_reports_outcomes_and_topics(tiny_session):
    out = run_cli("info", str(tiny_session))
    assert out.returncode == 0, out.stderr
    assert "6 complete of 6 planned" in out.stdout
    assert "/hand/encoders" in out.stdout and "foxglove.JointStates" in out.stdout
    held = [read_grasp(p, images=False).n_markers for p in grasp_files(tiny_session)]
    f = sum(n == 1 for n in held) / len(held)
    assert f"f = {f:.3f}  (95% CI" in out.stdout, out.stdout


def test_record_with_no_markers_is_a_one_line_error(tmp_path):
    out = run_cli("record", "--markers", "0", "--grasps", "2", "--out", str(tmp_path / "x"))
    assert out.returncode != 0
    assert out.stderr.strip() == "grasplog: error: --markers must be at least 1"
    assert not (tmp_path / "x").exists()


def test_record_resume_keeps_the_recorded_scene(tiny_session, tmp_path):
    """--resume with other --markers is refused before anything is written."""
    import json
    import shutil

    copy = tmp_path / "s"
    shutil.copytree(tiny_session, copy)
    before = sorted(p.name for p in copy.rglob("*"))
    markers = json.loads((copy / "session.json").read_text())["scene"]["n_markers"] + 1
    out = run_cli("record", "--out", str(copy), "--resume", "--markers", str(markers))
    assert out.returncode == 1
    assert out.stderr.strip() == (
        f"grasplog: error: --markers differs from the session being resumed ({markers - 1} "
        "markers); resuming continues it as it was recorded; leave out --markers"
    )
    assert sorted(p.name for p in copy.rglob("*")) == before
