"""MCAP recordings: round trip, independent reader, damage, schema versions, crash + resume."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from grasplog.recorder.config import RecordConfig
from grasplog.recorder.grasp import GraspSimulator
from grasplog.recorder.grasp_file import write_grasp
from grasplog.recorder.scene import settle_bin_pool
from grasplog.recorder.session import prepare_session, record_session
from grasplog.schemas import SCHEMA_VERSION, SchemaMinorWarning, parse_schema_version, topics
from grasplog.schemas.ground.errors import SchemaVersionError, SessionError
from grasplog.schemas.recording.layout import grasp_path, load_session, pending_grasps
from grasplog.schemas.recording.reader import read_grasp, read_session
from grasplog.schemas.recording.writer import encode_jpeg
from helpers import (
    CLI_SEED,
    QUICK_SCENE,
    TINY_SEED,
    assert_refuses_non_mcap_and_missing,
    rerun_mcap_check,
    run_cli,
    start_cli,
    wait_for_grasp_files,
)
from mcap.reader import make_reader
from mcap.writer import Writer


def test_write_read_round_trip(tmp_path):
    cfg = RecordConfig(out=tmp_path / "s", grasps=1, seed=4, scene=QUICK_SCENE)
    session = prepare_session(cfg, resume=False)
    pool = settle_bin_pool(QUICK_SCENE, 4)
    sim = GraspSimulator(QUICK_SCENE, 4, pool)
    trace = sim.run(0)
    path = write_grasp(
        grasp_path(cfg.out, 0),
        trace,
        session,
        encode_jpeg(sim.render_calibration(), 90),
        sim.intrinsics(),
    )
    rec = read_grasp(path)
    assert rec.complete and rec.problem == ""
    assert rec.grasp_id == 0 and rec.seed == 4
    assert rec.metadata["session_id"] == session["session_id"]
    assert json.loads(rec.metadata["scene"]) == QUICK_SCENE.to_dict()
    assert "mujoco" in json.loads(rec.metadata["versions"])
    np.testing.assert_array_equal(rec.encoder_position, trace.position)
    # the signature grid covers [0, T]; samples sit exactly on encoder times
    n_sig = int(round(QUICK_SCENE.grasp_duration * QUICK_SCENE.encoder_rate))
    assert rec.signature.shape == (n_sig, 5)
    np.testing.assert_allclose(rec.signature, trace.position[:n_sig], atol=1e-12)
    assert rec.n_markers == trace.n_held
    for a, b in zip(rec.held, trace.held, strict=True):
        np.testing.assert_allclose(a.position, b.position)
        assert a.theta == pytest.approx(b.theta)
    np.testing.assert_allclose(rec.camera_k, sim.intrinsics())
    assert rec.image_jpeg[:2] == b"\xff\xd8" and rec.calibration_jpeg[:2] == b"\xff\xd8"
    # log times are integer nanoseconds: the recorded origin plus simulation time
    origin = int(rec.metadata["time_origin_ns"])
    with open(path, "rb") as f:
        times = [
            m.log_time - origin
            for _, _, m in make_reader(f).iter_messages(topics=[topics.ENCODERS.name])
        ]
    assert times[0] == int(round(1e9 / QUICK_SCENE.encoder_rate))
    assert np.all(np.diff(times) == times[0])


def test_rerun_mcap_check_accepts_recorded_files(tiny_session):
    for path in sorted((tiny_session / "grasps").glob("*.mcap"))[:2]:
        out = rerun_mcap_check(path)
        assert out.returncode == 0, out.stdout + out.stderr
        for topic in topics.GRASP_TOPICS:
            if topic not in topics.LIVE_TOPICS:
                assert topic.name in out.stdout
        assert "error" not in out.stdout.lower()


def test_every_file_stands_alone_with_metadata(tiny_session):
    session = load_session(tiny_session)
    for path in sorted((tiny_session / "grasps").glob("*.mcap")):
        with open(path, "rb") as f:
            meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
        m = meta[topics.METADATA_NAME]
        assert m["session_id"] == session["session_id"]
        assert int(m["seed"]) == TINY_SEED
        assert {"schema_version", "grasp_id", "scene", "versions", "approach"} <= set(m)


def test_a_session_read_by_worker_processes_is_the_same(tiny_session, tmp_path, monkeypatch):
    from grasplog.schemas.recording import reader

    copy = tmp_path / "s"
    shutil.copytree(tiny_session, copy)
    victim = copy / "grasps" / "grasp_000004.mcap"
    victim.write_bytes(victim.read_bytes()[:5000])
    one = read_session(copy, workers=1)
    monkeypatch.setattr(reader, "READ_SECONDS", 10.0)  # a pool even for 6 files
    monkeypatch.setattr(reader, "READ_CHUNK", 2)
    seen = []
    two = read_session(copy, workers=2, progress=lambda done, total, stage="": seen.append(done))
    assert seen == list(range(1, 7))
    assert np.array_equal(one.signature, two.signature) and len(two) == 5
    assert one.grasp_ids.tolist() == two.grasp_ids.tolist() == [0, 1, 2, 3, 5]
    assert one.damaged == two.damaged and two.damaged[0][0].name == "grasp_000004.mcap"
    assert [r.metadata for r in one.records] == [r.metadata for r in two.records]


def test_truncated_file_is_reported_not_crashed_on(tiny_session, tmp_path):
    copy = tmp_path / "s"
    shutil.copytree(tiny_session, copy)
    victim = copy / "grasps" / "grasp_000002.mcap"
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 3])
    rec = read_grasp(victim)
    assert not rec.complete and "damaged after" in rec.problem and "truncated" in rec.problem
    assert rec.metadata["grasp_id"] == "2"  # what was complete is still there
    session = read_session(copy)
    assert 2 not in session.grasp_ids and len(session) == 5
    assert [p.name for p, _ in session.damaged] == ["grasp_000002.mcap"]
    out = run_cli("info", str(copy))
    assert out.returncode == 0, out.stderr
    assert "DAMAGED   grasp_000002.mcap" in out.stdout
    assert "5 complete of 6 planned, 1 damaged" in out.stdout


def test_garbage_file_is_a_clear_error(tmp_path):
    assert_refuses_non_mcap_and_missing(
        read_grasp, tmp_path, "grasp_000000.mcap", "not a readable grasplog recording"
    )


def _rewrite_with_schema_version(src: Path, dst: Path, version: str) -> None:
    with open(src, "rb") as f, open(dst, "wb") as g:
        reader = make_reader(f)
        w = Writer(g)
        w.start()
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        meta[topics.METADATA_NAME]["schema_version"] = version
        for name, m in meta.items():
            w.add_metadata(name, m)
        ids = {}
        for schema, channel, msg in reader.iter_messages():
            if channel.id not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
            w.add_message(ids[channel.id], msg.log_time, msg.data, msg.publish_time)
        w.finish()


def test_unknown_schema_version_is_refused_with_a_clear_message(tiny_session, tmp_path):
    dst = tmp_path / "grasp_000000.mcap"
    _rewrite_with_schema_version(tiny_session / "grasps" / "grasp_000000.mcap", dst, "99")
    with pytest.raises(SchemaVersionError, match="schema version 99.*upgrade grasplog"):
        read_grasp(dst)


V1_SESSION = Path(__file__).resolve().parents[1] / "data" / "v1_session"


def test_version_1_recordings_are_read_by_this_grasplog(tiny_session):
    """tests/data/v1_session: two grasps as grasplog wrote them at schema version 1."""
    old = read_session(V1_SESSION)
    assert len(old) == 2 and old.damaged == []
    assert {r.metadata["schema_version"] for r in old.records} == {"1"}
    assert old.signature.shape[1:] == read_session(tiny_session).signature.shape[1:]
    new = read_grasp(tiny_session / "grasps" / "grasp_000000.mcap")
    assert new.metadata["schema_version"] == SCHEMA_VERSION == "2.2"
    out = run_cli("info", str(V1_SESSION))
    assert out.returncode == 0 and "schema v1" in out.stdout and "2 complete" in out.stdout


def test_newer_minor_version_is_read_with_a_warning(tiny_session, tmp_path):
    dst = tmp_path / "grasp_000000.mcap"
    _rewrite_with_schema_version(tiny_session / "grasps" / "grasp_000000.mcap", dst, "2.7")
    with pytest.warns(SchemaMinorWarning, match="2.7 are newer"):
        rec = read_grasp(dst)
    assert rec.complete
    with pytest.raises(SchemaVersionError, match="unreadable schema version 'two'"):
        _rewrite_with_schema_version(dst, tmp_path / "b.mcap", "two")
        read_grasp(tmp_path / "b.mcap")


def test_session_of_an_unknown_major_version_is_refused(tiny_session, tmp_path):
    copy = tmp_path / "s"
    shutil.copytree(tiny_session, copy)
    session = json.loads((copy / "session.json").read_text())
    (copy / "session.json").write_text(json.dumps({**session, "schema_version": 99}))
    out = run_cli("info", str(copy))
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert "schema version 99" in out.stderr and "upgrade grasplog" in out.stderr
    major, minor = parse_schema_version(SCHEMA_VERSION)
    newer = f"{major}.{minor + 1}"
    (copy / "session.json").write_text(json.dumps({**session, "schema_version": newer}))
    out = run_cli("info", str(copy))
    assert out.returncode == 0 and "grasplog: warning:" in out.stderr
    assert out.stderr.count("warning") == 1  # once, not once per file


def test_workers_do_not_change_outcomes(tiny_session, tmp_path):
    other = tmp_path / "one_worker"
    record_session(RecordConfig(out=other, grasps=3, seed=TINY_SEED, workers=1, scene=QUICK_SCENE))
    a, b = read_session(tiny_session), read_session(other)
    np.testing.assert_array_equal(a.signature[:3], b.signature)
    np.testing.assert_array_equal(a.n_markers[:3], b.n_markers)


def test_existing_session_needs_resume(tiny_session):
    with pytest.raises(SessionError, match="already holds a session: continue it"):
        prepare_session(RecordConfig(out=tiny_session, grasps=6, seed=3), resume=False)


def test_sigkill_keeps_completed_grasps_and_resume_completes_without_duplicates(tmp_path):
    out = tmp_path / "killed"
    proc = start_cli(
        "record",
        "--grasps",
        "8",
        "--seed",
        "9",
        "--out",
        str(out),
        "--workers",
        "1",
        "--quiet",
        new_session=True,
    )
    wait_for_grasp_files(out, 2, proc)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole run: parent and workers
    proc.wait()
    survivors = sorted((out / "grasps").glob("*.mcap"))
    assert 2 <= len(survivors) < 8
    for p in survivors:  # every file that exists is complete
        assert read_grasp(p, images=False).complete
    res = run_cli("record", "--out", str(out), "--resume", "--quiet")
    assert res.returncode == 0, res.stderr
    files = sorted((out / "grasps").glob("*.mcap"))
    assert [p.name for p in files] == [f"grasp_{i:06d}.mcap" for i in range(8)]
    assert pending_grasps(out, 8) == []
    assert not list((out / "grasps" / ".partial").glob("*"))
    ids = [read_grasp(p, images=False).grasp_id for p in files]
    assert ids == list(range(8))
    assert "already there" in res.stdout


def test_reader_recovers_palm_pose_at_imaging_time(tiny_session):
    """Palm pose composed from /tf/wrist and /tf/static equals the simulator's."""
    from grasplog.recorder.grasp import GraspSimulator
    from grasplog.recorder.scene import settle_bin_pool

    rec = read_grasp(tiny_session / "grasps" / "grasp_000001.mcap")
    sim = GraspSimulator(QUICK_SCENE, TINY_SEED, settle_bin_pool(QUICK_SCENE, TINY_SEED))
    trace = sim.run(1)
    np.testing.assert_allclose(rec.palm_pose[:3], trace.palm_pose[:3], atol=1e-9)
    assert abs(abs(rec.palm_pose[3:] @ trace.palm_pose[3:]) - 1) < 1e-9
    assert rec.image_time == pytest.approx(trace.image_time)


