"""Two MuJoCo engines side by side on the same seeds (prints; asserts nothing).

Moving the lock's engine is a physics change; this is the measurement behind it. For each
engine it builds an environment of its own from the lock (``.engines/mujoco-<version>``:
every package at the lock's version, MuJoCo at the one asked for, this checkout
installed editable, so the code is the same), and in it

1. records the same session (``--grasps`` grasps of ``--seed``, ``--workers`` processes)
   and times it: grasps/s;
2. runs the vision system on it (Sec. VI-B accuracy, {0, 1, 2+} and {2, 3, 4+});
3. runs the same perturbed task trials (post-grasp paper, Sec. II-B: ``p = x + eps``,
   eps uniform with the default half-widths) for every task, ``--trials`` each.

Then it prints, side by side: grasps/s and their ratio, f with its 95% Wilson interval,
the histogram of markers held, the vision accuracies, the perturbed-trial success per
task, and the share of grasps (and of trials) whose outcome changed between the engines.
The two recordings run one after the other: keep the machine otherwise quiet.

    .venv/bin/python bench/bench_engine.py 4.0.1 4.2.0 --grasps 400 --seed 7 --trials 400

Needs the package index the first time an engine's environment is built (uv).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
UV = ROOT / ".tools" / "bin" / "uv"
ENGINE_PACKAGES = ("mujoco", "mujoco-core", "mujoco-studio", "mujoco-studio-wasm")


# -- the environments ---------------------------------------------------------------------
def engine_env(version: str) -> Path:
    """The python of an environment holding the lock with MuJoCo ``version`` (built once)."""
    env = ROOT / ".engines" / f"mujoco-{version}"
    python = env / "bin" / "python"
    if python.exists() and _version_in(python) == version:
        return python
    if not UV.exists():
        sys.exit("bench_engine: run scripts/setup.sh first (it installs uv into .tools/)")
    print(f"building {env} ...", flush=True)
    lock = subprocess.run(
        [str(UV), "export", "--frozen", "--no-hashes", "--no-emit-project", "--extra", "dev", "-q"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    keep = [
        line
        for line in lock.splitlines()
        if line.strip()
        and not line.startswith(("#", " "))
        and line.split("==")[0] not in ENGINE_PACKAGES
    ]
    reqs = env.parent / f"mujoco-{version}.txt"
    env.parent.mkdir(parents=True, exist_ok=True)
    reqs.write_text("\n".join([*keep, f"mujoco=={version}"]) + "\n")
    build = env.parent / "build-constraints.txt"
    build.write_text("setuptools==84.2.1\n")
    # --no-config: the project's [tool.uv] pins the lock's own engine, not this one
    run = {"check": True, "env": {**os.environ, "UV_PYTHON_DOWNLOADS": "never"}}
    subprocess.run(
        [str(UV), "venv", "-q", "--no-config", str(env), "--python", sys.executable], **run
    )
    pip = [str(UV), "pip", "install", "-q", "--no-config", "--python", str(python)]
    subprocess.run([*pip, "-r", str(reqs)], **run)
    subprocess.run([*pip, "--no-deps", "--build-constraint", str(build), "-e", str(ROOT)], **run)
    return python


def _version_in(python: Path) -> str:
    out = subprocess.run(
        [str(python), "-c", "import mujoco; print(mujoco.__version__)"],
        capture_output=True, text=True,
    )  # fmt: skip
    return out.stdout.strip()


# -- in one environment ---------------------------------------------------------------------
def worker(out: Path, grasps: int, seed: int, trials: int, workers: int) -> None:
    """Record, run vision and the trials under this environment's engine; write result.json."""
    import mujoco
    import numpy as np
    from grasplog.analytics.postgrasp.config import DEFAULT_EPS
    from grasplog.analytics.postgrasp.trials import TrialRunner, run_task_trials
    from grasplog.recorder.config import TASKS, RecordConfig
    from grasplog.recorder.session import record_session

    session = out / "session"
    t0 = time.perf_counter()
    record_session(RecordConfig(out=session, grasps=grasps, seed=seed, workers=workers))
    seconds = time.perf_counter() - t0
    t0 = time.perf_counter()
    vision = subprocess.run(
        [str(Path(sys.executable).parent / "grasplog"), "vision", str(session), "-q", "-j", str(workers)],
        capture_output=True, text=True,
    )  # fmt: skip
    if vision.returncode != 0:
        sys.exit(f"vision failed: {vision.stderr.strip()}")
    vision_seconds = time.perf_counter() - t0
    report = json.loads((session / "derived" / "vision" / "report.json").read_text())
    # the trials' in-hand states: the same on both engines (a fixed draw, not this session)
    rng = np.random.default_rng([seed, 0x5A7E])
    states = np.column_stack(
        [rng.uniform(-0.01, 0.01, 500), rng.uniform(-0.01, 0.01, 500), rng.uniform(0, np.pi, 500)]
    )
    runner = TrialRunner(workers=workers)
    tasks = {}
    t0 = time.perf_counter()
    for task in TASKS:
        result = run_task_trials(task, states, seed, trials, DEFAULT_EPS, runner)
        tasks[task] = [bool(s) for s in result.outcomes]
    trial_seconds = time.perf_counter() - t0
    result = {
        "mujoco": mujoco.__version__,
        "record_seconds": seconds,
        "vision_seconds": vision_seconds,
        "trial_seconds": trial_seconds,
        "vision_012": report["accuracy_012"]["value"],
        "vision_234": report["accuracy_234"]["value"],
        "trials": tasks,
    }
    (out / "result.json").write_text(json.dumps(result))


