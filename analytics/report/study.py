"""``grasplog report DIR`` on a study directory: one self-contained HTML page of the study.

The optimisation history, the parameter importances and the slices (Optuna's matplotlib
plots, read from the study's storage and inlined as PNG), the trials with links to their
own sessions' reports, and the confirmed comparison of the best motion with the default.
"""

from __future__ import annotations

import base64
import html
import json
import math
import warnings
from pathlib import Path

from grasplog.analytics.figure import png_bytes
from grasplog.analytics.report.figures import fmt
from grasplog.analytics.report.page import REPORT_FILE, STYLE, _table
from grasplog.analytics.study.config import CONFIRMATION_FILE, DB_FILE, STUDY_FILE
from grasplog.schemas.ground.errors import ConfigError, SessionError
from grasplog.schemas.ground.files import atomic_text

STUDY_REPORT = "report.html"


def is_study(path: Path) -> bool:
    """True when ``path`` is a study directory (``grasplog study --out``)."""
    return (Path(path) / STUDY_FILE).is_file()


def load_study(study_dir: Path):
    """``(optuna study, study.json)`` of a study directory."""
    import optuna
    from grasplog.analytics.study.run import one_line

    try:
        meta = json.loads((Path(study_dir) / STUDY_FILE).read_text())
        name = meta["study_name"]
        storage = meta["storage"] or f"sqlite:///{(Path(study_dir) / DB_FILE).resolve()}"
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SessionError(f"{study_dir}/{STUDY_FILE} is unreadable ({e})") from None
    meta["storage"] = storage
    if storage.startswith("sqlite:///") and not Path(storage[len("sqlite:///") :]).is_file():
        raise SessionError(
            f"{storage[len('sqlite:///') :]} is missing: the study's trials are gone"
        )
    optuna.logging.set_verbosity(optuna.logging.ERROR)  # a plot's "no complete trials" is shown
    try:
        return optuna.load_study(study_name=name, storage=storage), meta
    except Exception as e:  # a damaged database, a server not there, another study
        raise SessionError(
            f"cannot read the study {name} from {storage} ({one_line(e)}); is the file an "
            "intact SQLite database?"
        ) from None


def _plots(study) -> list[tuple[str, str, str]]:
    """(title, PNG base64 or "", why not drawn) of Optuna's matplotlib plots."""
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    drawn = []
    for title, plot in (
        ("Optimisation history", ovm.plot_optimization_history),
        ("Parameter importances (fANOVA)", ovm.plot_param_importances),
        ("Slices: value against each parameter", ovm.plot_slice),
    ):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                axes = plot(study)
            many = hasattr(axes, "flat")
            fig = (axes.flat[0] if many else axes).figure
            fig.set_size_inches(3.6 * len(axes.flat) + 1.6 if many else 7.0, 4.2)
            drawn.append((title, base64.b64encode(png_bytes(fig, tight=True)).decode("ascii"), ""))
            plt.close(fig)
        except Exception as e:  # too few complete trials for this plot
            drawn.append((title, "", str(e).split("\n")[0]))
    return drawn


def _link(study_dir: Path, session: str | None) -> str:
    if not session:
        return ""
    e = html.escape
    report = Path(session) / REPORT_FILE
    if (study_dir / report).exists():
        return f'<a href="{e(str(report))}">{e(session)}</a>'
    return f"{e(session)} (<code>grasplog report {e(str(study_dir / session))}</code>)"


