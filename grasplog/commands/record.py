"""``grasplog record``: a session of simulated grasps, one MCAP file per grasp.

A thin entry point over :func:`grasplog.recorder.session.record_session`.
"""

from __future__ import annotations

import click

from grasplog.exits import notes, took_over
from grasplog.options import (
    backend_options,
    default_of,
    out_option,
    progress_bar,
    quiet_option,
    ray_pool,
    seed_option,
    workers_option,
)
from grasplog.recorder.config import RecordConfig, SceneParams


@click.command("record")
@click.option(
    "--grasps",
    "-n",
    type=int,
    help=f"Grasps in the session [default: {default_of(RecordConfig, 'grasps')}].",
)
@seed_option(f"Session seed [default: {default_of(RecordConfig, 'seed')}].", default=None)
@out_option("Session directory.", required=True)
@workers_option(default=default_of(RecordConfig, "workers"))
@backend_options
@click.option("--resume", is_flag=True, help="Continue an interrupted session in --out.")
@click.option(
    "--markers",
    type=int,
    help=f"Markers in the bin [default: {default_of(SceneParams, 'n_markers')}].",
)
@quiet_option
def command(grasps, seed, out, workers, backend, address, resume, markers, quiet) -> None:
    """Record a session of simulated grasps, one MCAP file per grasp."""
    from grasplog.recorder.session import prepare_session, record_config, record_session
    from grasplog.schemas.provenance import check_resume
    from grasplog.schemas.recording.lock import writer_lock

    cfg = record_config(
        out, grasps=grasps, seed=seed, workers=workers, n_markers=markers, resume=resume
    )
    pool = ray_pool(backend, workers, address)  # None: record_session's own local pool
    with writer_lock(out, "record") as stale:
        if stale:
            took_over(stale)
        session = prepare_session(cfg, resume)  # errors before the progress bar appears
        if resume:
            notes(check_resume(out, session))
        hist = [0, 0, 0]
        with progress_bar("recording", quiet=quiet, keep=True) as bars:

            def on_grasp(grasp_id: int, n_markers: int) -> None:
                hist[min(n_markers, 2)] += 1
                n = sum(hist)
                bars.note(f"success {hist[1] / n:.2f} (0: {hist[0]}, 1: {hist[1]}, 2+: {hist[2]})")

            bars(0, cfg.grasps)
            summary = record_session(
                cfg,
                resume=resume,
                progress=bars,
                on_grasp=on_grasp,
                session=session,
                backend=pool,
            )
    s = summary["session"]
    msg = f"{out}: {summary['recorded']} grasps recorded"
    if summary["skipped"]:
        msg += f", {summary['skipped']} already there"
    if summary["partials"]:
        msg += f", {summary['partials']} interrupted writes discarded"
    if summary.get("seconds"):
        rate = summary["recorded"] / summary["seconds"]
        msg += f" in {summary['seconds']:.1f} s ({rate:.2f} grasps/s)"
    click.echo(msg + f" [session {s['session_id']}, seed {s['seed']}]")
