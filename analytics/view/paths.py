"""Every Rerun entity path of ``grasplog view``, named once (the table is in docs/view.md)."""

from __future__ import annotations

from grasplog.analytics.postgrasp.slices import PHI_SLICES

# -- per grasp: time series, logged at their sample times
SIGNATURE_SERIES = "grasps/signature"  # the five encoder channels, one entity
PROBABILITY_SERIES = "grasps/probability"
P_SERIES = f"{PROBABILITY_SERIES}/p"  # p_i = P(success) of M_i at the abort points
CUTOFF_SERIES = f"{PROBABILITY_SERIES}/cutoff"  # the cut-off pi_i, a step line
ABORT_SERIES = f"{PROBABILITY_SERIES}/abort"  # p where rule (1) aborted

# -- per grasp: one row each, read latest-at
SIGNATURE_PLOT = "grasps/plot/signature"  # 2D drawings of analytics.view.grasp_plots
PROBABILITY_PLOT = "grasps/plot/probability"
CAMERA = "grasps/camera"  # Transform3D + Pinhole of the palm camera (static)
CALIBRATION = f"{CAMERA}/calibration"  # empty-hand calibration image (static)
FRAME = f"{CAMERA}/frame"  # the recorded palm-camera JPEG
FRAME_TRUTH = f"{FRAME}/truth"  # held markers projected into the frame
FRAME_VISION = f"{FRAME}/vision"  # markers found by vision
FRAME_LEGEND = f"{FRAME}/legend"  # what the overlay colours mean (static)
ANNOTATIONS = "grasps/annotations"  # markdown: outcome, counts, poses, abort decision


def vision_step(key: str) -> str:
    """A vision step image (abort paper, Fig. 8 (b)-(e)): ``background``, ... ``markers``."""
    return f"{CAMERA}/vision/{key}"


# -- the 3D world
WORLD = "world"
BIN = f"{WORLD}/bin"
HAND = f"{WORLD}/hand"  # wrist pose; palm and wrist cylinders (static)
FINGERS = f"{HAND}/fingers"
MARKERS = f"{WORLD}/markers"

# -- the session overview
OUTCOMES = "session/outcomes"  # one point per grasp in each series
HELD = f"{OUTCOMES}/held"  # markers held (ground truth)
VISION_COUNT = f"{OUTCOMES}/vision_count"  # markers counted by vision
OUTCOME_HISTOGRAM = "session/outcome_histogram"
TAU = "session/tau"  # tau vs n bars: ``tuned``, ``holdout``, ``<set>_infinite``
TAU_TABLE = f"{TAU}/table"
SUMMARY = "session/summary"


def tau_bars(name: str) -> str:
    return f"{TAU}/{name}"


# -- post-grasp results (static)
POSTGRASP = "postgrasp"
PRIOR = f"{POSTGRASP}/prior"  # P(x) summed over theta on (x_palm, y_palm)
POSTERIOR = f"{POSTGRASP}/posterior"  # the example grasp's P(x|z); ``/truth``
POSTGRASP_TABLE = f"{POSTGRASP}/table"


def phi_slices() -> list[tuple[str, tuple[str, str]]]:
    """(entity name, its two error axes) of the phi slices: ``lateral_tilt``, ..."""
    return [(key.removeprefix("phi_"), axes) for key, axes in PHI_SLICES.items()]


def phi(task: str, pair: str) -> str:
    """A slice of phi(e) through e = 0 (post-grasp paper, Fig. 3 centre)."""
    return f"{POSTGRASP}/{task}/phi/{pair}"


def example(task: str) -> str:
    """The example's P(a_p|z), max over theta; ``/best``: the chosen p (post-grasp paper, Fig. 3 right)."""
    return f"{POSTGRASP}/{task}/example"


def calibration_plot(task: str) -> str:
    """Observed vs predicted success per rule, with Wilson intervals (post-grasp paper, Fig. 4 centre)."""
    return f"{POSTGRASP}/{task}/calibration"
