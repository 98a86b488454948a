"""``grasplog info``: a recorded session summarised (over :mod:`analytics.info`)."""

from __future__ import annotations

from pathlib import Path

import click

from grasplog.options import progress_bar


@click.command("info")
@click.argument("session", type=click.Path(path_type=Path))
@click.option(
    "--auc", is_flag=True, help="Also: held-out AUC of logistic regression on signature prefixes."
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def command(session, auc, as_json) -> None:
    """Summarise a recorded session: outcomes, success rate, topics, sizes, damaged files.

    Damaged files are listed with what is wrong; the exit status stays 0.
    """
    from analytics.info import info_json, render_info, session_info

    with progress_bar("checking") as bars:
        summary = session_info(session, progress=bars)
    if as_json:
        click.echo(info_json(summary))
        return
    click.echo(render_info(summary))
    if auc:
        from analytics.realism import auc_over_time
        from schemas.recording.reader import read_session

        data = read_session(session, workers=0)
        for quadratic in (False, True):
            scores = auc_over_time(data.signature, data.success, quadratic=quadratic)
            kind = "angles and squared angles" if quadratic else "encoder angles"
            click.echo(
                f"signature AUC, logistic regression on {kind} (5-fold held-out), first "
                + ", ".join(f"{int(100 * f)}%: {a:.3f}" for f, a in scores.items())
            )
