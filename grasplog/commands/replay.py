"""``grasplog replay``: Section V offline -- fit M_i, tune the cut-offs, print Table I."""

from __future__ import annotations

import math
from pathlib import Path

import click
from click import Choice
from click.core import ParameterSource

from grasplog.exits import LEFT_OUT_HELP, left_out, notes
from grasplog.options import (
    abort_points_option,
    backend_options,
    bootstrap_option,
    config_option,
    default_of,
    labels_option,
    out_option,
    parse_numbers,
    progress_bar,
    seed_option,
    workers_option,
)
from grasplog.replay.config import (
    CALIBRATIONS,
    CLASSIFIERS,
    FEATURE_SETS,
    PAPER_SEARCH,
    PAPER_SPLIT,
    PROTOCOLS,
    SEARCHES,
    ReplayConfig,
)
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.text import ASCII_DASH, number

#: how the tables name the --labels (the simulator's truth was "sim" when they were drawn)
LABELS_SHOWN = {"truth": "sim", "vision": "vision"}


def _pct(x: float) -> str:
    return f"{round(100 * x, 1) + 0.0:.1f}%" if math.isfinite(x) else "-"  # never "-0.0%"


def _tau(x: float) -> str:
    return number(x, dash=ASCII_DASH, infinity="inf")


def _fmt_ci(ev) -> str:
    lo, hi = ev.tau_ci
    if not math.isfinite(ev.tau):
        return "inf (no success reached)"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return _tau(ev.tau) + (" [-, inf]" if math.isfinite(lo) or math.isinf(hi) else "")
    return f"{ev.tau:.3f} [{lo:.2f}, {hi:.2f}]"


def _never_line(tau: float, success, R: float) -> str:
    f = float(success.mean()) if len(success) else float("nan")
    inv = f"1/f = {1 / f:.3f}" if f > 0 else "no success"
    if R:
        return f"tau = {_tau(tau)} (= (1 + R(1 - f))/f; {inv})"
    return f"tau = 1/f = {_tau(tau)}"


def _cells(row, first: list[str], stopping: str) -> list[str]:
    """A row of Table I: ``first``, the improvement, the held-out tau and its improvement,
    ``stopping`` (the optimal-stopping family), tau MC and the held-out aborts."""
    h = row.holdout
    held = [_fmt_ci(h), _pct(row.improvement_holdout)] if h else ["-", "-"]
    aborted = f"{h.aborted}/{h.grasps}" if h else "-"
    return [
        *first,
        _pct(row.improvement_tuned),
        *held,
        stopping,
        _tau(row.tau_monte_carlo),
        aborted,
    ]


def _console():
    from rich.console import Console

    return Console(width=max(140, Console().width))


def _print_paper_table(result, labels: str, success) -> None:
    from rich.table import Table

    split = result.split
    search = result.config.search
    table = Table(
        title=f"Table I as the paper did it (--protocol paper): normalised tau = expected "
        f"time to success / T, R = {result.config.abort_cost} T, labels: {labels}, search: {search}",
        title_justify="left",
    )
    columns = (
        "n",
        "tau tuned [95% CI]",
        "improv.",
        "tau held-out [95% CI]",
        "improv.",
        "stopping tuned/held-out",
        "tau MC",
        "aborted (held-out)",
    )
    for col in columns:
        table.add_column(col, justify="right")
    for row in result.rows:
        stopping = f"{_tau(row.stopping_tuned)} / {_tau(row.stopping_holdout)}"
        table.add_row(*_cells(row, [str(row.n), _fmt_ci(row.tuned)], stopping))
    console = _console()
    console.print(table)
    R = result.config.abort_cost
    console.print(
        f"grasps: {len(split.train)} train, {len(split.tune)} tune, {len(split.holdout)} "
        f"held-out; never aborting: {_never_line(result.baseline_tau, success[split.tune], R)} "
        f"(tune), {_tau(result.baseline_tau_holdout)} (held-out). 'stopping' = the "
        "one-parameter family pi_i = (T - t_i)/(c + R) tuned on the same grasps. tau MC = "
        "Monte Carlo of the Fig. 5 chain with the tuned P_i. Paper (K = 200, tuned only): "
        "2.17, 2.12, 1.98, 1.91, 1.58 for n = 1, 2, 4, 8, 16."
    )


