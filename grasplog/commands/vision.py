"""``grasplog vision``: run the vision system (Sec. VI-B) on a session and measure it.

A thin entry point: it parses the options and calls :mod:`grasplog.analytics.vision.evaluation`, which
reads the grasps, runs :func:`grasplog.analytics.vision.pipeline.run_pipeline` and writes the results.
"""

from __future__ import annotations

from pathlib import Path

import click

from grasplog.exits import LEFT_OUT_HELP, left_out
from grasplog.options import (
    backend_options,
    grasp_ids_option,
    out_option,
    parse_grasp_ids,
    progress_bar,
    quiet_option,
    ray_pool,
    workers_option,
)


@click.command(name="vision", epilog=LEFT_OUT_HELP)
@click.argument("session", type=click.Path(path_type=Path))
@grasp_ids_option(
    "grasps",
    "Only save the step images of these grasps (12, 12,40 or 10-20; repeatable).",
    short=True,
)
@click.option(
    "--save-dir",
    type=click.Path(path_type=Path),
    default=None,
    help="Where --grasp images go [default: SESSION/derived/vision/steps].",
)
@out_option("Where the table and report go [default: SESSION/derived/vision].", short=False)
@workers_option
@backend_options
@quiet_option
def command(session, grasps, save_dir, out, workers, backend, address, quiet) -> None:
    """Count the held markers in every grasp's palm image and compare with the simulator.

    Prints the confusion matrices for {0, 1, 2+} and {2, 3, 4+}, the accuracies next
    to the paper's, the pose error of single-marker grasps and the failing grasps, and
    writes SESSION/derived/vision/grasps.parquet (labels for replay and analytics).
    With --grasp, saves the intermediate images of those grasps as PNG instead.
    """
    from grasplog.analytics.vision import files as vision_files
    from grasplog.analytics.vision.accuracy import build_report, render_report
    from grasplog.analytics.vision.evaluation import run_session
    from grasplog.analytics.vision.montage import save_step_images

    if grasps:
        for png, row in save_step_images(session, parse_grasp_ids(grasps) or (), save_dir):
            click.echo(
                f"{png}  (grasp {row.grasp_id}: vision {row.count}, simulator "
                f"{row.truth_count}, confidence {row.confidence:.2f})"
            )
        return
    pool = ray_pool(backend, workers, address)
    with progress_bar("vision", quiet=quiet) as bars:
        result = run_session(session, workers=workers, backend=pool, progress=bars)
    report = build_report(result)
    table = vision_files.save_results(result, report, out)
    click.echo(render_report(report))
    click.echo(f"\nlabels: {table} ({len(result.rows)} grasps, {result.seconds:.1f} s)")
    left_out(result.damaged, "the vision results")
