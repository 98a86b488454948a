"""``grasplog study``: search the grasp motion with Optuna, one recorded session per trial."""

from __future__ import annotations

from pathlib import Path

import click

from grasplog.analytics.study.config import OBJECTIVES, StudyConfig
from grasplog.analytics.study.motion import DEFAULT_PARAMS, MOTION_LIMITS
from grasplog.options import (
    abort_points_option,
    backend_options,
    config_option,
    out_option,
    parse_numbers,
    progress_bar,
    seed_option,
    workers_option,
)
from grasplog.replay.config import ReplayConfig
from grasplog.schemas.ground.text import ASCII_DASH, number

HELP = {
    "params": "Motion parameters and their ranges, NAME=LOW:HIGH,... (motion only: "
    + ", ".join(MOTION_LIMITS)
    + ").",
    "trials": "Trials to finish (complete, pruned, or failed on too few grasps).",
    "grasps": "Grasps per trial.",
    "objective": "time: expected seconds to a successful grasp with the recommended abort "
    "policy, on held-out grasps (minimised); success: the success rate f (maximised).",
    "storage": "Optuna storage, any SQLAlchemy URL [default: sqlite:///OUT/study.db].",
    "chunk": "Grasps recorded between two looks of the pruner.",
    "confirm": "Grasps per motion re-recorded on a fresh seed to compare the best motion "
    "with the default (0: no confirmation).",
    "abort_cost": "R, seconds of the abort motion (the same for every motion).",
}


def _fmt(x, spec: str = ".2f") -> str:
    """A float or None as the study's table shows it; anything else (a count) as is."""
    if x is None or isinstance(x, float):
        return number(x, spec, dash=ASCII_DASH, infinity="inf")
    return str(x)


def _print_trials(rows: list[dict], objective: str) -> None:
    from rich.console import Console
    from rich.table import Table

    unit = "s to success (abort)" if objective == "time" else "f"
    table = Table(title=f"Trials (value: {unit})", title_justify="left")
    names = sorted({k for r in rows for k in r["params"]})
    for col in ("trial", "slot", "state", *names, "T (s)", "grasps", "f", "value", "policy"):
        table.add_column(col, justify="right")
    for r in rows:
        f = r["successes"] / r["grasps"] if r["grasps"] else float("nan")
        policy = f"n={r['n']} {r['policy']}" if r.get("policy") else ""
        table.add_row(
            str(r["number"]), str(r["index"]), r["state"].lower(),
            *[_fmt(r["params"].get(n), ".3f") for n in names],
            _fmt(r["T"]), str(r["grasps"]), _fmt(f, ".3f"), _fmt(r["value"], ".3f"), policy,
        )  # fmt: skip
    Console(width=max(120, Console().width)).print(table)


@click.command("study")
@click.option("--params", default=DEFAULT_PARAMS, show_default=True, help=HELP["params"])
@config_option("--trials", StudyConfig, "trials", HELP["trials"], type=int)
@config_option("--grasps", StudyConfig, "grasps", HELP["grasps"], type=int)
@out_option("Study directory (study.json, study.db, trials/, confirm/).", required=True)
@config_option(
    "--objective", StudyConfig, "objective", HELP["objective"], type=click.Choice(OBJECTIVES)
)
@click.option("--storage", default=None, metavar="URL", help=HELP["storage"])
@seed_option("Study seed: the sampler's and every trial's recording seed.")
@config_option("--chunk", StudyConfig, "chunk", HELP["chunk"], type=int)
@click.option("--no-prune", is_flag=True, help="Run every trial to its last grasp.")
@config_option("--confirm", StudyConfig, "confirm", HELP["confirm"], type=int)
@config_option("--abort-cost", StudyConfig, "abort_cost", HELP["abort_cost"], type=float)
@abort_points_option("Abort points n the replay protocol of each trial tries.", many=True)
@config_option(
    "--folds", ReplayConfig, "folds", "Cross-fitting folds of each trial's replay.", type=int
)
@workers_option
@backend_options
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(
    params: str, trials: int, grasps: int, out: Path, objective: str, storage: str | None,
    seed: int, chunk: int, no_prune: bool, confirm: int, abort_cost: float,
    abort_points: str, folds: int, workers: int, backend: str, address: str | None, quiet: bool,
) -> None:  # fmt: skip
    """Learn the grasp motion: every trial records a session of one motion and runs the
    replay protocol on it; Optuna (TPE) chooses the next motion, its pruner stops trials
    already much worse, and the best motion is confirmed against the default on fresh
    grasps. A killed study continues with the same command."""
    from grasplog.analytics.study.motion import parse_params
    from grasplog.api import study
    from grasplog.schemas.ground.errors import DataError

    points = parse_numbers(abort_points, "--abort-points", int, "1,2,4,8")
    cfg = StudyConfig(
        out=out, params=parse_params(params), trials=trials, grasps=grasps,
        objective=objective, storage=storage, seed=seed, chunk=chunk, prune=not no_prune,
        confirm=confirm, abort_cost=abort_cost, workers=workers, backend=backend,
        address=address, replay=ReplayConfig(abort_points=points, folds=folds),
    )  # fmt: skip
    unit = " s" if objective == "time" else ""
    stages = {"grasps": "running trial's grasps"}
    with progress_bar("trials", quiet=quiet, stages=stages, width=22) as bars:

        def on_trial(trial, best) -> None:
            if best is not None:
                bars.note(f"best {best.value:.3f}{unit} (trial {best.number})")

        result = study(cfg, progress=bars, on_trial=on_trial)
    _print_trials(result.trials, objective)
    counted = [r for r in result.trials if r["state"] != "FAIL" or r["error"]]
    recorded = sum(r["grasps"] for r in counted)
    pruned = sum(r["state"] == "PRUNED" for r in result.trials)
    click.echo(
        f"grasps recorded by the finished trials: {recorded} of {len(counted)} x {grasps} = "
        f"{len(counted) * grasps} ({pruned} pruned); this call simulated {result.recorded}"
        + (f"; {result.interrupted} interrupted trials marked FAIL and run again" if result.interrupted else "")
    )  # fmt: skip
    for r in result.trials:
        if r["error"]:
            click.echo(f"trial {r['number']} failed on its grasps: {r['error']}")
    from grasplog.analytics.study.run import best_trial

    best = best_trial(result.study)
    if best is None:
        raise DataError(
            "no trial completed: the replay protocol needs successes and failures in "
            "every fold and in the held-out part; give more --grasps"
        )
    if best is not None:
        motion = ", ".join(f"{k}={v:.4g}" for k, v in best.params.items())
        click.echo(f"best: trial {best.number}, {motion}: {best.value:.3f}{unit}")
    if result.confirmation is not None:
        click.echo(
            f"confirmation on {confirm} fresh grasps per motion: {result.confirmation.verdict}"
        )
    click.echo(f"study: {cfg.storage_url}; 'grasplog report {out}' draws it")
