"""Derived replay artefacts next to the session (rebuildable from the MCAP files).

``<session>/derived/replay/`` holds

* ``models.pkl`` -- the fitted M_i, the split (by session id and grasp id) and the config;
* ``table.json`` -- Table I for this data (tuned and held-out tau, CIs, P_i, cut-offs);
  infinite or undefined numbers are ``null``, explained under ``null_values``;
* ``cutoffs.json`` -- the tuned cut-offs per n, in the format ``--thresholds`` reads;
* ``probabilities.parquet`` -- p_i, pi_i and the abort decision of every grasp and n:
  ``aborted`` is true at the abort point t_i < T where rule (1) stopped the grasp (what
  the table counts as aborted); ``rejected`` is true at t_n = T when rule (1) fires
  there (the grasp ran to the end and counts as failed, whatever it held);
* ``information.json`` -- the information curve: AUC, Brier score and ECE of p_i per
  abort point on cross-fitted and held-out grasps.

``cutoffs.json`` names the ``models.pkl`` it was tuned with (by checksum) and the
signature layout, so ``--thresholds`` never applies cut-offs to other models.

Every file is written with :func:`grasplog.schemas.ground.files.atomic_write`.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import polars as pl
from grasplog.replay.chain import abort_indices
from grasplog.replay.config import ReplayConfig
from grasplog.replay.layout import Layout, layout_of
from grasplog.replay.protocol import ReplayResult, TableRow, run_protocol
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.files import (
    atomic_bytes,
    atomic_write,
    load_versioned_pickle,
    missing_columns,
    of_session,
    read_json,
    read_parquet,
    versioned_pickle,
)
from grasplog.schemas.ground.progress import Progress
from grasplog.schemas.recording.layout import DERIVED as RECORDING_DERIVED

DERIVED = Path(RECORDING_DERIVED, "replay")
MODELS_FILE = "models.pkl"
TABLE_FILE = "table.json"
CUTOFFS_FILE = "cutoffs.json"
PROBABILITIES_FILE = "probabilities.parquet"
INFORMATION_FILE = "information.json"
FORMAT_VERSION = 2


def derived_dir(session_dir: Path) -> Path:
    return Path(session_dir) / DERIVED


def json_safe(value, reasons: dict | None = None, key: str = ""):
    """``value`` with every non-finite float replaced by ``None`` (JSON has no inf/NaN).

    Where ``reasons`` is given, ``reasons[key_path]`` says what the ``None`` stood for:
    ``"infinite: no grasp reaches success"`` or ``"undefined"``.
    """
    if isinstance(value, dict):
        return {k: json_safe(v, reasons, f"{key}.{k}" if key else str(k)) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v, reasons, f"{key}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isfinite(v):
            return v
        if reasons is not None:
            reasons[key] = (
                "infinite: with these cut-offs no grasp reaches success"
                if v > 0
                else ("undefined (not a number)" if math.isnan(v) else "minus infinity")
            )
        return None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _json_bytes(doc: dict) -> bytes:
    reasons: dict[str, str] = {}
    safe = json_safe(doc, reasons)
    if reasons:
        safe["null_values"] = reasons
    return (json.dumps(safe, indent=2, allow_nan=False) + "\n").encode()


def _row_dict(row: TableRow) -> dict:
    d = {
        "n": row.n,
        "policy": row.policy or None,
        "cutoffs": row.cutoffs,
        "search_seconds": row.search_seconds,
        "tau_tuned": row.tuned.tau,
        "tau_tuned_ci": list(row.tuned.tau_ci),
        "P_tuned": row.tuned.P,
        "improvement_tuned": row.improvement_tuned,
        "tau_monte_carlo": row.tau_monte_carlo,
        "tau_stopping_tuned": row.stopping_tuned,
        "tau_stopping_holdout": row.stopping_holdout,
        "tuned": row.tuned.as_dict(),
    }
    if row.cv:
        d.update(tau_cv=row.tau_cv, cv=row.cv, confidence_vs_never=row.confidence)
    if row.holdout is not None:
        d.update(
            tau_holdout=row.holdout.tau,
            tau_holdout_ci=list(row.holdout.tau_ci),
            P_holdout=row.holdout.P,
            improvement_holdout=row.improvement_holdout,
            holdout=row.holdout.as_dict(),
        )
    return d


def _curves(by_n: dict) -> dict:
    """``{n: {part: [PointQuality]}}`` as JSON-ready dicts."""
    return {
        str(n): {part: [q.as_dict() for q in curve] for part, curve in parts.items()}
        for n, parts in by_n.items()
    }


def replay_and_save(
    data, success, config: ReplayConfig, out: Path, progress: Progress | None = None
) -> ReplayResult:
    """Section V on the grasps of ``data`` (a
    :class:`grasplog.schemas.recording.reader.SessionData`) labelled ``success``: run the
    protocol and write its artefacts into ``out``, as ``grasplog replay`` does. The one
    path from read grasps to a saved replay (the API's ``replay_sessions`` and a study's
    trials both take it)."""
    result = run_protocol(data.signature, success, config, progress=progress, rate=data.rate)
    scene = json.loads(data.records[0].metadata.get("scene", "null"))
    save_replay(out, result, data.session_ids, data.grasp_ids, success, layout_of(data), scene)
    return result


def save_replay(
    out: Path,
    result: ReplayResult,
    session_ids,
    grasp_ids,
    success,
    layout: Layout,
    scene: dict | None = None,
) -> Path:
    """Write every artefact of a replay run into ``out``; returns ``out``."""
    out = Path(out)
    T = layout.grasp_duration
    keys = [(str(s), int(g)) for s, g in zip(session_ids, grasp_ids, strict=True)]
    split = result.split
    models = {
        "config": asdict(result.config),
        "models": result.models,
        "split": {
            name: [keys[i] for i in getattr(split, name)] for name in ("train", "tune", "holdout")
        },
        "folds": None if split.folds is None else split.folds.tolist(),
        "layout": asdict(layout),
        "scene": scene,  # the scene parameters of the grasps (a live run simulates them)
    }
    model_bytes = versioned_pickle(models, FORMAT_VERSION)
    atomic_bytes(out / MODELS_FILE, model_bytes)
    model_sha256 = hashlib.sha256(model_bytes).hexdigest()
    table = {
        "format": FORMAT_VERSION,
        "protocol": result.config.protocol,
        "config": asdict(result.config),
        "grasps": {name: len(getattr(split, name)) for name in ("train", "tune", "holdout")},
        "baseline_tau": result.baseline_tau,
        "baseline_tau_holdout": result.baseline_tau_holdout,
        "recommended_n": result.recommended,
        "seconds": result.seconds,
        "rows": [_row_dict(r) for r in result.rows],
    }
    atomic_bytes(out / TABLE_FILE, _json_bytes(table))
    if result.information:
        info = {
            "format": FORMAT_VERSION,
            "classifier": result.config.classifier,
            "compare": result.config.compare,
            "curves": _curves({n: v for n, v in result.information.items() if n != "compare"}),
            "compare_curves": _curves(result.information.get("compare", {})),
        }
        atomic_bytes(out / INFORMATION_FILE, _json_bytes(info))
    rec = result.recommended_row
    policy = {
        "format": FORMAT_VERSION,
        "abort_cost": result.config.abort_cost,
        "recommended": None
        if rec is None
        else {"n": rec.n, "policy": rec.policy, "never_abort": rec.policy == "never"},
        "policies": {str(r.n): r.policy or result.config.search for r in result.rows},
        "cutoffs": {str(r.n): r.cutoffs for r in result.rows},
        "models": {"file": MODELS_FILE, "sha256": model_sha256},
        "layout": asdict(layout),
    }
    atomic_bytes(out / CUTOFFS_FILE, _json_bytes(policy))
    labels = split.labels(len(keys))
    frames = []
    for row in result.rows:
        p = result.probabilities[row.n]
        K, n = p.shape
        first = abort_indices(p, np.asarray(row.cutoffs))
        i = np.tile(np.arange(n), K)
        k = np.repeat(np.arange(K), n)
        fired = first[k] == i
        frames.append(
            pl.DataFrame(
                {
                    "session_id": [keys[j][0] for j in k],
                    "grasp_id": np.asarray([keys[j][1] for j in k], dtype=np.int64),
                    "split": [labels[j] for j in k],
                    "n": np.full(K * n, n, dtype=np.int64),
                    "abort_point": (i + 1).astype(np.int64),
                    "t": (i + 1) * T / n,
                    "p": p.ravel(),
                    "cutoff": np.tile(np.asarray(row.cutoffs), K),
                    "aborted": fired & (i < n - 1),
                    "rejected": fired & (i == n - 1),
                    "success": np.asarray(success)[k],
                }
            )
        )
    table = pl.concat(frames)
    atomic_write(out / PROBABILITIES_FILE, table.write_parquet)
    return out


#: what :func:`load_models` says when the models are missing or unusable
MODELS_WHAT = "fitted replay models"
MODELS_REMEDY = "run 'grasplog replay SESSION' (it fits the models that cut-offs re-apply)"


def load_models(out: Path) -> dict:
    """The fitted models and split of an earlier replay, with a clear error if absent.

    Raises
    ------
    DataError
        ``models.pkl`` is missing, unreadable or of another format version.
    """
    return load_versioned_pickle(
        Path(out) / MODELS_FILE, FORMAT_VERSION, MODELS_WHAT, MODELS_REMEDY
    )


@dataclass
class Policy:
    """A cut-offs file with the models it was tuned with (``--thresholds``)."""

    path: Path
    cutoffs: dict[int, np.ndarray]
    abort_cost: float | None
    saved: dict  # load_models() of the models the cut-offs belong to
    layout: Layout
    policies: dict[int, str]
    sha256: str = ""  # of the models file
    recommended: dict | None = None  # {"n", "policy", "never_abort"} of the replay run


def load_policy(path: Path) -> Policy:
    """A replay run's cut-offs and the models they were tuned with, checked to belong together.

    ``path`` is a ``cutoffs.json`` (the models are the ``models.pkl`` beside it, as named
    in the file) or the directory of a replay run.
    """
    path = Path(path)
    if not path.exists():
        raise DataError(
            f"{path}: no such replay run or cutoffs.json (run 'grasplog replay SESSION' to make one)"
        )
    if path.is_dir():
        path = path / CUTOFFS_FILE
    cutoffs, cost, doc = read_thresholds(path)
    ref = doc.get("models") if isinstance(doc, dict) else None
    if not isinstance(ref, dict) or "sha256" not in ref:
        raise DataError(
            f"{path}: names no models (a bare list of cut-offs means nothing without the "
            "models that produced the p_i); pass the cutoffs.json of a replay run, or add "
            '"models": {"file": "models.pkl", "sha256": ...} from that run'
        )
    model_path = path.parent / str(ref.get("file", MODELS_FILE))
    if not model_path.is_file():
        raise DataError(f"{path}: its models {model_path} are missing; re-run 'grasplog replay'")
    model_bytes = model_path.read_bytes()
    if hashlib.sha256(model_bytes).hexdigest() != ref["sha256"]:
        raise DataError(
            f"{path} was tuned with other models than {model_path} (checksum differs): "
            "a replay run was overwritten or files were mixed; re-run 'grasplog replay'"
        )
    saved = load_versioned_pickle(
        model_path, FORMAT_VERSION, MODELS_WHAT, MODELS_REMEDY, data=model_bytes
    )
    layout = Layout(**{**saved["layout"], "channels": tuple(saved["layout"]["channels"])})
    policies = {int(k): str(v) for k, v in (doc.get("policies") or {}).items()}
    return Policy(
        path, cutoffs, cost, saved, layout, policies, str(ref["sha256"]), doc.get("recommended")
    )


def read_thresholds(path: Path) -> tuple[dict[int, np.ndarray], float | None, dict]:
    """Read a cut-offs file (what :func:`load_policy` reads first): ``{"cutoffs": [..]}``
    or ``{"cutoffs": {"n": [..], ...}}``; ``({n: cutoffs}, abort_cost or None, the
    document)``, or a DataError naming what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such thresholds file")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataError(f"{path}: not valid JSON ({e})") from e
    raw = doc.get("cutoffs") if isinstance(doc, dict) else doc
    if isinstance(raw, list):
        raw = {str(len(raw)): raw}
    if not isinstance(raw, dict) or not raw:
        raise DataError(
            f'{path}: expected {{"cutoffs": [pi_1, ..., pi_n]}} or {{"cutoffs": {{"n": [...]}}}}'
        )
    out = {}
    for key, values in raw.items():
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            arr = np.asarray([np.nan])
        if arr.ndim != 1 or not key.isdigit() or int(key) != len(arr):
            raise DataError(f"{path}: cut-offs for n = {key} must be a list of {key} numbers")
        if np.any(~np.isfinite(arr)) or np.any((arr < 0) | (arr > 1)):
            raise DataError(f"{path}: cut-offs for n = {key} must lie in [0, 1]")
        out[int(key)] = arr
    cost = doc.get("abort_cost") if isinstance(doc, dict) else None
    if cost is not None and (
        not isinstance(cost, (int, float)) or not math.isfinite(cost) or cost < 0
    ):
        raise DataError(f"{path}: abort_cost must be a number >= 0")
    return out, cost, doc


