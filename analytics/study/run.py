"""``grasplog study``: Optuna searches the grasp motion, one recorded session per trial.

The study lives in Optuna's RDB storage (SQLite in ``OUT/study.db`` by default) and
``OUT/study.json`` (its settings); trial ``i`` is the session ``OUT/trials/iii`` recorded
on a seed of its own (:func:`derived_seed` of the study seed and ``i``).  Trials run one
after the other, their grasps on the worker pool (or Ray); a killed study resumes with
the same command:

* a finished trial (complete, pruned, or failed on its data) is never run again;
* a trial left RUNNING by a killed process is marked FAIL and its slot ``i`` run again
  with the same motion, its recording resumed from the grasps on disk (a FAIL is never
  counted: TPE and the pruner see complete and pruned trials only);
* the sampler of slot ``i`` is a TPE sampler seeded by (study seed, ``i``), so the same
  seed gives the same trials whether or not the study was interrupted.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import optuna
from grasplog.analytics.study.config import (
    DB_FILE,
    STUDY_FILE,
    TRIALS_DIR,
    StudyConfig,
    derived_seed,
)
from grasplog.analytics.study.motion import with_motion
from grasplog.analytics.study.pruner import SuccessRatePruner, running_value
from grasplog.analytics.study.session import judge, record_until, recorded_counts
from grasplog.schemas.ground.errors import DataError, SessionError
from grasplog.schemas.ground.files import atomic_json
from grasplog.schemas.ground.pool import Backend, make_backend
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.layout import SESSION_FILE
from grasplog.schemas.recording.lock import writer_lock

TrialState = optuna.trial.TrialState


@dataclass
class StudyRun:
    """What :func:`run_study` did."""

    study: optuna.Study
    trials: list[dict]  # one row per trial of the study (trial_rows)
    recorded: int  # grasps simulated by this call
    interrupted: int  # RUNNING trials of a killed process marked FAIL by this call
    confirmation: object | None = None  # confirm.Confirmation
    notes: list[str] = field(default_factory=list)


def trial_dir(out: Path, index: int) -> Path:
    return Path(out) / TRIALS_DIR / f"{index:03d}"


def _check_settings(cfg: StudyConfig) -> bool:
    """Refuse to continue a study of other settings, or to write into a session; True
    when ``out`` holds no study yet (:func:`_write_settings` after the storage opened)."""
    path = Path(cfg.out) / STUDY_FILE
    settings = json.loads(json.dumps(cfg.settings()))
    if (Path(cfg.out) / SESSION_FILE).exists():
        raise SessionError(f"{cfg.out} is a recorded session; give a new directory for the study")
    if path.exists():
        try:
            stored = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise SessionError(
                f"{path} is unreadable ({e}); give another output directory"
            ) from None
        differ = [k for k in settings if stored.get("settings", {}).get(k) != settings[k]]
        if differ:
            raise SessionError(
                f"{cfg.out} holds a study of other settings ({', '.join(differ)}); "
                "continue it with its own settings or give another output directory"
            )
        if stored.get("storage") not in (cfg.storage, cfg.storage_url):
            where = stored.get("storage") or f"its own {DB_FILE}"
            raise SessionError(f"{cfg.out} keeps its trials in {where}; continue it there")
        return False
    return True


def _write_settings(cfg: StudyConfig) -> None:
    atomic_json(
        Path(cfg.out) / STUDY_FILE,
        {
            "study_name": cfg.study_name,
            "storage": cfg.storage,  # None: OUT/study.db
            "settings": json.loads(json.dumps(cfg.settings())),
        },
    )


def stored_name(out: Path) -> str | None:
    """The study name ``OUT/study.json`` records (None: no study there yet)."""
    try:
        return json.loads((Path(out) / STUDY_FILE).read_text())["study_name"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def one_line(e: Exception) -> str:
    """The first line of an error from SQLAlchemy (whose messages run to several)."""
    return (str(e).strip().splitlines() or [type(e).__name__])[0]


def open_study(cfg: StudyConfig) -> optuna.Study:
    """The study of ``cfg`` in its storage (created, or loaded to be continued)."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        storage = optuna.storages.RDBStorage(cfg.storage_url)
    except Exception as e:  # SQLAlchemy's errors: a bad URL, a server that is not there
        raise SessionError(
            f"cannot open the study storage {cfg.storage_url} ({one_line(e)}); check the URL, "
            "or that the file is an intact SQLite database"
        ) from None
    return optuna.create_study(
        storage=storage,
        study_name=stored_name(cfg.out) or cfg.study_name,
        direction=cfg.direction,
        pruner=SuccessRatePruner(cfg.startup_trials) if cfg.prune else None,
        load_if_exists=True,
    )