def test_workers_do_not_outlive_a_killed_recording(tmp_path):
    """kill -9 of the recording process alone: its workers stop instead of lingering."""
    out = tmp_path / "orphans"
    proc = start_cli(
        "record", "--grasps", "40", "--seed", CLI_SEED, "--out", str(out), "--workers", "2",
        "--quiet",
    )  # fmt: skip
    wait_for_grasp_files(out, 1, proc)
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True)
    pids = [int(p) for p in children.stdout.split()]
    assert pids, "expected worker processes"
    proc.kill()
    proc.wait()
    deadline = time.time() + 20
    alive = pids
    while alive and time.time() < deadline:
        time.sleep(0.5)
        alive = [
            p
            for p in alive
            if Path(f"/proc/{p}").exists()
            and "zombie" not in Path(f"/proc/{p}/status").read_text().lower()
        ]
    assert not alive, f"workers still running after the recorder was killed: {alive}"


DATA = Path(__file__).resolve().parents[1] / "data"
V2_SESSION = DATA / "scene_v2"
V4_SESSION = DATA / "scene_v4"
V5_SESSION = DATA / "scene_v5"


def _resume_copy(src: Path, tmp_path: Path, edit=None) -> Path:
    """A copy of fixture ``src`` without its grasp file and settled bins (as a resume on
    another machine sees it), its ``session.json`` changed by ``edit(session)``."""
    copy = tmp_path / src.name
    shutil.copytree(src, copy)
    (copy / "bin_pool.npz").unlink()
    (copy / "grasps" / "grasp_000000.mcap").unlink()
    if edit is not None:
        session = load_session(copy)
        edit(session)
        (copy / "session.json").write_text(json.dumps(session))
    return copy


