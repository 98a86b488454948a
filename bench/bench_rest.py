"""How still the pile is when a grasp starts: marker speeds from the recorded poses
(prints; asserts nothing).

    .venv/bin/python -P bench/bench_rest.py sessions/s7 [sessions/s11 ...] [--window 0.1]

For every grasp, every marker's speed over the first ``--window`` seconds of the grasp
(the hand is still far above the bin then): the distance its position moves between the
first ``/bin/markers`` message and the first one at least ``--window`` later, divided by
their time apart (``grasplog.schemas.recording.reader.marker_poses``, 10 Hz).  Printed per
session: the median, the 90th percentile and the largest marker speed in mm/s, and the
share of markers above 0.05 and 0.5 mm/s -- the targets of a pile at rest (issue 22:
median below 0.05 mm/s, 90th percentile below 0.5 mm/s).  The second block does the same
over the whole grasp for the markers lying in the pile (centre below ``--pile-top``) and
far from the wrist in the bin's plane (``--far``): the pile's creep while the hand works
elsewhere.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from grasplog.schemas.recording.layout import grasp_files, load_session
from grasplog.schemas.recording.reader import (
    POSE_TOPICS,
    marker_poses,
    read_grasp,
    wrist_poses,
)

MM = 1000.0


def start_speeds(t: np.ndarray, poses: np.ndarray, window: float) -> np.ndarray:
    """(K,) marker speeds (m/s) between the first message and the first ``window`` later."""
    later = np.flatnonzero(t >= t[0] + window - 1e-9)
    if later.size == 0:
        return np.zeros(0)
    j = later[0]
    return np.linalg.norm(poses[j, :, :3] - poses[0, :, :3], axis=1) / (t[j] - t[0])


def far_speeds(
    t: np.ndarray, poses: np.ndarray, wt: np.ndarray, wrist: np.ndarray, far: float, top: float
) -> np.ndarray:
    """Speeds (m/s) between consecutive messages of the markers in the pile -- centre
    below ``top`` (m, world z) -- and farther than ``far`` (m, in the bin's plane) from the
    wrist, at both ends of the step (held, falling and presented markers are left out)."""
    if len(t) < 2 or len(wt) == 0:
        return np.zeros(0)
    hand = np.stack([np.interp(t, wt, wrist[:, k]) for k in (0, 1)], axis=1)  # (N, 2)
    gap = np.linalg.norm(poses[:, :, :2] - hand[:, None, :], axis=2)  # (N, K)
    inside = (gap > far) & (poses[:, :, 2] < top)
    keep = inside[1:] & inside[:-1]
    v = np.linalg.norm(np.diff(poses[:, :, :3], axis=0), axis=2) / np.diff(t)[:, None]
    return v[keep]


def summary(v: np.ndarray) -> str:
    if v.size == 0:
        return "no markers"
    mm = v * MM
    return (
        f"median {np.median(mm):.3f}, p90 {np.percentile(mm, 90):.3f}, max {mm.max():.2f} mm/s; "
        f"above 0.05 mm/s {100 * (mm > 0.05).mean():.1f}%, above 0.5 mm/s "
        f"{100 * (mm > 0.5).mean():.1f}% ({v.size} marker samples)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("sessions", nargs="+", type=Path, help="session directories")
    ap.add_argument("--window", type=float, default=0.1, help="seconds from the grasp's start")
    ap.add_argument(
        "--far",
        type=float,
        default=0.08,
        help="metres from the wrist in the bin's plane (block two)",
    )
    ap.add_argument("--pile-top", type=float, default=0.08, help="world z (m) of the pile's top")
    ap.add_argument("--grasps", type=int, default=0, help="the first K grasps (0 = all)")
    a = ap.parse_args()
    if a.window <= 0 or a.far < 0:
        ap.error("--window must be above 0 and --far at least 0")
    for session in a.sessions:
        if not (session / "session.json").exists():
            sys.exit(f"bench_rest: {session} is not a session (no session.json)")
        meta = load_session(session)
        files = grasp_files(session)
        if a.grasps > 0:
            files = files[: a.grasps]
        t0 = time.perf_counter()
        start, far = [], []
        for path in files:
            rec = read_grasp(path, images=False, keep=POSE_TOPICS)
            t, poses = marker_poses(rec)
            if len(t) < 2:
                continue
            start.append(start_speeds(t, poses, a.window))
            wt, wrist = wrist_poses(rec)
            far.append(far_speeds(t, poses, wt, wrist, a.far, a.pile_top))
        print(
            f"{session}: {len(files)} grasps, seed {meta.get('seed')}, scene version "
            f"{meta.get('scene_version')}, MuJoCo {meta.get('versions', {}).get('mujoco')}, "
            f"read in {time.perf_counter() - t0:.1f} s"
        )
        print(f"  first {a.window:g} s of each grasp: {summary(np.concatenate(start))}")
        print(
            f"  whole grasp, pile markers over {a.far:g} m from the wrist: "
            f"{summary(np.concatenate(far))}"
        )


if __name__ == "__main__":
    main()
