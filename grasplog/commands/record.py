"""``grasplog record``: a session of simulated grasps, one MCAP file per grasp.

A thin entry point over :func:`recorder.session.record_session`.
"""

from __future__ import annotations

import click

from grasplog.options import (
    backend_options,
    out_option,
    progress_bar,
    quiet_option,
    seed_option,
    workers_option,
)
from schemas.ground.errors import GrasplogError

MAX_GRASPS = 1_000_000  # per session
MAX_MARKERS = 60  # 100 no longer settle in the 20 cm bin


def took_over(stale: dict) -> None:
    """The note of a writer lock taken over from a process that is gone."""
    click.echo(
        f"note: took over the writer lock of pid {stale.get('pid')} on {stale.get('host')} "
        "(that process is gone)",
        err=True,
    )


@click.command("record")
@click.option(
    "--grasps", "-n", type=int, default=None, help="Grasps in the session [default: 200]."
)
@seed_option("Session seed [default: 0].", default=None)
@out_option("Session directory.", required=True)
@workers_option
@backend_options
@click.option("--resume", is_flag=True, help="Continue an interrupted session in --out.")
@click.option("--markers", type=int, default=None, help="Markers in the bin [default: 30].")
@quiet_option
def command(grasps, seed, out, workers, backend, address, resume, markers, quiet) -> None:
    """Record a session of simulated grasps, one MCAP file per grasp."""
    from recorder.pool import make_backend
    from recorder.scene import SceneParams
    from recorder.session import RecordConfig, prepare_session, record_session
    from schemas.recording.layout import load_session
    from schemas.recording.lock import writer_lock

    if resume and (out / "session.json").exists():
        session = load_session(out)
        scene = SceneParams.from_dict(session["scene"])
        if markers is not None and markers != scene.n_markers:
            raise GrasplogError(
                "--resume continues a session as it was recorded; leave out --markers"
            )
        seed = session["seed"] if seed is None else seed
        grasps = session["grasps"] if grasps is None else grasps
    else:
        if markers is not None and markers > MAX_MARKERS:
            raise GrasplogError(
                f"--markers: the bin holds at most {MAX_MARKERS} markers (got {markers})"
            )
        try:
            scene = SceneParams() if markers is None else SceneParams(n_markers=markers)
        except ValueError as e:
            raise GrasplogError(f"--markers: {e}") from None
    if grasps is not None and grasps > MAX_GRASPS:
        raise GrasplogError(
            f"--grasps: at most {MAX_GRASPS} per session (got {grasps}); record several"
        )
    given = {"grasps": grasps, "seed": seed}
    cfg = RecordConfig(
        out=out,
        workers=workers,
        scene=scene,
        **{k: v for k, v in given.items() if v is not None},  # else RecordConfig's defaults
    )
    pool = make_backend(backend, cfg.n_workers if backend == "local" else workers, address)
    with writer_lock(out, "record") as stale:
        if stale:
            took_over(stale)
        session = prepare_session(cfg, resume)  # errors before the progress bar appears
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