def _print_crossfit_table(result, labels: str, success) -> None:
    from rich.table import Table

    from grasplog.replay.policy import CONFIDENCE, EXACT_MAX_N, MIN_GAIN, MIN_SUPPORT

    cfg = result.config
    split = result.split
    R = cfg.abort_cost
    table = Table(
        title=f"Table I for this data (cross-fitted, {cfg.folds} folds): normalised tau = "
        f"expected time to success / T, R = {R} T, labels: {labels}, classifier: "
        f"{cfg.classifier} on '{cfg.feature_set}' features, calibration: {cfg.calibration}",
        title_justify="left",
    )
    for col in (
        "n",
        "policy",
        "tau CV",
        "improv.",
        "tau held-out [95% CI]",
        "improv.",
        "CV: stopping / exact",
        "tau MC",
        "aborted (held-out)",
    ):
        table.add_column(col, justify="right")
    for row in result.rows:
        mark = " *" if row.n == result.recommended else ""
        cv = f"{_tau(row.cv.get('stopping', math.nan))} / {_tau(row.cv.get('exact', math.nan))}"
        table.add_row(*_cells(row, [f"{row.n}{mark}", row.policy, _tau(row.tau_cv)], cv))
    console = _console()
    console.print(table)
    console.print(
        f"grasps: {len(split.train)} cross-fitted (each p_i from a model that did not train "
        f"on it; policies tuned and chosen on these), {len(split.holdout)} held-out (used "
        f"for nothing but the held-out column). Never aborting: "
        f"{_never_line(result.baseline_tau, success[split.train], R)} (cross-fitted), "
        f"{_tau(result.baseline_tau_holdout)} (held-out). tau CV = each fold's cut-offs "
        "tuned on the other folds. policy: never / stopping (pi_i = (T - t_i)/(c + R)) / "
        f"exact (free search up to n = {EXACT_MAX_N}, >= {MIN_SUPPORT} grasps behind each "
        "abort), chosen by tau CV "
        f"and kept only if it is {100 * MIN_GAIN:g}% faster than never aborting and faster "
        f"in {100 * CONFIDENCE:g}% of bootstrap resamples. * = recommended. tau MC = Monte "
        "Carlo of the Fig. 5 chain."
    )
    _print_information(result, console)
    rec = result.recommended_row
    if rec is None or rec.policy == "never":
        console.print(
            "[bold]recommended: never abort[/] -- no policy beat never aborting in "
            "cross-validation (cutoffs.json says so)"
        )
    else:
        h = rec.holdout
        held = (
            f"; held-out tau {_tau(h.tau)} vs never {_tau(result.baseline_tau_holdout)}"
            if h
            else ""
        )
        console.print(
            f"[bold]recommended: n = {rec.n}, {rec.policy} policy[/] (tau CV {_tau(rec.tau_cv)} "
            f"vs never {_tau(result.baseline_tau)}{held})"
        )


def _print_information(result, console) -> None:
    from rich.table import Table

    from grasplog.replay.protocol import information_n

    n = information_n(result.config.abort_points)
    info = result.information.get(n)
    if not info:
        return
    compare = result.information.get("compare", {}).get(n)
    table = Table(
        title=f"Information curve at the abort points of n = {n}: how well p_i tells "
        "success from failure (AUC), squared error (Brier), calibration (ECE, 10 bins)",
        title_justify="left",
    )
    name = result.config.classifier
    cols = ["t_i / T", f"{name} AUC cv", "AUC held-out", "Brier cv", "ECE cv", "ECE held-out"]
    if compare:
        cols += [f"{result.config.compare} AUC cv", "AUC held-out", "ECE cv"]
    for c in cols:
        table.add_column(c, justify="right")
    hold = info.get("holdout")

    def num(x):
        return number(x, dash=ASCII_DASH)

    for i, q in enumerate(info["crossfit"]):
        cells = [f"{q.t:.3f}", num(q.auc), num(hold[i].auc) if hold else "-", num(q.brier)]
        cells += [num(q.ece), num(hold[i].ece) if hold else "-"]
        if compare:
            c, ch = compare["crossfit"][i], compare.get("holdout")
            cells += [num(c.auc), num(ch[i].auc) if ch else "-", num(c.ece)]
        table.add_row(*cells)
    console.print(table)


