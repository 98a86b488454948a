"""The post-grasp figures (:mod:`grasplog.analytics.postgrasp.plots`) drawn from synthetic artifacts.

The artifacts are small files written to the contract of ``grasplog postgrasp run``
(``postgrasp.json`` as :func:`grasplog.analytics.postgrasp.files.to_dict` writes it, and
``postgrasp_grids.npz``); the figures are read back as images with OpenCV.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from grasplog.analytics.postgrasp.files import read_postgrasp_results
from grasplog.analytics.postgrasp.plots import figures, requirement_figure, write_plots
from grasplog.schemas.ground.errors import DataError

TASKS = ("place", "drop")
GRID_LOWER = (-0.03, -0.02, 0.0)  # m, m, rad
GRID_UPPER = (0.03, 0.02, np.pi)
GRID_SHAPE = (6, 5, 8)


def _centres() -> list[np.ndarray]:
    h = (np.array(GRID_UPPER) - GRID_LOWER) / GRID_SHAPE
    return [
        lo + (np.arange(n) + 0.5) * s for lo, n, s in zip(GRID_LOWER, GRID_SHAPE, h, strict=True)
    ]


def _bump(centre, widths) -> np.ndarray:
    """A smooth density on the grid around ``centre`` (theta periodic)."""
    x, y, t = np.meshgrid(*_centres(), indexing="ij")
    dt = (t - centre[2] + np.pi / 2) % np.pi - np.pi / 2
    return np.exp(
        -(((x - centre[0]) / widths[0]) ** 2)
        - ((y - centre[1]) / widths[1]) ** 2
        - (dt / widths[2]) ** 2
    )


def _phi(e: np.ndarray, top: float) -> np.ndarray:
    """A requirement that falls off with |e| (Fig. 3 centre)."""
    e = np.asarray(e, dtype=float)
    return top * np.exp(
        -((e[..., 0] / 0.012) ** 2) - (e[..., 1] / 0.008) ** 2 - (e[..., 2] / 0.2) ** 2
    )


def _rule(rng: np.random.Generator, n_bins: int = 5) -> dict:
    """One decision rule's results in the shape of ``postgrasp.json``; the last bin empty."""
    edges = np.linspace(0, 1, n_bins + 1)
    calibration = []
    for b in range(n_bins):
        if b == n_bins - 1:
            calibration.append(
                {
                    "bin": [edges[b], edges[b + 1]],
                    "count": 0,
                    "mean_predicted": None,
                    "observed": None,
                    "ci": [None, None],
                }
            )
            continue
        mean = (edges[b] + edges[b + 1]) / 2
        observed = float(np.clip(mean + rng.normal(0, 0.05), 0, 1))
        calibration.append(
            {
                "bin": [edges[b], edges[b + 1]],
                "count": int(rng.integers(3, 30)),
                "mean_predicted": mean,
                "observed": observed,
                "ci": [max(0.0, observed - 0.15), min(1.0, observed + 0.15)],
            }
        )
    rejection = [
        {
            "fraction": f,
            "n_accepted": int(60 * (1 - f)),
            "success_rate": 0.5 + 0.3 * f,
            "ci": [0.4 + 0.3 * f, 0.6 + 0.3 * f],
            "threshold": f,
        }
        for f in (0.0, 0.25, 0.5)
    ]
    predicted = rng.uniform(0, 1, 60)
    return {
        "success_rate": 0.5,
        "accepted_success_rate": 0.6,
        "n_aborted": 12,
        "ece": 0.05,
        "calibration": calibration,
        "rejection": rejection,
        "predicted": predicted.tolist(),
        "outcomes": (rng.uniform(0, 1, 60) < predicted).tolist(),
    }


