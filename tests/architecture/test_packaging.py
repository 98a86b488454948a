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
        folder = Path(ROOT, *setuptools["package-dir"][name.rsplit(".", 1)[0]].split("/"))
        assert list((folder / name.rsplit(".", 1)[1]).glob("*.xml")), name
    assert setuptools["package-dir"] == {package: folder for folder, package in FOLDERS.items()}