#: the help of the options of ``grasplog replay`` that take more than a few words
HELP = {
    "abort_cost": "Abort cost R in units of the grasp duration T.",
    "thresholds": "Evaluate a replay run's policy (its cutoffs.json or its directory, models "
    "included) on these sessions instead of tuning.",
    "protocol": "crossfit: cross-fitted p_i, policy chosen by cross-validation, held-out grasps "
    "apart; paper: Section V as the paper did it (train / tune / held-out split).",
    "holdout": "crossfit: share of grasps held out of everything.",
    "split": f"paper: train, tune, held-out fractions [default: {','.join(map(str, PAPER_SPLIT))}].",
    "search": f"paper: cut-off search [default: {PAPER_SEARCH}].",
    "classifier": "Probabilistic classifier of M_i (rvm: the paper's; hgb: gradient boosting, a "
    "non-paper reference).",
    "features": "What M_i sees: the hand's state at t_i (default for crossfit) or the raw "
    "prefix (default for paper).",
    "compare": "crossfit: also fit the reference classifier (hgb; rvm if --classifier hgb) "
    "and show its information curve.",
    "calibration": "crossfit: Platt scaling of each model, fitted on out-of-fold scores of its "
    "own training grasps.",
    "variance": "PCA retained variance [default: 0.99 state, 0.95 prefix].",
}