def write_artifacts(out: Path, tasks=TASKS, seed: int = 0) -> Path:
    """Synthetic ``postgrasp.json`` and ``postgrasp_grids.npz`` in ``out``."""
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    summary = {
        "format_version": 1,
        "config": {"tasks": list(tasks), "threshold": 0.5},
        "tasks": {
            t: {
                "trial_success_rate": 0.4,
                "n_trials": 150,
                "phi0": 0.9,
                "belief": _rule(rng),
                "most_likely": _rule(rng),
            }
            for t in tasks
        },
    }
    (out / "postgrasp.json").write_text(json.dumps(summary))
    truth = np.array([0.008, -0.004, 1.0])
    states = np.column_stack(
        [rng.normal(0, 0.01, 200), rng.normal(0, 0.006, 200), rng.uniform(0, np.pi, 200)]
    )
    axial, lateral, tilt = (
        np.linspace(-0.02, 0.02, 21),
        np.linspace(-0.02, 0.02, 17),
        np.linspace(-0.35, 0.35, 15),
    )
    posterior = _bump(truth + [0.003, 0.002, 0.2], (0.01, 0.008, 0.4))
    cell = np.prod((np.array(GRID_UPPER) - GRID_LOWER) / GRID_SHAPE)
    arrays = {
        "grid_lower": np.array(GRID_LOWER),
        "grid_upper": np.array(GRID_UPPER),
        "grid_shape": np.array(GRID_SHAPE),
        "prior": (p := _bump((0, 0, np.pi / 2), (0.015, 0.01, 1.0))) / (p.sum() * cell),
        "sensing_states": states,
        "example_id": np.array("bc8aeca340e04ae0:17"),
        "example_truth": truth,
        "example_posterior": posterior / (posterior.sum() * cell),
        "error_axial": axial,
        "error_lateral": lateral,
        "error_tilt": tilt,
        "tasks": np.array(tasks),
    }
    for k, t in enumerate(tasks):
        top = 0.95 - 0.2 * k
        errors = rng.uniform(-1, 1, (150, 3)) * [0.02, 0.02, 0.35]
        probs = top * posterior / posterior.max()
        best = np.unravel_index(np.argmax(probs), probs.shape)
        arrays |= {
            f"{t}_trial_errors": errors,
            f"{t}_trial_outcomes": rng.uniform(0, 1, len(errors)) < _phi(errors, top),
            f"{t}_phi_lateral_tilt": _phi(
                np.stack(np.broadcast_arrays(0, lateral[:, None], tilt), -1), top
            ),
            f"{t}_phi_axial_tilt": _phi(
                np.stack(np.broadcast_arrays(axial[:, None], 0, tilt), -1), top
            ),
            f"{t}_phi_axial_lateral": _phi(
                np.stack(np.broadcast_arrays(axial[:, None], lateral, 0), -1), top
            ),
            f"{t}_example_probabilities": probs,
            f"{t}_example_best": np.array([c[i] for c, i in zip(_centres(), best, strict=True)]),
        }
    np.savez(out / "postgrasp_grids.npz", **arrays)
    return out


def _rewrite_grids(out: Path, drop: str | None = None, **replace) -> None:
    with np.load(out / "postgrasp_grids.npz") as npz:
        arrays = {k: npz[k] for k in npz.files if k != drop}
    np.savez(out / "postgrasp_grids.npz", **(arrays | replace))


# --------------------------------------------------------------------------- figures


def test_write_plots_draws_every_figure_as_a_non_blank_png(tmp_path):
    out = write_artifacts(tmp_path / "postgrasp")
    paths = write_plots(out)
    names = [p.name for p in paths]
    assert names == [
        "prior.png",
        "posterior_example.png",
        "requirement_place.png",
        "requirement_drop.png",
        "calibration.png",
    ]
    for path in paths:
        assert path.parent == out / "plots"
        img = cv2.imread(str(path))
        assert img is not None, path
        assert img.shape[0] > 300 and img.shape[1] > 600, (path, img.shape)
        assert img.std() > 20, path  # axes, heatmaps and points, not a blank canvas
        assert _colours(img) > 50, path  # colour maps drawn
    assert not list((out / "plots").glob("*.tmp"))


