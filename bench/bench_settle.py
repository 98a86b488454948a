"""How still a settled bin is under MuJoCo's contact settings, side by side on the same
dropped bins (prints; asserts nothing).

    .venv/bin/python -P bench/bench_settle.py [--settle 1.5,4,8] [--bins 16] [--seed 7]

For each contact setting and settle time, the bins are settled by the recorder's own
``settle_bin_pool`` (the same seed-derived drops for every row; the pool keeps positions
only, velocities zeroed, as every grasp starts), then each is restarted from rest with
the hand parked and simulated for ``--window`` seconds, as the first moments of a grasp.
Printed: the markers' speeds over that window (median, 90th percentile, mm/s; issue 22's
targets for a pile at rest are 0.05 and 0.5), the share of steps whose solver ran to its
iteration cap, the deepest contact penetration, the share of degrees of freedom awake at
the end (rows with ``+sleep`` enable MuJoCo's sleeping islands), and the wall seconds
per simulated second while settling.

The settings (``--settings``): ``scene`` (the scene's own: pyramidal cones, impratio 1),
``elliptic`` (elliptic cones, impratio 10, as MuJoCo's modelling guide advises against
slip), ``noslip`` (the scene's plus 10 noslip iterations), ``elliptic+noslip``, and any
of them with ``+sleep``; ``v5`` is scene version 5 as the recorder settles it (at least
``--settle`` seconds, then until at rest, recorder/physics.py), restarted awake from
rest: how the pile creeps once the hand has woken it (a grasp of version 5 starts with
it asleep, still).  Exploration for the resting pile (issue 22).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import mujoco
import numpy as np
from grasplog.recorder.config import SceneParams
from grasplog.recorder.scene import ModelIndex, build_model, park_hand, settle_bin_pool

SETTINGS = ("scene", "elliptic", "noslip", "elliptic+noslip", "v5")
MM = 1000.0


def configure(model: mujoco.MjModel, setting: str) -> None:
    """Apply one named contact setting to ``model``'s options."""
    parts = setting.split("+")
    if "elliptic" in parts:
        model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        model.opt.impratio = 10.0
    if "noslip" in parts:
        model.opt.noslip_iterations = 10
    if "sleep" in parts:
        model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP


def from_rest(model, pool: np.ndarray, window: float) -> dict[str, float]:
    """Restart every pooled bin from rest, simulate ``window`` s; speeds and solver facts."""
    index = ModelIndex.of(model)
    data = mujoco.MjData(model)
    steps = int(round(window / model.opt.timestep))
    speeds, capped, deepest, awake = [], 0, 0.0, []
    for qpos in pool:
        mujoco.mj_resetData(model, data)
        data.qpos[:] = qpos
        park_hand(model, data, index)
        mujoco.mj_forward(model, data)
        start = data.qpos[index.marker_qpos[:, :3]].copy()
        for _ in range(steps):
            mujoco.mj_step(model, data)
            capped += int(data.solver_niter[0] >= model.opt.iterations)
            if data.ncon:
                deepest = min(deepest, float(data.contact.dist[: data.ncon].min()))
        moved = data.qpos[index.marker_qpos[:, :3]] - start
        speeds.append(np.linalg.norm(moved, axis=1) / (steps * model.opt.timestep))
        awake.append(data.nv_awake / model.nv)
    v = np.concatenate(speeds) * MM
    return {
        "median": float(np.median(v)),
        "p90": float(np.percentile(v, 90)),
        "capped": capped / (steps * len(pool)),
        "deepest": -deepest * MM,
        "awake": float(np.mean(awake)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--settings", default="scene,elliptic,elliptic+sleep,noslip")
    ap.add_argument("--settle", default="1.5,4,8", help="settle times, seconds (comma-separated)")
    ap.add_argument("--bins", type=int, default=16, help="bins settled per row")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--window", type=float, default=0.1, help="seconds simulated from rest")
    a = ap.parse_args()
    settings = [s.strip() for s in a.settings.split(",")]
    for s in settings:
        if s.removesuffix("+sleep") not in SETTINGS:
            ap.error(f"unknown setting {s!r}; choose from {', '.join(SETTINGS)}, each with +sleep")
    settle_times = [float(t) for t in a.settle.split(",")]
    if a.bins < 1 or a.window <= 0 or min(settle_times) <= 0:
        ap.error("--bins must be at least 1, --window and --settle above 0")
    base = SceneParams()
    print(
        f"MuJoCo {mujoco.__version__}, {base.n_markers} markers, {a.bins} bins of seed "
        f"{a.seed}, {a.window:g} s from rest with the hand parked; speeds in mm/s"
    )
    print(
        f"{'setting':<22} {'settle':>6} {'median':>8} {'p90':>8} {'at cap':>7} "
        f"{'deepest':>8} {'awake':>6} {'s/sim s':>8}"
    )
    for setting in settings:
        for settle in settle_times:
            params = dataclasses.replace(base, settle_time=settle, bin_pool=a.bins)
            version = 5 if setting.startswith("v5") else 4
            model = build_model(params, version)
            configure(model, setting)
            t0 = time.perf_counter()
            pool = settle_bin_pool(params, a.seed, model, version)
            cost = (time.perf_counter() - t0) / (settle * a.bins)
            r = from_rest(model, pool, a.window)
            print(
                f"{setting:<22} {settle:>5g}s {r['median']:>8.3f} {r['p90']:>8.3f} "
                f"{100 * r['capped']:>6.1f}% {r['deepest']:>6.2f}mm {r['awake']:>6.2f} "
                f"{cost:>8.3f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