def _trials_table(study_dir: Path, rows: list[dict], objective: str) -> str:
    e = html.escape
    names = sorted({k for r in rows for k in r["params"]})
    cols = ["trial", "slot", "state", *names, "T (s)", "grasps", "f", "value", "policy", "session"]
    head = "".join(f"<th>{e(c)}</th>" for c in cols)
    body = []
    for r in rows:
        f = r["successes"] / r["grasps"] if r["grasps"] else math.nan
        state = r["state"].lower() + (f" ({r['error']})" if r["error"] else "")
        if r["retry_of"] is not None:
            state += f", re-run of {r['retry_of']}"
        cells = [str(r["number"]), str(r["index"]), state]
        cells += [fmt(r["params"].get(n), ".4g") for n in names]
        cells += [fmt(r["T"], ".2f"), str(r["grasps"]), fmt(f), fmt(r["value"])]
        cells += [f"n = {r['n']} {r['policy']}" if r["policy"] else "–"]
        row = "".join(f"<td>{e(c)}</td>" for c in cells)
        body.append(f"<tr>{row}<td>{_link(study_dir, r['session'])}</td></tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _confirmation(study_dir: Path) -> str:
    path = study_dir / CONFIRMATION_FILE
    if not path.exists():
        return (
            '<p class="caption">No confirmation yet: <code>grasplog study</code> with '
            "<code>--confirm N</code> (N &gt; 0) records it after the trials.</p>"
        )
    c = json.loads(path.read_text())
    rows = []
    for arm, a in c["arms"].items():
        j = a["judged"]
        lo, hi = a["f_ci"]
        s_lo, s_hi = j["seconds_ci"]
        motion = ", ".join(f"{k} = {v:.4g}" for k, v in a["motion"].items())
        rows.append(
            [
                arm, motion, fmt(j["T"], ".2f"), str(j["grasps"]),
                f"{fmt(j['successes'] / j['grasps'])} [{fmt(lo)}, {fmt(hi)}]",
                f"{fmt(j['seconds'], '.2f')} [{fmt(s_lo, '.2f')}, {fmt(s_hi, '.2f')}]",
                fmt(j["never_seconds"], ".2f"), f"n = {j['n']} {j['policy']}",
                a["session"],
            ]
        )  # fmt: skip
    cols = [
        "motion", "parameters", "T (s)", "grasps", "f [95% CI]",
        "s to success, abort [95% CI]", "s, never abort", "policy", "session",
    ]  # fmt: skip
    cls = "" if c["beats"] else ' class="warning"'
    return (
        _table(cols, rows)
        + f"<p{cls}><b>{html.escape(c['verdict'])}</b></p>"
        + f'<p class="caption">Both motions re-recorded on the fresh seed {c["seed"]} '
        f"({c['grasps']} grasps each) and judged by the trials' replay protocol; the "
        "seconds are measured on each session's held-out grasps, the interval is the "
        "bootstrap 95% CI, f's is Wilson's.</p>"
    )


def render_study(study_dir: Path) -> tuple[str, int]:
    """The study page (a complete HTML document) and the grasps its trials recorded."""
    from grasplog.analytics.study.run import trial_rows

    e = html.escape
    study, meta = load_study(study_dir)
    rows = trial_rows(study)
    s = meta["settings"]
    counted = [r for r in rows if r["state"] != "FAIL" or r["error"]]
    recorded = sum(r["grasps"] for r in counted)
    pruned = sum(r["state"] == "PRUNED" for r in rows)
    objective = s["objective"]
    unit = (
        "expected seconds to a successful grasp with abort (held-out)"
        if objective == "time"
        else "success rate f"
    )
    summary = [
        ["study", f"{study_dir} ({meta['study_name']})"],
        ["storage", meta["storage"]],
        ["motion searched", ", ".join(s["params"])],
        ["objective", f"{objective}: {unit}"],
        ["seed", str(s["seed"])],
        ["trials finished", f"{len(counted)} ({pruned} pruned)"],
        ["grasps recorded / trials x grasps", f"{recorded} / {len(counted) * s['grasps']}"],
    ]
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>grasplog study: {e(study_dir.name)}</title>",
        f"<style>{STYLE}</style></head><body>",
        f"<h1>Study {e(study_dir.name)}</h1>",
        '<section id="summary"><h2>Study summary</h2>',
        _table(["item", "value"], summary, "summary"),
        "</section>",
        '<section id="confirmation"><h2>Confirmed comparison: best motion vs default</h2>',
        _confirmation(study_dir),
        "</section>",
    ]
    for title, png, why in _plots(study):
        parts.append(f"<section><h2>{e(title)}</h2>")
        if png:
            parts.append(
                f'<div class="panel"><img alt="{e(title)}" src="data:image/png;base64,{png}"></div>'
            )
        else:
            parts.append(f'<p class="warning">not drawn: {e(why)}</p>')
        parts.append("</section>")
    parts += [
        '<section id="trials"><h2>Trials</h2>',
        _trials_table(study_dir, rows, objective),
        '<p class="caption">A pruned trial stopped after the grasps shown; a failed one '
        "with a reason had too few successes or failures for the protocol; a failed one "
        "without was interrupted and its slot run again.</p></section>",
        "</body></html>",
    ]
    return "\n".join(parts), recorded


def write_study_report(study_dir: Path, out: Path | None = None) -> tuple[Path, int]:
    """Write the page of the study in ``study_dir`` (default ``STUDY/report.html``)
    atomically; returns (path, grasps recorded by its trials)."""
    if out is not None and Path(out).suffix.lower() not in (".html", ".htm"):
        raise ConfigError("out", f"writes an HTML page: name it *.html (got {out})")
    study_dir = Path(study_dir)
    page, recorded = render_study(study_dir)
    path = Path(out) if out is not None else study_dir / STUDY_REPORT
    return atomic_text(path, page), recorded
