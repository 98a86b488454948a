"""``grasplog info --json``: the summary as JSON, with the sizes on disk."""

from __future__ import annotations

import json

from grasplog.schemas.recording.layout import grasp_files
from grasplog.schemas.recording.reader import read_grasp
from helpers import run_cli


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


def test_info_auc_of_too_few_grasps_is_one_line_and_no_half_json(tiny_session):
    for extra in ((), ("--json",)):
        out = run_cli("info", str(tiny_session), "--auc", *extra)
        assert out.returncode == 1 and "Traceback" not in out.stderr
        assert out.stderr.strip().splitlines() == [
            "grasplog: error: AUC needs at least 5 successes and 5 failures"
        ]
        if extra:  # JSON is printed whole or not at all
            assert out.stdout == ""
        else:  # the summary itself still came first
            assert "grasps    6 complete of 6 planned" in out.stdout


def test_signature_auc_sees_what_separates_successes():
    import numpy as np
    from grasplog.analytics.info import AUC_FEATURES, signature_auc

    class Data:  # the two fields signature_auc reads of a SessionData
        rng = np.random.default_rng(0)
        success = np.arange(60) % 2 == 0
        signature = rng.normal(0, 0.1, (60, 40, 5))
        signature[success, 20:, 0] += 1.0  # told apart only from half-way through T

    auc = signature_auc(Data())
    assert set(auc) == set(AUC_FEATURES)
    for by_fraction in auc.values():
        assert list(by_fraction) == ["0.25", "0.5", "0.75", "1.0"]
        assert by_fraction["0.25"] < 0.8 and by_fraction["1.0"] > 0.95
