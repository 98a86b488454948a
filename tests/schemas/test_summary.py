"""``grasplog info`` through the MCAP summary agrees with reading every message."""

from __future__ import annotations

import shutil

import pytest
from grasplog.recorder.grasp import T_ABORT_BACK, T_ABORT_OPEN
from grasplog.replay.config import RunConfig
from grasplog.replay.live import run_live
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.recording.reader import read_usable
from grasplog.schemas.recording.summary import Glance, glance
from helpers import QUICK_SCENE

DATA_FILES = ("tests/data/scene_v2", "tests/data/v1_session")


class _AbortFirst:
    """A policy that aborts every attempt at its first abort point."""

    checkpoints = (34, 340)

    def decide(self, i, prefix):
        return 0.1, 0.5


def _agree(path, session_id=None) -> Glance | None:
    seen = glance(path, session_id)
    rec, problem = read_usable(path, images=False, session_id=session_id)
    if seen is not None:  # answered through the summary: exactly what the whole read says
        assert rec is not None, problem
        assert seen == Glance.of_record(rec)
    return seen


def test_intact_files_are_answered_by_the_summary_as_by_a_whole_read(tiny_session):
    files = sorted((tiny_session / "grasps").glob("*.mcap"))
    for path in files:
        assert _agree(path) is not None
    from pathlib import Path

    for d in DATA_FILES:  # older scene and schema versions
        for path in sorted((Path(d) / "grasps").glob("*.mcap")):
            assert _agree(path) is not None


def test_aborted_live_attempts_are_answered_as_aborted(tmp_path):
    out = tmp_path / "run"
    cfg = RunConfig(
        out=out, successes=1, seed=3, scene=QUICK_SCENE, max_attempts=2, policy={"kind": "test"}
    )
    with pytest.raises(DataError):
        run_live(cfg, _AbortFirst())
    for path in sorted((out / "grasps").glob("*.mcap")):
        seen = _agree(path)
        assert seen is not None and seen.aborted
        assert seen.duration == pytest.approx(0.34 + T_ABORT_BACK + T_ABORT_OPEN)


@pytest.mark.parametrize("where", ["chunk", "summary", "tail", "message index"])
def test_damage_is_left_to_the_whole_read(tiny_session, tmp_path, where):
    src = sorted((tiny_session / "grasps").glob("*.mcap"))[1]
    data = bytearray(src.read_bytes())
    from mcap.reader import make_reader

    with open(src, "rb") as f:
        summary = make_reader(f).get_summary()
    chunk = summary.chunk_indexes[0]
    if where == "chunk":
        data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF
    elif where == "summary":
        data[len(data) - 200] ^= 0xFF
    elif where == "tail":
        data = data[:-40]  # the footer is gone; the data section is whole
    else:
        first = min(chunk.message_index_offsets.values())
        data[first + 9 + 2 + 4 + 8] ^= 0x01  # an offset in the first channel's index
    victim = tmp_path / src.name
    victim.write_bytes(bytes(data))
    assert glance(victim) is None
    rec, problem = read_usable(victim, images=False)
    if where in ("chunk", "message index"):  # a chunk CRC, the data section's CRC
        assert rec is None and "damaged" in problem
    else:  # the summary only repeats what the data holds
        assert rec is not None


def test_a_file_of_another_session_is_left_to_the_whole_read(tiny_session, tmp_path):
    path = sorted((tiny_session / "grasps").glob("*.mcap"))[0]
    assert glance(path, "another-session") is None
    assert read_usable(path, session_id="another-session")[0] is None
    copy = tmp_path / "s"
    shutil.copytree(tiny_session, copy)
    assert glance(copy / "grasps" / path.name) is not None
