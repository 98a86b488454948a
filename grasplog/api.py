"""grasplog's public API: sessions opened, recorded, replayed, run live and reported.

Everything here is re-exported by `grasplog` (``grasplog.open_session``, ...) and the
command line is built on it: ``grasplog record`` calls `record`, ``grasplog replay``
`replay_sessions` and `apply_policy`, ``grasplog run`` `run`, ``grasplog report``
`report`, ``grasplog study`` `study`, ``grasplog info`` `Session.info`. Other modules
are internal: their names may move between releases.

(Section V's replay is ``replay_sessions``: ``grasplog.replay`` is the package of the
abort paper's maths.)

Errors are `GrasplogError` and its subclasses
(``SessionError``, ``RecordingError``, ``SchemaVersionError``, ``DataError``,
``ConfigError``), each with a message that says what is wrong and what to do; nothing
here prints or exits. ``progress`` arguments take ``progress(done, total, stage="")``
(`grasplog.schemas.ground.progress`).

Example::

    import grasplog

    session = grasplog.record(grasplog.RecordConfig(out="sessions/s7", grasps=200, seed=7))
    print(session.outcomes().group_by("n_markers").len())
    result = grasplog.replay_sessions([session.path], grasplog.ReplayConfig(abort_points=(1, 4, 16)))
    print(result.result.recommended)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from grasplog.analytics.postgrasp.config import THRESHOLD
from grasplog.recorder.config import RecordConfig
from grasplog.replay.config import BOOTSTRAP, ReplayConfig, RunConfig
from grasplog.schemas.ground.errors import SessionError
from grasplog.schemas.ground.progress import Progress

if TYPE_CHECKING:  # heavy modules: imported where they are used
    import numpy as np
    import polars as pl

    from grasplog.analytics.info import SessionInfo
    from grasplog.analytics.study.config import StudyConfig
    from grasplog.analytics.study.run import StudyRun
    from grasplog.replay.artifacts import Policy
    from grasplog.replay.live import RunPolicy, RunSummary, TaskStage
    from grasplog.replay.protocol import Reapplied, ReplayResult
    from grasplog.schemas.ground.pool import Backend
    from grasplog.schemas.recording.reader import GraspRecord, SessionData

__all__ = [
    "Session",
    "open_session",
    "RecordResult",
    "record",
    "ReplayRun",
    "replay_sessions",
    "PolicyRun",
    "apply_policy",
    "LiveRun",
    "run",
    "ReportResult",
    "report",
    "study",
]

PathLike = str | Path


# -- a session ---------------------------------------------------------------------------
class Session:
    """A recorded session (or live run) directory: its ``session.json`` and grasp files.

    Open one with `open_session`. Reading is lazy: nothing but ``session.json`` is
    read until a method asks for grasps.
    """

    def __init__(self, path: PathLike) -> None:
        from grasplog.schemas.recording.layout import load_session

        self.path = Path(path)
        #: the parsed ``session.json`` (docs/file-format.md lists its keys)
        self.meta: dict = load_session(self.path)

    def __repr__(self) -> str:
        return (
            f"Session({str(self.path)!r}, id={self.id!r}, seed={self.seed}, "
            f"grasps={len(self)}, engine={self.engine!r})"
        )

    @property
    def id(self) -> str:
        """The session id (16 hex digits), also in every grasp file."""
        return str(self.meta["session_id"])

    @property
    def seed(self) -> int:
        """The seed every grasp of the session is drawn from."""
        return int(self.meta["seed"])

    @property
    def engine(self) -> str:
        """The physics engine the grasps were simulated by, e.g. ``"MuJoCo 4.2.0"``."""
        from grasplog.schemas.provenance import engine

        return engine(self.meta.get("versions", {}))

    @property
    def is_run(self) -> bool:
        """True for a live run's directory (``grasplog run``), False for a recording."""
        return self.meta.get("kind") == "run"

    def grasp_ids(self) -> list[int]:
        """The ids of the grasp files on disk, in order (complete, aborted or damaged)."""
        from grasplog.schemas.recording.layout import grasp_files

        return [int(p.stem.split("_")[1]) for p in grasp_files(self.path)]

    def __len__(self) -> int:
        return len(self.grasp_ids())

    def grasp(self, grasp_id: int, images: bool = True) -> GraspRecord:
        """One grasp's record: encoders, signature, outcome, held markers, images.

        Raises `RecordingError` for a damaged file
        and `SessionError` for a missing one.
        """
        from grasplog.schemas.recording.layout import grasp_path
        from grasplog.schemas.recording.reader import read_grasp

        path = grasp_path(self.path, int(grasp_id))
        if not path.exists():
            raise SessionError(f"{self.path}: no grasp {grasp_id} (no {path.name})")
        return read_grasp(path, images=images)

    def read(self, workers: int = 1, progress: Progress | None = None) -> SessionData:
        """Every usable grasp as arrays (signature (K, S, C), outcomes, ids): what the
        abort models are fitted on; damaged files are listed in ``.damaged``."""
        from grasplog.schemas.recording.reader import read_session

        return read_session(self.path, progress=progress, workers=workers)

    def info(self, progress: Progress | None = None) -> SessionInfo:
        """What ``grasplog info`` prints: counts, histogram, success rate and its interval,
        sizes, topics, missing and damaged files (``render_info`` turns it into text)."""
        from grasplog.analytics.info import session_info

        return session_info(self.path, progress=progress)

    def outcomes(self, workers: int = 1) -> pl.DataFrame:
        """One row per usable grasp: the outcome table of ``grasplog export``
        (``session_id``, ``session``, ``grasp_id``, ``seed``, ``n_markers``, ``success``,
        ``split`` (the replay's, where it ran), ``grasp_duration``, ``scene_version``).
        Live attempts aborted before T are left out, as in the export."""
        import polars as pl

        from grasplog.analytics.export import OUTCOME_SCHEMA, outcome_row
        from grasplog.replay.artifacts import replay_splits

        data = self.read(workers=workers)
        splits = replay_splits(self.path, self.id)
        rows = [
            outcome_row(r, self.id, self.path.name, splits.get(r.grasp_id)) for r in data.records
        ]
        return pl.DataFrame(rows, schema=OUTCOME_SCHEMA)

    def signatures(self, workers: int = 1) -> pl.DataFrame:
        """One row per grasp and sample of the common signature grid: the signature table
        of ``grasplog export`` (``t`` in seconds, one column per encoder channel in rad,
        ``n_markers``, ``success``, ``split``)."""
        import polars as pl

        from grasplog.analytics.export import signature_frame
        from grasplog.replay.artifacts import replay_splits

        data = self.read(workers=workers)
        splits = replay_splits(self.path, self.id)
        frames = [
            signature_frame(r, self.id, self.path.name, splits.get(r.grasp_id))
            for r in data.records
        ]
        return pl.concat(frames, how="vertical")


