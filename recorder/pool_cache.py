"""A cache of settled bin pools shared by the sessions of one machine.

Settling the bins (:func:`grasplog.recorder.scene.settle_bin_pool`) costs seconds of
simulation per session, and its result depends only on what goes into it: the scene
parameters, the seed, the compiled model, the engine and the code that settles. Each
session keeps its own copy (``bin_pool.npz``, what ``--resume`` reads); this cache lets a
new session of the same scene and seed start from the pool another session already
settled, bit for bit the pool it would have settled itself.

The key is a SHA-256 of everything the pool is a function of: the scene dictionary, the
seed, the scene version, the model's MJCF as MuJoCo writes it back, the MuJoCo and numpy
versions, and the source of the modules that drop and settle the markers. A change to any of them is a new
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
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
from grasplog.recorder import exact, physics, scene
from grasplog.recorder.config import SCENE_VERSION, SceneParams
from grasplog.schemas.ground.files import atomic_npz, read_npz

CACHE_ENV = "GRASPLOG_CACHE_DIR"
POOLS = "bin_pools"


def cache_dir() -> Path | None:
    """The cache folder of this user, or None when ``GRASPLOG_CACHE_DIR`` is empty."""
    chosen = os.environ.get(CACHE_ENV)
    if chosen is not None:
        return Path(chosen).expanduser() if chosen.strip() else None
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "grasplog"


def pool_key(params: SceneParams, seed: int, version: int = SCENE_VERSION) -> str:
    """The hex SHA-256 of everything the settled pool of ``(params, seed)`` in scene
    ``version`` depends on."""
    digest = hashlib.sha256()
    head = {
        "scene": params.to_dict(),
        "seed": int(seed),
        "scene_version": int(version),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }
    digest.update(json.dumps(head, sort_keys=True).encode())
    digest.update(scene.build_spec(params, version).to_xml().encode())
    for module in (scene, exact, physics):
        digest.update(Path(module.__file__).read_bytes())
    return digest.hexdigest()


def settled_pool(
    params: SceneParams,
    seed: int,
    settle: Callable[..., np.ndarray],
    version: int = SCENE_VERSION,
) -> np.ndarray:
    """The pool of ``(params, seed)`` in scene ``version``: another session's if this
    machine has it, else ``settle(params, seed, version=version)``, kept for the next
    session (a cache that cannot be written is no error)."""
    folder = cache_dir()
    key = pool_key(params, seed, version)
    path = None if folder is None else folder / POOLS / f"{key}.npz"
    pool = None if path is None else (read_npz(path) or {}).get("pool")
    if pool is not None and pool.ndim == 2 and len(pool) == params.bin_pool:
        return pool
    pool = settle(params, seed, version=version)  # none yet, or a damaged entry: rewritten below
    if path is not None:
        try:
            atomic_npz(path, pool=pool)
        except OSError:
            pass  # a read-only or full cache folder: the next session settles again
    return pool
