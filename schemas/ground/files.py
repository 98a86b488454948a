"""Atomic file writes, versioned pickles and checked reads of derived tables.

Every file grasplog writes goes through :func:`atomic_write`: the content is written to
a temporary name beside the target and moved into place only once complete
(``os.replace``), so a crash or a full disk never leaves a half-written file where a
complete one is expected, and a failed write leaves nothing behind.
"""

from __future__ import annotations

import io
import json
import os
import pickle
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from grasplog.schemas.ground.errors import DataError

if TYPE_CHECKING:
    import polars as pl


def temporary_name(path: Path) -> Path:
    """The hidden name beside ``path`` that :func:`atomic_write` writes first."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def atomic_write(path: Path, write: Callable[[Path], object], tmp: Path | None = None) -> Path:
    """Call ``write(tmp)`` and move ``tmp`` onto ``path`` once it returns; returns ``path``.

    ``tmp`` is :func:`temporary_name` of ``path`` unless given (it must be on the same
    filesystem).  The parent directories of ``path`` and ``tmp`` are created.  If
    ``write`` raises, the temporary file is removed and the exception goes on; ``path``
    is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path) if tmp is None else Path(tmp)
    tmp.parent.mkdir(parents=True, exist_ok=True)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def atomic_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def atomic_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def atomic_json(path: Path, obj, *, indent: int = 2, sort_keys: bool = True) -> Path:
    """Write ``obj`` as JSON (and a final newline) to ``path`` atomically."""
    return atomic_text(path, json.dumps(obj, indent=indent, sort_keys=sort_keys) + "\n")


def atomic_npz(path: Path, **arrays) -> Path:
    """``np.savez`` of ``arrays`` to ``path`` atomically (through an open file: ``np.savez``
    adds ``.npz`` to a name without it)."""
    import numpy as np

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)

    return atomic_write(path, write)


def read_npz(path: Path) -> dict | None:
    """The arrays of an ``.npz`` file written by :func:`atomic_npz`, or None when it is
    missing or damaged (for files that can be made again, such as caches)."""
    import zipfile

    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None


def versioned_pickle(payload: dict, version: int) -> bytes:
    """The bytes :func:`save_versioned_pickle` writes: ``payload`` with ``"format": version``."""
    return pickle.dumps({**payload, "format": version}, protocol=pickle.HIGHEST_PROTOCOL)


def save_versioned_pickle(path: Path, payload: dict, version: int) -> Path:
    """Pickle ``payload`` with ``"format": version`` to ``path`` atomically."""
    return atomic_bytes(path, versioned_pickle(payload, version))


#: the top-level packages grasplog installed before everything moved under ``grasplog.``
OLD_TOP_LEVEL = ("recorder", "replay", "analytics", "schemas")


def current_module(module: str) -> str:
    """The name today of a module named ``module`` in a file written before the namespace
    move (``analytics.postgrasp.grid``: ``grasplog.analytics.postgrasp.grid``)."""
    return f"grasplog.{module}" if module.split(".")[0] in OLD_TOP_LEVEL else module


class _Unpickler(pickle.Unpickler):
    """Finds classes that moved to another module since the file was written."""

    def __init__(self, file, moved: dict[tuple[str, str], str]):
        super().__init__(file)
        self.moved = moved

    def find_class(self, module, name):
        return super().find_class(current_module(self.moved.get((module, name), module)), name)


def load_versioned_pickle(
    path: Path,
    version: int,
    what: str,
    remedy: str,
    moved: dict[tuple[str, str], str] | None = None,
    data: bytes | None = None,
) -> dict:
    """The dict pickled at ``path`` by :func:`save_versioned_pickle` with ``version``.

    ``what`` names the file for the messages ("fitted replay models") and ``remedy`` says
    how to make a new one ("run 'grasplog replay SESSION'"). ``moved`` maps the
    ``(module, class)`` of a class that has moved since to its module now, so files
    written before the move still load; so do files that name grasplog's modules by
    their names before the namespace move (:func:`current_module`).  ``data``: the file's bytes, already read by the
    caller (``path`` then only names the file in the messages).

    Raises
    ------
    DataError
        The file is missing, unreadable, or of another format version.
    """
    path = Path(path)
    if data is None and not path.is_file():
        raise DataError(f"no {what} at {path}; {remedy}")
    try:
        with io.BytesIO(data) if data is not None else open(path, "rb") as f:
            payload = _Unpickler(f, moved or {}).load()
    except Exception as e:  # a damaged or foreign pickle is a data problem
        raise DataError(f"{path}: unreadable {what} ({type(e).__name__}); {remedy}") from e
    if not isinstance(payload, dict) or payload.get("format") != version:
        raise DataError(f"{path}: {what} of another format than {version}; {remedy}")
    return payload


def read_json(path: Path) -> dict:
    """The JSON object in ``path``.

    Raises
    ------
    FileNotFoundError
        There is no file at ``path``.
    DataError
        The file is not a JSON object (damaged, or being written by an old version).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(2, "not found", str(path))
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataError(f"{path}: unreadable ({type(e).__name__})") from e
    if not isinstance(doc, dict):
        raise DataError(f"{path}: unreadable (not a JSON object)")
    return doc


def read_parquet(path: Path) -> tuple[pl.DataFrame | None, str]:
    """A derived-results table, or None with the reason (being written, damaged)."""
    import polars as pl

    try:
        return pl.read_parquet(path), ""
    except (OSError, pl.exceptions.PolarsError) as e:
        return None, f"{Path(path).name} is unreadable ({type(e).__name__}: {e})"


def missing_columns(frame: pl.DataFrame, needed: Iterable[str]) -> list[str]:
    """The names in ``needed`` that are not columns of ``frame``."""
    return [c for c in needed if c not in frame.columns]


def of_session(frame: pl.DataFrame, session_id: str, grasp_ids: list[int]) -> pl.DataFrame:
    """The rows of ``grasp_ids`` (and of ``session_id`` where the table names sessions)."""
    import polars as pl

    if "session_id" in frame.columns:
        frame = frame.filter(pl.col("session_id") == session_id)
    return frame.filter(pl.col("grasp_id").is_in(grasp_ids))
