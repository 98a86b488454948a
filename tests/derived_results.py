"""Synthetic derived results written to the contracts of ``derived/`` (shared by tests)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from grasplog.schemas.recording.layout import grasp_files, load_session
from grasplog.schemas.recording.reader import read_grasp


def write_replay_run(session: Path, ns=(1, 2, 4), seed: int = 3) -> Path:
    """``derived/replay`` of ``session`` written by the replay's own writer (``save_replay``).

    Only the p_i are invented (uniform at random: the tiny session is too small to fit
    models); the split, the evaluation of every cut-off (Prop. 1 with its bootstrap CI),
    the information curves and the files are the protocol's. n = 2 aborts at its first
    abort point below p = 0.5; n = 4's cut-offs abort every grasp, so its held-out tau is
    infinite (written as null with its reason). Returns the run's directory."""
    from grasplog.replay.artifacts import derived_dir, save_replay
    from grasplog.replay.config import ReplayConfig
    from grasplog.replay.information import information_curve
    from grasplog.replay.layout import layout_of
    from grasplog.replay.models import AbortPointModels
    from grasplog.replay.protocol import ReplayResult, Split, TableRow, evaluate_cutoffs
    from grasplog.schemas.recording.reader import read_session

    data = read_session(session)
    success = data.success
    K = len(success)
    hold = np.arange(K)[::3]
    train = np.setdiff1d(np.arange(K), hold)
    folds = np.zeros(K, dtype=int)
    folds[train] = np.arange(len(train)) % 2
    split = Split(train=train, tune=train, holdout=hold, folds=folds[train])
    cfg = ReplayConfig(abort_points=tuple(ns), folds=2, bootstrap=50)
    rng = np.random.default_rng(seed)
    rows, probabilities, information = [], {}, {}
    for n in ns:
        p = rng.uniform(size=(K, n))
        cutoffs = np.zeros(n)
        if n == 2:
            cutoffs[0] = 0.5
        elif n == 4:
            cutoffs[:] = 1.0
        tuned = evaluate_cutoffs(p[train], success[train], cutoffs, cfg.abort_cost, 50)
        held = evaluate_cutoffs(p[hold], success[hold], cutoffs, cfg.abort_cost, 50)
        rows.append(TableRow(n=n, cutoffs=[float(c) for c in cutoffs], search_seconds=0.0,
                             tuned=tuned, holdout=held, tau_monte_carlo=tuned.tau,
                             policy="never" if n == 1 else "exact",
                             cv={"never": tuned.tau}))  # fmt: skip
        probabilities[n] = p
        information[n] = {
            "crossfit": information_curve(p[train], success[train]),
            "holdout": information_curve(p[hold], success[hold]),
        }
    never = evaluate_cutoffs(probabilities[1][:, :1], success, np.zeros(1), cfg.abort_cost, 0).tau
    models = AbortPointModels(n_samples=data.signature.shape[1], classifier="rvm", variance=0.95)
    result = ReplayResult(cfg, split, models, rows, probabilities, never, never,
                          information=information, recommended=ns[1])  # fmt: skip
    out = derived_dir(session)
    save_replay(out, result, data.session_ids, data.grasp_ids, success, layout_of(data))
    return out


def fit_postgrasp(session: Path, tasks=("place", "insert")) -> Path:
    """``derived/postgrasp`` of ``session`` as ``grasplog postgrasp run`` writes it: the
    framework fitted and validated by ``evaluate_states`` (real task trials in MuJoCo) and
    saved by its writers. Only the in-hand states are synthetic (a sensor map of the state
    plus noise): the tiny session holds too few single-marker grasps. Returns the directory."""
    from grasplog.analytics.postgrasp.config import EvalConfig
    from grasplog.analytics.postgrasp.evaluation import evaluate_states
    from grasplog.analytics.postgrasp.files import save_evaluation, save_grids, save_models
    from grasplog.analytics.postgrasp.states import GraspStates

    rng = np.random.default_rng(0)
    n = 40
    x = np.c_[rng.uniform(-0.02, 0.02, (n, 2)), rng.uniform(0, np.pi, n)]
    feats = np.c_[x[:, 0] * 20, x[:, 1] * 20, np.cos(2 * x[:, 2]), np.sin(2 * x[:, 2])]
    z = np.c_[feats, feats[:, 0] + feats[:, 1]] + rng.normal(0, 0.02, (n, 5))
    states = GraspStates(x, x.copy(), z, [("synthetic", i) for i in range(n)])
    cfg = EvalConfig(tasks=tuple(tasks), n_sensing=30, n_trials=40, n_validation=10, seed=1,
                     grid_shape=(8, 8, 6), bins=5)  # fmt: skip
    out = Path(session) / "derived" / "postgrasp"
    ev = evaluate_states(states, cfg, out=out)
    for write in (save_models, save_grids, save_evaluation):
        write(ev, out)
    return out