@pytest.mark.parametrize("fixture", [V5_SESSION, V4_SESSION], ids=lambda p: p.name)
def test_a_grasp_resimulated_today_is_bit_identical_to_its_file(tmp_path, fixture):
    """``record --resume`` of the scene-version-5 fixture, and of the version-4 one that an
    earlier grasplog recorded (tests/data/make_scene_fixture.py), simulates it again
    exactly, each as its own version: bin settling (to rest, in version 5) and grasp alike.

    Holds under the engine the fixture records (the lock's MuJoCo; another engine is
    refused, as below), on any CPU on which that engine computes the same bits: every
    input of the simulation is computed CPU-independently (recorder/exact.py). What the
    engine computes -- encoders, the markers' poses, the palm pose -- is compared bit for
    bit; the held markers' palm-frame poses are derived from it in numpy and compared to
    1e-12 (metres, radians).
    """
    import mujoco

    version = int(fixture.name.removeprefix("scene_v"))
    session = load_session(fixture)
    assert session["scene_version"] == version
    assert session["versions"]["mujoco"] == mujoco.__version__, (
        "the fixture was recorded under another engine: regenerate it for the lock's "
        "(tests/data/make_scene_fixture.py)"
    )
    copy = _resume_copy(fixture, tmp_path)
    res = run_cli("record", "--out", str(copy), "--resume", "--quiet", "--workers", "1")
    assert res.returncode == 0, res.stderr
    old = read_grasp(fixture / "grasps" / "grasp_000000.mcap")
    new = read_grasp(copy / "grasps" / "grasp_000000.mcap")
    assert new.metadata["scene_version"] == str(version)
    assert load_session(copy)["scene_version"] == version
    assert new.metadata["scene"] == old.metadata["scene"]
    for field in ("encoder_t", "encoder_position", "encoder_effort", "final_marker_poses"):
        np.testing.assert_array_equal(getattr(new, field), getattr(old, field), err_msg=field)
    np.testing.assert_array_equal(new.palm_pose, old.palm_pose)
    assert new.n_markers == old.n_markers
    for a, b in zip(new.held, old.held, strict=True):
        np.testing.assert_allclose(a.position, b.position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.quaternion, b.quaternion, rtol=0, atol=1e-12)


