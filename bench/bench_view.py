"""Seconds and megabytes to write the Rerun recording of a session (prints; asserts nothing).

For each grasp count (the first N grasps of the session) the recording is written to a
temporary .rrd with :func:`grasplog.analytics.view.session.log_session`, once with the vision steps
computed on the fly (when ``analytics.vision.pipeline`` is importable) and once without, and the
file is read back with ``rerun.chunk.RrdReader`` to say where the bytes go.

    .venv/bin/python bench/bench_view.py --session sessions/s1000 --grasps 200 1000
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import rerun as rr
from grasplog.analytics.view.session import APP_ID, log_session
from grasplog.analytics.view.vision_steps import load_vision_pipeline
from grasplog.schemas.recording.layout import grasp_files
from rerun.chunk import RrdReader

GROUPS = {  # entity path prefix -> what it is, for the size breakdown
    "/grasps/camera/frame": "frames (recorded JPEG)",
    "/grasps/camera/vision": "vision steps (JPEG)",
    "/grasps/signature": "signature series",
    "/grasps/probability": "p(t) series",
    "/world": "3D hand and markers",
}


def write(session: Path, grasps: list[int], out: Path, vision_steps: bool) -> tuple[float, int]:
    """Seconds to log ``grasps`` into ``out`` (file closed), and the file's size in bytes."""
    rec = rr.RecordingStream(APP_ID)
    rec.save(str(out))
    started = time.perf_counter()
    log_session(session, grasps, recording=rec, vision_steps=vision_steps)
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - started, out.stat().st_size


def breakdown(path: Path) -> dict[str, float]:
    """Share of the recording's (uncompressed) bytes per group of entities."""
    sizes: dict[str, int] = defaultdict(int)
    for chunk in RrdReader(path).stream().to_chunks():
        group = next((g for p, g in GROUPS.items() if chunk.entity_path.startswith(p)), "other")
        sizes[group] += chunk.to_record_batch().nbytes
    total = sum(sizes.values()) or 1
    return {g: sizes[g] / total for g in sorted(sizes, key=lambda g: -sizes[g])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", type=Path, required=True, help="a recorded session directory")
    ap.add_argument("--grasps", type=int, nargs="+", default=[200, 1000])
    ap.add_argument("--no-vision", action="store_true", help="only the run without vision steps")
    args = ap.parse_args()

    ids = sorted(int(p.stem.split("_")[1]) for p in grasp_files(args.session))
    pipeline, why = load_vision_pipeline()
    modes = [False] if (args.no_vision or pipeline is None) else [True, False]
    if pipeline is None:
        print(f"(vision steps skipped: {why})")
    print(f"session {args.session} ({len(ids)} grasp files)")
    print(
        f"{'grasps':>7} {'vision steps':>12} {'seconds':>8} {'MB':>7} {'ms/grasp':>9} {'kB/grasp':>9}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.grasps:
            chosen = ids[:n]
            for steps in modes:
                out = Path(tmp) / f"view_{n}_{int(steps)}.rrd"
                seconds, size = write(args.session, chosen, out, steps)
                k = len(chosen)
                print(
                    f"{k:>7} {'yes' if steps else 'no':>12} {seconds:>8.1f} {size / 1e6:>7.1f} "
                    f"{1000 * seconds / k:>9.1f} {size / 1e3 / k:>9.1f}"
                )
                shares = ", ".join(f"{g} {100 * s:.0f}%" for g, s in breakdown(out).items())
                print(f"{'':>7}   bytes: {shares}")
                out.unlink()


if __name__ == "__main__":
    main()
