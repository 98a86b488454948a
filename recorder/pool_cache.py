"""A cache of settled bin pools shared by the sessions of one machine.

Settling the bins (:func:`grasplog.recorder.scene.settle_bin_pool`) costs seconds of
simulation per session, and its result depends only on what goes into it: the scene
parameters, the seed, the compiled model, the engine and the code that settles. Each
session keeps its own copy (``bin_pool.npz``, what ``--resume`` reads); this cache lets a
new session of the same scene and seed start from the pool another session already
settled, bit for bit the pool it would have settled itself.

The key is a SHA-256 of everything the pool is a function of: the scene dictionary, the
seed, the model's MJCF as MuJoCo writes it back, the MuJoCo and numpy versions, and the
source of the modules that drop and settle the markers. A change to any of them is a new
key, never a stale pool.

Where: ``$GRASPLOG_CACHE_DIR/bin_pools``, by default ``$XDG_CACHE_HOME/grasplog`` (else
``~/.cache/grasplog``); ``GRASPLOG_CACHE_DIR=`` (empty) turns the cache off. The cache is
only an optimisation: a folder that cannot be written, or a damaged entry, means the pool
is settled again, never an error.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path

import mujoco
import numpy as np
from grasplog.recorder import exact, scene
from grasplog.recorder.config import SceneParams
from grasplog.schemas.ground.files import atomic_write

CACHE_ENV = "GRASPLOG_CACHE_DIR"
POOLS = "bin_pools"


def cache_dir() -> Path | None:
    """The cache folder of this user, or None when ``GRASPLOG_CACHE_DIR`` is empty."""
    chosen = os.environ.get(CACHE_ENV)
    if chosen is not None:
        return Path(chosen).expanduser() if chosen.strip() else None
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "grasplog"


def pool_key(params: SceneParams, seed: int) -> str:
    """The hex SHA-256 of everything the settled pool of ``(params, seed)`` depends on."""
    digest = hashlib.sha256()
    head = {
        "scene": params.to_dict(),
        "seed": int(seed),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }
    digest.update(json.dumps(head, sort_keys=True).encode())
    digest.update(scene.build_spec(params).to_xml().encode())
    for module in (scene, exact):
        digest.update(Path(module.__file__).read_bytes())
    return digest.hexdigest()


def cached_pool(params: SceneParams, seed: int) -> np.ndarray | None:
    """The pool another session settled for ``(params, seed)``, or None."""
    path = _entry(params, seed)
    if path is None or not path.exists():
        return None
    try:
        with np.load(path) as z:
            pool = z["pool"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None  # damaged: settled again, and the entry rewritten
    return pool if pool.ndim == 2 and len(pool) == params.bin_pool else None


def store_pool(params: SceneParams, seed: int, pool: np.ndarray) -> None:
    """Keep ``pool`` for the next session of ``(params, seed)``; a failure is ignored."""
    path = _entry(params, seed)
    if path is None:
        return
    try:
        atomic_write(path, lambda tmp: _save(tmp, pool))
    except OSError:
        pass  # a read-only or full cache folder: the next session settles again


def _entry(params: SceneParams, seed: int) -> Path | None:
    folder = cache_dir()
    return None if folder is None else folder / POOLS / f"{pool_key(params, seed)}.npz"


def _save(tmp: Path, pool: np.ndarray) -> None:
    with open(tmp, "wb") as f:  # np.savez adds ".npz" to a name without it
        np.savez(f, pool=pool)