def open_session(path: PathLike) -> Session:
    """The session (or live run) in directory ``path``.

    Raises `SessionError` when ``path`` holds no
    readable ``session.json``, and ``SchemaVersionError`` for an unknown schema version.
    """
    return Session(path)


# -- recording ---------------------------------------------------------------------------
@dataclass
class RecordResult:
    """What `record` did."""

    session: Session
    recorded: int  # grasps simulated now
    skipped: int  # grasps already on disk (a resume)
    partials: int  # interrupted writes discarded
    seconds: float  # wall time of the simulation
    notes: list[str] = field(default_factory=list)  # one-line notes (e.g. another CPU class)
    stale_lock: dict | None = None  # the writer lock taken over from a dead process


def record(
    config: RecordConfig,
    *,
    resume: bool = False,
    backend: Backend | None = None,
    progress: Progress | None = None,
    on_grasp: Callable[[int, int], None] | None = None,
) -> RecordResult:
    """Record (or with ``resume``, finish) the session ``config.out``: one MCAP file per
    grasp, written atomically; grasp ``i`` depends only on the seed, ``i`` and the scene
    (with ``config.bin == "sequential"``: on its bin chain's earlier grasps too, recorded
    in ``config.chains`` chains, :mod:`grasplog.recorder.bin`).

    ``backend``: where the grasps are simulated (default: a local pool of
    ``config.workers`` processes; ``make_backend("ray", ...)`` for a Ray cluster).
    ``on_grasp(grasp_id, n_markers)`` is called after every grasp. ``config.scene_version``
    picks the simulation (a resumed session keeps its own); a session of another engine,
    or of a scene version this grasplog does not simulate, is not continued
    (``SessionError``).
    """
    from grasplog.recorder.session import prepare_session, record_session
    from grasplog.schemas.provenance import check_resume
    from grasplog.schemas.recording.lock import writer_lock

    out = Path(config.out)
    with writer_lock(out, "record") as stale:
        meta = prepare_session(config, resume)
        notes = check_resume(out, meta) if resume else []
        summary = record_session(
            config, resume=resume, progress=progress, on_grasp=on_grasp, session=meta,
            backend=backend,
        )  # fmt: skip
    return RecordResult(
        session=open_session(out),
        recorded=summary["recorded"],
        skipped=summary["skipped"],
        partials=summary["partials"],
        seconds=summary.get("seconds", 0.0),
        notes=notes,
        stale_lock=stale,
    )


