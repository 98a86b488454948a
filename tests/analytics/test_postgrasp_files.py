"""models.pkl of the post-grasp framework: versioned, and readable across the package split."""

from __future__ import annotations

import pickle

import pytest

from analytics.postgrasp.files import MODELS_FILE, MODELS_FORMAT, load_models
from analytics.postgrasp.grid import StateGrid
from schemas.ground.errors import DataError


def _write(path, payload, old_module: bool = False) -> None:
    data = pickle.dumps(payload, protocol=0)  # text opcodes: the module name is plain text
    if old_module:  # as written before analytics/postgrasp.py became a package
        data = data.replace(b"analytics.postgrasp.grid\n", b"analytics.postgrasp\n")
        assert b"canalytics.postgrasp\nStateGrid" in data
    path.write_bytes(data)


@pytest.mark.parametrize("old_module", [False, True])
def test_models_load_also_when_written_before_the_split(tmp_path, old_module):
    grid = StateGrid((0.0, 0.0), (1.0, 2.0), (2, 3))
    _write(tmp_path / MODELS_FILE, {"format": MODELS_FORMAT, "grid": grid}, old_module)
    loaded = load_models(tmp_path)
    assert type(loaded["grid"]) is StateGrid and loaded["grid"] == grid


def test_models_of_another_format_or_damaged_are_one_clear_error(tmp_path):
    _write(tmp_path / MODELS_FILE, {"format": MODELS_FORMAT + 1})
    with pytest.raises(DataError, match="another format"):
        load_models(tmp_path)
    (tmp_path / MODELS_FILE).write_bytes(b"\x80\x04not a pickle")
    with pytest.raises(DataError, match="unreadable post-grasp models"):
        load_models(tmp_path)
    with pytest.raises(DataError, match="no post-grasp models"):
        load_models(tmp_path / "absent")
