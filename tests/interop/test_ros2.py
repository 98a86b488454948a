"""ROS 2 bags in and out (grasplog import ros2, export --format ros2).

A bag written here with rosbags' own writer (tests/robot_bags.py: a two-finger gripper,
another joint order, extra joints, 250 Hz, jittered stamps) imports with its map, its
signatures are the analytic joint curves within the stated linear-interpolation bound,
and it replays; a simulated session exported to ROS 2 and imported back gives the same
outcomes, signatures and replay Table I; the bags open with rosbags' AnyReader and every
message decodes; each bad input costs one line.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from grasplog.analytics.interop.bagmap import load_map, parse_map
from grasplog.analytics.interop.bagread import bag_hash
from grasplog.analytics.interop.ros2_export import MAP_FILE, export_ros2
from grasplog.analytics.interop.ros2_import import import_ros2
from grasplog.schemas.ground.errors import ConfigError, RecordingError
from grasplog.schemas.recording.reader import read_session
from robot_bags import (
    DURATION,
    GRASP_LENGTH,
    MAP,
    MAX_SECOND_DERIVATIVE,
    Faults,
    grasp_start_ns,
    motor,
    write_robot_bag,
)

GRASPS = 40
FRAMES = int(round(DURATION * 100))  # per grasp on the 100 Hz grid


@dataclass
class Ran:
    returncode: int
    stdout: str
    stderr: str


def grasplog(*args: str) -> Ran:
    """The real ``grasplog`` command, run in this process (a subprocess spends seconds
    starting; the help test below runs one): exit status, stdout and stderr."""
    import contextlib
    import io

    from grasplog.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(list(args))
            code = 0
        except SystemExit as e:
            code = int(e.code or 0)
    return Ran(code, out.getvalue(), err.getvalue())


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    """The hand-written bag and the session ``grasplog import ros2`` made of it."""
    root = tmp_path_factory.mktemp("robot")
    bag = write_robot_bag(root / "bag", GRASPS, seed=1)
    (root / "map.toml").write_text(MAP)
    out = grasplog(
        "import", "ros2", str(bag.path), "--map", str(root / "map.toml"), "-o", str(root / "s")
    )
    assert out.returncode == 0, out.stderr
    assert f"{GRASPS} of {GRASPS} grasps imported" in out.stdout
    return bag, root / "s"


@pytest.fixture(scope="module")
def replayed(robot):
    """``grasplog replay`` (the command) on the imported session: its Table I."""
    _, session_dir = robot
    out = grasplog(
        "replay", str(session_dir), "--protocol", "paper", "--classifier", "logistic",
        "--abort-points", "1,2,4", "--bootstrap", "200", "--workers", "1",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    return json.loads((session_dir / "derived/replay/table.json").read_text())


def all_messages_decode(bag: Path) -> dict[str, int]:
    """Open ``bag`` with rosbags' AnyReader, decode every message; topic -> count."""
    from rosbags.highlevel import AnyReader

    counts: dict[str, int] = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        expected = {c.topic: c.msgcount for c in reader.connections}
    assert counts == expected
    return counts


def test_a_hand_written_bag_imports_within_the_interpolation_bound(robot):
    bag, session_dir = robot
    session = json.loads((session_dir / "session.json").read_text())
    assert session["kind"] == "imported" and "scene" not in session
    src = session["source"]
    assert src["storage"] == "mcap" and src["sha256"] == bag_hash(bag.path)
    assert src["topics"]["/robot/joint_states"] == "sensor_msgs/msg/JointState"
    assert src["joints"] == ["gripper_motor", "left_finger", "right_finger"]
    assert src["source_rate"] == pytest.approx(250.0, rel=0.01)
    data = read_session(session_dir, images=True)
    assert data.channels == ["motor", "finger_0", "finger_1"] and len(data) == GRASPS
    assert data.n_markers.tolist() == bag.held
    assert data.t[0] == pytest.approx(0.01) and data.t[-1] == pytest.approx(DURATION)
    for i, (rec, gains, stamps) in enumerate(zip(data.records, bag.gains, bag.stamps, strict=True)):
        # the grasp file keeps the source samples (250 Hz), the reader interpolates
        assert np.median(np.diff(rec.encoder_t)) == pytest.approx(1 / 250, rel=0.05)
        h = np.diff(stamps[(stamps >= -0.01) & (stamps <= DURATION + 0.01)]).max()
        bound = h**2 / 8 * MAX_SECOND_DERIVATIVE
        # a grasp starts when its phase message (std_msgs/String: no stamp) was received
        shift = (int(rec.metadata["time_origin_ns"]) - grasp_start_ns(i)) * 1e-9
        assert 0 < shift < 0.002
        truth = motor(rec.t + shift)[:, None] * np.array([1.0, *gains])
        err = np.abs(rec.signature - truth).max()
        assert err <= bound + 1e-12, (err, bound)
        assert rec.image_jpeg is not None and rec.camera_k[0, 0] == 10.0


