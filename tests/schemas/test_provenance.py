"""What made a recording (schemas/provenance.py): engine, machine, and the checks on them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from grasplog.schemas.ground.errors import SessionError
from grasplog.schemas.provenance import (
    check_resume,
    engine,
    engine_notes,
    machine,
    mixed_engines,
    package_versions,
)
from helpers import run_cli

V4_SESSION = Path(__file__).resolve().parents[1] / "data" / "scene_v4"


def _session(mujoco: str, cpu_class: str | None = None) -> dict:
    versions = {**package_versions(), "mujoco": mujoco}
    out = {"versions": versions}
    if cpu_class:
        out["machine"] = {"cpu_class": cpu_class}
    return out


def test_the_machine_names_its_cpu_class():
    import mujoco
    import numpy as np

    m = machine()
    assert m["cpu_class"].split()[0] == m["arch"] and m["arch"]
    assert m["cpu_class"].split()[1:] == m["simd"]
    assert engine(package_versions()) == f"MuJoCo {mujoco.__version__}"
    assert package_versions()["numpy"] == np.__version__


def test_resume_refuses_another_engine_and_notes_another_cpu_class():
    import mujoco

    here = mujoco.__version__
    with pytest.raises(
        SessionError, match=rf"MuJoCo 1\.0\.0 and this environment has MuJoCo {here}"
    ):
        check_resume("s", _session("1.0.0"))
    other_assets = {**_session(here), "versions": {**package_versions(), "mjcf_assets_sha256": "0"}}
    with pytest.raises(SessionError, match="MJCF assets 0"):
        check_resume("s", other_assets)
    assert check_resume("s", _session(here, machine()["cpu_class"])) == []
    (note,) = check_resume("s", _session(here, "aarch64 ASIMD"))
    assert "aarch64 ASIMD" in note and "not bit for bit" in note


def test_sessions_of_different_engines_are_named():
    import mujoco

    here = mujoco.__version__
    assert mixed_engines({"a": _session(here), "b": _session(here)}) is None
    note = mixed_engines({"a": _session(here), "b": _session("1.0.0"), "c": _session("1.0.0")})
    assert f"MuJoCo {here}: a" in note and "MuJoCo 1.0.0: b, c" in note
    assert engine_notes({"a": _session(here)}, simulating=True) == []
    (only,) = engine_notes({"a": _session("1.0.0")}, simulating=True)
    assert "recorded under MuJoCo 1.0.0" in only and f"runs under MuJoCo {here}" in only


def test_info_shows_the_engine_and_the_machine():
    res = run_cli("info", str(V4_SESSION))
    assert res.returncode == 0, res.stderr
    session = json.loads((V4_SESSION / "session.json").read_text())
    (line,) = [x for x in res.stdout.splitlines() if x.startswith("engine")]
    assert f"MuJoCo {session['versions']['mujoco']}" in line
    assert session["machine"]["cpu_class"] in line
    as_json = json.loads(run_cli("info", str(V4_SESSION), "--json").stdout)
    assert as_json["versions"]["mujoco"] == session["versions"]["mujoco"]
    assert as_json["machine"] == session["machine"]
