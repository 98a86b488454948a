"""``grasplog record``: a session of simulated grasps, one MCAP file per grasp.

A thin entry point over :func:`grasplog.api.record`.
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
from grasplog.recorder.bin import BIN_MODES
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
@click.option(
    "--bin",
    "bin_mode",
    type=click.Choice(BIN_MODES),
    help="fresh: every grasp from a settled bin; sequential: grasps one after another in "
    "the bin the last one left (refilled by --refill) [default: fresh].",
)
@click.option(
    "--refill",
    help="Sequential bin: 'below:S' refills when fewer than S x markers are left, 'every:K' "
    f"after every K grasps [default: {default_of(RecordConfig, 'refill')}].",
)
@click.option(
    "--chains",
    type=int,
    help="Sequential bin: independent bins the grasps are dealt to (grasp i in bin "
    f"i mod chains), recorded in parallel [default: {default_of(RecordConfig, 'chains')}].",
)
@click.option(
    "--scene-version",
    type=int,
    help="The simulation to record: 5 (a pile at rest, woken by the hand) or 4 (the "
    "earlier scene, to extend its sessions) [default: "
    f"{default_of(RecordConfig, 'scene_version')}; a resumed session keeps its own].",
)
@quiet_option
def command(
    grasps, seed, out, workers, backend, address, resume, markers, bin_mode, refill, chains,
    scene_version, quiet,
) -> None:  # fmt: skip
    """Record a session of simulated grasps, one MCAP file per grasp."""
    from grasplog.api import record
    from grasplog.recorder.session import record_config

    cfg = record_config(
        out, grasps=grasps, seed=seed, workers=workers, n_markers=markers, resume=resume,
        bin_mode=bin_mode, refill=refill, chains=chains, scene_version=scene_version,
    )  # fmt: skip
    pool = ray_pool(backend, workers, address)  # None: the library's own local pool
    hist = [0, 0, 0]
    with progress_bar("recording", quiet=quiet, keep=True) as bars:

        def on_grasp(grasp_id: int, n_markers: int) -> None:
            hist[min(n_markers, 2)] += 1
            n = sum(hist)
            bars.note(f"success {hist[1] / n:.2f} (0: {hist[0]}, 1: {hist[1]}, 2+: {hist[2]})")

        result = record(cfg, resume=resume, backend=pool, progress=bars, on_grasp=on_grasp)
    if result.stale_lock:
        took_over(result.stale_lock)
    notes(result.notes)
    msg = f"{out}: {result.recorded} grasps recorded"
    if result.skipped:
        msg += f", {result.skipped} already there"
    if result.partials:
        msg += f", {result.partials} interrupted writes discarded"
    if result.seconds:
        msg += f" in {result.seconds:.1f} s ({result.recorded / result.seconds:.2f} grasps/s)"
    click.echo(msg + f" [session {result.session.id}, seed {result.session.seed}]")
