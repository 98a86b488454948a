"""Sequential-bin sessions: bin chains, their recorded bin state, exact resumption, refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest
from grasplog.recorder.bin import BinState, RefillRule
from grasplog.recorder.config import RecordConfig
from grasplog.recorder.scene import BIN_HALF_INNER, BIN_WALL_TOP
from grasplog.recorder.session import chain_grasps, record_config, record_session
from grasplog.replay.sequential import markers_inside
from grasplog.schemas.ground.errors import ConfigError, SessionError
from grasplog.schemas.recording.reader import read_grasp
from helpers import QUICK_SCENE, TINY_SEED, rerun_mcap_check, run_cli


def _cfg(out, grasps, workers, **kw):
    return RecordConfig(
        out=out, grasps=grasps, seed=TINY_SEED, workers=workers, scene=QUICK_SCENE,
        bin="sequential", chains=2, **kw,
    )  # fmt: skip


def _grasp(out, i):
    return read_grasp(out / "grasps" / f"grasp_{i:06d}.mcap", images=False)


def test_refill_rules_parse_and_fire():
    below, every = RefillRule.parse("below:0.6"), RefillRule.parse("every:3")
    assert (below.due(17, 9, 30), below.due(18, 9, 30)) == (True, False)
    assert (every.due(5, 3, 30), every.due(29, 2, 30)) == (True, False)
    assert every.due(0, 1, 30) and below.due(0, 0, 30)  # an empty bin is always refilled
    assert RefillRule.from_dict(every.to_dict()) == every and str(every) == "every:3"
    for bad in ("above:0.5", "below:0", "below:1.5", "every:0", "every:2.5", "below:x"):
        with pytest.raises(ConfigError, match="^refill "):
            RefillRule.parse(bad)
    with pytest.raises(ConfigError, match="^refill belongs to a sequential bin"):
        RecordConfig(out="x", refill="every:2")
    with pytest.raises(ConfigError, match="^chains at most one per grasp"):
        RecordConfig(out="x", grasps=3, bin="sequential", chains=4)
    assert chain_grasps(1, 3, 10) == [1, 4, 7]


def test_a_sequential_session_is_set_by_its_seed_and_resumes_to_the_same_bits(tmp_path):
    """Two workers straight through, or one worker cut after two grasps and extended by
    --resume: the same grasps. A file deleted and recorded again has the same bytes."""
    a, b = tmp_path / "a", tmp_path / "b"
    record_session(_cfg(a, 3, 2))
    record_session(_cfg(b, 2, 1))
    record_session(record_config(b, grasps=3, workers=1, resume=True), resume=True)
    session = json.loads((a / "session.json").read_text())
    assert session["bin"] == {"mode": "sequential", "refill": {"kind": "below", "value": 0.6},
                              "chains": 2}  # fmt: skip
    for i in range(3):
        x, y = _grasp(a, i), _grasp(b, i)
        np.testing.assert_array_equal(x.encoder_position, y.encoder_position)
        np.testing.assert_array_equal(x.final_marker_poses, y.final_marker_poses)
        assert x.metadata["bin"] == y.metadata["bin"]
    states = [BinState.from_dict(json.loads(_grasp(a, i).metadata["bin"])) for i in range(3)]
    assert [(s.chain, s.since_refill) for s in states] == [(0, 0), (1, 0), (0, 1)]
    assert states[0].markers_left == states[1].markers_left == QUICK_SCENE.n_markers
    # the second grasp of a chain starts from the bin the first one left: what stayed in
    end = _grasp(a, 0).final_marker_poses
    inside = (np.abs(end[:, :2]).max(axis=1) < BIN_HALF_INNER) & (end[:, 2] < BIN_WALL_TOP)
    assert states[2].markers_left == inside.sum() == markers_inside(end)
    # chain 1 starts from another bin than chain 0, each chain from its own
    assert not np.array_equal(_grasp(a, 0).encoder_position, _grasp(a, 1).encoder_position)
    path = a / "grasps" / "grasp_000002.mcap"
    before = path.read_bytes()
    path.unlink()
    again = record_session(record_config(a, workers=1, resume=True), resume=True)
    assert again["recorded"] == 1 and path.read_bytes() == before
    assert rerun_mcap_check(path).returncode == 0
    with pytest.raises(SessionError, match="leave bin and refill and chains unset"):
        record_config(a, bin_mode="fresh", resume=True)
    with pytest.raises(SessionError, match="leave bin and refill and chains unset"):
        record_config(a, refill="every:3", resume=True)


def test_a_fresh_session_carries_no_bin_state(tiny_session):
    assert "bin" not in _grasp(tiny_session, 0).metadata
    assert "bin" not in json.loads((tiny_session / "session.json").read_text())


def test_the_command_line_refuses_bad_bin_options_in_one_line(tmp_path):
    out = str(tmp_path / "s")
    for args, flag in (
        (("--bin", "sequential", "--refill", "every:0"), "--refill"),
        (("--refill", "every:2"), "--refill"),
    ):
        res = run_cli("record", "--out", out, "-n", "2", *args)
        assert res.returncode != 0 and res.stderr.strip().count("\n") == 0, res.stderr
        assert flag in res.stderr and "Traceback" not in res.stderr
