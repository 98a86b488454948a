"""``grasplog info``: a recorded session summarised (over :mod:`grasplog.analytics.info`)."""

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
    from grasplog.analytics.info import (
        AUC_FEATURES,
        info_dict,
        info_json,
        render_info,
    )
    from grasplog.api import open_session

    with progress_bar("checking") as bars:
        summary = open_session(session).info(progress=bars)
    if not as_json:
        click.echo(render_info(summary))
    if auc:
        from grasplog.analytics.info import signature_auc
        from grasplog.schemas.recording.reader import read_session

        scores = signature_auc(read_session(session, workers=0))
    if as_json:
        doc = info_dict(summary)
        if auc:
            doc["signature_auc"] = scores
        click.echo(info_json(doc))
    elif auc:
        for features, by_fraction in scores.items():
            click.echo(
                f"signature AUC, logistic regression on {AUC_FEATURES[features]} (5-fold "
                "held-out), first "
                + ", ".join(f"{int(100 * float(f))}%: {a:.3f}" for f, a in by_fraction.items())
            )
