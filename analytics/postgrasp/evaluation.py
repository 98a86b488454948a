"""End-to-end validation of the post-grasp framework on recorded grasps (post-grasp paper,
Sec. II and Sec. III, Fig. 4).

:func:`evaluate` reads sessions, keeps the single-marker grasps (:mod:`.states`), fits the
sensing model (Eq. 2), runs the perturbed task trials and fits ``phi`` (:mod:`.trials`,
Sec. II-B), and validates both decision rules (:mod:`.validation`, Eq. 3 and Fig. 4).
The procedure, the output layout and the choices are in docs/postgrasp.md.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from grasplog.analytics.postgrasp.config import EvalConfig, session_directories
from grasplog.analytics.postgrasp.files import check_out
from grasplog.analytics.postgrasp.results import PostgraspEvaluation, TaskEvaluation
from grasplog.analytics.postgrasp.sensing import SensingModel
from grasplog.analytics.postgrasp.states import (
    GraspStates,
    grasp_states,
    inside_grid,
    split_indices,
    state_grid,
)
from grasplog.analytics.postgrasp.trials import TrialRunner, fit_requirement, run_task_trials
from grasplog.analytics.postgrasp.validation import validate_task
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.progress import Progress, in_stage, report


def evaluate_states(
    states: GraspStates,
    config: EvalConfig | None = None,
    runner: TrialRunner | None = None,
    progress: Progress | None = None,
    out: Path | None = None,
) -> PostgraspEvaluation:
    """Fit and validate the framework on single-marker grasps.

    Parameters
    ----------
    states : GraspStates
        From :func:`grasp_states`.
    config : EvalConfig, optional
        Default :class:`EvalConfig` (paper-sized).
    runner : TrialRunner, optional
        The task scene and where the task trials run (default: ``TrialRunner()``).
    progress : callable, optional
        ``progress(done, total, stage)`` (:mod:`grasplog.schemas.ground.progress`).
    out : Path, optional
        Output directory; trial files go to ``out/trials`` (temporary if not given).

    Returns
    -------
    PostgraspEvaluation

    Notes
    -----
    Post-grasp paper: sensing model Sec. II-A, Eq. 2; requirements Sec. II-B; decisions
    Eq. 3; validation Sec. III, Fig. 4.
    """

    t0 = time.perf_counter()
    config = EvalConfig() if config is None else config
    x, z = np.asarray(states.x, dtype=float), np.asarray(states.z, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or z.ndim != 2 or len(z) != len(x):
        raise DataError(f"x must be (N, 3) and z (N, m) with the same N; got {x.shape}, {z.shape}")
    check_out(out, config)
    sen, val = split_indices(states.ids, config.n_sensing, config.n_validation, config.seed)
    grid = state_grid(states.label[sen], config.grid_shape)
    keep = inside_grid(states.label[sen], grid)
    sensing_set = states.subset(sen[keep])
    validation = states.subset(val)
    timings = {}
    t = time.perf_counter()
    report(progress, 0, 1, "fit sensing model")
    sensing = SensingModel(grid, max_gp_samples=config.max_gp_samples, seed=config.seed).fit(
        sensing_set.label, sensing_set.z
    )
    report(progress, 1, 1, "fit sensing model")
    timings["fit_sensing_s"] = time.perf_counter() - t
    posteriors = sensing.posterior(validation.z)
    trials_dir = None if out is None else Path(out) / "trials"
    results = {}
    for task in config.tasks:
        t = time.perf_counter()
        trials = run_task_trials(
            task, sensing_set, config.seed, config.n_trials, config.eps_half_width, runner,
            progress, None if trials_dir is None else trials_dir / task / "perturbed",
        )  # fmt: skip
        timings[f"{task}_trials_s"] = time.perf_counter() - t
        t = time.perf_counter()
        req = fit_requirement(trials, grid, config.seed)
        timings[f"{task}_fit_requirement_s"] = time.perf_counter() - t
        t = time.perf_counter()
        req.matrix(grid)
        timings[f"{task}_requirement_matrix_s"] = time.perf_counter() - t
        t = time.perf_counter()
        belief, ml = validate_task(
            task, posteriors, req, grid, validation, config.seed,
            threshold=config.threshold, bins=config.bins, runner=runner, progress=progress,
            directory=None if trials_dir is None else trials_dir / task / "validation",
        )  # fmt: skip
        timings[f"{task}_validation_s"] = time.perf_counter() - t
        results[task] = TaskEvaluation(
            task, trials, float(req.phi(np.zeros((1, 3)))[0]), belief, ml, req
        )
    return PostgraspEvaluation(
        config=config,
        grid=grid,
        n_single=len(x),
        sensing_ids=sensing_set.ids,
        validation_ids=validation.ids,
        tasks=results,
        sensing=sensing,
        validation=validation,
        posteriors=posteriors,
        sensing_states=sensing_set.label,
        n_outside_grid=int((~keep).sum()),
        notes=dict(states.notes),
        seconds=time.perf_counter() - t0,
        timings=timings,
    )


def evaluate(
    session_dirs: Path | Sequence[Path],
    config: EvalConfig | None = None,
    runner: TrialRunner | None = None,
    progress: Progress | None = None,
    out: Path | None = None,
) -> PostgraspEvaluation:
    """Evaluate the post-grasp framework on recorded sessions (Sec. II, Sec. III / Fig. 4).

    Reads the sessions, keeps the single-marker grasps (:func:`grasp_states`) and runs
    :func:`evaluate_states`; see there and docs/postgrasp.md for the procedure.  Every
    session must be a directory (a clear error before anything is read).
    """
    from grasplog.schemas.recording.reader import read_session

    t0 = time.perf_counter()
    config = EvalConfig() if config is None else config
    dirs = session_directories(session_dirs)
    data = read_session(dirs, progress=in_stage(progress, "read grasps"), workers=0)
    states = grasp_states(data, config.labels, dirs)
    result = evaluate_states(states, config, runner, progress, out)
    result.sessions = [str(d) for d in dirs]
    result.damaged = data.damaged
    result.seconds = time.perf_counter() - t0
    return result
