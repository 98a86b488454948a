"""The scripts in examples/ run as a user runs them, on a small recorded session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from helpers import CLI_SEED

ROOT = Path(__file__).resolve().parents[2]


def _example(name: str, *args: str) -> str:
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / name), *args],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


def _drawn(png: Path) -> None:
    import matplotlib.image as mpimg

    pixels = mpimg.imread(png)
    assert pixels.ndim == 3 and pixels.shape[0] > 100 and pixels.std() > 0.05, png


@pytest.fixture(scope="module")
def example_session(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("examples") / "s"
    # 48 grasps of CLI_SEED hold the 10 successes outside the held-out quarter that
    # 5-fold cross-fitting needs (scene version 5; 32 held only 7)
    text = _example("record_and_outcomes.py", str(out), "--grasps", "48", "--seed", CLI_SEED)
    assert "48 grasps recorded now" in text and "success rate f = " in text
    _drawn(out / "signatures.png")
    return out


def test_record_and_outcomes_resumes_what_is_there(example_session):
    text = _example("record_and_outcomes.py", str(example_session), "--grasps", "48")
    assert "0 grasps recorded now, 48 already there" in text


def test_replay_then_the_policy_on_a_session(example_session):
    text = _example("replay_and_plot.py", str(example_session), "--abort-points", "1,4")
    assert "never aborting, held-out: tau/T = " in text and "n =   4" in text
    assert "192 probabilities of 48 grasps" in text  # n = 4 abort points of every grasp
    _drawn(example_session / "p_of_t.png")
    text = _example("policy_on_another_session.py", str(example_session), str(example_session))
    assert "never aborting: tau/T = " in text and "n =   4" in text
