"""``derived/postgrasp/``: postgrasp.json, models.pkl and postgrasp_grids.npz, written and read.

The one home of the post-grasp run's files (post-grasp paper, Sec. II-III): their names,
their keys, the writers :func:`save_evaluation`, :func:`save_models`, :func:`save_grids`
and the checked readers :func:`read_postgrasp_results`, :func:`load_models`.
"""

from __future__ import annotations

import functools
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from grasplog.analytics.postgrasp.config import EvalConfig, config_dict
from grasplog.analytics.postgrasp.decision import BELIEF, MOST_LIKELY, RULES
from grasplog.analytics.postgrasp.results import PostgraspEvaluation, RuleResult
from grasplog.analytics.postgrasp.slices import ERROR_INDEX, PHI_SLICES, grids_dict
from grasplog.schemas.ground.errors import DataError, GrasplogError
from grasplog.schemas.ground.files import (
    atomic_text,
    atomic_write,
    load_versioned_pickle,
    read_json,
    save_versioned_pickle,
)
from grasplog.schemas.ground.inhand import ERROR_NAMES
from grasplog.schemas.recording.layout import DERIVED, load_session

POSTGRASP_DIR = Path(DERIVED, "postgrasp")  # default output of 'grasplog postgrasp run'
RESULT_FILE = "postgrasp.json"
MODELS_FILE = "models.pkl"
GRIDS_FILE = "postgrasp_grids.npz"
MODELS_FORMAT = 2
RULE_KEY = {BELIEF: "belief", MOST_LIKELY: "most_likely"}
"""The key in postgrasp.json of each rule of :data:`grasplog.analytics.postgrasp.decision.RULES`."""
POSTGRASP_RULES = tuple(RULE_KEY[rule] for rule in RULES)  # the rules' keys, in RULES order
RULE_LABELS = {RULE_KEY[BELIEF]: "belief (Eq. 3)", RULE_KEY[MOST_LIKELY]: "most-likely pose"}
"""How figures and tables name each rule key of :data:`POSTGRASP_RULES`."""
RULE_ENTRY_KEYS = ("ece", "calibration", "rejection")
CALIBRATION_KEYS = ("count", "mean_predicted", "observed", "ci")
REJECTION_KEYS = ("fraction", "n_accepted", "success_rate", "ci")
GRID_KEYS = (
    "grid_lower",
    "grid_upper",
    "grid_shape",
    "prior",
    "sensing_states",
    "example_id",
    "example_truth",
    "example_posterior",
    "error_axial",
    "error_lateral",
    "error_tilt",
    "tasks",
)
TASK_GRID_KEYS = (  # stored as "<task>_<key>"
    "trial_errors",
    "trial_outcomes",
    "phi_lateral_tilt",
    "phi_axial_tilt",
    "phi_axial_lateral",
    "example_probabilities",
    "example_best",
)
RERUN_HINT = "run 'grasplog postgrasp run SESSION' first"


def save_models(ev: PostgraspEvaluation, out: Path) -> Path:
    """Pickle the grid, sensing model and requirements to ``out/models.pkl`` (atomic)."""
    payload = {
        "format": MODELS_FORMAT,  # first, as before: the same bytes for the same models
        "config": config_dict(ev.config),
        "sessions": ev.sessions,
        "grid": ev.grid,
        "sensing": ev.sensing,
        "requirements": {t: te.requirement for t, te in ev.tasks.items()},
    }
    return save_versioned_pickle(Path(out) / MODELS_FILE, payload, MODELS_FORMAT)


#: classes of models.pkl that lived in the single module analytics/postgrasp.py before
#: the package was split: files fitted then still load
MOVED_CLASSES = {
    ("analytics.postgrasp", "StateGrid"): "grasplog.analytics.postgrasp.grid",
    ("analytics.postgrasp", "SensingModel"): "grasplog.analytics.postgrasp.sensing",
    ("analytics.postgrasp", "TaskRequirement"): "grasplog.analytics.postgrasp.requirement",
}


def load_models(out: Path) -> dict:
    """Read ``models.pkl`` written by :func:`save_models`; clear errors otherwise."""
    return load_versioned_pickle(
        Path(out) / MODELS_FILE, MODELS_FORMAT, "post-grasp models", RERUN_HINT, MOVED_CLASSES
    )