def test_an_imported_session_replays_reports_and_refuses_run(robot, replayed, tmp_path):
    _, session_dir = robot
    assert [r["n"] for r in replayed["rows"]] == [1, 2, 4]
    info = grasplog("info", str(session_dir))
    assert info.returncode == 0 and "source    ROS 2 bag" in info.stdout
    assert ", imported, schema" in info.stdout and "seed" not in info.stdout.splitlines()[0]
    # what the report shows (read_report_data); drawing it (matplotlib) costs seconds here
    from grasplog.analytics.report.data import read_report_data
    from grasplog.analytics.report.page import summary_rows

    data = read_report_data(session_dir)
    assert len(data.outcomes) == GRASPS and data.grasp_duration == DURATION
    assert np.isnan(data.settled).all()  # no marker poses: unknown, not "settled at 0"
    rows = dict(summary_rows(data))
    assert rows["imported from"].startswith("ROS 2 bag") and "bag sha256" in rows
    run = grasplog(
        "run", "--policy", str(session_dir / "derived/replay"), "-o", str(tmp_path / "r")
    )
    assert run.returncode == 1 and "fitted on imported grasps" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


def test_round_trip_of_the_imported_session_keeps_table_one(robot, replayed, tmp_path):
    """imported -> ros2 -> imported: same outcomes, same signatures, Table I within its CI;
    the bag opens with AnyReader and every message decodes; --thresholds applies the first
    session's policy to the second (the same hand)."""
    from grasplog.replay.config import ReplayConfig

    from grasplog.api import apply_policy, replay_sessions

    _, a = robot
    export_ros2([a], tmp_path / "bag")
    counts = all_messages_decode(tmp_path / "bag")
    assert counts["/grasp/outcome"] == GRASPS and counts["/camera/palm/image/compressed"] == GRASPS
    summary = import_ros2(tmp_path / "bag", load_map(tmp_path / "bag" / MAP_FILE), tmp_path / "b")
    assert summary.imported == GRASPS and not summary.problems
    da, db = read_session(a), read_session(tmp_path / "b")
    assert db.n_markers.tolist() == da.n_markers.tolist()
    assert np.abs(db.signature - da.signature).max() <= summary.bound
    given = {k: tuple(v) if isinstance(v, list) else v for k, v in replayed["config"].items()}
    rb = replay_sessions(tmp_path / "b", ReplayConfig(**given), out=tmp_path / "rb").result
    for row_a, row_b in zip(replayed["rows"], rb.rows, strict=True):
        lo, hi = (np.inf if x is None else x for x in row_a["tau_holdout_ci"])
        assert lo <= row_b.holdout.tau <= hi, (row_b.n, row_b.holdout.tau, lo, hi)
    applied = apply_policy(tmp_path / "b", a / "derived/replay", bootstrap=100)
    assert len(applied.reapplied.success) == GRASPS and applied.reapplied.evaluations


def test_a_simulated_session_round_trips_through_ros2(tiny_session, tmp_path):
    out = grasplog("export", str(tiny_session), "--format", "ros2", "-o", str(tmp_path / "bag"))
    assert out.returncode == 0 and "6 grasps as a ROS 2 bag" in out.stdout, out.stderr
    counts = all_messages_decode(tmp_path / "bag")
    assert counts["/grasp/outcome"] == 6
    assert set(counts) == {
        "/joint_states", "/grasp/phase", "/grasp/outcome", "/camera/palm/image/compressed",
        "/camera/palm/camera_info",
    }  # fmt: skip
    back = import_ros2(tmp_path / "bag", load_map(tmp_path / "bag" / MAP_FILE), tmp_path / "s")
    assert back.imported == 6 and not back.problems
    sim, imp = read_session(tiny_session, images=True), read_session(tmp_path / "s", images=True)
    assert imp.n_markers.tolist() == sim.n_markers.tolist()
    assert imp.channels == sim.channels and imp.grasp_duration == sim.grasp_duration
    # the encoder samples are on the grid: nothing to interpolate, the same numbers
    assert np.abs(imp.signature - sim.signature).max() <= back.bound
    assert np.array_equal(imp.signature, sim.signature)
    assert [r.image_jpeg for r in imp.records] == [r.image_jpeg for r in sim.records]


