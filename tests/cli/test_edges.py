"""Options checked at the edge: one-line errors, never a traceback, nothing half-written."""

from __future__ import annotations

import json
import resource
import signal
import subprocess
import sys
import time

import pytest
from grasplog.analytics.postgrasp.config import EvalConfig, config_dict
from grasplog.analytics.postgrasp.files import RESULT_FILE, check_out
from grasplog.schemas import topics
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.recording.layout import PARTIAL_DIR
from grasplog.schemas.recording.writer import remove_empty_partial, write_mcap_atomic
from helpers import run_cli, start_cli, wait_for_grasp_files

from grasplog.cli import resume_hint


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["record", "--grasps", "2000000", "--out", "{t}/a"], "--grasps at most"),
        (["record", "--grasps", "x", "--out", "{t}/a"], "'x' is not a valid integer"),
        (["record", "--markers", "500", "--out", "{t}/a"], "the bin holds at most"),
        (["record", "--grasps", "1", "--out", "{t}/file"], "exists and is not a directory"),
        (["replay", "{s}", "--abort-cost", "nan"], "--abort-cost must be a finite number"),
        (["replay", "{s}", "--abort-cost", "inf"], "--abort-cost must be a finite number"),
        (["replay", "{s}", "--bootstrap", "-5"], "--bootstrap must be >= 0"),
        (["vision", "{s}", "--out", "{t}/file"], "a file is in the way"),
        (["vision", "{s}", "-j", "-3"], "not in the range"),
        (["view", "{s}", "--web", "--web-port", "-1"], "not in the range"),
        (["view", "{s}", "--grasp", "0-99999999999", "--save", "{t}/v.rrd"], "not a valid"),
        (["postgrasp", "run", "{s}", "-j", "-3", "--out", "{t}/pg"], "not in the range"),
        (["postgrasp", "run", "{s}", "--tasks", "place,fly"], "unknown task 'fly'"),
        (["recover", "{t}/file", "--out", "{t}/r.mcap"], "not an MCAP file"),
    ],
)
def test_absurd_options_are_one_line_errors(tiny_session, tmp_path, args, needle):
    (tmp_path / "file").write_text("not a directory\n")
    out = run_cli(*[a.format(s=tiny_session, t=tmp_path) for a in args])
    assert out.returncode in (1, 2), out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("grasplog: error:"), out.stderr
    assert needle in lines[0]
    assert not (tmp_path / "a").exists() and not (tmp_path / "pg").exists()  # nothing created


def _limit_file_size():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)
    resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))


def test_a_failing_write_is_one_line_and_leaves_no_partial_file(tmp_path):
    """A file-size limit makes writes fail as a full disk does, without root."""
    out = subprocess.run(
        [sys.executable, "-m", "grasplog.cli", "record", "--grasps", "2", "-j", "1", "-q",
         "--out", str(tmp_path / "s")],
        capture_output=True, text=True, timeout=600, preexec_fn=_limit_file_size,
    )  # fmt: skip
    assert out.returncode == 1, out.stderr
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "File too large" in lines[0] and "file-size limit" in lines[0]
    grasps = tmp_path / "s" / "grasps"
    assert not list(grasps.glob("grasp_*.mcap"))
    assert not list((grasps / PARTIAL_DIR).glob("*")) if (grasps / PARTIAL_DIR).exists() else True


def test_a_write_that_fails_midway_leaves_nothing_behind(tmp_path):
    def messages():
        yield 0.0, topics.PHASE, topics.PHASE.message_type()
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        write_mcap_atomic(tmp_path / "x.mcap", [topics.PHASE], {"a": "b"}, messages(), "t")
    assert not (tmp_path / "x.mcap").exists()
    assert list((tmp_path / PARTIAL_DIR).iterdir()) == []
    remove_empty_partial(tmp_path)
    assert not (tmp_path / PARTIAL_DIR).exists()


def test_interrupt_hints_name_the_command_that_continues():
    assert "record --out DIR --resume" in resume_hint(["record", "--out", "x"])
    assert "run ... --resume" in resume_hint(["run", "--policy", "never"])
    assert "re-uses every trial" in resume_hint(["postgrasp", "run", "s"])
    assert resume_hint(["replay", "s"]) == "" and resume_hint(["view", "s"]) == ""


