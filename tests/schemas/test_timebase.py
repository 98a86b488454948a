"""The time base: a recorded session start plus simulation time, the grasp otherwise fixed."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from grasplog.recorder.config import RecordConfig
from grasplog.recorder.grasp import GraspSimulator
from grasplog.recorder.grasp_file import write_grasp
from grasplog.recorder.scene import settle_bin_pool
from grasplog.recorder.session import prepare_session
from grasplog.schemas import topics
from grasplog.schemas.recording.layout import grasp_files, grasp_path, load_session
from grasplog.schemas.recording.reader import read_grasp
from grasplog.schemas.recording.writer import encode_jpeg, write_mcap_atomic
from grasplog.schemas.timebase import GRASP_SPACING_S, TIME_ORIGIN_KEY, shift_timestamps
from helpers import QUICK_SCENE, rerun_mcap_check
from mcap.reader import make_reader


def _messages(path):
    """(topic, log time, publish time, message) of every message of a file, in order."""
    out = []
    with open(path, "rb") as f:
        for _, channel, msg in make_reader(f).iter_messages():
            decoded = topics.BY_NAME[channel.topic].message_type.FromString(msg.data)
            out.append((channel.topic, msg.log_time, msg.publish_time, decoded))
    return out


def test_files_carry_the_sessions_real_date(tiny_session):
    session = load_session(tiny_session)
    created = dt.datetime.strptime(session["created"], "%Y-%m-%dT%H:%M:%S%z")
    for path in grasp_files(tiny_session):
        rec = read_grasp(path, images=False)
        origin = int(rec.metadata[TIME_ORIGIN_KEY])
        expected = int(created.timestamp()) + GRASP_SPACING_S * rec.grasp_id
        assert origin == expected * 1_000_000_000
        msgs = _messages(path)
        first = dt.datetime.fromtimestamp(msgs[0][1] / 1e9, dt.UTC)
        assert abs(first - created) < dt.timedelta(seconds=GRASP_SPACING_S * (rec.grasp_id + 1))
        # every message's own timestamp is on the same clock as its log time
        for _, log_time, publish_time, msg in msgs:
            assert publish_time == log_time
            if msg.HasField("timestamp"):
                assert msg.timestamp.ToNanoseconds() == log_time
        # the reader gives simulation time from the start of the grasp
        assert rec.encoder_t[0] == pytest.approx(1 / QUICK_SCENE.encoder_rate)
        assert rec.encoder_t[-1] == pytest.approx(3.4)
    assert rerun_mcap_check(grasp_files(tiny_session)[0]).returncode == 0


def test_the_same_grasp_in_two_sessions_differs_only_by_the_recorded_start(tmp_path):
    cfg = RecordConfig(out=tmp_path / "a", grasps=1, seed=5, scene=QUICK_SCENE)
    session = prepare_session(cfg, resume=False)
    sim = GraspSimulator(QUICK_SCENE, 5, settle_bin_pool(QUICK_SCENE, 5))
    trace = sim.run(0)
    calibration, K = encode_jpeg(sim.render_calibration(), 90), sim.intrinsics()
    later = dict(session, created="2031-05-04T09:30:00+0000")
    old = {k: v for k, v in session.items() if k != "created"}  # no recorded start: origin 0
    paths = []
    for name, s in (("a", session), ("b", later), ("old", old)):
        paths.append(write_grasp(tmp_path / name / "grasp_000000.mcap", trace, s, calibration, K))
    files = [_messages(p) for p in paths]
    origins = [int(read_grasp(p).metadata[TIME_ORIGIN_KEY]) for p in paths]
    assert origins[0] != origins[1] and origins[2] == 0
    assert len({len(f) for f in files}) == 1
    for a, b, old_msg in zip(*files, strict=True):
        assert a[0] == b[0] == old_msg[0]
        assert a[1] - origins[0] == b[1] - origins[1] == old_msg[1]
        shift_timestamps(a[3], -origins[0])
        shift_timestamps(b[3], -origins[1])
        assert (
            a[3].SerializeToString() == b[3].SerializeToString() == old_msg[3].SerializeToString()
        )
    recs = [read_grasp(p) for p in paths]
    for r in recs[1:]:
        np.testing.assert_array_equal(r.encoder_t, recs[0].encoder_t)
        np.testing.assert_array_equal(r.signature, recs[0].signature)
        assert r.image_time == recs[0].image_time and r.n_markers == recs[0].n_markers
    # a file written before this time base has no origin key at all: read as sim time
    meta = {k: v for k, v in recs[2].metadata.items() if k != TIME_ORIGIN_KEY}
    with open(paths[2], "rb") as f:
        raw = [
            (
                m.log_time * 1e-9,
                topics.BY_NAME[c.topic],
                topics.BY_NAME[c.topic].message_type.FromString(m.data),
            )
            for _, c, m in make_reader(f).iter_messages()
        ]
    legacy = write_mcap_atomic(
        tmp_path / "legacy" / "grasp_000000.mcap", topics.GRASP_TOPICS[:9], meta, raw, "old"
    )
    old_rec = read_grasp(legacy)
    np.testing.assert_array_equal(old_rec.encoder_t, recs[0].encoder_t)
    assert old_rec.n_markers == recs[0].n_markers and grasp_path(cfg.out, 0).parent.exists()
