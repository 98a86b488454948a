"""``grasplog run``: live abort and retry in the simulator with a replay run's policy."""

from __future__ import annotations

from pathlib import Path

import click

from grasplog.exits import notes, took_over
from grasplog.options import (
    abort_points_option,
    backend_options,
    bootstrap_option,
    config_option,
    default_of,
    out_option,
    progress_bar,
    quiet_option,
    seed_option,
    threshold_option,
    workers_option,
)
from grasplog.recorder.config import TASKS
from grasplog.replay.config import BIN_MODES, RunConfig


def _report_task(out, summary, stage, name, n, replay, T, R, bootstrap, seed) -> None:
    """The closing lines of a run with a post-grasp task: measured against predicted
    (``replay``: the replay run the policy came from, None for never)."""
    from grasplog.analytics.postgrasp.task_stage import task_run_report

    r = task_run_report(summary.attempts, stage, replay, n, T, R, bootstrap, seed)
    click.echo(
        f"{out}: {summary.successes} finished {stage.task} tasks in {r.attempts} attempts "
        f"({r.aborted_grasps} grasps aborted, {r.succeeded_grasps} succeeded; {r.executed} "
        f"tasks executed, {r.succeeded_grasps - r.executed} aborted below P = "
        f"{stage.threshold:g}), policy: {name}"
        + (f", {summary.resumed} attempts resumed" if summary.resumed else "")
    )
    lo, hi = r.tau_ci
    click.echo(
        f"measured   tau/T = {r.tau:.3f} [95% CI {lo:.3f}, {hi:.3f}] (total time / finished tasks)"
    )
    if r.executed:
        wlo, whi = r.won_ci
        click.echo(
            f"executed   {r.won}/{r.executed} succeeded = {r.won / r.executed:.3f} "
            f"[95% CI {wlo:.3f}, {whi:.3f}]; predicted {r.claimed:.3f} (mean Eq. 3 probability "
            "of the executed actions)"
        )
    if r.tau_g is None:
        click.echo("predicted  - (pass a replay run as --policy, with --abort-points 1 for never)")
        return
    pred = r.prediction
    if pred is None:
        click.echo(f"predicted  - ({stage.directory} has no postgrasp.json validation results)")
        return
    plo, phi = pred.tau_ci
    click.echo(
        f"predicted  tau/T = {pred.tau:.3f} [95% CI {plo:.3f}, {phi:.3f}] (grasps: "
        f"Proposition 1, held-out tau_g = {r.tau_g:.3f}; task: executed a = {pred.accept:.3f}, "
        f"success s = {pred.success:.3f} on {pred.n_validation} validation grasps)"
    )


def _refuse_imported(policy_arg: str, out: Path) -> None:
    """One line when the run would need a scene an imported session does not have: a
    policy fitted on a real robot's grasps (``grasplog import``), or --out one of them."""
    import json

    from grasplog.schemas.ground.errors import DataError
    from grasplog.schemas.recording.layout import IMPORTED_SCENE_VERSION, SESSION_FILE

    if (Path(out) / SESSION_FILE).is_file():
        try:
            kind = json.loads((Path(out) / SESSION_FILE).read_text()).get("kind")
        except (OSError, ValueError, AttributeError):
            kind = None
        if kind == "imported":
            raise DataError(
                f"{out} is an imported session (a real robot's grasps): grasplog run simulates "
                "and cannot continue it; give another output directory"
            )
    path = Path(policy_arg)
    path = path / "cutoffs.json" if path.is_dir() else path
    try:
        layout = json.loads(path.read_text()).get("layout") or {}
    except (OSError, ValueError, AttributeError):
        return  # not readable here: the policy loader says what is wrong
    if layout.get("scene_version") == IMPORTED_SCENE_VERSION:
        raise DataError(
            f"{policy_arg} was fitted on imported grasps (a real robot's, no scene): grasplog "
            "run needs the simulator and its scene; evaluate the policy offline with "
            "'grasplog replay SESSION --thresholds' instead"
        )