def test_bad_grasps_cost_one_line_each_and_the_rest_is_imported(tmp_path):
    faults = Faults(gap_in=2, unlabelled=4, swapped=3, lacking_joint=5)
    bag = write_robot_bag(tmp_path / "bag", 8, seed=2, faults=faults)
    (tmp_path / "map.toml").write_text(MAP)
    out = grasplog(
        "import",
        "ros2",
        str(bag.path),
        "--map",
        str(tmp_path / "map.toml"),
        "-o",
        str(tmp_path / "s"),
    )
    assert out.returncode == 3, out.stderr
    assert "Traceback" not in out.stderr
    notes = out.stderr.strip().splitlines()
    assert all(line.startswith("note: ") for line in notes), notes
    assert any("grasp 2" in n and "without joint samples" in n for n in notes)
    assert any("grasp 4" in n and "no outcome label" in n for n in notes)
    assert any("3 sample(s) stamped before an earlier one" in n for n in notes)
    assert any("5 message(s) without joint 'left_finger'" in n for n in notes)
    assert len(notes) == 4
    assert out.stdout.strip().startswith(f"{tmp_path / 's'}: 6 of 8 grasps imported")
    assert read_session(tmp_path / "s").n_markers.tolist() == [
        bag.held[i] for i in (0, 1, 3, 5, 6, 7)
    ]


def bag_error(tmp_path, text=MAP, faults=None, damage=None):
    bag = write_robot_bag(tmp_path / "bag", 2, faults=faults)
    if damage:
        damage(bag.path)
    with pytest.raises((RecordingError, ConfigError)) as e:
        import_ros2(bag.path, parse_map(text), tmp_path / "s")
    assert not (tmp_path / "s" / "session.json").exists()
    return str(e.value)


def test_whole_bag_problems_are_one_line_errors(tmp_path):
    assert "joint 'thumb' is in no message" in bag_error(
        tmp_path / "a", MAP.replace('"left_finger"', '"thumb"')
    )
    assert "std_msgs/msg/String, a message type grasplog cannot use" in bag_error(
        tmp_path / "b", MAP.replace('topic = "/robot/joint_states"', 'topic = "/gripper/phase"')
    )
    assert "no topic /nowhere" in bag_error(
        tmp_path / "c", MAP.replace('"/gripper/objects_held"', '"/nowhere"')
    )
    assert "still being written" in bag_error(tmp_path / "d", faults=Faults(no_metadata=True))


def test_a_truncated_bag_is_one_line(tmp_path):
    def truncate(path: Path) -> None:
        mcap = next(path.glob("*.mcap"))
        mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])

    bag = write_robot_bag(tmp_path / "bag", 4)
    truncate(bag.path)
    (tmp_path / "map.toml").write_text(MAP)
    out = grasplog(
        "import",
        "ros2",
        str(bag.path),
        "--map",
        str(tmp_path / "map.toml"),
        "-o",
        str(tmp_path / "s"),
    )
    assert "Traceback" not in out.stderr and out.returncode in (1, 3), out.stderr
    if out.returncode == 1:
        assert len(out.stderr.strip().splitlines()) == 1
    else:
        assert any("truncated" in line for line in out.stderr.splitlines())


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("motor =", "moter ="), r"\[joints\] has an unknown key 'moter'"),
        (("[outcome]", "[outcomes]"), r"unknown section \[outcomes\]"),
        (
            ("duration = 0.6", 'duration = "long"'),
            r"\[signature\] duration must be a positive number",
        ),
        (
            ('phase_topic = "/gripper/phase"', 'phase_topic = "/p"\ntrigger_topic = "/t"'),
            "exactly one of",
        ),
        (('fingers = ["left_finger", "right_finger"]', "fingers = []"), "fingers must be a list"),
        (("[grasps]", "[grasps\n"), "not valid TOML"),
    ],
)
def test_wrong_map_files_are_refused_naming_the_key(edit, match):
    with pytest.raises(ConfigError, match=match):
        parse_map(MAP.replace(*edit))


def test_a_wrong_map_is_one_line_naming_the_flag(tmp_path):
    (tmp_path / "map.toml").write_text(MAP.replace("motor =", "moter ="))
    out = grasplog(
        "import",
        "ros2",
        str(tmp_path),
        "--map",
        str(tmp_path / "map.toml"),
        "-o",
        str(tmp_path / "s"),
    )
    assert out.returncode == 1
    assert (
        out.stderr.strip()
        == "grasplog: error: --map [joints] has an unknown key 'moter'; it takes fingers, motor, topic"
    )