@click.command("replay", epilog=LEFT_OUT_HELP)
@click.argument("sessions", nargs=-1, required=True, type=click.Path(path_type=Path))
@abort_points_option("Numbers of abort points n to evaluate (comma-separated).", many=True)
@config_option("--abort-cost", ReplayConfig, "abort_cost", HELP["abort_cost"])
@click.option("--thresholds", type=click.Path(path_type=Path), help=HELP["thresholds"])
@config_option("--protocol", ReplayConfig, "protocol", HELP["protocol"], type=Choice(PROTOCOLS))
@config_option("--holdout", ReplayConfig, "holdout", HELP["holdout"])
@config_option("--folds", ReplayConfig, "folds", "crossfit: folds.")
@click.option("--split", "split_text", help=HELP["split"])
@click.option("--search", "search_method", type=Choice(SEARCHES), help=HELP["search"])
@config_option(
    "--classifier", ReplayConfig, "classifier", HELP["classifier"], type=Choice(CLASSIFIERS)
)
@click.option("--features", type=Choice(FEATURE_SETS), help=HELP["features"])
@click.option("--compare", is_flag=True, help=HELP["compare"])
@config_option(
    "--calibration", ReplayConfig, "calibration", HELP["calibration"], type=Choice(CALIBRATIONS)
)
@click.option("--variance", type=float, help=HELP["variance"])
@seed_option("Split and folds seed.", default=default_of(ReplayConfig, "seed"))
@bootstrap_option("Bootstrap resamples for the confidence intervals (0: none).")
@labels_option(
    "Ground truth from the simulator (truth; 'sim' is accepted too) or from the vision system.",
    aliases={"sim": "truth"},
)
@workers_option(
    default=default_of(ReplayConfig, "workers"),
    help="Processes fitting the models; 0 = one per core.",
)
@backend_options
@out_option("Where artefacts go [default: FIRST_SESSION/derived/replay].", short=False)
def command(
    sessions,
    abort_points,
    abort_cost,
    thresholds,
    protocol,
    holdout,
    folds,
    split_text,
    search_method,
    classifier,
    features,
    compare,
    calibration,
    variance,
    seed,
    bootstrap,
    labels,
    workers,
    backend,
    address,
    out,
) -> None:
    """Train per-abort-point models, choose abort cut-offs offline, print Table I.

    With --thresholds, evaluate a saved policy on recorded grasps (no re-simulation).
    """
    from grasplog.replay.config import check_abort_cost, check_bootstrap
    from grasplog.schemas.recording.layout import load_session

    # check every argument before the (long) read of the sessions, and before the
    # models' libraries load (seconds): a wrong path or option answers at once
    check_bootstrap(bootstrap)
    check_abort_cost(abort_cost)
    for session in sessions:
        load_session(session)
    from grasplog.api import apply_policy, replay_sessions

    stages = {"fit": "fitting M_i", "search": "choosing", "compare": "reference"}
    if thresholds is not None:
        from grasplog.replay.artifacts import load_policy

        load_policy(thresholds)  # a bad path fails before the read
        # R given on the command line (0 included) overrides the policy's own
        given = click.get_current_context().get_parameter_source("abort_cost")
        policy_cost = abort_cost if given is ParameterSource.COMMANDLINE else None
        with progress_bar("reading", width=11, stages=stages) as bars:
            applied = apply_policy(
                sessions, thresholds, abort_cost=policy_cost, bootstrap=bootstrap,
                labels=labels, workers=workers, progress=bars,
            )  # fmt: skip
        notes(applied.notes)
        _print_reapplied(applied.policy, applied.reapplied)
        left_out(applied.data.damaged, "the replay")
        return
    if out is not None and out.exists() and not out.is_dir():
        raise DataError(f"--out {out} exists and is not a directory")
    reference = ("rvm" if classifier == "hgb" else "hgb") if compare else None
    points = parse_numbers(abort_points, "--abort-points", int, "1,2,4,8")
    cfg = ReplayConfig(
        abort_points=tuple(sorted(set(points))),
        abort_cost=abort_cost,
        split=parse_numbers(split_text, "--split") if split_text else None,
        search=search_method,
        classifier=classifier,
        variance=variance,
        seed=seed,
        bootstrap=bootstrap,
        protocol=protocol,
        features=features,
        holdout=holdout,
        folds=folds,
        compare=reference,
        calibration=calibration,
        workers=workers,
        backend=backend,
        address=address,
    )
    with progress_bar("reading", width=11, stages=stages) as bars:
        done = replay_sessions(sessions, cfg, out=out, labels=labels, progress=bars)
    notes(done.notes)
    if cfg.protocol == "paper":
        _print_paper_table(done.result, LABELS_SHOWN[labels], done.success)
    else:
        _print_crossfit_table(done.result, LABELS_SHOWN[labels], done.success)
    click.echo(
        f"artefacts: {done.out}/ (table.json, cutoffs.json, models.pkl, probabilities.parquet"
        + (", information.json)" if done.result.information else ")")
    )
    left_out(done.data.damaged, "the replay")


def _print_reapplied(policy, reapplied) -> None:
    """The lines of ``--thresholds``: the saved policy on the grasps it did not train on."""
    succ, R = reapplied.success, reapplied.abort_cost
    click.echo(
        f"evaluating {policy.path} ({len(policy.cutoffs)} policies) on {len(succ)} "
        f"grasps that did not train its models (R = {R} T); never aborting: "
        f"{_never_line(reapplied.never, succ, R)}"
    )
    for n, name, ev in reapplied.evaluations:
        lo, hi = ev.tau_ci
        click.echo(
            f"n = {n:>3} {name:>8}: tau = {_tau(ev.tau)} [95% CI {_tau(lo)}, {_tau(hi)}]  "
            f"aborted early {ev.aborted}/{ev.grasps}, successes wrongly aborted "
            f"{ev.wrongly_aborted}/{int(succ.sum())}, abort time saved {ev.time_saved:.1f} T"
        )
        click.echo("        P_i = " + " ".join(f"{x:.3f}" for x in ev.P))