def save_grids(ev: PostgraspEvaluation, out: Path, example: int = 0) -> Path:
    """Write :func:`grids_dict` to ``out/postgrasp_grids.npz`` (atomic)."""
    arrays = grids_dict(ev, example)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:  # a file object: numpy adds no ".npz" to its name
            np.savez_compressed(f, **arrays)

    return atomic_write(Path(out) / GRIDS_FILE, write)


def saved_config(out: Path) -> dict:
    """The ``config`` of an earlier run's ``out/postgrasp.json``; ``{}`` if none is readable."""
    try:
        return read_json(Path(out) / RESULT_FILE).get("config", {})
    except (FileNotFoundError, DataError):
        return {}


SETTINGS_OF_TRIALS = ("n_sensing", "n_trials", "n_validation", "seed", "eps_half_width",
                      "grid_shape", "labels", "max_gp_samples")  # fmt: skip
"""The settings a re-run into the same output directory must keep (its trials depend on them)."""


def check_out(out: Path | None, config: EvalConfig) -> None:
    """Refuse an output directory that holds another run's results (other trial settings)."""
    old = {} if out is None else saved_config(out)
    if not old:
        return
    new = config_dict(config)
    changed = [k for k in SETTINGS_OF_TRIALS if k in old and old[k] != new[k]]
    old_eps, new_eps = old.get("eps_half_width"), new["eps_half_width"]
    if "eps_half_width" in changed and isinstance(old_eps, dict) and isinstance(new_eps, dict):
        # trials are kept per task: only the tasks of this run must keep their eps
        if all(old_eps.get(t, new_eps[t]) == new_eps[t] for t in new_eps):
            changed.remove("eps_half_width")
    if changed:
        raise DataError(
            f"{out} holds a post-grasp run with other settings ({', '.join(changed)}); "
            "write this run to another directory, or delete that one"
        )


