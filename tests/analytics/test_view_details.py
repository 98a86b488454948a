"""Small things of the figures: montage labels, colour legends, grasp names, thin data, no data."""

from __future__ import annotations

import shutil
import types

import numpy as np
from derived_results import write_postgrasp_results
from grasplog.analytics.postgrasp.files import PHI_SLICES, read_postgrasp_results
from grasplog.analytics.postgrasp.plots import prior_figure
from grasplog.analytics.view.images import NO_DATA_RGB, colormap
from grasplog.analytics.vision.montage import LABEL_HEIGHT, MARKER_LEGEND, step_montage
from grasplog.schemas.recording.layout import load_session


def test_montage_labels_sit_above_the_tiles_and_the_colours_have_a_legend():
    rng = np.random.default_rng(0)
    h, w = 40, 320  # the palm camera frame is 320 wide
    steps = {
        k: rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
        for k in ("background", "colour", "edges", "markers")
    }
    frame, calib = (rng.integers(0, 255, (h, w, 3), dtype=np.uint8) for _ in range(2))
    out = step_montage(frame, calib, types.SimpleNamespace(steps=steps), "grasp 1")
    assert out.shape == (2 * (h + LABEL_HEIGHT) + LABEL_HEIGHT, 3 * w, 3)
    top = h + 2 * LABEL_HEIGHT  # second row of tiles, below its label strip
    np.testing.assert_array_equal(out[top : top + h, 2 * w :], steps["markers"])  # "count N" kept
    np.testing.assert_array_equal(out[LABEL_HEIGHT : LABEL_HEIGHT + h, :w], frame)
    legend = out[-LABEL_HEIGHT:].reshape(-1, 3)
    for colour, _ in MARKER_LEGEND:
        assert (legend == colour).all(axis=1).any(), colour  # a swatch of every overlay colour


def test_phi_outside_the_trials_is_no_data_not_zero(tmp_path):
    out = write_postgrasp_results(tmp_path, tasks=("place",))
    res = read_postgrasp_results(out)
    errors = res.task("place", "trial_errors")
    axes = res.error_axes()
    k = {"axial": 0, "lateral": 1, "tilt": 2}
    for key, (a, b) in PHI_SLICES.items():
        phi = res.phi_measured("place", key)
        raw = res.task("place", key)
        for i, ea in enumerate(axes[a]):
            for j, eb in enumerate(axes[b]):
                inside = errors[:, k[a]].min() <= ea <= errors[:, k[a]].max()
                inside &= errors[:, k[b]].min() <= eb <= errors[:, k[b]].max()
                assert (phi[i, j] == raw[i, j]) if inside else np.isnan(phi[i, j])
        assert np.isnan(phi).any()  # the synthetic box is narrower than the slice axes
        rgb = colormap(phi, vmax=1.0)
        assert ((rgb == NO_DATA_RGB).all(axis=2) == np.isnan(phi)).all()


def test_thin_sensing_data_is_flagged_and_grasps_are_named(tmp_path, tiny_session):
    out = write_postgrasp_results(tmp_path, tasks=("place",))
    res = read_postgrasp_results(out)
    assert len(res.grids["sensing_states"]) == 20
    fig = prior_figure(res)
    assert "warning" in fig.get_suptitle() and "20 grasps" in fig.get_suptitle()
    assert res.example_name == "grasp 3 of session abc"  # not in a session: its id, shortened
    session = tmp_path / "s7"
    session.mkdir()
    sid = load_session(tiny_session)["session_id"]
    shutil.copy(tiny_session / "session.json", session / "session.json")
    grids = dict(np.load(out / "postgrasp_grids.npz"))
    grids["example_id"] = np.array(f"{sid}:4")
    post = session / "derived" / "postgrasp"
    post.mkdir(parents=True)
    np.savez(post / "postgrasp_grids.npz", **grids)
    (post / "postgrasp.json").write_text((out / "postgrasp.json").read_text())
    assert read_postgrasp_results(post).example_name == "grasp 4 of s7"