# -- replay (Section V) ------------------------------------------------------------------
def _sessions(sessions: PathLike | Session | Sequence[PathLike | Session]) -> list[Path]:
    if isinstance(sessions, (str, Path, Session)):
        sessions = [sessions]
    return [s.path if isinstance(s, Session) else Path(s) for s in sessions]


def _read(
    dirs: list[Path], labels: str, workers: int, progress: Progress | None
) -> tuple[SessionData, np.ndarray, list[str]]:
    """The grasps of ``dirs``, their success labels (``truth`` or ``vision``), and notes."""
    from grasplog.schemas.provenance import engine_notes
    from grasplog.schemas.recording.layout import load_session
    from grasplog.schemas.recording.reader import read_session

    data = read_session(dirs, progress=progress, workers=workers)
    notes = engine_notes({str(d): load_session(d) for d in dirs})
    if data.aborted:
        notes.append(
            f"{len(data.aborted)} live attempts aborted before T left out (their signature "
            "stops at the abort); the rest survived a policy, so they are not a random "
            "sample of grasps"
        )
    success = data.success
    if labels == "vision":
        from grasplog.analytics.vision.files import vision_success

        success = vision_success(dirs, data.session_ids, data.grasp_ids)
    return data, success, notes


@dataclass
class ReplayRun:
    """What `replay_sessions` found and wrote."""

    result: ReplayResult  # Table I's rows, the cut-offs, the fitted models
    data: SessionData  # the grasps it read
    success: np.ndarray  # (K,) bool: the labels it used
    out: Path  # where table.json, cutoffs.json, models.pkl, ... were written
    notes: list[str] = field(default_factory=list)


def replay_sessions(
    sessions: PathLike | Session | Sequence[PathLike | Session],
    config: ReplayConfig | None = None,
    *,
    out: PathLike | None = None,
    labels: str = "truth",
    progress: Progress | None = None,
) -> ReplayRun:
    """Section V of the abort paper on recorded grasps: fit the per-abort-point models M_i
    (PCA + RVM), choose the cut-offs on Eq. 2 and measure them on held-out grasps
    (Table I); the artefacts go to ``out`` (default: the first session's
    ``derived/replay``).

    ``labels``: ``"truth"`` (the simulator) or ``"vision"`` (``grasplog vision``'s counts).
    """
    from grasplog.replay.artifacts import derived_dir, replay_and_save
    from grasplog.schemas.ground.errors import DataError

    dirs = _sessions(sessions)
    config = config or ReplayConfig()
    out = Path(out) if out is not None else derived_dir(dirs[0])
    if out.exists() and not out.is_dir():
        raise DataError(f"{out} exists and is not a directory")
    data, success, notes = _read(dirs, labels, config.workers, progress)
    result = replay_and_save(data, success, config, out, progress=progress)
    slow = result.models.unconverged()
    if slow:
        notes.append(
            f"{slow} of the fitted RVMs stopped at max_iter before their marginal "
            "likelihood fully converged (they are still usable)"
        )
    return ReplayRun(result=result, data=data, success=success, out=out, notes=notes)


