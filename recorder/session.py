"""Record a session of grasps: many worker processes, crash-safe, resumable.

A session directory holds::

    session.json        what was asked for: seed, grasp count, scene, versions, session id
    bin_pool.npz        the settled bins every grasp starts from (derived from the seed)
    grasps/             one complete MCAP file per grasp, grasp_000000.mcap ...
    grasps/.partial/    files being written; moved into grasps/ only when complete

Grasp ``i`` depends only on (seed, i, scene), so the files are identical whatever the
number of workers, and ``--resume`` just records the grasps whose file is missing.

A *sequential* session (``bin="sequential"``, :mod:`grasplog.recorder.bin`) runs its grasps
in ``chains`` independent bins: grasp ``i`` is the ``i // chains``-th grasp of chain
``i % chains``, which starts from the bin its chain's previous grasp left.  Chains run in
parallel, a few grasps of each at a time; a chain goes on from its last file (its bin
state in the metadata, its marker poses at the end), so the files are the same whatever
the workers, and whether the session was interrupted and resumed or not.
"""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import numpy as np
from grasplog.recorder.bin import BinState, RefillRule, SequentialBin
from grasplog.recorder.config import (
    RECORDABLE_VERSIONS,
    SCENE_VERSION,
    RecordConfig,
    SceneParams,
    session_scene_version,
)
from grasplog.recorder.pool_cache import settled_pool
from grasplog.recorder.scene import settle_bin_pool
from grasplog.schemas import SCHEMA_VERSION
from grasplog.schemas.ground.errors import ResumeError, SessionError
from grasplog.schemas.ground.files import atomic_json, atomic_npz, read_npz
from grasplog.schemas.ground.pool import Backend, WorkerJob
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.provenance import check_resume, machine, package_versions
from grasplog.schemas.recording.layout import (
    BIN_POOL_FILE,
    SESSION_FILE,
    clear_partials,
    create_session_dir,
    grasp_path,
    load_session,
    pending_grasps,
)

_BIN_SETTINGS = ("bin", "refill", "chains")  # what a resumed session keeps of its bin