REPLAY_PROBABILITIES = DERIVED / PROBABILITIES_FILE
REPLAY_TABLE = DERIVED / TABLE_FILE

PROBABILITY_COLUMNS = ("grasp_id", "n", "abort_point", "t", "p", "cutoff", "aborted", "success")
TABLE_KEYS = ("n", "tau_tuned", "tau_holdout")


def load_probabilities(
    session_dir: Path, session_id: str, grasp_ids: list[int], abort_points: int | None
) -> tuple[pl.DataFrame | None, int | None, str]:
    """Replay's p(t) rows for the viewed grasps at one n (default: the largest n).

    Returns ``(rows or None, n, note)``; the note says why nothing is shown.

    Raises
    ------
    DataError
        ``abort_points`` was asked for but the file has no rows of that n.
    """
    path = Path(session_dir) / REPLAY_PROBABILITIES
    if not path.exists():
        return None, None, f"no replay results ({REPLAY_PROBABILITIES} not found): no p(t) panel"
    frame, why = read_parquet(path)
    if frame is None:
        return None, None, f"{why}: no p(t) panel"
    missing = missing_columns(frame, PROBABILITY_COLUMNS)
    if missing:
        return None, None, f"{REPLAY_PROBABILITIES} lacks columns {missing}: no p(t) panel"
    available = sorted(int(n) for n in frame["n"].unique())
    n = max(available) if abort_points is None else int(abort_points)
    if n not in available:
        raise DataError(
            f"{path}: no results for {n} abort points; it has n = " + ", ".join(map(str, available))
        )
    rows = of_session(frame.filter(pl.col("n") == n), session_id, grasp_ids)
    if rows.is_empty():
        return None, n, f"{REPLAY_PROBABILITIES} has no rows for the viewed grasps"
    return rows.sort("grasp_id", "abort_point"), n, ""


