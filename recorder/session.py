"""Record a session of grasps: many worker processes, crash-safe, resumable.

A session directory holds::

    session.json        what was asked for: seed, grasp count, scene, versions, session id
    bin_pool.npz        the settled bins every grasp starts from (derived from the seed)
    grasps/             one complete MCAP file per grasp, grasp_000000.mcap ...
    grasps/.partial/    files being written; moved into grasps/ only when complete

Grasp ``i`` depends only on (seed, i, scene), so the files are identical whatever the
number of workers, and ``--resume`` just records the grasps whose file is missing.
"""

from __future__ import annotations

import hashlib
import os
import platform
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from recorder.pool import Backend, LocalBackend, WorkerJob
from recorder.scene import SCENE_VERSION, SceneParams, settle_bin_pool
from schemas import SCHEMA_VERSION
from schemas.ground.errors import ConfigError, SessionError
from schemas.ground.files import atomic_json, atomic_write
from schemas.ground.geometry import HAND_XML, SCENE_XML
from schemas.ground.progress import Progress
from schemas.recording.layout import (
    BIN_POOL_FILE,
    SESSION_FILE,
    clear_partials,
    create_session_dir,
    grasp_path,
    load_session,
    pending_grasps,
)


def package_versions() -> dict[str, str]:
    """Versions that determine the outcomes (packages and the MJCF assets), in every file."""
    from importlib.metadata import PackageNotFoundError, version

    digest = hashlib.sha256(HAND_XML.read_bytes() + SCENE_XML.read_bytes()).hexdigest()
    out = {"python": platform.python_version(), "mjcf_assets_sha256": digest[:16]}
    for name in ("grasplog", "mujoco", "numpy", "mcap", "protobuf", "opencv-python-headless"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "unknown"
    return out


@dataclass(frozen=True)
class RecordConfig:
    """What ``grasplog record`` was asked to do."""

    out: Path  # session directory
    grasps: int = 200  # number of grasps in the session
    seed: int = 0  # session seed; grasp i is a function of (seed, i) only
    workers: int = 0  # worker processes; 0 means one per core
    scene: SceneParams = SceneParams()

    def __post_init__(self) -> None:
        if self.grasps < 1:
            raise ConfigError("grasps", f"must be at least 1 (got {self.grasps})")
        if self.workers < 0:
            raise ConfigError("workers", f"must be 0 (all cores) or more (got {self.workers})")
        if self.seed < 0:
            raise ConfigError("seed", f"must be a non-negative integer (got {self.seed})")

    @property
    def n_workers(self) -> int:
        return self.workers or os.cpu_count() or 1


def new_session(cfg: RecordConfig) -> dict:
    return {
        "session_id": uuid.uuid4().hex[:16],
        "seed": cfg.seed,
        "grasps": cfg.grasps,
        "scene": cfg.scene.to_dict(),
        "schema_version": SCHEMA_VERSION,
        "scene_version": SCENE_VERSION,
        "versions": package_versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def prepare_session(cfg: RecordConfig, resume: bool) -> dict:
    """Create the session directory (or check the existing one when resuming)."""
    out = Path(cfg.out)
    existing = out / SESSION_FILE
    if resume:
        if not existing.exists():
            raise SessionError(f"{out}: nothing to resume (no {SESSION_FILE})")
        session = load_session(out)
        if session["seed"] != cfg.seed or session["scene"] != cfg.scene.to_dict():
            raise SessionError(
                f"{out} was recorded with seed {session['seed']} and its own scene; "
                "--resume continues it as it was, so leave out --seed and scene options"
            )
        if cfg.grasps > session["grasps"]:
            session["grasps"] = cfg.grasps  # resuming may extend a session
            atomic_json(existing, session)
        return session
    create_session_dir(out)
    session = new_session(cfg)
    atomic_json(existing, session)
    return session


def bin_pool_for(session_dir: Path, session: dict) -> np.ndarray:
    """The settled bin pool: loaded if cached and valid, else settled and cached."""
    params = SceneParams.from_dict(session["scene"])
    path = Path(session_dir) / BIN_POOL_FILE
    if path.exists():
        try:
            with np.load(path) as z:
                if int(z["seed"]) == session["seed"] and len(z["pool"]) == params.bin_pool:
                    return z["pool"]
        except (OSError, ValueError, KeyError):
            pass  # damaged cache: settle again
    pool = settle_bin_pool(params, session["seed"])
    # np.savez adds ".npz" to a name without it: write through an open file
    atomic_write(path, lambda tmp: _save_npz(tmp, pool=pool, seed=session["seed"]))
    return pool


def _save_npz(tmp: Path, **arrays) -> None:
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)


# -- worker side ------------------------------------------------------------------------
_worker: dict = {}


def _init_worker(session_dir: str, session: dict, pool: np.ndarray) -> None:
    """Set up a recording worker (any backend): the simulator and the calibration image."""
    from recorder.grasp import GraspSimulator
    from schemas.recording.writer import encode_jpeg

    params = SceneParams.from_dict(session["scene"])
    sim = GraspSimulator(params, session["seed"], pool)
    _worker.update(
        dir=Path(session_dir),
        session=session,
        sim=sim,
        K=sim.intrinsics(),
        calibration=encode_jpeg(sim.render_calibration(), params.jpeg_quality),
    )


def _record_one(grasp_id: int) -> tuple[int, int, float]:
    from recorder.grasp_file import write_grasp

    t0 = time.perf_counter()
    trace = _worker["sim"].run(grasp_id)
    write_grasp(
        grasp_path(_worker["dir"], grasp_id),
        trace,
        _worker["session"],
        _worker["calibration"],
        _worker["K"],
    )
    return grasp_id, trace.n_held, time.perf_counter() - t0


def record_session(
    cfg: RecordConfig,
    resume: bool = False,
    progress: Progress | None = None,
    session: dict | None = None,
    backend: Backend | None = None,
    on_grasp: Callable[[int, int], None] | None = None,
) -> dict:
    """Record (or resume) a session; returns a summary dict.

    After every completed grasp, ``on_grasp(grasp_id, n_markers)`` and then
    ``progress(done, total)`` are called (grasps already recorded count as done).
    ``session`` is the result of :func:`prepare_session` when the caller already ran it
    (the CLI does, so that a bad ``--out`` fails before any progress bar appears).
    ``backend`` runs the grasps (default: a local pool of ``cfg.workers`` processes);
    on Ray every worker writes its files into ``cfg.out`` (shared storage).
    """
    session = session or prepare_session(cfg, resume)
    out = Path(cfg.out)
    n_partial = clear_partials(out)
    todo = pending_grasps(out, session["grasps"])
    already = session["grasps"] - len(todo)
    summary = {"session": session, "recorded": 0, "skipped": already, "partials": n_partial}
    if not todo:
        return summary
    pool = bin_pool_for(out, session)
    t0 = time.perf_counter()
    done = already
    backend = backend or LocalBackend(cfg.n_workers)
    job = WorkerJob(_record_one, _init_worker, (str(out.resolve()), session, pool))
    # a task per grasp keeps a kill's loss small; on a big cluster several grasps per
    # task keep the driver's task rate (about a thousand a second) from limiting it
    chunk = max(1, backend.workers // 128)
    for grasp_id, n_held, _ in backend.run(job, todo, chunk=chunk):
        done += 1
        summary["recorded"] += 1
        if on_grasp:
            on_grasp(grasp_id, n_held)
        if progress:
            progress(done, session["grasps"])
    summary["seconds"] = time.perf_counter() - t0
    return summary
