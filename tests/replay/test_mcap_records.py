"""The fast MCAP record walk yields what mcap's StreamReader yields, and fails as it does."""

from __future__ import annotations

import pytest
from mcap.exceptions import McapError
from mcap.records import Channel, DataEnd, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from schemas.recording.records import records


def _library(path):
    """mcap's records of the kinds the fast walk yields (the rest are index and summary)."""
    kinds = (Channel, DataEnd, Message, Metadata, Schema)
    with open(path, "rb") as f:
        return [r for r in StreamReader(f, validate_crcs=True).records if isinstance(r, kinds)]


def _fast(path):
    with open(path, "rb") as f:
        return list(records(f))


def test_same_records_in_the_same_order_as_mcap(tiny_session):
    for path in sorted((tiny_session / "grasps").glob("*.mcap"))[:2]:
        fast, library = _fast(path), _library(path)
        assert len(fast) > 700 and fast == library
        assert any(isinstance(r, Metadata) for r in fast)


def test_a_truncated_file_fails_as_mcap_fails(tiny_session, tmp_path):
    data = (tiny_session / "grasps" / "grasp_000001.mcap").read_bytes()
    for keep in (len(data) // 3, len(data) - 5, 4):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[:keep])
        with pytest.raises(McapError):
            _fast(cut)
        with pytest.raises(Exception):  # noqa: B017  (mcap raises several kinds)
            _library(cut)


@pytest.mark.parametrize("where", [0.3, 0.6])
def test_damage_inside_a_chunk_fails_as_mcap_fails(tiny_session, tmp_path, where):
    data = bytearray((tiny_session / "grasps" / "grasp_000000.mcap").read_bytes())
    data[int(len(data) * where)] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(Exception) as library:
        _library(bad)
    with pytest.raises(Exception) as fast:
        _fast(bad)
    assert type(fast.value) is type(library.value)


def test_pose_decoders_give_the_recorded_wrist_and_marker_poses(tiny_session):
    import numpy as np

    from schemas.recording.layout import grasp_files
    from schemas.recording.reader import POSE_TOPICS, marker_poses, read_grasp, wrist_poses

    rec = read_grasp(grasp_files(tiny_session)[0], images=False, keep=POSE_TOPICS)
    t, wrist = wrist_poses(rec)
    assert wrist.shape == (len(t), 7) and len(t) > 10 and np.all(np.diff(t) > 0)
    assert np.allclose(np.linalg.norm(wrist[:, 3:], axis=1), 1.0)
    tm, markers = marker_poses(rec)
    assert markers.ndim == 3 and markers.shape[0] == len(tm) > 1 and markers.shape[2] == 7
    assert np.allclose(markers[-1], rec.final_marker_poses)
    bare = read_grasp(grasp_files(tiny_session)[0], images=False)
    assert wrist_poses(bare)[1].shape == (0, 7) and marker_poses(bare)[1].shape[0] == 0
