"""The installed wheel: built from this tree, installed (not editable) into a fresh
environment that already holds another distribution's top-level ``analytics`` package,
then used from outside the repository: the CLI records, tells and replays, and the API
reads the session. Nothing is downloaded: every package comes from uv's cache, which
scripts/setup.sh filled from the lock.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UV = ROOT / ".tools" / "bin" / "uv"

pytestmark = pytest.mark.skipif(not UV.exists(), reason="uv not set up (run scripts/setup.sh)")


def _run(args, cwd: Path, **kw) -> subprocess.CompletedProcess:
    # PYTHONDONTWRITEBYTECODE dropped: the new environment's first process writes the
    # bytecode the next ones read (else each compiles numpy, scipy, ... again)
    drop = ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONDONTWRITEBYTECODE")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env |= {"UV_OFFLINE": "1", "UV_NO_CONFIG": "1", "UV_PYTHON_DOWNLOADS": "never"}
    out = subprocess.run(
        [str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, f"{args}: {out.stdout}\n{out.stderr}"
    return out


def _other_analytics_wheel(where: Path) -> Path:
    """A wheel of someone else's distribution whose top-level package is ``analytics``."""
    wheel = where / "someone_elses_analytics-1.0-py3-none-any.whl"
    info = "someone_elses_analytics-1.0.dist-info"
    files = {
        "analytics/__init__.py": 'OWNER = "someone else"\n',
        f"{info}/METADATA": "Metadata-Version: 2.1\nName: someone-elses-analytics\nVersion: 1.0\n",
        f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
    }
    record = "".join(f"{name},,\n" for name in files) + f"{info}/RECORD,,\n"
    with zipfile.ZipFile(wheel, "w") as z:
        for name, text in {**files, f"{info}/RECORD": record}.items():
            z.writestr(name, text)
    return wheel


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The python of a fresh environment holding the wheel, and the wheel's path."""
    tmp = tmp_path_factory.mktemp("wheel")
    from setuptools import build_meta

    here, leftover = Path.cwd(), not (ROOT / "build").exists()
    os.chdir(ROOT)
    try:
        wheel = tmp / build_meta.build_wheel(str(tmp))
    finally:
        os.chdir(here)
        if leftover:  # setuptools builds in ROOT/build: take away what it left
            shutil.rmtree(ROOT / "build", ignore_errors=True)
    names = zipfile.ZipFile(wheel).namelist()
    for needed in (
        "grasplog/schemas/ground/assets/p2_hand.xml",
        "grasplog/schemas/ground/assets/scene.xml",
        "grasplog/schemas/ground/assets/tasks.xml",
        "grasplog/schemas/grasplog.proto",
        "grasplog/py.typed",
        "grasplog/replay/rvm.py",
        "grasplog/analytics/postgrasp/decision.py",
    ):
        assert needed in names, needed
    assert not [
        n for n in names if n.split("/")[0] in ("recorder", "replay", "analytics", "schemas")
    ]
    lock = _run(
        [UV, "export", "--frozen", "--no-hashes", "--no-emit-project", "-q"], cwd=ROOT
    ).stdout  # the runtime packages of the lock, without the extras
    (tmp / "requirements.txt").write_text(lock)
    venv = tmp / "venv"
    _run([UV, "venv", "-q", venv, "--python", sys.executable], cwd=tmp)
    python = venv / "bin" / "python"
    pip = [UV, "pip", "install", "-q", "--python", python]
    _run([*pip, _other_analytics_wheel(tmp)], cwd=tmp)
    # the export lists every package: no resolution (offline, it would need each wheel's
    # metadata in the cache, where set-up leaves only the wheels)
    _run([*pip, "--no-deps", "-r", tmp / "requirements.txt"], cwd=tmp)
    _run([*pip, "--no-deps", wheel], cwd=tmp)
    return python


def test_the_wheel_installs_beside_another_top_level_analytics(installed, tmp_path):
    code = (
        "import analytics, grasplog, grasplog.analytics.info as info, json\n"
        "print(json.dumps([analytics.OWNER, grasplog.__file__, info.__file__]))\n"
    )
    owner, top, info = json.loads(_run([installed, "-c", code], cwd=tmp_path).stdout)
    assert owner == "someone else"  # not replaced by grasplog's analytics
    for path in (top, info):
        assert str(installed.parents[1]) in path and str(ROOT) not in path


def test_the_installed_cli_and_api_record_tell_and_replay(installed, tmp_path):
    grasplog = installed.parent / "grasplog"
    session = tmp_path / "s"
    # 24 grasps of seed 7: enough successes outside the held-out part for 2 folds
    _run(
        [grasplog, "record", "--grasps", "24", "--seed", "7", "--out", session, "-q"], cwd=tmp_path
    )
    info = _run([grasplog, "info", session, "--json"], cwd=tmp_path).stdout
    assert json.loads(info)["complete"] == 24
    out = _run(
        [
            grasplog,
            "replay",
            session,
            "--abort-points",
            "1,2",
            "--folds",
            "2",
            "--bootstrap",
            "100",
        ],
        cwd=tmp_path,
    ).stdout
    assert "artefacts:" in out and (session / "derived" / "replay" / "cutoffs.json").exists()
    code = (
        "import sys, grasplog\n"
        "s = grasplog.open_session(sys.argv[1])\n"
        "print(len(s), s.outcomes().height, s.engine)\n"
    )
    n, rows, *engine = _run([installed, "-c", code, session], cwd=tmp_path).stdout.split()
    assert (n, rows) == ("24", "24") and engine[0] == "MuJoCo"
