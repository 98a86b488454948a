"""The arrays behind the post-grasp figures and the Rerun view (``postgrasp_grids.npz``):
the prior, the learned requirements phi on planes of the error space, and one validation
grasp's posterior with its Eq. 3 success map (Paolini et al., Eq. 3, Fig. 3)."""

from __future__ import annotations

import numpy as np
from grasplog.analytics.postgrasp.config import task_eps
from grasplog.analytics.postgrasp.decision import decide
from grasplog.analytics.postgrasp.requirement import TaskRequirement
from grasplog.analytics.postgrasp.results import PostgraspEvaluation
from grasplog.schemas.ground.inhand import ERROR_NAMES

PHI_SLICES = {  # slice key: the two error axes it spans (the third error is 0)
    "phi_lateral_tilt": ("lateral", "tilt"),
    "phi_axial_tilt": ("axial", "tilt"),
    "phi_axial_lateral": ("axial", "lateral"),
}


ERROR_INDEX = {name: k for k, name in enumerate(ERROR_NAMES)}  # axial, lateral, tilt: 0, 1, 2


def grids_dict(ev: PostgraspEvaluation, example: int = 0, n_axis: int = 41) -> dict:
    """Arrays for the plots and the Rerun view (saved as ``postgrasp_grids.npz``).

    ``example`` picks the validation grasp whose posterior and Eq. 3 map are shown.
    """
    grid, shape = ev.grid, ev.grid.shape
    eps = np.max([task_eps(ev.config.eps_half_width, t) for t in ev.tasks], axis=0)
    reach = 1.5 * max(float(np.hypot(eps[0], eps[1])), 1e-3)
    ax = np.linspace(-reach, reach, n_axis)
    tilt_reach = min(1.5 * max(float(eps[2]), 0.05), np.pi / 2)
    tilt = np.linspace(-tilt_reach, tilt_reach, n_axis)
    axes = {"axial": ax, "lateral": ax, "tilt": tilt}
    out = {
        "grid_lower": np.array(grid.lower),
        "grid_upper": np.array(grid.upper),
        "grid_shape": np.array(shape),
        "prior": ev.sensing.prior.reshape(shape),
        "sensing_states": np.asarray(ev.sensing_states, dtype=float).reshape(-1, 3),
        **{f"error_{name}": axes[name] for name in ERROR_NAMES},
        "tasks": np.array(list(ev.tasks)),
    }
    i = int(np.clip(example, 0, len(ev.validation) - 1))
    sid, gid = ev.validation.ids[i]
    out["example_id"] = np.array(f"{sid}:{gid}")
    out["example_truth"] = ev.validation.x[i]
    out["example_posterior"] = ev.posteriors[i].reshape(shape)
    for task, te in ev.tasks.items():
        req = te.requirement
        out[f"{task}_trial_errors"] = te.trials.errors
        out[f"{task}_trial_outcomes"] = te.trials.outcomes
        for key, (ea, eb) in PHI_SLICES.items():
            out[f"{task}_{key}"] = _phi_slice(
                req, axes[ea], axes[eb], ERROR_INDEX[ea], ERROR_INDEX[eb]
            )
        d = decide(ev.posteriors[i], req, grid, ev.config.threshold)
        out[f"{task}_example_probabilities"] = d.probabilities.reshape(shape)
        out[f"{task}_example_best"] = d.p_best
    return out


def _phi_slice(req: TaskRequirement, a: np.ndarray, b: np.ndarray, ia: int, ib: int):
    """``phi`` on the plane of error components ``ia`` x ``ib`` (the third one zero)."""
    e = np.zeros((len(a), len(b), 3))
    e[..., ia], e[..., ib] = a[:, None], b[None, :]
    return req.phi(e.reshape(-1, 3)).reshape(len(a), len(b))
