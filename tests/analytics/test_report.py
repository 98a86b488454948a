"""``grasplog report``: the HTML page of a session, read back as a user's browser would.

The session is the tiny recorded one with real vision results (``grasplog vision``), a
replay run and post-grasp results written by their own writers (tests/derived_results.py:
the replay's p_i and the post-grasp in-hand states are synthetic, because the protocols
need more grasps than a test can record quickly).  Numbers are read out of the page's
tables and compared with the artefacts; a real headless Chromium loads the page.
"""

from __future__ import annotations

import base64
import io
import json
import shutil
import subprocess
from html.parser import HTMLParser

import numpy as np
import polars as pl
import pytest
from derived_results import fit_postgrasp, write_replay_run
from grasplog.analytics.report.figures import fmt, tau_panel
from grasplog.analytics.report.settled import held_count, read_held_trace
from grasplog.schemas.recording.layout import grasp_files
from grasplog.schemas.recording.reader import read_grasp
from helpers import run_cli
from PIL import Image

SECTIONS = ("summary", "outcomes", "information", "fans", "table1", "vision", "postgrasp")


class Page(HTMLParser):
    """Sections (by id) of a report: their tables (rows of cell texts) and image sources."""

    def __init__(self, text: str):
        super().__init__()
        self.sections: dict[str, dict] = {}
        self.current = None
        self.cell = None
        self.row = None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self.current = self.sections.setdefault(a["id"], {"tables": [], "images": []})
        elif self.current is None:
            return
        elif tag == "table":
            self.current["tables"].append([])
        elif tag == "tr":
            self.row = []
            self.current["tables"][-1].append(self.row)
        elif tag in ("td", "th"):
            self.cell = []
        elif tag == "img":
            self.current["images"].append(a["src"])

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self.cell is not None:
            self.row.append("".join(self.cell))
            self.cell = None
        elif tag == "section":
            self.current = None

    def handle_data(self, data):
        if self.cell is not None:
            self.cell.append(data)


@pytest.fixture(scope="module")
def reported(tiny_session, tmp_path_factory):
    """A copy of the tiny session with every derived result, and its report."""
    session = tmp_path_factory.mktemp("report") / "tiny"
    shutil.copytree(tiny_session, session)
    out = run_cli("vision", str(session), "-q")
    assert out.returncode == 0, out.stderr
    write_replay_run(session)
    fit_postgrasp(session, tasks=("place", "insert"))
    html = session / "derived" / "report.html"
    out = run_cli("report", str(session), "-q", "--figures", str(session / "figures"))
    assert out.returncode == 0, out.stderr
    assert str(html) in out.stdout
    return session, html, Page(html.read_text())


def test_report_holds_every_section_and_each_image_is_a_png(reported):
    _, html, page = reported
    assert tuple(page.sections) == SECTIONS
    for key in SECTIONS[1:]:
        (src,) = page.sections[key]["images"]
        assert src.startswith("data:image/png;base64,")
        img = Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1])))
        assert img.format == "PNG" and img.width > 300 and img.height > 200
        assert np.asarray(img.convert("L")).std() > 5  # something is drawn
        assert page.sections[key]["tables"], f"{key}: no table of numbers"
    text = html.read_text()
    assert "http://" not in text and "https://" not in text and "<script" not in text


def test_report_figures_are_the_pages_images_as_files(reported):
    """``--figures DIR``: each figure of the page also as DIR/<section>.png, the same bytes."""
    session, _, page = reported
    written = sorted(p.stem for p in (session / "figures").glob("*.png"))
    assert written == sorted(SECTIONS[1:])  # every section but the summary has a figure
    for key in SECTIONS[1:]:
        (src,) = page.sections[key]["images"]
        assert (
            base64.b64decode(src.split(",", 1)[1])
            == (session / "figures" / f"{key}.png").read_bytes()
        )


def test_report_numbers_equal_the_artefacts(reported):
    session, _, page = reported
    derived = session / "derived"
    table = json.loads((derived / "replay" / "table.json").read_text())
    (rows,) = page.sections["table1"]["tables"]
    assert rows[0][:3] == ["n", "policy", "τ tuned"]
    for cells, r in zip(rows[1:], table["rows"], strict=True):
        assert cells[0] == f"{r['n']}{' *' if r['n'] == table['recommended_n'] else ''}"
        # a tau stored as null is infinite (table.json's null_values says why)
        assert cells[2] == ("∞" if r["tau_tuned"] is None else fmt(r["tau_tuned"]))
        assert cells[4] == ("∞" if r["tau_holdout"] is None else fmt(r["tau_holdout"]))
        if r["tau_tuned"] is not None:
            assert cells[3] == f"{fmt(r['tau_tuned_ci'][0])}–{fmt(r['tau_tuned_ci'][1])}"
    assert any(r["tau_tuned"] is None for r in table["rows"]), "n = 4 aborts every grasp"
    assert set(table["null_values"]) >= {"rows[2].tau_tuned", "rows[2].tau_holdout"}
    info = json.loads((derived / "replay" / "information.json").read_text())
    (rows,) = page.sections["information"]["tables"]
    for cells, h, c in zip(
        rows[1:], info["curves"]["4"]["holdout"], info["curves"]["4"]["crossfit"], strict=True
    ):
        assert float(cells[0]) == pytest.approx(h["t"])
        assert cells[2:6] == [fmt(h["auc"]), fmt(c["auc"]), fmt(c["brier"]), fmt(c["ece"])]
    vision = json.loads((derived / "vision" / "report.json").read_text())
    (rows,) = page.sections["vision"]["tables"]
    assert rows[1][1] == fmt(100 * vision["accuracy_012"]["value"], ".2f")
    assert rows[1][2] == f"{vision['accuracy_012']['correct']}/{vision['accuracy_012']['n']}"
    assert rows[1][4] == fmt(100 * vision["paper_012"]["value"], ".2f")
    post = json.loads((derived / "postgrasp" / "postgrasp.json").read_text())
    (rows,) = page.sections["postgrasp"]["tables"]
    assert [(c[0], c[2]) for c in rows[1:]] == [
        (t, fmt(post["tasks"][t][rule]["ece"]))
        for t in post["tasks"]
        for rule in ("belief", "most_likely")
    ]
    # outcomes: the reader's counts; p(t): the recommended n = 2 with its cut-offs and aborts
    held = np.bincount(
        [read_grasp(p, images=False).n_markers for p in grasp_files(session)], minlength=6
    )
    (rows,) = page.sections["outcomes"]["tables"]
    assert [int(c[1]) for c in rows[1:6]] == list(held[:5])
    prob = pl.read_parquet(derived / "replay" / "probabilities.parquet").filter(pl.col("n") == 2)
    (rows,) = page.sections["fans"]["tables"]
    assert len(rows) == 3
    for cells, i in zip(rows[1:], (1, 2), strict=True):
        at = prob.filter(pl.col("abort_point") == i)
        assert cells[2] == fmt(at["cutoff"][0])
        stopped = at.filter(pl.col("aborted"))
        assert int(cells[5]) + int(cells[6]) == stopped.height