def test_a_session_is_not_continued_under_another_engine(tmp_path):
    """A session recorded under another MuJoCo (here: its recorded version changed) is
    refused with one line naming both engines and what to do; nothing is written."""
    import mujoco

    copy = _resume_copy(V4_SESSION, tmp_path, lambda s: s["versions"].update(mujoco="3.9.9"))
    res = run_cli("record", "--out", str(copy), "--resume", "--quiet")
    assert res.returncode == 1
    line = res.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert "MuJoCo 3.9.9" in line and f"MuJoCo {mujoco.__version__}" in line
    assert "record a new session" in line
    assert list((copy / "grasps").glob("*.mcap")) == []


def test_a_session_of_an_older_scene_version_is_read_but_not_continued(tmp_path):
    """The scene-version-2 fixture still reads; resuming it is refused in one line (the
    new grasps would be of another simulation)."""
    old = read_grasp(V2_SESSION / "grasps" / "grasp_000000.mcap")
    assert old.metadata["scene_version"] == "2" and old.encoder_position.shape[1] == 5
    copy = _resume_copy(V2_SESSION, tmp_path)
    res = run_cli("record", "--out", str(copy), "--resume", "--quiet")
    assert res.returncode == 1
    assert "scene version 2" in res.stderr and "scene versions 4, 5" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert list((copy / "grasps").glob("*.mcap")) == []


def test_a_resume_on_another_cpu_class_says_so(tmp_path):
    """Another CPU class is no reason to refuse (the same distribution), but the resume
    says that the new grasps are not bit for bit what the first machine simulated."""
    copy = _resume_copy(
        V4_SESSION, tmp_path, lambda s: s["machine"].update(cpu_class="riscv64 RVV")
    )
    res = run_cli("record", "--out", str(copy), "--resume", "--workers", "1", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "riscv64 RVV" in res.stderr and "not bit for bit" in res.stderr
    assert (copy / "grasps" / "grasp_000000.mcap").exists()
    meta = read_grasp(copy / "grasps" / "grasp_000000.mcap").metadata
    assert json.loads(meta["machine"])["cpu_class"] != "riscv64 RVV"  # the machine that ran it
