"""``grasplog info --json``: the summary as JSON, with the sizes on disk."""

from __future__ import annotations

import json

from helpers import run_cli

from schemas.recording.layout import grasp_files
from schemas.recording.reader import read_grasp


def test_info_json_matches_the_files(tiny_session):
    out = run_cli("info", str(tiny_session), "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    files = grasp_files(tiny_session)
    held = [read_grasp(p, images=False).n_markers for p in files]
    assert doc["complete"] == len(files) and doc["planned"] == 6
    assert doc["histogram"] == {
        "0": held.count(0),
        "1": held.count(1),
        "2": held.count(2),
        "3+": sum(h >= 3 for h in held),
    }
    assert doc["success_rate"] == held.count(1) / len(held)
    assert doc["size_bytes"] == sum(p.stat().st_size for p in files)
    assert {t["topic"] for t in doc["topics"]} >= {"/hand/encoders", "/grasp/outcome"}
    text = run_cli("info", str(tiny_session)).stdout
    assert f"{doc['size_bytes'] / 1e6:.1f} MB of grasp files" in text