def read_validation(out: Path, task: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The belief rule's predicted probabilities and outcomes on the validation grasps of
    ``task`` in ``out/postgrasp.json``, or None when that file is missing."""
    path = Path(out) / RESULT_FILE
    wrong = f"{path}: not a post-grasp result with the task {task}"
    try:
        summary = read_json(path)
    except FileNotFoundError:
        return None
    except DataError as e:
        raise DataError(wrong) from e
    try:
        belief = summary["tasks"][task][RULE_KEY[BELIEF]]
        predicted = np.array(belief["predicted"], dtype=float)
        outcomes = np.array(belief["outcomes"], dtype=bool)
    except (KeyError, TypeError, ValueError) as e:
        raise DataError(wrong) from e
    return predicted, outcomes


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _rule_dict(r: RuleResult) -> dict:
    c, rc = r.calibration, r.rejection
    return {
        "success_rate": _num(r.success_rate),
        "accepted_success_rate": _num(r.accepted_success_rate),
        "n_aborted": int(r.aborted.sum()),
        "ece": _num(c.ece),
        "calibration": [
            {
                "bin": [_num(c.edges[b]), _num(c.edges[b + 1])],
                "count": int(c.count[b]),
                "mean_predicted": _num(c.mean_predicted[b]),
                "observed": _num(c.observed_rate[b]),
                "ci": [_num(c.ci_low[b]), _num(c.ci_high[b])],
            }
            for b in range(len(c.count))
        ],
        "rejection": [
            {
                "fraction": _num(rc.fractions[i]),
                "n_accepted": int(rc.n_accepted[i]),
                "success_rate": _num(rc.success_rate[i]),
                "ci": [_num(rc.ci_low[i]), _num(rc.ci_high[i])],
                "threshold": _num(rc.threshold[i]),
            }
            for i in range(len(rc.fractions))
        ],
        "predicted": [float(v) for v in r.predicted],
        "belief_probability": [float(v) for v in r.belief_probability],
        "outcomes": [bool(v) for v in r.outcomes],
        "actions": r.actions.tolist(),
    }


def to_dict(ev: PostgraspEvaluation) -> dict:
    """JSON-ready summary (NaN as null) of an evaluation."""
    cfg = ev.config
    return {
        "format_version": 1,
        "sessions": ev.sessions,
        "seconds": ev.seconds,
        "config": config_dict(cfg),
        "timings_s": ev.timings,
        "n_outside_grid": ev.n_outside_grid,
        "notes": ev.notes,
        "grid": {"lower": list(ev.grid.lower), "upper": list(ev.grid.upper)},
        "n_single": ev.n_single,
        "sensing_ids": [list(i) if isinstance(i, tuple) else i for i in ev.sensing_ids],
        "validation_ids": [list(i) if isinstance(i, tuple) else i for i in ev.validation_ids],
        "tasks": {
            t: {
                "trial_success_rate": te.trials.success_rate,
                "n_trials": len(te.trials.outcomes),
                "phi0": te.phi0,
                **{RULE_KEY[r.rule]: _rule_dict(r) for r in (te.belief, te.most_likely)},
            }
            for t, te in ev.tasks.items()
        },
    }


def save_evaluation(ev: PostgraspEvaluation, out: Path) -> Path:
    """Write :func:`to_dict` atomically to ``out/postgrasp.json``; returns the path."""
    return atomic_text(Path(out) / RESULT_FILE, json.dumps(to_dict(ev), indent=1))


@dataclass
class PostgraspResults:
    """What ``grasplog postgrasp run`` saved (checked by :func:`read_postgrasp_results`).

    ``summary`` is ``postgrasp.json`` (per task and decision rule: calibration table,
    rejection curve, ECE); ``grids`` the arrays of ``postgrasp_grids.npz`` on the state
    grid ``(x_palm, y_palm, theta)``: prior, an example posterior, and per task the trial
    errors, the slices of ``phi(e)`` and the example's Eq. 3 ``P(a_p = 1 | z)``.
    """

    out_dir: Path
    summary: dict
    grids: dict[str, np.ndarray]

    @property
    def tasks(self) -> list[str]:
        """The tasks of the grids file, in its order."""
        return [str(t) for t in self.grids["tasks"]]

    @property
    def example_id(self) -> str:
        """``session id:grasp id`` of the example grasp."""
        return str(np.ravel(self.grids["example_id"])[0])

    @functools.cached_property
    def example_name(self) -> str:
        """The example grasp by name: ``grasp 3 of s7`` (the session's directory when the
        results sit in its ``derived/postgrasp``), not the opaque ``session id:grasp id``."""
        sid, _, gid = self.example_id.rpartition(":")
        session_dir = self.out_dir.parent.parent
        try:
            if load_session(session_dir).get("session_id") == sid:
                return f"grasp {gid} of {session_dir.name}"
        except (GrasplogError, OSError):
            pass
        return f"grasp {gid} of session {sid[:8]}" if sid else f"grasp {gid}"

    def task(self, task: str, key: str) -> np.ndarray:
        """A per-task array of the grids file, e.g. ``task("place", "example_best")``."""
        return self.grids[f"{task}_{key}"]

    def spacing(self) -> np.ndarray:
        """Cell size per state dimension (m, m, rad)."""
        g = self.grids
        return (g["grid_upper"] - g["grid_lower"]) / g["grid_shape"]

    def centres(self) -> list[np.ndarray]:
        """Cell centres along ``x_palm``, ``y_palm``, ``theta``: ``lower + (i + 1/2) h``."""
        g, h = self.grids, self.spacing()
        return [g["grid_lower"][k] + (np.arange(g["grid_shape"][k]) + 0.5) * h[k] for k in range(3)]

    def phi_measured(self, task: str, key: str) -> np.ndarray:
        """A phi slice (``key`` of :data:`PHI_SLICES`) with NaN outside the box of the
        trials' errors: there ``phi`` is set to 0 for want of data, not measured."""
        a, b = PHI_SLICES[key]
        errors = np.asarray(self.task(task, "trial_errors"), dtype=float)
        k = ERROR_INDEX
        lo, hi = errors.min(axis=0), errors.max(axis=0)
        axes = self.error_axes()

        def inside(name: str) -> np.ndarray:
            v = np.asarray(axes[name], dtype=float)
            return (v >= lo[k[name]] - 1e-12) & (v <= hi[k[name]] + 1e-12)

        phi = np.asarray(self.task(task, key), dtype=float).copy()
        phi[~np.outer(inside(a), inside(b))] = np.nan
        return phi

    def error_axes(self) -> dict[str, np.ndarray]:
        """The error axes of the phi slices: ``axial``, ``lateral`` (m), ``tilt`` (rad)."""
        return {k: self.grids[f"error_{k}"] for k in ERROR_NAMES}


def _numbers(rows: list[dict], key: str) -> np.ndarray:
    return np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)