def load_tau_table(session_dir: Path) -> tuple[dict | None, str]:
    """Replay's tau-vs-n table (``derived/replay/table.json``), or None with a note."""
    path = Path(session_dir) / REPLAY_TABLE
    try:
        table = read_table(path.parent)
        rows = table["rows"]
        bad = [k for k in TABLE_KEYS if any(k not in r for r in rows)]
    except FileNotFoundError:  # not a file (or gone since)
        return None, f"no replay table ({REPLAY_TABLE} not found): no tau-vs-n plot"
    except DataError as e:  # read_json's: the cause is the JSON error, if any
        why = e.__cause__
        detail = f"{type(why).__name__}: {why}" if why else "not a JSON object"
        return None, f"{REPLAY_TABLE} is unreadable ({detail}): no tau plot"
    except (KeyError, TypeError) as e:
        return None, f"{REPLAY_TABLE} is unreadable ({type(e).__name__}: {e}): no tau plot"
    if bad or not rows:
        return None, f"{REPLAY_TABLE} rows lack {bad or 'rows'}: no tau-vs-n plot"
    table["rows"] = sorted(rows, key=lambda r: r["n"])
    return table, ""


def read_table(out: Path) -> dict:
    """``table.json`` of the replay run in ``out`` (FileNotFoundError if absent)."""
    return read_json(Path(out) / TABLE_FILE)