def _slots(study: optuna.Study) -> tuple[set[int], dict[int, optuna.trial.FrozenTrial]]:
    """(slots finished, slot -> the last interrupted trial of a slot not finished)."""
    done: set[int] = set()
    interrupted: dict[int, optuna.trial.FrozenTrial] = {}
    for t in study.get_trials(deepcopy=False):
        index = t.user_attrs.get("index")
        if index is None:
            continue
        finished = t.state in (TrialState.COMPLETE, TrialState.PRUNED) or (
            t.state == TrialState.FAIL and "error" in t.user_attrs
        )
        if finished:
            done.add(index)
        elif t.state == TrialState.FAIL:
            interrupted[index] = t
    return done, {i: t for i, t in interrupted.items() if i not in done}


def mark_interrupted(study: optuna.Study) -> int:
    """Mark FAIL every trial left RUNNING (by a killed process: the caller holds the
    study's lock, so no live one runs); returns how many."""
    running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING))
    for t in running:
        study.tell(t.number, state=TrialState.FAIL, skip_if_finished=True)
    return len(running)


def _backend(cfg: StudyConfig) -> Backend | None:
    """Ray, or None: each recording then picks its own (Backend.for_items)."""
    if cfg.backend == "ray":
        return make_backend("ray", cfg.workers, cfg.address)
    return None


def ask_motion(
    study: optuna.Study,
    cfg: StudyConfig,
    index: int,
    retry: optuna.trial.FrozenTrial | None = None,
) -> tuple[optuna.trial.Trial, dict[str, float]]:
    """A new trial for slot ``index`` and its motion: drawn by a TPE sampler seeded by
    (study seed, ``index``) from the finished trials, or the motion of ``retry`` (the
    interrupted trial of that slot) again."""
    study.sampler = optuna.samplers.TPESampler(seed=derived_seed(cfg.seed, "sampler", index))
    if retry is not None:
        study.enqueue_trial(retry.params, user_attrs={"retry_of": retry.number})
    trial = study.ask()
    return trial, {r.name: trial.suggest_float(r.name, r.low, r.high) for r in cfg.params}