def _points(rows: list[dict], columns: dict[str, str], count: str) -> dict[str, np.ndarray]:
    """Arrays of ``rows``: ``columns`` (name -> key, NaN where null), the Wilson interval
    ``ci_low``/``ci_high`` and the integer ``count`` column."""
    ci = np.array([[np.nan if c is None else c for c in r["ci"]] for r in rows], dtype=float)
    ci = ci.reshape(len(rows), 2)
    points = {name: _numbers(rows, key) for name, key in columns.items()}
    counts = np.array([int(r[count]) for r in rows], dtype=int)
    return points | {"ci_low": ci[:, 0], "ci_high": ci[:, 1], count: counts}


def calibration_points(rule: dict) -> dict[str, np.ndarray]:
    """The non-empty bins of one rule's calibration table in ``postgrasp.json`` (Fig. 4 centre).

    Returns arrays ``predicted`` (bin mean), ``observed``, ``ci_low``, ``ci_high`` (Wilson
    95%, NaN where null) and ``count``, one entry per bin with grasps.
    """
    rows = [
        b
        for b in rule["calibration"]
        if b and b["count"] and b["mean_predicted"] is not None and b["observed"] is not None
    ]
    return _points(rows, {"predicted": "mean_predicted", "observed": "observed"}, "count")


def rejection_points(rule: dict) -> dict[str, np.ndarray]:
    """One rule's rejection curve in ``postgrasp.json`` (Fig. 4 right), NaN where null.

    Returns arrays ``fraction`` (rejected), ``success_rate``, ``ci_low``, ``ci_high`` and
    ``n_accepted``, one entry per rejected fraction.
    """
    rows = [c for c in rule["rejection"] if c]
    columns = {"fraction": "fraction", "success_rate": "success_rate"}
    return _points(rows, columns, "n_accepted")


def _rerun_hint(path: Path) -> str:
    return f"{RERUN_HINT} (it writes {path.name} into {path.parent})"


def _read_grids(path: Path) -> dict[str, np.ndarray]:
    """The arrays of ``postgrasp_grids.npz``, every key and shape checked."""
    if not path.exists():
        raise DataError(f"{path} not found: {_rerun_hint(path)}")
    try:
        with np.load(path, allow_pickle=False) as npz:
            grids = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise DataError(
            f"{path} is unreadable ({type(e).__name__}: {e}); {_rerun_hint(path)}"
        ) from e
    missing = [k for k in GRID_KEYS if k not in grids]
    tasks = [str(t) for t in np.atleast_1d(grids.get("tasks", np.array([])))]
    missing += [f"{t}_{k}" for t in tasks for k in TASK_GRID_KEYS if f"{t}_{k}" not in grids]
    if missing:
        raise DataError(f"{path} lacks key(s) {', '.join(missing)}; {_rerun_hint(path)}")
    grids["tasks"] = np.atleast_1d(grids["tasks"])
    shape = tuple(int(n) for n in np.ravel(grids["grid_shape"]))
    axes = {k: len(np.ravel(grids[f"error_{k}"])) for k in ERROR_NAMES}
    expected = {
        "grid_lower": (3,),
        "grid_upper": (3,),
        "grid_shape": (3,),
        "prior": shape,
        "example_truth": (3,),
        "example_posterior": shape,
    }
    for t in tasks:
        n_trials = len(grids[f"{t}_trial_errors"])
        expected |= {
            f"{t}_trial_errors": (n_trials, 3),
            f"{t}_trial_outcomes": (n_trials,),
            f"{t}_example_probabilities": shape,
            f"{t}_example_best": (3,),
        }
        expected |= {f"{t}_{key}": (axes[a], axes[b]) for key, (a, b) in PHI_SLICES.items()}
    bad = [
        f"{k} {grids[k].shape} (expected {v})" for k, v in expected.items() if grids[k].shape != v
    ]
    if grids["sensing_states"].ndim != 2 or grids["sensing_states"].shape[1:] != (3,):
        bad.append(f"sensing_states {grids['sensing_states'].shape} (expected (N, 3))")
    if grids["example_id"].size != 1:
        bad.append(f"example_id {grids['example_id'].shape} (expected one 'session:grasp')")
    if bad:
        raise DataError(f"{path}: wrong shape of {'; '.join(bad)}; {_rerun_hint(path)}")
    for t in tasks:
        grids[f"{t}_trial_outcomes"] = grids[f"{t}_trial_outcomes"].astype(bool)
    return grids


