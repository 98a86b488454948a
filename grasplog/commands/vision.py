"""``grasplog vision``: run the vision system (Sec. VI-B) on a session and measure it.

A thin entry point: it parses the options and calls :mod:`analytics.vision.evaluation`, which
reads the grasps, runs :func:`analytics.vision.pipeline.run_pipeline` and writes the results.
"""

from __future__ import annotations

from pathlib import Path

import click

from grasplog.exits import LEFT_OUT_HELP, left_out
from grasplog.options import backend_options, parse_grasp_ids, workers_option
from schemas.ground.errors import GrasplogError


def _progress(quiet: bool):
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("[bold]vision[/]"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        disable=quiet,
        transient=True,
    )


@click.command(name="vision", epilog=LEFT_OUT_HELP)
@click.argument("session", type=click.Path(path_type=Path))
@click.option(
    "--grasp",
    "-g",
    "grasps",
    multiple=True,
    help="Only save the step images of these grasps (12, 12,40 or 10-20; repeatable).",
)
@click.option(
    "--save-dir",
    type=click.Path(path_type=Path),
    default=None,
    help="Where --grasp images go [default: SESSION/derived/vision/steps].",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="Where the table and report go [default: SESSION/derived/vision].",
)
@workers_option
@backend_options
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(session, grasps, save_dir, out, workers, backend, address, quiet) -> None:
    """Count the held markers in every grasp's palm image and compare with the simulator.

    Prints the confusion matrices for {0, 1, 2+} and {2, 3, 4+}, the accuracies next
    to the paper's, the pose error of single-marker grasps and the failing grasps, and
    writes SESSION/derived/vision/grasps.parquet (labels for replay and analytics).
    With --grasp, saves the intermediate images of those grasps as PNG instead.
    """
    from analytics.vision import evaluation as ve
    from analytics.vision import files as vision_files

    if workers < 0:
        raise GrasplogError(f"--workers must be 0 (one per core) or more (got {workers})")
    if grasps:
        for png, row in ve.save_step_images(session, parse_grasp_ids(grasps) or (), save_dir):
            click.echo(
                f"{png}  (grasp {row.grasp_id}: vision {row.count}, simulator "
                f"{row.truth_count}, confidence {row.confidence:.2f})"
            )
        return
    pool = None
    if backend == "ray" or address:
        from recorder.pool import make_backend

        pool = make_backend(backend, workers, address)
    with _progress(quiet) as bar:
        task = bar.add_task("vision", total=None)
        result = ve.run_session(
            session,
            workers=workers,
            backend=pool,
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )
    report = ve.build_report(result)
    table = vision_files.save_results(result, report, out)
    click.echo(ve.render_report(report))
    click.echo(f"\nlabels: {table} ({len(result.rows)} grasps, {result.seconds:.1f} s)")
    left_out(result.damaged, "the vision results")
