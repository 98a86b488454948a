"""Damaged recordings: every reading entry point names the file, leaves it out, uses the rest."""

from __future__ import annotations

import random
import shutil

import pytest
from grasplog.analytics.info import session_info
from grasplog.analytics.view.sources import plan_view, read_views
from grasplog.analytics.vision.evaluation import run_session
from grasplog.schemas.recording.reader import read_grasp, read_session, read_usable
from helpers import DAMAGE_KINDS, damage, reads_the_same, run_cli


@pytest.fixture(scope="module")
def victim_session(tiny_session, tmp_path_factory):
    """A private copy of the tiny session whose grasp files the tests damage and restore."""
    copy = tmp_path_factory.mktemp("damage") / "s"
    shutil.copytree(tiny_session, copy)
    return copy


def test_seeded_fuzz_over_every_reading_entry_point(victim_session):
    """Truncations, bit flips, zeroed and garbled ranges, empty and foreign files: no
    exception escapes, the damaged file is named and every other grasp is still used.
    A file may only pass as usable if what it yields equals the undamaged original
    (damage confined to the MCAP summary, which repeats the data)."""
    rng = random.Random(13)
    files = sorted((victim_session / "grasps").glob("grasp_*.mcap"))
    originals = {p: p.read_bytes() for p in files}
    clean = {p: read_grasp(p) for p in files}
    named = 0
    for trial in range(18):
        victim = files[trial % len(files)]
        kind = DAMAGE_KINDS[trial % len(DAMAGE_KINDS)]
        victim.write_bytes(damage(originals[victim], kind, rng))
        try:
            data = read_session(victim_session)  # replay, postgrasp, info --auc
            info = session_info(victim_session)  # info
            skipped = []
            views = [v for batch in read_views(plan_view(victim_session), skipped) for v in batch]
            if data.damaged:
                named += 1
                assert [p.name for p, _ in data.damaged] == [victim.name], (kind, data.damaged)
                assert data.damaged[0][1], "a reason is given"
                assert len(data) == len(files) - 1 and victim not in [r.path for r in data.records]
                assert [n for n, _ in info.damaged] == [victim.name]
                assert info.complete == len(files) - 1
                assert [g for g, _ in skipped] == [clean[victim].grasp_id]
                assert len(views) == len(files) - 1
            else:
                assert kind not in ("empty", "foreign"), f"{kind} damage went unnoticed"
                assert reads_the_same(read_grasp(victim), clean[victim]), (
                    f"{kind}: changed data passed"
                )
                assert len(data) == len(files) and not info.damaged and not skipped
        finally:
            victim.write_bytes(originals[victim])
    assert named >= 14  # nearly every damage is in the data section


def test_seeded_fuzz_of_the_reader_alone(victim_session, tmp_path):
    """More damage per second at the one reader every entry point goes through."""
    rng = random.Random(7)
    files = sorted((victim_session / "grasps").glob("grasp_*.mcap"))
    victim = tmp_path / files[2].name
    clean = read_grasp(files[2])
    outcomes = {"damaged": 0, "intact": 0}
    for trial in range(240):
        kind = DAMAGE_KINDS[trial % len(DAMAGE_KINDS)]
        victim.write_bytes(damage(files[2].read_bytes(), kind, rng))
        rec, why = read_usable(victim)
        if rec is None:
            assert why and "\n" not in why
            outcomes["damaged"] += 1
        else:
            assert kind not in ("empty", "foreign") and reads_the_same(rec, clean), kind
            outcomes["intact"] += 1
    assert outcomes["damaged"] >= 200, outcomes


def test_vision_leaves_a_damaged_file_out_and_counts_the_rest(victim_session):
    victim = victim_session / "grasps" / "grasp_000004.mcap"
    original = victim.read_bytes()
    rng = random.Random(4)
    try:
        for kind in ("garble", "truncate"):
            victim.write_bytes(damage(original, kind, rng))
            result = run_session(victim_session, workers=1)
            assert [name for name, _ in result.damaged] == [victim.name]
            assert sorted(r.grasp_id for r in result.rows) == [0, 1, 2, 3, 5]
    finally:
        victim.write_bytes(original)


@pytest.mark.parametrize(
    ("command", "code", "needle"),
    [
        (["info", "{s}"], 0, "DAMAGED   grasp_000001.mcap: damaged"),
        (["vision", "{s}", "--workers", "1", "-q"], 3, "5 grasps"),
        (["view", "{s}", "--save", "{tmp}/v.rrd", "--no-3d"], 3, "5 grasps logged"),
        (["replay", "{s}"], 1, ""),  # too few grasps for the protocol: a one-line error
        (["postgrasp", "decide", "{s}", "--grasp", "0-5"], 1, ""),  # no models: one line
    ],
)
def test_commands_on_a_damaged_session(victim_session, tmp_path, command, code, needle):
    """The real commands: no traceback; the damaged file is named in one note."""
    victim = victim_session / "grasps" / "grasp_000001.mcap"
    original = victim.read_bytes()
    victim.write_bytes(original[: len(original) // 2])
    try:
        args = [a.format(s=victim_session, tmp=tmp_path) for a in command]
        out = run_cli(*args)
    finally:
        victim.write_bytes(original)
    assert "Traceback" not in out.stderr, out.stderr
    assert out.returncode == code, out.stdout + out.stderr
    assert needle in out.stdout
    if code == 3:
        notes = [ln for ln in out.stderr.splitlines() if ln.startswith("note:")]
        assert len(notes) == 1 and "grasp_000001.mcap" in notes[0], out.stderr
    if code == 1:
        assert out.stderr.strip().count("\n") == 0 and out.stderr.startswith("grasplog: error:")


def test_a_changed_byte_outside_every_chunk_is_a_checksum_mismatch(tiny_session, tmp_path):
    """The metadata record sits outside the compressed chunks; the data section's CRC
    (written by our writer) is what catches a digit changed in it."""
    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    src = sorted((tiny_session / "grasps").glob("*.mcap"))[0]
    with open(src, "rb") as f:
        (end,) = [r for r in StreamReader(f).records if isinstance(r, DataEnd)]
    assert end.data_section_crc != 0
    data = bytearray(src.read_bytes())
    at = data.index(b"approach")
    digit = next(i for i in range(at, len(data)) if chr(data[i]).isdigit())
    data[digit] = ord("7") if data[digit] != ord("7") else ord("3")
    path = tmp_path / "grasps" / src.name
    path.parent.mkdir()
    path.write_bytes(bytes(data))
    rec, problem = read_usable(path, images=False)
    assert rec is None and "checksum mismatch" in problem