# -- the comparison ---------------------------------------------------------------------------
def _held(session: Path) -> dict[int, int]:
    from grasplog.schemas.recording.reader import read_session

    data = read_session(session)
    return {int(g): int(n) for g, n in zip(data.grasp_ids, data.n_markers, strict=True)}


def _wilson(k: int, n: int) -> tuple[float, float]:
    from grasplog.analytics.stats import wilson_interval

    return wilson_interval(k, n)


def compare(old: Path, new: Path, versions: tuple[str, str]) -> None:
    res = [json.loads((d / "result.json").read_text()) for d in (old, new)]
    held = [_held(d / "session") for d in (old, new)]
    common = sorted(set(held[0]) & set(held[1]))
    n = len(common)
    rows = []
    rate = [len(h) / r["record_seconds"] for h, r in zip(held, res, strict=True)]
    rows.append(("grasps/s (record)", *(f"{x:.2f}" for x in rate), f"{rate[1] / rate[0]:.2f}x"))
    for i, h in enumerate(held):
        k = sum(v == 1 for v in h.values())
        lo, hi = _wilson(k, len(h))
        res[i]["f"] = f"{k / len(h):.3f} [{lo:.3f}, {hi:.3f}]"
        res[i]["hist"] = "/".join(
            str(sum(c(v) for v in h.values()))
            for c in (lambda v: v == 0, lambda v: v == 1, lambda v: v == 2, lambda v: v >= 3)
        )
    rows.append(("f [95% CI]", res[0]["f"], res[1]["f"], ""))
    rows.append(("held 0/1/2/3+", res[0]["hist"], res[1]["hist"], ""))
    same = sum(held[0][g] == held[1][g] for g in common)
    rows.append(("grasps holding the same count", "", "", f"{same / n:.1%} of {n}"))
    rows.append(("vision {0,1,2+}", *(f"{r['vision_012']:.2%}" for r in res), ""))
    rows.append(("vision {2,3,4+}", *(f"{r['vision_234']:.2%}" for r in res), ""))
    for task in res[0]["trials"]:
        a, b = (r["trials"][task] for r in res)
        cells = []
        for s in (a, b):
            lo, hi = _wilson(sum(s), len(s))
            cells.append(f"{sum(s) / len(s):.3f} [{lo:.2f}, {hi:.2f}]")
        changed = sum(x != y for x, y in zip(a, b, strict=True)) / len(a)
        rows.append((f"{task} trials success", *cells, f"{changed:.1%} changed"))
    head = ("", f"MuJoCo {versions[0]}", f"MuJoCo {versions[1]}", "")
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(4)]
    for r in [head, *rows]:
        print("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", nargs="?", help="MuJoCo version, e.g. 4.0.1")
    ap.add_argument("new", nargs="?", help="MuJoCo version, e.g. 4.2.0")
    ap.add_argument("--grasps", type=int, default=400)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--trials", type=int, default=400, help="perturbed trials per task")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, default=ROOT / "sessions" / "bench_engine")
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        worker(args.worker, args.grasps, args.seed, args.trials, args.workers)
        return
    if not (args.old and args.new):
        ap.error("give two MuJoCo versions, e.g. 4.0.1 4.2.0")
    pythons = [engine_env(v) for v in (args.old, args.new)]
    dirs = []
    for version, python in zip((args.old, args.new), pythons, strict=True):
        d = args.out / f"s{args.seed}_n{args.grasps}_mujoco-{version}"
        if not (d / "result.json").exists():
            if d.exists():
                sys.exit(f"bench_engine: {d} holds an unfinished run; remove it")
            d.mkdir(parents=True)
            print(
                f"MuJoCo {version}: recording {args.grasps} grasps, vision, trials ...", flush=True
            )
            subprocess.run(
                [str(python), __file__, "--worker", str(d), "--grasps", str(args.grasps),
                 "--seed", str(args.seed), "--trials", str(args.trials),
                 "--workers", str(args.workers)],
                check=True, env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
            )  # fmt: skip
        dirs.append(d)
    print(
        f"\n{args.grasps} grasps of seed {args.seed} on {args.workers} workers, "
        f"{args.trials} perturbed trials per task (cores: {os.cpu_count()})\n"
    )
    compare(dirs[0], dirs[1], (args.old, args.new))


if __name__ == "__main__":
    main()