def _run_trial(
    study: optuna.Study,
    cfg: StudyConfig,
    index: int,
    retry: optuna.trial.FrozenTrial | None,
    backend: Backend | None,
    progress: Progress | None,
) -> tuple[int, optuna.trial.FrozenTrial]:
    """Run slot ``index``: sample (or, retrying, re-use) its motion, record, judge, tell.
    Returns (grasps recorded, the finished trial)."""
    trial, motion = ask_motion(study, cfg, index, retry)
    scene = with_motion(cfg.world, motion)
    T = scene.grasp_duration
    out = trial_dir(cfg.out, index)
    seed = derived_seed(cfg.seed, "trial", index)
    for key, value in (
        ("index", index), ("seed", seed), ("session", str(out.relative_to(cfg.out))),
        ("T", T), ("objective", cfg.objective),
    ):  # fmt: skip
        trial.set_user_attr(key, value)
    recorded = 0
    try:
        done, successes = recorded_counts(out)  # a re-run slot resumes its recording
        trial.set_user_attr("grasps_done", done)
        trial.set_user_attr("successes", successes)
        report(progress, done, cfg.grasps, "grasps")

        def on_grasp(_grasp_id: int, n_held: int) -> None:
            nonlocal done, successes, recorded
            done, recorded, successes = done + 1, recorded + 1, successes + (n_held == 1)
            report(progress, done, cfg.grasps, "grasps")

        while done < cfg.grasps:
            upto = min(cfg.grasps, (done // cfg.chunk + 1) * cfg.chunk)
            record_until(out, upto, seed, scene, cfg.workers, backend, on_grasp)
            done, successes = recorded_counts(out)  # the files are the truth
            trial.set_user_attr("grasps_done", done)
            trial.set_user_attr("successes", successes)
            if done < cfg.grasps:
                trial.report(running_value(cfg.objective, T, successes, done), done)
                if trial.should_prune():
                    trial.set_user_attr("pruned_at", done)
                    return recorded, study.tell(trial, state=TrialState.PRUNED)
        trial.set_user_attr("running_value", running_value(cfg.objective, T, successes, done))
        try:
            judged = judge(out, cfg.replay_for(T))
        except DataError as e:
            if cfg.objective == "time":
                raise
            trial.set_user_attr("replay_error", str(e))
            return recorded, study.tell(trial, successes / done)
        for key, value in judged.as_dict().items():
            trial.set_user_attr(key, value)
        value = judged.seconds if cfg.objective == "time" else judged.f
        return recorded, study.tell(trial, value)
    except DataError as e:  # the motion's grasps cannot support the protocol
        trial.set_user_attr("error", str(e))
        return recorded, study.tell(trial, state=TrialState.FAIL)
    except BaseException:  # interrupted (or a bug): FAIL, and the slot is run again
        study.tell(trial, state=TrialState.FAIL, skip_if_finished=True)
        raise


def trial_rows(study: optuna.Study) -> list[dict]:
    """One dict per trial: number, slot, state, motion, value and what it measured."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        a = t.user_attrs
        rows.append(
            {
                "number": t.number,
                "index": a.get("index"),
                "state": t.state.name,
                "params": dict(t.params),
                "value": t.value,
                "grasps": a.get("grasps_done", 0),
                "successes": a.get("successes", 0),
                "T": a.get("T"),
                "session": a.get("session"),
                "policy": a.get("policy"),
                "n": a.get("n"),
                "seconds_ci": a.get("seconds_ci"),
                "never_seconds": a.get("never_seconds"),
                "error": a.get("error"),
                "retry_of": a.get("retry_of"),
            }
        )
    return rows


def best_trial(study: optuna.Study) -> optuna.trial.FrozenTrial | None:
    """The best complete trial (None when none completed)."""
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not complete:
        return None
    sign = 1 if study.direction == optuna.study.StudyDirection.MINIMIZE else -1
    return min(complete, key=lambda t: (sign * t.value, t.number))


def run_study(
    cfg: StudyConfig,
    progress: Progress | None = None,
    on_trial: Callable[[optuna.trial.FrozenTrial, optuna.trial.FrozenTrial | None], None]
    | None = None,
) -> StudyRun:
    """Run (or continue) the study of ``cfg`` until ``cfg.trials`` slots are finished,
    then the confirmation (``cfg.confirm`` grasps per motion; :mod:`.confirm`).

    ``progress(done, total, stage)``: stage ``""`` counts finished trials, ``"grasps"``
    the running trial's grasps, ``"confirm"`` the confirmation's; ``on_trial(trial,
    best)`` is called after each trial (``best``: the best complete trial so far).
    """
    from grasplog.analytics.study.confirm import confirm_best

    out = Path(cfg.out)
    with writer_lock(out, "study"):
        new = _check_settings(cfg)
        study = open_study(cfg)
        if new:
            _write_settings(cfg)
        interrupted = mark_interrupted(study)
        backend = _backend(cfg)
        recorded = 0
        while True:
            done, retry = _slots(study)
            todo = [i for i in range(cfg.trials) if i not in done]
            report(progress, cfg.trials - len(todo), cfg.trials)
            if not todo:
                break
            index = todo[0]
            n, finished = _run_trial(study, cfg, index, retry.get(index), backend, progress)
            recorded += n
            if on_trial:
                on_trial(finished, best_trial(study))
        notes = []
        if best_trial(study) is None:
            notes.append("no trial completed: nothing to confirm")
        confirmation = None
        if cfg.confirm and best_trial(study) is not None:
            confirmation = confirm_best(cfg, best_trial(study), backend, progress)
            recorded += confirmation.recorded
    return StudyRun(study, trial_rows(study), recorded, interrupted, confirmation, notes)