def test_import_help_stays_light():
    code = (
        "import sys\nfrom grasplog.cli import main\n"
        "for argv in (['import', '--help'], ['import', 'ros2', '--help']):\n"
        "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
        "print([m for m in ('rosbags', 'numpy', 'polars') if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_lerobot_dataset_of_an_imported_session(robot, tmp_path):
    """export --format lerobot: LeRobot's v3.0 layout, one episode per grasp, the frames
    the signature, the outcome and the replay's abort decision per episode."""
    import shutil

    import polars as pl
    import pyarrow.parquet as pq
    from grasplog.replay.config import ReplayConfig

    from grasplog.api import replay_sessions

    session = tmp_path / "s"
    shutil.copytree(robot[1], session, ignore=shutil.ignore_patterns("derived"))
    config = ReplayConfig(
        abort_points=(1, 2, 4), classifier="logistic", bootstrap=20, folds=3, workers=1,
        calibration="none",
    )  # fmt: skip
    n = replay_sessions(session, config).result.recommended
    assert n is not None
    out = grasplog("export", str(session), "--format", "lerobot", "-o", str(tmp_path / "ds"))
    assert out.returncode == 0, out.stderr
    ds = tmp_path / "ds"
    info = json.loads((ds / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 100
    assert info["total_episodes"] == GRASPS and info["total_frames"] == GRASPS * FRAMES
    assert info["features"]["observation.state"] == {
        "dtype": "float32", "shape": [3], "names": ["motor", "finger_0", "finger_1"],
    }  # fmt: skip
    frames = pl.read_parquet(ds / "data/chunk-000/file-000.parquet")
    episodes = pl.read_parquet(ds / "meta/episodes/chunk-000/file-000.parquet")
    assert frames["index"].to_list() == list(range(GRASPS * FRAMES))
    data = read_session(session)
    state = np.stack(frames["observation.state"].to_numpy())
    assert np.array_equal(state, data.signature.reshape(-1, 3).astype(np.float32))
    for row in episodes.iter_rows(named=True):
        part = frames[row["dataset_from_index"] : row["dataset_to_index"]]
        assert set(part["episode_index"].to_list()) == {row["episode_index"]}
    assert episodes["grasplog/n_markers"].to_list() == data.n_markers.tolist()
    probs = pl.read_parquet(session / "derived/replay/probabilities.parquet")
    fired = set(probs.filter((pl.col("n") == n) & pl.col("aborted"))["grasp_id"].to_list())
    assert episodes["grasplog/abort_n"].to_list() == [n] * GRASPS
    aborted = dict(zip(episodes["grasplog/grasp_id"], episodes["grasplog/aborted"], strict=True))
    assert {g for g, a in aborted.items() if a} == fired
    assert pq.read_schema(ds / "meta/tasks.parquet").pandas_metadata["index_columns"] == ["task"]
    again = grasplog("export", str(session), "--format", "lerobot", "-o", str(ds))
    assert again.returncode == 1 and "exists already" in again.stderr


def test_the_readme_map_is_a_complete_map():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    text = readme.split("## Your own robot's data", 1)[1].split("```toml", 1)[1].split("```")[0]
    parsed = parse_map(text)
    assert parsed.joints == ("motor", "left", "right") and parsed.outcome_topic


def test_sqlite3_storage_trigger_windows_and_csv_labels(tmp_path):
    """The other storage and the other window and label sources give the same grasps."""
    bag = write_robot_bag(tmp_path / "bag", 3, seed=4, storage="sqlite3")
    trigger = MAP.replace(
        'phase_topic = "/gripper/phase"\nstart = "grasp_start"\nend = "grasp_end"',
        'trigger_topic = "/gripper/go"',
    )
    a = import_ros2(bag.path, parse_map(trigger), tmp_path / "a")
    assert a.imported == 3 and not a.problems
    assert json.loads((tmp_path / "a/session.json").read_text())["source"]["storage"] == "sqlite3"
    starts = [grasp_start_ns(i) * 1e-9 for i in range(3)]
    (tmp_path / "windows.csv").write_text(
        "start,end\n" + "".join(f"{s:.9f},{s + GRASP_LENGTH:.9f}\n" for s in starts)
    )
    (tmp_path / "labels.csv").write_text(
        "grasp_id,objects\n" + "".join(f"{i},{h}\n" for i, h in enumerate(bag.held))
    )
    csv_map = trigger.replace('trigger_topic = "/gripper/go"', 'csv = "windows.csv"')
    csv_map = csv_map.replace('topic = "/gripper/objects_held"', 'csv = "labels.csv"')
    (tmp_path / "csv.toml").write_text(csv_map)
    b = import_ros2(bag.path, load_map(tmp_path / "csv.toml"), tmp_path / "b")
    assert b.imported == 3 and not b.problems
    da, db = read_session(tmp_path / "a"), read_session(tmp_path / "b")
    assert da.n_markers.tolist() == db.n_markers.tolist() == bag.held
    # trigger times are stamped on receipt (1 ms late), the CSV's are the true starts
    assert np.abs(da.signature - db.signature).max() < 0.01