@dataclass
class PolicyRun:
    """What `apply_policy` measured."""

    policy: Policy  # the saved policy (cut-offs and models of a replay run)
    reapplied: Reapplied  # tau and its interval per n, on the grasps it did not train on
    data: SessionData
    notes: list[str] = field(default_factory=list)


def apply_policy(
    sessions: PathLike | Session | Sequence[PathLike | Session],
    policy: PathLike,
    *,
    abort_cost: float | None = None,
    bootstrap: int = BOOTSTRAP,
    labels: str = "truth",
    workers: int = 1,
    progress: Progress | None = None,
) -> PolicyRun:
    """A replay run's policy (its directory or ``cutoffs.json``) re-applied to recorded
    grasps that did not train its models: tau per n with its interval, nothing re-fitted.
    ``abort_cost`` (R in units of T) defaults to the policy's own."""
    from grasplog.replay.artifacts import load_policy
    from grasplog.replay.config import check_abort_cost, check_bootstrap
    from grasplog.replay.protocol import reapply_policy

    check_bootstrap(bootstrap)
    loaded = load_policy(Path(policy))
    if abort_cost is not None:
        check_abort_cost(abort_cost)
    if abort_cost is not None:
        R = float(abort_cost)
    else:
        R = 0.0 if loaded.abort_cost is None else float(loaded.abort_cost)
    data, success, notes = _read(_sessions(sessions), labels, workers, progress)
    reapplied = reapply_policy(data, success, loaded, R, bootstrap)
    return PolicyRun(policy=loaded, reapplied=reapplied, data=data, notes=notes)


# -- live abort and retry ----------------------------------------------------------------
@dataclass
class LiveRun:
    """What `run` did: the attempts, and what the run needs to report on itself."""

    summary: RunSummary  # every attempt: its cost, whether it finished, when it aborted
    config: RunConfig
    session: Session  # the run directory
    policy: RunPolicy  # what ran: its rule, n, and the replay run it came from
    stage: TaskStage | None  # the post-grasp task stage (None without a task)
    notes: list[str] = field(default_factory=list)
    stale_lock: dict | None = None