@click.command("run")
@click.option(
    "--policy",
    "policy_arg",
    required=True,
    help="A replay run's directory (or its cutoffs.json), or 'never' (never abort).",
)
@abort_points_option("Which n of the policy to run [default: the one it recommends].")
@config_option("--successes", RunConfig, "successes", "Stop after these.")
@seed_option(
    f"Run seed [default: {default_of(RunConfig, 'seed')}; with --resume, the run's].", default=None
)
@out_option("Run directory.", required=True)
@config_option(
    "--bin", RunConfig, "bin", dest="bin_mode", type=click.Choice(BIN_MODES),
    help="fresh: every attempt from a settled bin; sequential: the bin as the last attempt "
    "left it (refilled when low).",
)  # fmt: skip
@config_option(
    "--refill", RunConfig, "refill",
    help="--bin sequential: 'below:S' refills when fewer than S x markers are left, "
    "'every:K' after every K attempts.",
)  # fmt: skip
@click.option(
    "--task", type=click.Choice(TASKS),
    help="After each successful grasp, choose the action by Eq. 3 of the post-grasp "
    "models and execute it; --successes then counts finished tasks.",
)  # fmt: skip
@threshold_option(
    "Abort the task when its best action's success probability is below this "
    "(0: never abort the task).",
    flag="--task-threshold",
)
@click.option(
    "--postgrasp",
    "postgrasp_dir",
    type=click.Path(path_type=Path),
    default=None,
    help="A 'grasplog postgrasp run' directory [default: derived/postgrasp beside the "
    "policy's replay run].",
)
@click.option("--max-attempts", type=int, default=None, help="Give up after this many.")
@workers_option(
    default=None,
    help="Worker processes for fresh-bin attempts (0 = one per core) [default: one per core "
    "with --bin fresh, 1 with --bin sequential, which cannot run in parallel].",
)
@backend_options
@click.option("--resume", is_flag=True, help="Continue an interrupted run in --out.")
@bootstrap_option("CI resamples.")
@quiet_option
def command(
    policy_arg, abort_points, successes, seed, out, bin_mode, refill, task, task_threshold,
    postgrasp_dir, max_attempts, workers, backend, address, resume, bootstrap, quiet,
) -> None:  # fmt: skip
    """Abort and retry live in the simulator until --successes grasps succeed.

    At each abort point the policy's model gives p_i from the signature so far and the
    attempt is aborted when p_i < pi_i; prints the measured expected time to success next
    to Proposition 1's prediction from the replay's held-out grasps. With --task, every
    successful grasp is followed by the post-grasp decision (execute the Eq. 3 action or
    abort the task) and the loop counts finished tasks.
    """
    from grasplog.api import run
    from grasplog.replay.config import check_bootstrap
    from grasplog.replay.live import ABORT_COST, describe, measured_tau, predicted_tau

    check_bootstrap(bootstrap)
    _refuse_imported(policy_arg, out)
    label = "finished tasks" if task else "successes"
    with progress_bar(label, quiet=quiet, keep=True) as bars:

        def on_attempt(summary, config) -> None:  # after each attempt: the run so far
            bars(summary.successes, config.successes)
            bars.note(describe(summary, config.scene.grasp_duration, ABORT_COST))

        done = run(
            out, policy_arg, abort_points=abort_points, successes=successes, seed=seed,
            bin=bin_mode, refill=refill, task=task, task_threshold=task_threshold, postgrasp=postgrasp_dir,
            max_attempts=max_attempts, workers=workers, backend=backend, address=address,
            resume=resume, on_attempt=on_attempt,
        )  # fmt: skip
    if done.stale_lock:
        took_over(done.stale_lock)
    notes(done.notes)
    summary, stage, ran = done.summary, done.stage, done.policy
    seed = done.config.seed  # the run's own when --resume left it out
    replay, n, T = ran.replay, ran.n, done.config.scene.grasp_duration
    R = ABORT_COST / T
    if stage is not None:
        _report_task(out, summary, stage, ran.name, n, replay, T, R, bootstrap, seed)
        return
    tau, (lo, hi) = measured_tau(summary.attempts, T, ABORT_COST, bootstrap, seed)
    aborted = sum(a.aborted_at is not None for a in summary.attempts)
    click.echo(
        f"{out}: {summary.successes} successes in {len(summary.attempts)} attempts "
        f"({aborted} aborted; R = {ABORT_COST:.2f} s = {R:.3f} T), policy: {ran.name}"
        + (f", {summary.resumed} attempts resumed" if summary.resumed else "")
    )
    click.echo(f"measured   tau/T = {tau:.3f} [95% CI {lo:.3f}, {hi:.3f}] (total time / successes)")
    pred = predicted_tau(replay, n, R, bootstrap) if replay is not None else None
    if pred is not None:
        plo, phi = pred.tau_ci
        click.echo(
            f"predicted  tau/T = {pred.tau:.3f} [95% CI {plo:.3f}, {phi:.3f}] (Proposition 1 with "
            f"the replay's held-out P_i, R = {R:.3f} T)"
        )
    elif replay is None:
        click.echo("predicted  - (pass a replay run as --policy with --abort-points 1 for one)")
    if replay is not None and done.config.bin == "sequential":
        _report_sequential(replay, n, R, done.config.refill_rule, bootstrap, seed)


def _report_sequential(replay, n, R, rule, bootstrap, seed) -> None:
    """The bin-state prediction of a sequential run (replay/dependent.py)."""
    from grasplog.replay.sequential import sequential_prediction

    est, why = sequential_prediction(replay, n, R, rule, bootstrap, seed)
    if est is None:
        click.echo(f"bin states - ({why})")
        return
    lo, hi = est.tau_ci
    plo, phi = est.prop1_ci
    click.echo(
        f"bin states tau/T = {est.tau:.3f} [95% CI {lo:.3f}, {hi:.3f}] (renewal over the "
        f"markers left, the sequential session's held-out grasps, {est.cycles} refill cycles "
        f"resampled; as independent: {est.prop1:.3f} [{plo:.3f}, {phi:.3f}])"
    )
