"""``grasplog export``: the tables read back equal what the reader gives for each grasp."""

from __future__ import annotations

import json
import shutil

import numpy as np
import polars as pl
import pytest
from derived_results import write_replay_run
from grasplog.schemas.recording.layout import grasp_files, load_session
from grasplog.schemas.recording.reader import read_grasp
from helpers import run_cli


@pytest.fixture(scope="module")
def two_sessions(tiny_session, tmp_path_factory):
    """The tiny session and a copy of it under another session id (a second session)."""
    other = tmp_path_factory.mktemp("export") / "other"
    shutil.copytree(tiny_session, other)
    meta = json.loads((other / "session.json").read_text())
    meta["session_id"] = "0123456789abcdef"
    (other / "session.json").write_text(json.dumps(meta))
    return tiny_session, other


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_export_round_trips_the_readers_signatures_and_outcomes(two_sessions, tmp_path, fmt):
    out = tmp_path / fmt
    res = run_cli("export", *map(str, two_sessions), "--format", fmt, "--out", str(out), "-q")
    assert res.returncode == 0, res.stderr
    read = pl.read_parquet if fmt == "parquet" else pl.read_csv
    sig, outcomes = read(out / f"signatures.{fmt}"), read(out / f"outcomes.{fmt}")
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no parts left behind
    for session in two_sessions:
        sid = load_session(session)["session_id"]
        for path in grasp_files(session):
            rec = read_grasp(path, images=False)
            rows = sig.filter((pl.col("session_id") == sid) & (pl.col("grasp_id") == rec.grasp_id))
            np.testing.assert_allclose(rows["t"].to_numpy(), rec.t, rtol=0, atol=1e-12)
            exported = rows.select(rec.channels).to_numpy()
            np.testing.assert_allclose(exported, rec.signature, rtol=0, atol=1e-12)
            assert set(rows["n_markers"]) == {rec.n_markers}
            (row,) = outcomes.filter(
                (pl.col("session_id") == sid) & (pl.col("grasp_id") == rec.grasp_id)
            ).iter_rows(named=True)
            assert (row["n_markers"], row["success"], row["seed"]) == (
                rec.n_markers,
                rec.success,
                rec.seed,
            )
            assert row["session"] == session.name
    assert outcomes.height == 2 * len(grasp_files(two_sessions[0]))


def test_export_carries_the_replay_split(tiny_session, tmp_path):
    """The split each grasp had in the replay run, as the replay's writer recorded it."""
    session = tmp_path / "s"
    shutil.copytree(tiny_session, session)
    run = write_replay_run(session)
    written = pl.read_parquet(run / "probabilities.parquet").unique(["grasp_id", "split"])
    split = dict(zip(written["grasp_id"], written["split"], strict=True))
    assert set(split.values()) == {"crossfit", "holdout"}
    res = run_cli("export", str(session), "--out", str(tmp_path / "x"), "-q")
    assert res.returncode == 0, res.stderr
    outcomes = pl.read_parquet(tmp_path / "x" / "outcomes.parquet")
    assert dict(zip(outcomes["grasp_id"], outcomes["split"], strict=True)) == split


@pytest.mark.parametrize(
    "args,needle",
    [
        (["/no/such/session", "--out", "OUT"], "session"),
        (["S", "S", "--out", "OUT"], "twice"),
        (["S", "--format", "xlsx", "--out", "OUT"], "--format"),
    ],
)
def test_export_errors_are_one_line(tiny_session, tmp_path, args, needle):
    args = [
        str(tiny_session) if a == "S" else str(tmp_path / "o") if a == "OUT" else a for a in args
    ]
    res = run_cli("export", *args)
    assert res.returncode != 0
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("grasplog: error:") and needle in lines[0]
