"""pyproject.toml's package list is the tree: every folder of Python code installs, under
``grasplog.``, and nothing else does (a new sub-package that is not listed would be left
out of the wheel; the wheel test then fails at its import)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from helpers import FOLDERS, REPO, module_name

ROOT = REPO


def test_every_package_of_the_tree_is_listed_and_nothing_else():
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    data = {name for name in listed if name.endswith(".assets")}  # folders of data files
    in_tree = {
        module_name(init) for folder in FOLDERS for init in (ROOT / folder).rglob("__init__.py")
    }
    assert listed - data == in_tree
    for name in data:
        top = max((p for p in setuptools["package-dir"] if name.startswith(p + ".")), key=len)
        rest = name[len(top) + 1 :].split(".")
        folder = Path(ROOT, *setuptools["package-dir"][top].split("/"), *rest)
        assert list(folder.glob("*.xml")), name
    assert setuptools["package-dir"] == {package: folder for folder, package in FOLDERS.items()}