def session_header(
    seed: int, grasps: int, scene: SceneParams, scene_version: int = SCENE_VERSION
) -> dict:
    """What every ``session.json`` begins with (a live run's adds ``kind`` and ``live``)."""
    return {
        "session_id": uuid.uuid4().hex[:16],
        "seed": seed,
        "grasps": grasps,
        "scene": scene.to_dict(),
        "schema_version": SCHEMA_VERSION,
        "scene_version": scene_version,
        "versions": package_versions(),
        "machine": machine(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def new_session(cfg: RecordConfig) -> dict:
    """The ``session.json`` of a new recording (a sequential one adds ``bin``)."""
    session = session_header(cfg.seed, cfg.grasps, cfg.scene, cfg.scene_version)
    if cfg.bin_record is not None:
        session["bin"] = cfg.bin_record
    return session


def session_bin(session: dict) -> dict | None:
    """The ``bin`` record of a sequential session's ``session.json`` (None: fresh bins)."""
    return session.get("bin")


def record_config(
    out: Path,
    *,
    grasps: int | None = None,
    seed: int | None = None,
    workers: int = 0,
    n_markers: int | None = None,
    resume: bool = False,
    bin_mode: str | None = None,
    refill: str | None = None,
    chains: int | None = None,
    scene_version: int | None = None,
) -> RecordConfig:
    """The :class:`RecordConfig` of ``grasplog record``: what is given, else (resuming a
    session) what the session was recorded with, else the defaults.

    A resumed session keeps its scene, scene version and bin: a different ``n_markers``,
    bin mode, refill rule or chain count is a :class:`SessionError` (and a different scene
    version, from :func:`prepare_session`).
    """
    if resume and (Path(out) / SESSION_FILE).exists():
        session = load_session(out)
        scene = SceneParams.from_dict(session["scene"])
        was_version = session_scene_version(session)
        if scene_version is None and was_version in RECORDABLE_VERSIONS:
            scene_version = was_version  # else prepare_session says why it cannot go on
        if n_markers is not None and n_markers != scene.n_markers:
            raise ResumeError(
                "n_markers",
                f"differs from the session being resumed ({scene.n_markers} markers); "
                "resuming continues it as it was recorded",
                leave_out=("n_markers",),
            )
        seed = session["seed"] if seed is None else seed
        grasps = session["grasps"] if grasps is None else grasps
        was = session_bin(session)
        recorded = (
            {"bin_mode": "fresh"}
            if was is None
            else {
                "bin_mode": was["mode"],
                "refill": str(RefillRule.from_dict(was["refill"])),
                "chains": was["chains"],
            }
        )
        asked = {"bin_mode": bin_mode, "refill": refill, "chains": chains}
        for name, value in asked.items():
            if value is None:
                continue
            if name == "refill" and was is not None:
                value = str(RefillRule.parse(value))
            if value != recorded.get(name):
                raise ResumeError(
                    {"bin_mode": "bin"}.get(name, name),
                    "differs from the session being resumed; resuming continues it as it was "
                    "recorded",
                    leave_out=_BIN_SETTINGS,
                )
        bin_mode, refill, chains = (recorded.get(k) for k in ("bin_mode", "refill", "chains"))
    else:
        scene = SceneParams.for_recording(n_markers)
    given = {"grasps": grasps, "seed": seed, "bin": bin_mode, "refill": refill, "chains": chains,
             "scene_version": scene_version}  # fmt: skip
    return RecordConfig(
        out=out,
        workers=workers,
        scene=scene,
        **{k: v for k, v in given.items() if v is not None},  # else RecordConfig's defaults
    )


def session_to_resume(out: Path) -> dict:
    """The ``session.json`` of ``out`` (a session or a run) that ``--resume`` continues.

    A session of an earlier scene version that this grasplog still simulates
    (:data:`grasplog.recorder.config.RECORDABLE_VERSIONS`) resumes as that version.

    Raises :class:`SessionError` if there is none, or if it was simulated by a scene
    version or engine this grasplog does not simulate (continuing it would mix two
    simulations; see :func:`grasplog.schemas.provenance.check_resume`, whose notes the
    caller may show).
    """
    if not (Path(out) / SESSION_FILE).exists():
        raise SessionError(f"{out}: nothing to resume (no {SESSION_FILE})")
    session = load_session(out)
    version = session_scene_version(session)
    if version not in RECORDABLE_VERSIONS:
        known = ", ".join(str(v) for v in RECORDABLE_VERSIONS)
        raise SessionError(
            f"{out} was recorded as scene version {version} and this grasplog simulates "
            f"scene versions {known}; continuing it would mix two simulations: "
            f"record a new session (its version-{version} files still read)"
        )
    check_resume(out, session)
    return session


def start_session(out: Path, session: dict) -> dict:
    """Create the directory ``out`` of a new session (or run) and write its ``session.json``."""
    create_session_dir(Path(out))
    atomic_json(Path(out) / SESSION_FILE, session)
    return session


def prepare_session(cfg: RecordConfig, resume: bool) -> dict:
    """Create the session directory (or check the existing one when resuming)."""
    out = Path(cfg.out)
    if not resume:
        return start_session(out, new_session(cfg))
    session = session_to_resume(out)
    if session_bin(session) != cfg.bin_record:
        raise ResumeError(
            "bin",
            f"differs from the bin {out} was recorded with (mode, refill rule or chains); "
            "resuming continues it as it was",
            leave_out=_BIN_SETTINGS,
        )
    if session_scene_version(session) != cfg.scene_version:
        raise ResumeError(
            "scene_version",
            f"differs: {out} was recorded as scene version {session_scene_version(session)}, "
            "and resuming continues it as it was",
            leave_out=("scene_version",),
        )
    if session["seed"] != cfg.seed or session["scene"] != cfg.scene.to_dict():
        raise ResumeError(
            "seed",
            f"or scene differs: {out} was recorded with seed {session['seed']} and its own "
            "scene, and resuming continues it as it was",
            leave_out=("seed", "n_markers"),
        )
    if cfg.grasps > session["grasps"]:
        session["grasps"] = cfg.grasps  # resuming may extend a session
        atomic_json(out / SESSION_FILE, session)
    return session


def bin_pool_for(session_dir: Path, session: dict) -> np.ndarray:
    """The settled bin pool: the session's own copy if there is a valid one, else the
    machine's cached pool of the same scene and seed (:mod:`grasplog.recorder.pool_cache`),
    else settled now; kept in the session and the cache."""
    params = SceneParams.from_dict(session["scene"])
    path = Path(session_dir) / BIN_POOL_FILE
    own = read_npz(path) or {}  # missing or damaged: settled again
    seed, kept = own.get("seed"), own.get("pool", ())
    if seed is not None and int(seed) == session["seed"] and len(kept) == params.bin_pool:
        return kept
    pool = settled_pool(params, session["seed"], settle_bin_pool, session_scene_version(session))
    atomic_npz(path, pool=pool, seed=session["seed"])
    return pool


# -- worker side ------------------------------------------------------------------------
#: seconds one grasp takes here (simulate, render, write: about 2 to 3 grasps/s per core)
GRASP_SECONDS = 0.4


def simulator(params: SceneParams, seed: int, pool: np.ndarray, scene_version: int):
    """``(sim, K, calibration_jpeg)``: a :class:`grasplog.recorder.grasp.GraspSimulator` of
    ``scene_version``, its palm camera's pinhole matrix and its encoded calibration image --
    what writes grasp files."""
    from grasplog.recorder.grasp import GraspSimulator
    from grasplog.schemas.recording.writer import encode_jpeg

    sim = GraspSimulator(params, seed, pool, scene_version=scene_version)
    return sim, sim.intrinsics(), encode_jpeg(sim.render_calibration(), params.jpeg_quality)


def _init_worker(session_dir: str, session: dict, pool: np.ndarray) -> dict:
    """A recording worker's context (any backend): the simulator and the calibration image."""
    check_resume(f"session {session['session_id']}", session)  # a worker of another engine
    params = SceneParams.from_dict(session["scene"])
    sim, K, calibration = simulator(params, session["seed"], pool, session_scene_version(session))
    return {"dir": Path(session_dir), "session": session, "sim": sim, "K": K,
            "calibration": calibration}  # fmt: skip


def _record_one(w: dict, grasp_id: int) -> tuple[int, int, float]:
    from grasplog.recorder.grasp_file import write_grasp

    t0 = time.perf_counter()
    trace = w["sim"].run(grasp_id)
    write_grasp(grasp_path(w["dir"], grasp_id), trace, w["session"], w["calibration"], w["K"])
    return grasp_id, trace.n_held, time.perf_counter() - t0


SEGMENT = 5  # grasps of one chain per task: the progress a kill can lose, per chain


def chain_grasps(chain: int, chains: int, grasps: int) -> list[int]:
    """The grasp ids of bin chain ``chain`` of a sequential session, in the chain's order."""
    return list(range(chain, grasps, chains))


def chain_todo(session_dir: Path, session: dict) -> list[list[int]]:
    """Per chain, the grasps still to record: from the chain's first missing file on (a
    later file that exists is recorded again, to the same bits)."""
    missing = set(pending_grasps(session_dir, session["grasps"]))
    chains = session["bin"]["chains"]
    todo = []
    for c in range(chains):
        ids = chain_grasps(c, chains, session["grasps"])
        first = next((j for j, g in enumerate(ids) if g in missing), len(ids))
        todo.append(ids[first:])
    return todo


def _record_segment(w: dict, item: tuple[int, list[int]]) -> list[tuple[int, int, float]]:
    """Grasps ``ids`` of bin chain ``chain`` in a worker, one after another, going on from
    the chain's previous file (or a first fill): ``[(grasp_id, n_held, seconds)]``."""
    from grasplog.recorder.grasp_file import write_grasp
    from grasplog.schemas.recording.reader import read_grasp

    chain, ids = item
    session, sim = w["session"], w["sim"]
    spec = session["bin"]
    chains = spec["chains"]
    bin_ = SequentialBin(sim, RefillRule.from_dict(spec["refill"]), session["seed"], chain)
    before = ids[0] - chains
    if before >= 0:  # go on from the previous grasp of the chain, as recorded
        rec = read_grasp(grasp_path(w["dir"], before), images=False)
        if not rec.complete or "bin" not in rec.metadata:
            raise SessionError(
                f"{grasp_path(w['dir'], before)}: {rec.problem or 'no bin state'}; "
                "delete it and resume to record it again"
            )
        state = BinState.from_dict(json.loads(rec.metadata["bin"]))
        bin_.resume_from(state, rec.final_marker_poses, before)
    done = []
    for grasp_id in ids:
        t0 = time.perf_counter()
        state = bin_.state
        trace = sim.run(grasp_id, keep_bin=True)
        trace.bin = {"mode": spec["mode"], "refill": spec["refill"], **state.to_dict()}
        write_grasp(grasp_path(w["dir"], grasp_id), trace, session, w["calibration"], w["K"])
        bin_.after_grasp(grasp_id)
        done.append((grasp_id, trace.n_held, time.perf_counter() - t0))
    return done


def _record_chains(
    out: Path, session: dict, todo: list[list[int]], backend: Backend, pool, on_done
) -> None:
    """The pending grasps of a sequential session (``todo``: :func:`chain_todo`): rounds of
    one segment per chain, the chains of a round in parallel."""
    job = WorkerJob(_record_segment, _init_worker, (str(out.resolve()), session, pool))
    while any(todo):
        items = [(c, ids[:SEGMENT]) for c, ids in enumerate(todo) if ids]
        todo = [ids[SEGMENT:] for ids in todo]
        for results in backend.run(job, items):
            for grasp_id, n_held, _ in results:
                on_done(grasp_id, n_held)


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
    report(progress, already, session["grasps"])
    if not todo:
        return summary
    pool = bin_pool_for(out, session)
    t0 = time.perf_counter()
    done = already
    if session_bin(session) is not None:
        chains = chain_todo(out, session)
        todo = [g for ids in chains for g in ids]
        summary["skipped"] = already = session["grasps"] - len(todo)
        report(progress, already, session["grasps"])
        done = already

        def on_done(grasp_id: int, n_held: int) -> None:
            nonlocal done
            done += 1
            summary["recorded"] += 1
            if on_grasp:
                on_grasp(grasp_id, n_held)
            report(progress, done, session["grasps"])

        # the chains run side by side, each one grasp after another: a chain is the item
        busy = sum(1 for ids in chains if ids)
        per_chain = GRASP_SECONDS * len(todo) / busy
        backend = backend or Backend.for_items(busy, cfg.workers, per_chain)
        _record_chains(out, session, chains, backend, pool, on_done)
        summary["seconds"] = time.perf_counter() - t0
        return summary
    backend = backend or Backend.for_items(len(todo), cfg.workers, GRASP_SECONDS)
    job = WorkerJob(_record_one, _init_worker, (str(out.resolve()), session, pool))
    # a task per grasp keeps a kill's loss small; on a big cluster several grasps per
    # task keep the driver's task rate (about a thousand a second) from limiting it
    chunk = max(1, backend.workers // 128)
    for grasp_id, n_held, _ in backend.run(job, todo, chunk=chunk):
        done += 1
        summary["recorded"] += 1
        if on_grasp:
            on_grasp(grasp_id, n_held)
        report(progress, done, session["grasps"])
    summary["seconds"] = time.perf_counter() - t0
    return summary