def replay_probability_rows(session: Path, ns, values) -> list[dict]:
    """Rows of ``derived/replay/probabilities.parquet`` (held-out split): one per grasp of
    ``session``, n of ``ns`` and abort point i; ``values(rec, n, i)`` gives the row's
    other columns (t, p, cutoff, aborted, ..., success)."""
    sid = load_session(session)["session_id"]
    rows = []
    for path in grasp_files(session):
        rec = read_grasp(path, images=False)
        for n in ns:
            for i in range(1, n + 1):
                key = {"session_id": sid, "grasp_id": rec.grasp_id, "split": "holdout"}
                rows.append(key | {"n": n, "abort_point": i} | values(rec, n, i))
    return rows


def write_postgrasp_results(session: Path, tasks=("place", "insert")) -> Path:
    """Synthetic ``derived/postgrasp`` artifacts on a 4 x 3 x 5 grid (the eval's contract),
    for the readers' edge cases a fit does not promise: trials whose errors cover less than
    the φ axes, a prior from 20 sensing grasps.  Fitted results: :func:`fit_postgrasp`."""
    rng = np.random.default_rng(1)
    out = session / "derived" / "postgrasp"
    out.mkdir(parents=True, exist_ok=True)
    shape = (4, 3, 5)

    def rule() -> dict:
        bins = [
            {
                "bin": [0.0, 0.5],
                "count": 7,
                "mean_predicted": 0.3,
                "observed": 0.4,
                "ci": [0.2, 0.6],
            },
            {
                "bin": [0.5, 1.0],
                "count": 0,
                "mean_predicted": None,
                "observed": None,
                "ci": [None, None],
            },
        ]
        rejection = [
            {
                "fraction": f,
                "n_accepted": int(8 * (1 - f)),
                "success_rate": 0.5 + f / 2,
                "ci": [0.3, 0.8],
                "threshold": f,
            }
            for f in (0.0, 0.25, 0.5)
        ]
        return {
            "success_rate": 0.5,
            "accepted_success_rate": 0.6,
            "ece": 0.04,
            "calibration": bins,
            "rejection": rejection,
        }

    summary = {
        "config": {"tasks": list(tasks), "threshold": 0.5},
        "tasks": {t: {"phi0": 0.9, "belief": rule(), "most_likely": rule()} for t in tasks},
    }
    (out / "postgrasp.json").write_text(json.dumps(summary))
    axes = {"axial": np.linspace(-0.02, 0.02, 5), "lateral": np.linspace(-0.02, 0.02, 4)}
    axes["tilt"] = np.linspace(-0.3, 0.3, 3)
    arrays = {
        "grid_lower": np.array([-0.02, -0.01, 0.0]),
        "grid_upper": np.array([0.02, 0.01, np.pi]),
        "grid_shape": np.array(shape),
        "prior": rng.uniform(0, 1, shape),
        "sensing_states": rng.uniform(-0.01, 0.01, (20, 3)),
        "example_id": np.array("abc:3"),
        "example_truth": np.array([0.004, -0.002, 1.0]),
        "example_posterior": rng.uniform(0, 1, shape),
        "tasks": np.array(tasks),
    } | {f"error_{k}": v for k, v in axes.items()}
    for t in tasks:
        arrays |= {
            f"{t}_trial_errors": rng.uniform(-0.02, 0.02, (10, 3)),
            f"{t}_trial_outcomes": rng.uniform(0, 1, 10) < 0.5,
            f"{t}_phi_lateral_tilt": rng.uniform(0, 1, (4, 3)),
            f"{t}_phi_axial_tilt": rng.uniform(0, 1, (5, 3)),
            f"{t}_phi_axial_lateral": rng.uniform(0, 1, (5, 4)),
            f"{t}_example_probabilities": rng.uniform(0, 1, shape),
            f"{t}_example_best": np.array([0.005, 0.0, 0.9]),
        }
    np.savez(out / "postgrasp_grids.npz", **arrays)
    return out
