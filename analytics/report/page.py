"""``grasplog report``: one self-contained HTML page of a session and its derived results.

Each figure is an inlined PNG with the table of its numbers beside it; the page loads
nothing from anywhere.  The sections, in order: docs/report.md.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from grasplog.analytics.figure import png_bytes
from grasplog.analytics.report import figures as rf
from grasplog.analytics.report.data import ReportData, read_report_data
from grasplog.analytics.stats import wilson_interval
from grasplog.schemas.ground.errors import ConfigError
from grasplog.schemas.ground.files import atomic_bytes, atomic_text
from grasplog.schemas.ground.progress import Progress

REPORT_FILE = Path("derived") / "report.html"

STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1500px; color: #222;
       padding: 0 1em; line-height: 1.4; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; }
h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
.panel { display: flex; flex-wrap: wrap; gap: 1.5em; align-items: flex-start; }
.panel img { max-width: 100%; height: auto; border: 1px solid #eee; }
table { border-collapse: collapse; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; }
th { background: #f3f3f3; }
td:first-child, th:first-child { text-align: left; }
.caption { color: #555; font-size: 0.85em; max-width: 60em; }
.warning { color: #8a4b00; background: #fff4e0; padding: 0.3em 0.6em; border-left: 3px solid #e69500; }
.missing li code { background: #f3f3f3; padding: 0 0.3em; }
"""


def _png(fig) -> str:
    return base64.b64encode(png_bytes(fig)).decode("ascii")


def _table(columns: list[str], rows: list[list[str]], cls: str = "") -> str:
    e = html.escape
    head = "".join(f"<th>{e(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{e(str(v))}</td>" for v in r) + "</tr>" for r in rows)
    attr = f' class="{cls}"' if cls else ""
    return f"<table{attr}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _section(key: str, panel: rf.Panel) -> str:
    e = html.escape
    notes = "".join(f'<p class="warning">warning: {e(n)}</p>' for n in panel.notes)
    caption = f'<p class="caption">{e(panel.caption)}</p>' if panel.caption else ""
    return (
        f'<section id="{key}"><h2>{e(panel.title)}</h2>{notes}<div class="panel">'
        f'<img alt="{e(panel.title)}" src="data:image/png;base64,{_png(panel.figure)}">'
        f"<div>{_table(panel.columns, panel.rows, 'numbers')}{caption}</div></div></section>"
    )


def summary_rows(data: ReportData) -> list[list[str]]:
    """The session summary as (item, value) rows."""
    s = data.session
    k = len(data.outcomes)
    succ = data.success_count
    f = succ / k if k else float("nan")
    lo, hi = wilson_interval(succ, k)
    rows = [
        ["session", f"{data.session_dir} ({s.get('session_id', '?')})"],
        ["seed", str(s.get("seed", "?"))],
        ["recorded", str(s.get("created", "?"))],
        ["scene version", str(s.get("scene_version", 1))],
        ["grasps readable / planned", f"{k} / {s.get('grasps', '?')}"],
        ["T, signature length (s)", rf.fmt(data.grasp_duration, ".2f")],
        ["success rate f", f"{rf.fmt(f)} (95% CI {rf.fmt(lo)}–{rf.fmt(hi)})"],
        ["τ/T without early abort (1/f)", rf.fmt(1 / f if f > 0 else float("inf"))],
    ]
    if s.get("kind") == "imported":  # a real robot's grasps: no scene, no seed
        src = s.get("source", {})
        rows[1:4] = [
            ["imported from", f"ROS 2 bag {src.get('path')} ({src.get('storage')} storage)"],
            ["bag sha256", str(src.get("sha256", "?"))],
        ]
    if data.aborted:
        rows.append(["aborted attempts (not counted)", str(data.aborted)])
    if data.unreadable:
        rows.append(["unreadable grasp files", ", ".join(data.unreadable[:10])])
    return rows


def _panels(data: ReportData) -> list[tuple[str, rf.Panel]]:
    panels = [("outcomes", rf.outcome_panel(data.outcomes))]
    if data.bin_states:
        panels.append(("bin", rf.bin_panel(data.bin_states, data.grasp_ids, data.outcomes)))
    if data.information is not None:
        config = (data.table or {}).get("config")
        panels.append(
            (
                "information",
                rf.information_panel(data.information, data.settled, data.grasp_duration, config),
            )
        )
    if data.probabilities is not None and data.probabilities.height:
        n = rf.fan_n(data.table, data.probabilities)
        panels.append(
            ("fans", rf.fan_panel(data.probabilities, n, data.grasp_duration, data.table))
        )
    if data.table is not None and data.table.get("rows"):
        panels.append(("table1", rf.tau_panel(data.table)))
    if data.vision is not None:
        panels.append(("vision", rf.vision_panel(data.vision)))
    if data.postgrasp is not None:
        panels.append(("postgrasp", rf.postgrasp_panel(data.postgrasp)))
    return panels


def render_html(data: ReportData) -> str:
    """The report page of ``data`` (a complete HTML document)."""
    e = html.escape
    name = data.session_dir.name or str(data.session_dir)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>grasplog report: {e(name)}</title>",
        f"<style>{STYLE}</style></head><body>",
        f"<h1>Session {e(name)}</h1>",
        '<section id="summary"><h2>Session summary</h2>',
        _table(["item", "value"], summary_rows(data), "summary"),
    ]
    k = len(data.outcomes)
    if k < 30:
        parts.append(
            f'<p class="warning">warning: only {k} grasps: every rate below is rough '
            "(see the confidence intervals)</p>"
        )
    if data.missing:
        items = "".join(
            f"<li>{e(m.section)}: {e(m.why)}; make it with <code>{e(m.command)}</code></li>"
            for m in data.missing
        )
        parts.append(f'<div class="missing"><p>Not shown yet:</p><ul>{items}</ul></div>')
    parts.append("</section>")
    parts += [_section(key, panel) for key, panel in _panels(data)]
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(
    session_dir: Path,
    out: Path | None = None,
    progress: Progress | None = None,
    figures: Path | None = None,
) -> tuple[Path, ReportData]:
    """Read ``session_dir``, write its report to ``out`` atomically; returns (path, data).

    ``out`` defaults to ``SESSION/derived/report.html`` and must name an HTML file
    (``ConfigError`` before anything is read); ``progress(grasps read, grasp files)`` is
    called while the grasps are read. ``figures``: also write each figure of the page
    as ``<figures>/<section>.png`` (``outcomes``, ``information``, ``fans``, ``table1``,
    ``vision``, ``postgrasp``: those the session has results for).
    """
    if out is not None and Path(out).suffix.lower() not in (".html", ".htm"):
        raise ConfigError("out", f"writes an HTML page: name it *.html (got {out})")
    if figures is not None and Path(figures).exists() and not Path(figures).is_dir():
        raise ConfigError("figures", f"names a directory for the PNGs; {figures} is a file")
    session_dir = Path(session_dir)
    data = read_report_data(session_dir, progress)
    page = render_html(data)
    out = Path(out) if out is not None else session_dir / REPORT_FILE
    if figures is not None:
        Path(figures).mkdir(parents=True, exist_ok=True)
        for key, panel in _panels(data):
            atomic_bytes(Path(figures) / f"{key}.png", png_bytes(panel.figure))
    return atomic_text(out, page), data