def _colours(img: np.ndarray) -> int:
    """How many distinct colours an 8-bit BGR image holds (each pixel packed into one
    integer: ``np.unique(..., axis=0)`` on the rows takes seconds per figure)."""
    b, g, r = (img[..., k].astype(np.uint32) for k in range(3))
    return len(np.unique((r << 16) | (g << 8) | b))


def _pixels(fig) -> np.ndarray:
    """The figure drawn on its Agg canvas, as an RGB array (what savefig would encode)."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3]


def test_the_figures_follow_the_tasks_of_the_artifacts(tmp_path):
    """One requirement figure per task, and one calibration row per task: the calibration
    figure of one task is shorter than that of two (its size, without drawing it)."""
    two = read_postgrasp_results(write_artifacts(tmp_path / "two"))
    one = read_postgrasp_results(write_artifacts(tmp_path / "one", tasks=("insert",)))
    assert [name for name, _ in figures(one)] == [
        "prior.png",
        "posterior_example.png",
        "requirement_insert.png",
        "calibration.png",
    ]

    def height(res) -> float:
        return dict(figures(res))["calibration.png"](res).get_size_inches()[1]

    assert height(one) < height(two)


def test_the_requirement_figure_shows_the_task_data(tmp_path):
    """Figures of two tasks with different trials and phi are different images."""
    res = read_postgrasp_results(write_artifacts(tmp_path / "postgrasp"))
    place, drop = (_pixels(requirement_figure(res, t)) for t in TASKS)
    assert place.shape == drop.shape
    assert place.std() > 20 and np.mean(place != drop) > 0.01


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize("missing", ["postgrasp.json", "postgrasp_grids.npz"])
def test_a_missing_artifact_is_a_data_error_naming_it(tmp_path, missing):
    out = write_artifacts(tmp_path / "postgrasp")
    (out / missing).unlink()
    with pytest.raises(DataError, match=f"{missing} not found.*grasplog postgrasp run SESSION"):
        write_plots(out)
    assert not (out / "plots").exists()


@pytest.mark.parametrize("key", ["prior", "example_posterior", "drop_phi_axial_tilt", "tasks"])
def test_a_missing_grid_key_is_a_data_error_naming_file_and_key(tmp_path, key):
    out = write_artifacts(tmp_path / "postgrasp")
    _rewrite_grids(out, drop=key)
    with pytest.raises(DataError, match=rf"postgrasp_grids\.npz lacks key\(s\) {key}"):
        write_plots(out)


def test_a_wrong_shape_is_a_data_error_naming_the_key(tmp_path):
    out = write_artifacts(tmp_path / "postgrasp")
    _rewrite_grids(out, place_example_probabilities=np.zeros((6, 5, 7)))
    with pytest.raises(DataError, match=r"place_example_probabilities \(6, 5, 7\)"):
        write_plots(out)


def test_missing_json_keys_and_stale_files_are_data_errors(tmp_path):
    out = write_artifacts(tmp_path / "postgrasp")
    summary = json.loads((out / "postgrasp.json").read_text())
    del summary["tasks"]["drop"]["most_likely"]["calibration"]
    (out / "postgrasp.json").write_text(json.dumps(summary))
    with pytest.raises(
        DataError, match=r"postgrasp\.json lacks key\(s\) tasks\.drop\.most_likely\.calibration"
    ):
        write_plots(out)
    del summary["tasks"]["drop"]
    (out / "postgrasp.json").write_text(json.dumps(summary))
    with pytest.raises(DataError, match=r"has task\(s\) \['drop'\] that postgrasp\.json lacks"):
        write_plots(out)
    (out / "postgrasp.json").write_text("{not json")
    with pytest.raises(DataError, match=r"postgrasp\.json is unreadable"):
        write_plots(out)


def test_an_npz_with_pickled_objects_is_refused(tmp_path):
    out = write_artifacts(tmp_path / "postgrasp")
    _rewrite_grids(out, tasks=np.array([{"place": 1}], dtype=object))
    with pytest.raises(DataError, match=r"postgrasp_grids\.npz is unreadable"):
        write_plots(out)