def test_ctrl_c_in_record_is_one_line_with_the_resume_hint(tmp_path):
    out = tmp_path / "s"
    proc = start_cli("record", "--grasps", "40", "-j", "1", "-q", "--out", str(out))
    wait_for_grasp_files(out, 1, proc)
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert b"Traceback" not in err
    assert err.decode().strip().splitlines()[-1].endswith("continues the recording")


def test_a_subset_of_tasks_into_a_three_task_run_is_not_refused_for_eps(tmp_path):
    three = EvalConfig(tasks=("place", "drop", "insert"), seed=1)
    (tmp_path / RESULT_FILE).write_text(json.dumps({"config": config_dict(three)}))
    check_out(tmp_path, EvalConfig(tasks=("place",), seed=1))  # only --tasks differs
    with pytest.raises(DataError, match=r"other settings \(eps_half_width\)"):
        check_out(
            tmp_path,
            EvalConfig(tasks=("place",), seed=1, eps_half_width={"place": (0.01, 0.01, 0.1)}),
        )
    with pytest.raises(DataError, match=r"other settings \(seed\)"):
        check_out(tmp_path, EvalConfig(tasks=("place",), seed=2))


def _listening(port: int) -> set[str]:
    """Local addresses (hex, as /proc/net/tcp writes them) listening on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            rows = open(table).read().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            local, state = row.split()[1], row.split()[3]
            addr, hexport = local.rsplit(":", 1)
            if state == "0A" and int(hexport, 16) == port:
                found.add(addr)
    return found


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/net/tcp")
def test_web_viewer_listens_on_localhost_only_and_stops_with_grasplog(tiny_session):
    web, grpc = _free_port(), _free_port()
    proc = start_cli("view", str(tiny_session), "--grasp", "0", "--web", "--web-port", str(web),
                     "--grpc-port", str(grpc))  # fmt: skip
    try:
        line = proc.stdout.readline().decode()
        while line and "web viewer:" not in line:
            line = proc.stdout.readline().decode()
        assert f"http://127.0.0.1:{web}/" in line, proc.stderr.read().decode()
        assert _listening(web) == {"0100007F"} and _listening(grpc) == {"0100007F"}
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    deadline = time.time() + 10
    while time.time() < deadline and (_listening(web) or _listening(grpc)):
        time.sleep(0.2)
    assert not _listening(web) and not _listening(grpc)  # the server went with grasplog


@pytest.mark.parametrize(
    "key, value, needle",
    [
        ("grasps", None, "'grasps' must be a whole number >= 0, not null"),
        ("grasps", -3, "'grasps' must be a whole number >= 0, not -3"),
        ("seed", [], "'seed' must be a whole number, not []"),
        ("seed", True, "'seed' must be a whole number, not true"),
        ("scene", "big", "'scene' must be an object"),
        ("session_id", 7, "'session_id' must be a string"),
        ("scene_version", 0, "'scene_version' must be a whole number >= 1"),
        ("versions", [1], "'versions' must be an object"),
        ("session_id", ..., "'session_id' is missing"),
    ],
)
def test_session_json_values_of_the_wrong_type_are_named(
    tiny_session, tmp_path, key, value, needle
):
    """Every reader meets session.json's values through one check: a value of the wrong type
    is named with its key, before anything uses it."""
    import shutil

    from grasplog.schemas.ground.errors import SessionError
    from grasplog.schemas.recording.layout import load_session

    copy = tmp_path / "s"
    shutil.copytree(tiny_session, copy, ignore=shutil.ignore_patterns("*.mcap"))
    meta = json.loads((copy / "session.json").read_text())
    if value is ...:
        del meta[key]
    else:
        meta[key] = value
    (copy / "session.json").write_text(json.dumps(meta))
    with pytest.raises(SessionError, match="damaged session file") as e:
        load_session(copy)
    assert needle in str(e.value)
    if key == "grasps" and value is None:  # the command that printed a traceback
        out = run_cli("info", str(copy))
        assert out.returncode != 0 and len(out.stderr.strip().splitlines()) == 1
        assert needle in out.stderr, out.stderr