def test_missing_results_are_named_with_the_command_that_makes_them(tiny_session, tmp_path):
    out_file = tmp_path / "r.html"
    out = run_cli("report", str(tiny_session), "--out", str(out_file), "-q")
    assert out.returncode == 0, out.stderr
    page = Page(out_file.read_text())
    assert tuple(page.sections) == ("summary", "outcomes")
    text = out_file.read_text()
    for command in ("grasplog replay", "grasplog vision", "grasplog postgrasp run"):
        assert f"{command} {tiny_session}" in text
        assert command in out.stdout
    assert not (tiny_session / "derived").exists()  # --out: nothing written into the session


@pytest.mark.parametrize(
    "args,needle",
    [
        (["/nonexistent/session"], "session"),
        (["SESSION", "--out", "x.png"], "*.html"),
    ],
)
def test_report_errors_are_one_line(tiny_session, tmp_path, args, needle):
    args = [str(tiny_session) if a == "SESSION" else a for a in args]
    out = run_cli("report", *args)
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("grasplog: error:") and needle in lines[0]


def test_an_infinite_tau_is_marked_not_dropped():
    table = {
        "baseline_tau": 3.0,
        "rows": [
            {"n": 1, "tau_tuned": 3.0, "tau_holdout": 3.1, "tau_holdout_ci": [2.8, 3.4]},
            {"n": 8, "tau_tuned": 2.5, "tau_holdout": None, "tau_holdout_ci": [None, None]},
        ],
    }
    panel = tau_panel(table)
    assert [r[4] for r in panel.rows] == ["3.100", "∞"]
    (ax,) = panel.figure.axes
    labels = ax.get_legend_handles_labels()[1]
    assert any("τ = ∞" in lab for lab in labels)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["1", "8"]


def test_held_count_is_the_simulators_test_and_matches_every_recorded_outcome(tiny_session):
    palm = np.array([0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0])  # palm axes = world axes
    markers = np.array([[0.0, 0.0, 0.35], [0.5, 0.0, 0.35], [0.0, 0.0, 0.0]])
    assert held_count(markers, palm) == 1  # by the palm; too far aside; in the bin
    for gid, path in enumerate(grasp_files(tiny_session)):
        trace = read_held_trace(path, gid)
        assert trace.held[-1] == trace.outcome == read_grasp(path, images=False).n_markers
        assert 0.0 <= trace.settled_time <= trace.t[-1]
        after = trace.held[trace.t >= trace.settled_time]
        assert np.all(after == trace.outcome)


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


CHECK = """<script>
window.__errors = [];
window.addEventListener("error", e => window.__errors.push(String(e.message || e.target.src)), true);
const _error = console.error;
console.error = (...a) => { window.__errors.push(a.join(" ")); _error(...a); };
window.addEventListener("load", () => {
  const imgs = [...document.images];
  const pre = document.createElement("pre");
  pre.id = "check";
  pre.textContent = JSON.stringify({images: imgs.length,
                                    decoded: imgs.filter(i => i.complete && i.naturalWidth > 0).length,
                                    errors: window.__errors});
  document.body.appendChild(pre);
});
</script>"""


@pytest.mark.skipif(_chromium() is None, reason="no chromium on PATH (apt-get install chromium)")
def test_a_headless_browser_loads_the_report_without_errors(reported, tmp_path):
    _, html, page = reported
    probe = tmp_path / "probe.html"
    probe.write_text(html.read_text().replace("<head>", "<head>" + CHECK, 1))
    out = subprocess.run(
        [
            _chromium(),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-logging=stderr",
            "--dump-dom",
            probe.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    start = out.stdout.index('<pre id="check">') + len('<pre id="check">')
    result = json.loads(
        out.stdout[start : out.stdout.index("</pre>", start)].replace("&quot;", '"')
    )
    n_images = sum(len(s["images"]) for s in page.sections.values())
    assert result == {"images": n_images, "decoded": n_images, "errors": []}
    assert not [line for line in out.stderr.splitlines() if ":CONSOLE" in line]
