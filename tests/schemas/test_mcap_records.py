"""The fast MCAP record walk yields what mcap's StreamReader yields, and fails as it does."""

from __future__ import annotations

import pytest
from grasplog.schemas.recording.records import records
from mcap.exceptions import McapError
from mcap.records import Channel, DataEnd, Message, Metadata, Schema
from mcap.stream_reader import StreamReader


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
    from grasplog.schemas.ground.geometry import compose
    from grasplog.schemas.recording.layout import grasp_files
    from grasplog.schemas.recording.reader import POSE_TOPICS, marker_poses, read_grasp, wrist_poses

    rec = read_grasp(grasp_files(tiny_session)[0], images=False, keep=POSE_TOPICS)
    t, wrist = wrist_poses(rec)
    assert wrist.shape == (len(t), 7) and len(t) > 10 and np.all(np.diff(t) > 0)
    assert np.allclose(np.linalg.norm(wrist[:, 3:], axis=1), 1.0)
    tm, markers = marker_poses(rec)
    assert markers.ndim == 3 and markers.shape[0] == len(tm) > 1 and markers.shape[2] == 7
    assert np.allclose(markers[-1], rec.final_marker_poses)
    bare = read_grasp(grasp_files(tiny_session)[0], images=False)
    assert wrist_poses(bare)[1].shape == (0, 7) and marker_poses(bare)[1].shape[0] == 0
    # the palm pose comes from the last wrist pose, kept or skipped
    assert bare.palm_pose is not None and np.array_equal(rec.palm_pose, bare.palm_pose)
    assert np.allclose(bare.palm_pose, compose(wrist[-1], rec.palm_in_wrist))


def test_a_walk_of_some_topics_yields_theirs_and_accounts_for_the_rest(tiny_session):
    from grasplog.schemas import topics
    from grasplog.schemas.recording.records import Skipped

    path = sorted((tiny_session / "grasps").glob("*.mcap"))[0]
    library = _library(path)
    topic_of = {r.id: r.topic for r in library if isinstance(r, Channel)}
    every = [r for r in library if isinstance(r, Message)]
    wanted, gathered = {topics.OUTCOME.name, topics.MARKER_POSES.name}, topics.ENCODERS.name
    skipped = Skipped(gather=frozenset({gathered}))
    with open(path, "rb") as f:
        fast = list(records(f, topics=wanted, skipped=skipped))
    # the other records all come, and of the messages exactly those of the wanted topics
    assert [r for r in fast if not isinstance(r, Message)] == [
        r for r in library if not isinstance(r, Message)
    ]
    assert [r for r in fast if isinstance(r, Message)] == [
        m for m in every if topic_of[m.channel_id] in wanted
    ]
    # the rest is counted per channel, the last one kept, the gathered ones all kept
    yielded = sum(isinstance(r, Message) for r in fast)
    assert yielded + sum(skipped.counts.values()) == len(every)
    wrist = [m for m in every if topic_of[m.channel_id] == topics.WRIST_POSE.name]
    assert len(wrist) > 10 and skipped.last(topics.WRIST_POSE.name) == wrist[-1]
    assert skipped.last(topics.OUTCOME.name) is None  # yielded, not skipped
    encoders = [m for m in every if topic_of[m.channel_id] == gathered]
    assert skipped.all(gathered) == [(m.log_time, m.data) for m in encoders]
    assert skipped.last(gathered) is None and len(encoders) > 100


def test_encoder_messages_decoded_together_equal_one_by_one(tiny_session):
    import numpy as np
    from grasplog.schemas import topics
    from grasplog.schemas.recording.layout import grasp_files
    from grasplog.schemas.recording.reader import joint_states, read_grasp

    rec = read_grasp(grasp_files(tiny_session)[0], images=False, keep=(topics.ENCODERS.name,))
    raw = [data for _, data in rec.raw[topics.ENCODERS.name]]
    one_by_one = [topics.ENCODERS.message_type.FromString(d) for d in raw]
    want = np.array([[j.position for j in m.joints] for m in one_by_one])
    position, effort, bad = joint_states(raw, rec.channels)
    assert (
        bad is None
        and np.array_equal(position, want)
        and np.array_equal(position, rec.encoder_position)
    )
    assert np.array_equal(effort, [[j.effort for j in m.joints] for m in one_by_one])
    # a message listing its joints in another order is read as it lists them, one by one
    swapped = topics.ENCODERS.message_type()
    swapped.CopyFrom(one_by_one[1])
    swapped.joints[0].position, swapped.joints[1].position = 7.0, 8.0
    swapped.joints[0].name, swapped.joints[1].name = swapped.joints[1].name, swapped.joints[0].name
    position, _, bad = joint_states([raw[0], swapped.SerializeToString(), *raw[2:]], rec.channels)
    assert bad is None and position[1, :2].tolist() == [7.0, 8.0]
    assert np.array_equal(position[2:], want[2:])
    # a message that does not decode ends the arrays before it, with its error
    position, effort, bad = joint_states([*raw[:5], b"\xff\xff\xff", *raw[5:]], rec.channels)
    assert bad is not None and np.array_equal(position, want[:5]) and effort.shape == (5, 5)