def _rule_problems(task: str, rule: str, result) -> list[str]:
    """What one rule's entry of ``postgrasp.json`` lacks, as ``tasks.T.R.key`` names."""
    where = f"tasks.{task}.{rule}"
    if not isinstance(result, dict):
        return [where]
    problems = [f"{where}.{k}" for k in RULE_ENTRY_KEYS if k not in result]
    for list_key, keys in (("calibration", CALIBRATION_KEYS), ("rejection", REJECTION_KEYS)):
        rows = result.get(list_key, [])
        if not isinstance(rows, list):
            problems.append(f"{where}.{list_key}")
            continue
        problems += [
            f"{where}.{list_key}[{i}].{k}"
            for i, row in enumerate(rows)
            if row is not None  # an empty bin may be null
            for k in keys
            if not isinstance(row, dict) or k not in row
        ]
    return problems


def _read_summary(path: Path) -> dict:
    """``postgrasp.json``, with the keys the views read checked."""
    try:
        summary = read_json(path)
    except FileNotFoundError:
        raise DataError(f"{path} not found: {_rerun_hint(path)}") from None
    except DataError as e:
        why = e.__cause__  # None: JSON, but not an object
        if why is None:
            raise DataError(f"{path} lacks key 'tasks' (a mapping); {_rerun_hint(path)}") from None
        raise DataError(
            f"{path} is unreadable ({type(why).__name__}: {why}); {_rerun_hint(path)}"
        ) from why
    try:
        tasks = summary["tasks"]
        problems = [
            p
            for task, result in tasks.items()
            for rule in POSTGRASP_RULES
            for p in _rule_problems(
                task, rule, result.get(rule) if isinstance(result, dict) else None
            )
        ]
    except (KeyError, TypeError, AttributeError):
        raise DataError(f"{path} lacks key 'tasks' (a mapping); {_rerun_hint(path)}") from None
    if not tasks:
        raise DataError(f"{path} has no tasks; {_rerun_hint(path)}")
    if problems:
        shown = ", ".join(problems[:6]) + (" ..." if len(problems) > 6 else "")
        raise DataError(f"{path} lacks key(s) {shown}; {_rerun_hint(path)}")
    return summary


def read_postgrasp_results(out_dir: Path) -> PostgraspResults:
    """Read and check ``postgrasp.json`` and ``postgrasp_grids.npz`` of one evaluation.

    Raises
    ------
    DataError
        A file is missing, unreadable, lacks a key or has an array of the wrong shape
        (the message names the file and the key), or the two files list different tasks.
    """
    out_dir = Path(out_dir)
    summary = _read_summary(out_dir / RESULT_FILE)
    grids = _read_grids(out_dir / GRIDS_FILE)
    results = PostgraspResults(out_dir, summary, grids)
    stray = [t for t in results.tasks if t not in summary["tasks"]]
    if stray:
        raise DataError(
            f"{out_dir / GRIDS_FILE} has task(s) {stray} that {RESULT_FILE} lacks "
            f"(files of different runs?); {_rerun_hint(out_dir / RESULT_FILE)}"
        )
    return results


def load_postgrasp(session_dir: Path) -> tuple[PostgraspResults | None, str]:
    """The session's post-grasp results (``derived/postgrasp/``), or None with a note."""
    out_dir = Path(session_dir) / POSTGRASP_DIR
    if not (out_dir / GRIDS_FILE).exists():
        return None, f"no post-grasp results ({POSTGRASP_DIR / GRIDS_FILE} not found)"
    try:
        return read_postgrasp_results(out_dir), ""
    except DataError as e:
        return None, f"post-grasp results not shown: {e}"
