"""ROS 2 bags in and out, LeRobot out: seconds per 1000 grasps (prints).

1. a ROS 2 bag of ``--grasps`` grasps of a two-finger gripper is written with rosbags'
   own writer (``tests/robot_bags.py``: 250 Hz, jittered stamps, extra joints; seeded);
2. ``grasplog import ros2`` of that bag (the library call), timed;
3. the imported session exported again as a ROS 2 bag and as a LeRobot dataset, timed;
   with ``--session`` (a recorded, simulated session) that one too, side by side;
4. with ``--lerobot-python`` (the interpreter of a separate environment that has
   ``lerobot``: torch is never part of grasplog's lock), the LeRobot dataset is loaded
   with LeRobot's own ``LeRobotDataset`` and a few frames are read.

    .venv/bin/python bench/bench_interop.py --grasps 1000 --work /tmp/interop
    .venv/bin/python bench/bench_interop.py --session sessions/s7 --lerobot-python /tmp/lr/bin/python
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

from grasplog.analytics.interop.bagmap import parse_map
from grasplog.analytics.interop.lerobot import export_lerobot
from grasplog.analytics.interop.ros2_export import export_ros2
from grasplog.analytics.interop.ros2_import import import_ros2

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from robot_bags import MAP, write_robot_bag  # noqa: E402

LOAD = """
import sys, time
from lerobot.datasets.lerobot_dataset import LeRobotDataset
t = time.perf_counter()
ds = LeRobotDataset("local/grasplog", root=sys.argv[1])
item = ds[0], ds[len(ds) - 1]
print(f"LeRobotDataset: {ds.num_episodes} episodes, {len(ds)} frames, fps {ds.fps}, "
      f"state {tuple(item[0]['observation.state'].shape)}, loaded in {time.perf_counter() - t:.1f} s")
"""


def timed(what: str, grasps: int, fn):
    t, cpu = time.perf_counter(), time.process_time()
    result = fn()
    s, c = time.perf_counter() - t, time.process_time() - cpu
    print(
        f"{what:<44} {s:8.1f} s for {grasps} grasps = {s / grasps * 1000:8.1f} s per 1000 "
        f"(CPU of this process {c / grasps * 1000:7.1f} s per 1000)"
    )
    return result


def exports(session: Path, work: Path, name: str, grasps: int) -> Path:
    timed(f"export ros2 ({name})", grasps, lambda: export_ros2([session], work / f"{name}_bag"))
    dataset = work / f"{name}.lerobot"
    timed(f"export lerobot ({name})", grasps, lambda: export_lerobot([session], dataset))
    return dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=1000, help="grasps in the written bag")
    ap.add_argument("--seed", type=int, default=0, help="seed of the written bag")
    ap.add_argument("--work", type=Path, default=Path("/tmp/grasplog-bench-interop"))
    ap.add_argument("--session", type=Path, help="also export this recorded session")
    ap.add_argument("--lerobot-python", help="python of an environment with lerobot")
    ap.add_argument("--bag", type=Path, help="a bag this bench wrote before (same --grasps)")
    args = ap.parse_args()
    shutil.rmtree(args.work, ignore_errors=True)
    args.work.mkdir(parents=True)
    print(f"seed {args.seed}, {args.grasps} grasps, work directory {args.work}")
    # (not "robot.bag": rosbags takes a path ending in .bag for a ROS 1 bag)
    if args.bag:
        bag_path = args.bag
    else:
        bag_path = timed(
            "write the bag (rosbags writer, not timed below)",
            args.grasps,
            lambda: write_robot_bag(args.work / "robot_bag", args.grasps, seed=args.seed),
        ).path
    size = sum(p.stat().st_size for p in bag_path.iterdir()) / 1e6
    print(f"bag: {size:.1f} MB, 250 Hz joint states")
    summary = timed(
        "import ros2 (bag -> session)",
        args.grasps,
        lambda: import_ros2(bag_path, parse_map(MAP), args.work / "imported"),
    )
    print(f"imported {summary.imported} of {summary.windows}, {len(summary.problems)} problems")
    datasets = [exports(args.work / "imported", args.work, "imported", summary.imported)]
    if args.session:
        from grasplog.schemas.recording.layout import grasp_files

        n = len(grasp_files(args.session))
        datasets.append(exports(args.session, args.work, "simulated", n))
    if args.lerobot_python:
        for dataset in datasets:
            out = subprocess.run(
                [args.lerobot_python, "-c", LOAD, str(dataset)], capture_output=True, text=True
            )
            print(out.stdout.strip() or f"LeRobotDataset failed: {out.stderr.strip()[-600:]}")


if __name__ == "__main__":
    main()
