"""``grasplog postgrasp``: the post-grasp framework of the second paper (Sec. II, III).

``run`` fits P(x|z) (Eq. 2) and phi (Sec. II-B) from recorded grasps and recorded task
trials, chooses actions by Eq. 3 and validates them like Fig. 4; ``decide`` applies the
fitted models to recorded grasps. Thin entry points over :mod:`grasplog.analytics.postgrasp.evaluation`.
"""

from __future__ import annotations

import math
from pathlib import Path

import click

from grasplog.analytics.postgrasp.config import DEFAULT_EPS, QUICK, EvalConfig
from grasplog.exits import LEFT_OUT_HELP, left_out, notes
from grasplog.options import (
    backend_options,
    config_option,
    default_of,
    grasp_ids_option,
    labels_option,
    out_option,
    parse_grasp_ids,
    progress_bar,
    quiet_option,
    ray_pool,
    seed_option,
    threshold_option,
    workers_option,
)
from grasplog.recorder.config import check_task
from grasplog.schemas.ground.errors import DataError

_EPS_SHOWN = "; ".join(f"{task} " + ",".join(map(str, eps)) for task, eps in DEFAULT_EPS.items())


def parse_tasks(text: str) -> tuple[str, ...]:
    """``place,drop`` -> ``("place", "drop")``; a one-line error for unknown names."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    for name in names:  # before parse_eps looks their defaults up; none: EvalConfig says so
        check_task(name, "tasks")
    return tuple(dict.fromkeys(names))


def parse_eps(values: tuple[str, ...], tasks: tuple[str, ...]) -> dict:
    """``--eps`` values -> per-task half widths (m, m, rad).

    ``0.02,0.02,0.35`` sets every task; ``insert=0.005,0.005,0.07`` one task; tasks not
    named keep their defaults.
    """
    eps = {t: DEFAULT_EPS[t] for t in tasks}
    for text in values:
        name, sep, rest = text.partition("=")
        targets = [name.strip()] if sep else list(tasks)
        if sep:
            check_task(name.strip(), "eps_half_width")
        try:
            triple = tuple(float(v) for v in (rest if sep else text).split(","))
        except ValueError:
            triple = ()
        if len(triple) != 3 or any(not v >= 0 for v in triple):
            raise DataError(
                "--eps: expected three non-negative numbers like 0.02,0.02,0.35, or "
                f"TASK=0.005,0.005,0.07 (got {text!r})"
            )
        for t in targets:
            eps[t] = triple
    return eps


def parse_grid(text: str) -> tuple[int, int, int]:
    """``12,12,12`` -> cells per state dimension (at least 2 each)."""
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or min(values) < 2:
        raise DataError(f"--grid: expected three integers >= 2 like 12,12,12 (got {text!r})")
    return values


@click.group("postgrasp", short_help="Post-grasp belief, task requirements and best actions.")
def command() -> None:
    """Post-grasp framework (second paper): pose belief P(x|z), task requirements phi,
    and the action most likely to place, drop or insert the held marker."""


@command.command(
    "run",
    short_help="Fit the models on recorded grasps and trials, validate (Fig. 4).",
    epilog=LEFT_OUT_HELP,
)
@click.argument("sessions", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--tasks",
    default=",".join(default_of(EvalConfig, "tasks")),
    show_default=True,
    help="Tasks to run.",
)
@click.option(
    "--trials",
    type=int,
    default=None,
    help=f"Perturbed trials per task [{default_of(EvalConfig, 'n_trials')}].",
)
@click.option(
    "--validation",
    type=int,
    default=None,
    help=f"Validation grasps [{default_of(EvalConfig, 'n_validation')}].",
)
@click.option(
    "--sensing",
    type=int,
    default=None,
    help=f"Most sensing-model grasps [{default_of(EvalConfig, 'n_sensing')}].",
)
@threshold_option()
@seed_option(default=default_of(EvalConfig, "seed"))
@click.option(
    "--eps",
    multiple=True,
    help="Perturbation half widths (axial m, lateral m, tilt rad): 0.02,0.02,0.35 for "
    f"all tasks or TASK=... for one [{_EPS_SHOWN}].",
)
@click.option(
    "--grid",
    default=",".join(map(str, default_of(EvalConfig, "grid_shape"))),
    show_default=True,
    help="State grid cells (x, y, axis).",
)
@labels_option("Label x by the simulator, or by the vision system (run 'grasplog vision' first).")
@config_option("--gp-samples", EvalConfig, "max_gp_samples", "Most samples per GP fit.", type=int)
@click.option(
    "--quick",
    is_flag=True,
    help=f"Small run: {QUICK['n_trials']} trials, {QUICK['n_validation']} validation, "
    f"{QUICK['n_sensing']} sensing.",
)
@out_option("Output directory [first SESSION/derived/postgrasp].", short=False)
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@workers_option
@backend_options
@quiet_option
def run(
    sessions, tasks, trials, validation, sensing, threshold, seed, eps, grid, labels,
    gp_samples, quick, out, no_plots, workers, backend, address, quiet,
) -> None:  # fmt: skip
    """Fit P(x|z) (Eq. 2) and phi (Sec. II-B) on recorded grasps and MuJoCo task trials
    (recorded as MCAP), choose actions by Eq. 3, validate them (Fig. 4) and plot."""
    from grasplog.analytics.postgrasp.config import session_directories
    from grasplog.analytics.postgrasp.evaluation import evaluate
    from grasplog.analytics.postgrasp.files import (
        POSTGRASP_DIR,
        save_evaluation,
        save_grids,
        save_models,
    )
    from grasplog.analytics.postgrasp.report import render_report
    from grasplog.analytics.postgrasp.trials import TrialRunner
    from grasplog.schemas.provenance import engine_notes
    from grasplog.schemas.recording.layout import load_session

    names = parse_tasks(tasks)
    config = EvalConfig.sized(
        quick, n_trials=trials, n_validation=validation, n_sensing=sensing, tasks=names,
        threshold=threshold, seed=seed, eps_half_width=parse_eps(eps, names),
        grid_shape=parse_grid(grid), labels=labels, max_gp_samples=gp_samples,
    )  # fmt: skip
    dirs = session_directories(sessions)
    notes(engine_notes({str(d): load_session(d) for d in dirs}, simulating=True))
    out = out or dirs[0] / POSTGRASP_DIR
    runner = TrialRunner(workers=workers, backend=ray_pool(backend, workers, address))
    with progress_bar("post-grasp", quiet=quiet, width=24) as bars:
        result = evaluate(dirs, config, runner, bars, out)
    click.echo(render_report(result))
    paths = [save_evaluation(result, out), save_models(result, out), save_grids(result, out)]
    if not no_plots:
        from grasplog.analytics.postgrasp.plots import write_plots

        paths += write_plots(out)
    click.echo(f"wrote {len(paths)} files to {out} (trials under {out / 'trials'})")
    left_out(result.damaged, "the post-grasp run")


@command.command(
    "decide",
    short_help="Best action and its success probability for recorded grasps.",
    epilog=LEFT_OUT_HELP,
)
@click.argument("session", type=click.Path(path_type=Path))
@grasp_ids_option("grasp", "Grasp ids: 3, 3,7, 10-20.", required=True)
@click.option(
    "--models",
    type=click.Path(path_type=Path),
    default=None,
    help="Directory of models.pkl [SESSION/derived/postgrasp].",
)
@threshold_option()
def decide_cmd(session, grasp, models, threshold) -> None:
    """Best action, its success probability (Eq. 3) and abort/execute for recorded grasps."""
    from grasplog.analytics.postgrasp.recorded import decide_session

    ids = parse_grasp_ids(grasp)  # a bad --grasp is reported before the models are loaded
    damaged = []
    for one in decide_session(session, ids, models, threshold):
        if one.record is None:
            click.echo(f"grasp {one.grasp_id}: left out, {one.path.name} {one.problem}")
            damaged.append((one.path, one.problem))
            continue
        for line in _decision_lines(one):
            click.echo(line)
    left_out(damaged, "the decisions")


def _decision_lines(one) -> list[str]:
    """The lines of ``postgrasp decide`` for one grasp: its truth, then one per task."""
    deg = 180 / math.pi
    rec = one.record
    truth = f"holds {rec.n_markers} marker(s)"
    if rec.n_markers == 1 and rec.held:
        h = rec.held[0]
        truth += (
            f", truly at x={1e3 * h.position[0]:.1f} mm y={1e3 * h.position[1]:.1f} mm "
            f"theta={deg * h.axis_angle:.1f} deg"
        )
    lines = [f"grasp {one.grasp_id} ({truth})"]
    if rec.n_markers != 1:
        lines.append(
            "  note: the post-grasp models assume one held marker; count the markers "
            "first (grasplog vision) and retry the grasp otherwise"
        )
    for task, d in one.decisions.items():
        p = d.p_best
        lines.append(
            f"  {task:<6} best p = ({1e3 * p[0]:.1f} mm, {1e3 * p[1]:.1f} mm, "
            f"{deg * p[2]:.1f} deg)  P(success) = {d.probability:.3f}  -> "
            + ("ABORT" if d.abort else "execute")
            + f"   [most likely pose: P = {d.most_likely_probability:.3f}]"
        )
    return lines
