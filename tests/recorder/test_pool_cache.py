"""The machine's cache of settled bin pools (:mod:`grasplog.recorder.pool_cache`): a new
session of the same scene and seed starts from the pool another settled, bit for bit, and
the cache never decides anything: a miss, a damaged entry or no cache at all settles."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from grasplog.recorder import pool_cache, session
from grasplog.recorder.config import SCENE_VERSION
from grasplog.recorder.session import bin_pool_for
from grasplog.schemas.ground.files import read_npz
from helpers import QUICK_SCENE

SEED = 3
ONE_BIN = replace(QUICK_SCENE, bin_pool=1)


def _session(seed: int = SEED, params=ONE_BIN, version: int = SCENE_VERSION) -> dict:
    return {"seed": seed, "scene": params.to_dict(), "scene_version": version}


@pytest.fixture
def settles(monkeypatch):
    """The (bin_pool, seed) of every pool settled while the test runs."""
    calls = []
    real = session.settle_bin_pool

    def counted(params, seed, *a, **k):
        calls.append((params.bin_pool, seed))
        return real(params, seed, *a, **k)

    monkeypatch.setattr(session, "settle_bin_pool", counted)
    return calls


def test_a_second_session_reads_the_pool_the_first_settled(tmp_path, monkeypatch, settles):
    monkeypatch.setenv(pool_cache.CACHE_ENV, str(tmp_path / "cache"))
    first = bin_pool_for(tmp_path / "a", _session())
    second = bin_pool_for(tmp_path / "b", _session())
    assert settles == [(1, SEED)]
    np.testing.assert_array_equal(first, second)
    with np.load(tmp_path / "b" / "bin_pool.npz") as z:  # the session keeps its own copy
        np.testing.assert_array_equal(z["pool"], first)
    # another seed, another scene: other keys, settled again
    bin_pool_for(tmp_path / "c", _session(seed=SEED + 1))
    bin_pool_for(tmp_path / "d", _session(params=replace(ONE_BIN, settle_time=0.5)))
    assert settles == [(1, SEED), (1, SEED + 1), (1, SEED)]
    assert len(list((tmp_path / "cache" / pool_cache.POOLS).glob("*.npz"))) == 3


def test_a_damaged_entry_is_settled_again_and_replaced(tmp_path, monkeypatch, settles):
    monkeypatch.setenv(pool_cache.CACHE_ENV, str(tmp_path / "cache"))
    good = bin_pool_for(tmp_path / "a", _session())
    (entry,) = (tmp_path / "cache" / pool_cache.POOLS).glob("*.npz")
    entry.write_bytes(entry.read_bytes()[:100])  # truncated
    again = bin_pool_for(tmp_path / "b", _session())
    assert len(settles) == 2
    np.testing.assert_array_equal(again, good)  # settling is deterministic in the seed
    assert read_npz(entry) is not None  # rewritten whole


def test_an_empty_cache_variable_turns_the_cache_off(tmp_path, monkeypatch, settles):
    monkeypatch.setenv(pool_cache.CACHE_ENV, "")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert pool_cache.cache_dir() is None
    bin_pool_for(tmp_path / "a", _session())
    bin_pool_for(tmp_path / "b", _session())
    assert len(settles) == 2 and not (tmp_path / "home").exists()


def test_an_unwritable_cache_folder_is_no_error(tmp_path, monkeypatch, settles):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(pool_cache.CACHE_ENV, str(blocker))
    pool = bin_pool_for(tmp_path / "a", _session())
    assert pool.shape[0] == 1 and settles == [(1, SEED)]


def test_the_key_follows_the_engine_and_the_model(monkeypatch):
    key = pool_cache.pool_key(ONE_BIN, SEED)
    assert key == pool_cache.pool_key(ONE_BIN, SEED)
    assert key != pool_cache.pool_key(replace(ONE_BIN, n_markers=ONE_BIN.n_markers + 1), SEED)
    assert key != pool_cache.pool_key(ONE_BIN, SEED, version=4)  # another simulation
    monkeypatch.setattr(pool_cache.mujoco, "__version__", "0.0.0")
    assert key != pool_cache.pool_key(ONE_BIN, SEED)


def test_the_default_folder_is_the_users_cache(monkeypatch, tmp_path):
    monkeypatch.delenv(pool_cache.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert pool_cache.cache_dir() == tmp_path / "xdg" / "grasplog"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert pool_cache.cache_dir() == tmp_path / ".cache" / "grasplog"


def test_a_damaged_session_copy_is_settled_again(tmp_path, monkeypatch, settles):
    monkeypatch.setenv(pool_cache.CACHE_ENV, "")
    good = bin_pool_for(tmp_path / "a", _session())
    own = tmp_path / "a" / "bin_pool.npz"
    own.write_bytes(own.read_bytes()[:100])
    np.testing.assert_array_equal(bin_pool_for(tmp_path / "a", _session()), good)
    assert len(settles) == 2
