"""models.pkl of the post-grasp framework: versioned, and readable across the package split."""

from __future__ import annotations

import pickle

import pytest
from grasplog.analytics.postgrasp.files import MODELS_FILE, MODELS_FORMAT, load_models
from grasplog.analytics.postgrasp.grid import StateGrid
from grasplog.schemas.ground.errors import DataError

#: how models.pkl named the grid's module: today, before the namespace move (top-level
#: ``analytics``), and before analytics/postgrasp.py became a package
ERAS = {
    "today": b"grasplog.analytics.postgrasp.grid\n",
    "top-level": b"analytics.postgrasp.grid\n",
    "one module": b"analytics.postgrasp\n",
}


def _write(path, payload, era: str = "today") -> None:
    data = pickle.dumps(payload, protocol=0)  # text opcodes: the module name is plain text
    if era != "today":
        assert ERAS["today"] in data
        data = data.replace(ERAS["today"], ERAS[era])
    path.write_bytes(data)


@pytest.mark.parametrize("era", list(ERAS))
def test_models_load_also_when_written_under_older_module_names(tmp_path, era):
    grid = StateGrid((0.0, 0.0), (1.0, 2.0), (2, 3))
    _write(tmp_path / MODELS_FILE, {"format": MODELS_FORMAT, "grid": grid}, era)
    if era != "today":
        assert b"grasplog" not in (tmp_path / MODELS_FILE).read_bytes()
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
