"""The environment is the lock (uv.lock, installed by scripts/setup.sh).

Every installed package that the lock names has a version the lock gives it, and the
engine is the one ``[tool.uv] constraint-dependencies`` pins: a package upgraded by hand
(``pip install -U mujoco``) fails here, before it changes any grasp.
"""

from __future__ import annotations

import re
import sysconfig
import tomllib
from collections import defaultdict
from importlib.metadata import distributions, version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _locked() -> dict[str, set[str]]:
    lock = tomllib.loads((ROOT / "uv.lock").read_text())
    out: dict[str, set[str]] = defaultdict(set)
    for package in lock["package"]:
        out[_canonical(package["name"])].add(package["version"])
    return out


def _installed():
    """The distributions installed in the environment's own site-packages.

    Not ``distributions()`` over ``sys.path``: importing setuptools appends its
    ``_vendor`` folder to ``sys.path``, and the copies of packaging and platformdirs it
    vendors there are part of setuptools, not packages the lock installs.
    """
    site = sorted({sysconfig.get_paths()[key] for key in ("purelib", "platlib")})
    return list(distributions(path=site))


def test_every_installed_package_the_lock_names_has_the_locked_version():
    locked = _locked()
    assert {"mujoco", "mujoco-core", "numpy", "rerun-sdk", "ray", "pytest"} <= set(locked)
    import setuptools  # noqa: F401  (puts its _vendor folder on sys.path, as other tests may)

    installed = _installed()
    assert {"mujoco", "numpy", "pytest"} <= {_canonical(d.metadata["Name"]) for d in installed}
    wrong = sorted(
        f"{dist.metadata['Name']} {dist.version} (lock: {', '.join(sorted(locked[name]))})"
        for dist in installed
        if (name := _canonical(dist.metadata["Name"])) in locked
        and dist.version not in locked[name]
    )
    assert not wrong, "installed outside the lock (run scripts/setup.sh): " + "; ".join(wrong)


def test_the_engine_is_the_one_the_lock_pins():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    pins = dict(
        c.split("==") for c in pyproject["tool"]["uv"]["constraint-dependencies"] if "==" in c
    )
    engine = pins["mujoco"]
    assert _locked()["mujoco"] == {engine}
    for name in ("mujoco", "mujoco-core"):
        assert version(name) == engine, f"{name} {version(name)} installed, the lock pins {engine}"