def read_information(out: Path) -> dict:
    """``information.json`` of the replay run in ``out`` (FileNotFoundError if absent)."""
    return read_json(Path(out) / INFORMATION_FILE)


def read_probabilities(
    out: Path, session_id: str | None = None, n: int | None = None, split: str | None = None
) -> pl.DataFrame:
    """``probabilities.parquet`` of the replay run in ``out``: the rows of ``session_id``
    (where the table names sessions), ``n`` abort points and ``split``, each if given.

    Raises
    ------
    FileNotFoundError
        No such file: replay has not run.
    """
    path = Path(out) / PROBABILITIES_FILE
    if not path.is_file():
        raise FileNotFoundError(2, "not found", str(path))
    frame = pl.read_parquet(path)
    if session_id is not None and "session_id" in frame.columns:
        frame = frame.filter(pl.col("session_id") == session_id)
    if n is not None:
        frame = frame.filter(pl.col("n") == n)
    if split is not None:
        frame = frame.filter(pl.col("split") == split)
    return frame


def replay_splits(session_dir: Path, session_id: str) -> dict[int, str]:
    """grasp id -> its replay split (``train`` / ``tune`` / ``holdout``...), {} if replay has
    not run (or its table is unreadable)."""
    path = derived_dir(session_dir) / PROBABILITIES_FILE
    if not path.is_file():
        return {}
    try:
        frame = (
            pl.scan_parquet(path)
            .filter(pl.col("session_id") == session_id)
            .select("grasp_id", "split")
            .unique("grasp_id")
            .collect()
        )
    except (OSError, pl.exceptions.PolarsError):
        return {}
    return dict(zip(frame["grasp_id"].to_list(), frame["split"].to_list(), strict=True))