def run(
    out: PathLike,
    policy: PathLike = "never",
    *,
    abort_points: int | None = None,
    successes: int | None = None,
    seed: int | None = None,
    bin: str | None = None,
    task: str | None = None,
    task_threshold: float = THRESHOLD,
    postgrasp: PathLike | None = None,
    max_attempts: int | None = None,
    refill: str | None = None,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
    on_attempt: Callable[[RunSummary, RunConfig], None] | None = None,
) -> LiveRun:
    """Abort and retry live in the simulator until ``successes`` grasps succeed (with a
    ``task``: until that many post-grasp tasks finish), in run directory ``out``.

    ``policy``: ``"never"`` or a replay run (its directory or ``cutoffs.json``), run with
    ``abort_points`` (default: the n it recommends). At each abort point the policy's model
    gives p_i from the signature so far, and the attempt is aborted when p_i < pi_i.
    ``bin``: ``"fresh"`` (every attempt from a settled bin) or ``"sequential"`` (with the
    refill rule ``refill``, :mod:`grasplog.recorder.bin`). Defaults
    are `RunConfig`'s; with ``resume``, the seed, bin and refill rule left out are the
    run's own. ``on_attempt(summary, config)`` is
    called after each attempt (the run so far, and the run's config).
    """
    from grasplog.replay.live import attempt_backend, load_run_policy, prepare_run, run_live
    from grasplog.schemas.provenance import check_resume
    from grasplog.schemas.recording.lock import writer_lock

    chosen = load_run_policy(str(policy), abort_points)
    stage = None
    if task:
        from grasplog.analytics.postgrasp.task_stage import stage_for_run

        stage = stage_for_run(task, task_threshold, postgrasp, chosen.replay)
    given = {"successes": successes, "seed": seed, "bin": bin, "max_attempts": max_attempts}
    given["refill"] = refill
    if resume:  # what is left out is the run's own (its seed, bin and refill rule)
        from grasplog.replay.live import resumed_settings

        kept = resumed_settings(Path(out))
        given.update({k: v for k, v in kept.items() if given.get(k) is None})
    config = RunConfig(
        out=Path(out), scene=chosen.scene, scene_version=chosen.scene_version,
        policy=chosen.record,
        task=stage.describe() if stage is not None else None,
        **{k: v for k, v in given.items() if v is not None},  # else RunConfig's defaults
    )  # fmt: skip
    pool = attempt_backend(config.bin, workers, backend, address, attempts=config.successes)
    with writer_lock(out, "run") as stale:
        meta = prepare_run(config, resume)
        notes = check_resume(out, meta) if resume else []
        report = None if on_attempt is None else (lambda summary: on_attempt(summary, config))
        summary = run_live(
            config, chosen.rule, resume=resume, on_attempt=report, run=meta, stage=stage,
            backend=pool,
        )  # fmt: skip
    return LiveRun(
        summary=summary, config=config, session=open_session(out), policy=chosen,
        stage=stage, notes=notes, stale_lock=stale,
    )  # fmt: skip


# -- the report --------------------------------------------------------------------------
@dataclass
class ReportResult:
    """What `report` wrote."""

    path: Path  # the HTML page
    grasps: int  # grasps it shows
    missing: list = field(default_factory=list)  # sections not shown: .section, .why, .command


def report(
    session: PathLike | Session,
    out: PathLike | None = None,
    progress: Progress | None = None,
    figures: PathLike | None = None,
) -> ReportResult:
    """One self-contained HTML page of ``session``: outcomes, Table I, p(t), vision and
    post-grasp results where they were computed (default: ``derived/report.html``); of a
    study directory (``grasplog study``), the study's page (default: ``DIR/report.html``,
    ``figures`` unused); a
    section whose results are missing names the command that makes them. ``figures``: a
    directory that also gets each figure as a PNG (``fans.png``, ``table1.png``, ...)."""
    path = session.path if isinstance(session, Session) else Path(session)
    from grasplog.schemas.recording.layout import check_directory

    check_directory(path)  # a wrong path answers before the figures' libraries load
    from grasplog.analytics.report.page import write_report
    from grasplog.analytics.report.study import is_study, write_study_report

    if is_study(path):  # a grasp-motion study (grasplog study): its own page
        written, recorded = write_study_report(path, None if out is None else Path(out))
        return ReportResult(path=written, grasps=recorded)
    written, data = write_report(
        path,
        None if out is None else Path(out),
        progress=progress,
        figures=None if figures is None else Path(figures),
    )
    return ReportResult(path=written, grasps=len(data.outcomes), missing=list(data.missing))


# -- the grasp-motion study --------------------------------------------------------------
def study(
    config: StudyConfig,
    *,
    progress: Progress | None = None,
    on_trial: Callable | None = None,
) -> StudyRun:
    """Learn the grasp motion (``grasplog study``): Optuna's TPE searches the motion
    parameters ``config.params``; every trial records a session in ``config.out/trials``
    and is judged by the replay protocol (expected seconds to a success with abort on
    held-out grasps, or f); then the best and the default motion are confirmed on fresh
    grasps. A killed study continues when called again with the same config
    (docs/study.md). ``on_trial(trial, best)`` is called after each trial."""
    from grasplog.analytics.study.run import run_study

    return run_study(config, progress=progress, on_trial=on_trial)
