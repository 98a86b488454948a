"""Synthetic derived results written to the contracts of ``derived/`` (shared by tests)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from grasplog.schemas.recording.layout import grasp_files, load_session
from grasplog.schemas.recording.reader import read_grasp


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
    """Synthetic ``derived/postgrasp`` artifacts on a 4 x 3 x 5 grid (the eval's contract)."""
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
