"""Frames per second of the vision system (Sec. VI-B), whole pipeline and each step.

    .venv/bin/python bench/bench_vision.py SESSION [--frames 100] [--repeat 3]

Decodes the first --frames recorded palm images of SESSION once (decoding is timed
apart), then times each step of :mod:`grasplog.analytics.vision.pipeline` and the whole
:func:`~grasplog.analytics.vision.pipeline.run_pipeline` (which also draws the step images) in one
process, best of --repeat passes.  Prints only.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from grasplog.analytics.vision.params import STEP_TIMING_KEYS, VisionParams
from grasplog.analytics.vision.pipeline import run_pipeline
from grasplog.analytics.vision.truth import frames_of
from grasplog.schemas.recording.layout import grasp_files
from grasplog.schemas.recording.reader import read_grasp


def load(session: Path, n: int):
    grasps = []
    t_read = t_decode = 0.0
    for path in grasp_files(session)[:n]:
        t0 = time.perf_counter()
        rec = read_grasp(path, images=True)
        t1 = time.perf_counter()
        frame, cal = frames_of(rec)
        t_decode += time.perf_counter() - t1
        t_read += t1 - t0
        grasps.append((frame, cal, rec.camera_k, rec.camera_pose, rec.palm_pose, rec.n_markers))
    return grasps, t_read, t_decode


def time_steps(grasps, p: VisionParams) -> dict[str, float]:
    """Seconds per step, summed over the frames (``run_pipeline``'s own step timings)."""
    t = dict.fromkeys(STEP_TIMING_KEYS, 0.0)
    for frame, cal, k, cam, palm, _ in grasps:
        run_pipeline(frame, cal, k, cam, palm, p, timings=t)
    return t


def time_pipeline(grasps) -> float:
    t0 = time.perf_counter()
    for frame, cal, k, cam, palm, _ in grasps:
        run_pipeline(frame, cal, k, cam, palm)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("session", type=Path)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    grasps, t_read, t_decode = load(args.session, args.frames)
    n = len(grasps)
    if n == 0:
        raise SystemExit(f"{args.session}: no grasp files")
    counts = np.array([g[5] for g in grasps])
    h, w = grasps[0][0].shape[:2]
    print(
        f"{n} frames {w}x{h} from {args.session} (markers held: 0: {np.sum(counts == 0)}, "
        f"1: {np.sum(counts == 1)}, 2+: {np.sum(counts >= 2)})"
    )
    print(
        f"  read MCAP {1e3 * t_read / n:.1f} ms/grasp, decode 2 JPEGs {1e3 * t_decode / n:.1f} ms"
    )
    p = VisionParams()
    best = min(time_pipeline(grasps) for _ in range(args.repeat))
    steps = [time_steps(grasps, p) for _ in range(args.repeat)]
    print(
        f"full pipeline: {n / best:.1f} frames/s ({1e3 * best / n:.1f} ms/frame, best of {args.repeat})"
    )
    for key in steps[0]:
        s = min(st[key] for st in steps)
        print(f"  step {key:<14} {1e3 * s / n:6.2f} ms/frame  ({n / s:8.1f} frames/s)")
    total = sum(min(st[k] for st in steps) for k in steps[0])
    print(
        f"  steps alone (no drawing) {1e3 * total / n:.1f} ms/frame; drawing and mapping the rest"
    )
    for name, pick in (("0", counts == 0), ("1", counts == 1), ("2+", counts >= 2)):
        sub = [g for g, keep in zip(grasps, pick, strict=True) if keep]
        if sub:
            best = min(time_pipeline(sub) for _ in range(args.repeat))
            print(f"  frames holding {name:<2} markers: {len(sub) / best:6.1f} frames/s")


if __name__ == "__main__":
    main()
