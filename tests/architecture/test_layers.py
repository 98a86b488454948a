"""The layers of grasplog import only downward (docs/architecture.md).

Every ``import`` in the packages, at module level or inside a function, is checked
against the layer table below: a module may import its own layer or one beneath it,
never one above.  A new module joins the layer of the package it is put in.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import FOLDERS, module_name

ROOT = Path(__file__).resolve().parents[2]

#: bottom to top; a module belongs to the layer of the longest prefix that names it
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("ground", ("grasplog.schemas.ground",)),
    ("format", ("grasplog.schemas",)),
    ("simulator", ("grasplog.recorder",)),
    ("paper A", ("grasplog.replay",)),
    (
        "statistics",
        ("grasplog.analytics", "grasplog.analytics.stats", "grasplog.analytics.realism"),
    ),
    ("vision", ("grasplog.analytics.vision",)),
    ("post-grasp", ("grasplog.analytics.postgrasp",)),
    ("view", ("grasplog.analytics.view",)),
    ("interop", ("grasplog.analytics.interop",)),
    ("study", ("grasplog.analytics.study",)),
    (
        "tools",
        ("grasplog.analytics.report", "grasplog.analytics.info", "grasplog.analytics.export"),
    ),
    ("api", ("grasplog.api",)),
    ("cli", ("grasplog",)),
]


def layer_of(module: str) -> int | None:
    best, level = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, level = len(p), i
    return level


def module_path(module: str) -> Path | None:
    """The file or package folder of an installed module name, if it is grasplog's."""
    for folder, package in sorted(FOLDERS.items(), key=lambda kv: -len(kv[1])):
        if module == package or module.startswith(package + "."):
            rest = module[len(package) :].lstrip(".")
            return ROOT / folder / Path(*rest.split(".")) if rest else ROOT / folder
    return None


def imported_modules(path: Path, text: str | None = None, probes=()):
    """``(line, module)`` of every grasplog import in a file, or in ``text`` (``from a
    import b`` gives ``a.b`` when that is a module, one of ``probes`` included, else ``a``)."""
    tree = ast.parse(path.read_text() if text is None else text)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                where = module_path(sub)
                is_module = sub in probes or (
                    where is not None
                    and (where.with_suffix(".py").exists() or (where / "__init__.py").exists())
                )
                yield node.lineno, sub if is_module else node.module


def source_files() -> list[Path]:
    return sorted(
        p for pkg in FOLDERS for p in (ROOT / pkg).rglob("*.py") if not p.name.endswith("_pb2.py")
    )


def _modules(probes: dict[str, str]):
    """``(name, path, text)`` of every source module, and of the ``probes`` (module name ->
    source text: modules that exist only for a test, never written into the tree, where a
    test running beside it on another worker would see them)."""
    for path in source_files():
        yield module_name(path), path, None
    for name, text in probes.items():
        yield name, Path(f"<probe {name}>"), text


def upward_imports(probes: dict[str, str] | None = None) -> list[str]:
    found = []
    probes = probes or {}
    for name, path, text in _modules(probes):
        mine = layer_of(name)
        assert mine is not None, f"{path} belongs to no layer: add its package to LAYERS"
        for line, target in imported_modules(path, text, probes):
            theirs = layer_of(target)
            if theirs is not None and theirs > mine:
                where = path.relative_to(ROOT) if text is None else path
                found.append(
                    f"{where}:{line} ({LAYERS[mine][0]}) imports {target} ({LAYERS[theirs][0]})"
                )
    return found


def test_every_import_runs_down_a_layer():
    assert upward_imports() == []


def test_the_check_sees_an_upward_import():
    """The walk is not vacuous: a ground module importing the CLI is reported."""
    probe = {"grasplog.schemas.ground._layer_probe": "from grasplog import cli\n"}
    assert any("_layer_probe" in f for f in upward_imports(probe))
    assert not any("_layer_probe" in f for f in upward_imports())


#: runs ``--help`` of the group and of every command registered in it, groups included
HELPS = """
import click

from grasplog.cli import cli, main


def helps(group, path=()):
    yield [*path, "--help"]
    for name, command in group.commands.items():
        if isinstance(command, click.Group):
            yield from helps(command, (*path, name))
        else:
            yield [*path, name, "--help"]


for argv in helps(cli):
    try:
        main(argv)
    except SystemExit:
        pass
"""


@pytest.mark.parametrize("heavy", ["sklearn", "mujoco", "rerun", "polars", "cv2", "numpy"])
def test_help_imports_no_heavy_library(heavy):
    """``grasplog --help`` (and every command's --help) stays light."""
    code = f"import sys\n{HELPS}\nprint({heavy!r} in sys.modules)\n"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert out.stdout.strip().splitlines()[-1] == "False", out.stdout + out.stderr


@pytest.mark.parametrize(
    "module",
    ["grasplog.recorder.config", "grasplog.replay.config", "grasplog.analytics.postgrasp.config"],
)
def test_config_modules_are_light(module):
    """The config dataclasses whose defaults ``--help`` shows import no numpy (nor worse)."""
    heavy = ("numpy", "mujoco", "polars", "sklearn", "rerun", "cv2")
    code = f"import sys, {module}\nprint([m for m in {heavy!r} if m in sys.modules])\n"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


#: the most lines a module may hold: past it, a module holds more than one job
MAX_MODULE_LINES = 800


def import_cycles(probes: dict[str, str] | None = None) -> list[list[str]]:
    """The import cycles among grasplog's modules (every import, at module level, inside a
    function or under ``TYPE_CHECKING``), and the ``probes`` (see :func:`_modules`):
    Tarjan's strongly connected components."""
    graph: dict[str, set[str]] = {}
    probes = probes or {}
    for here, path, text in _modules(probes):
        graph.setdefault(here, set()).update(
            t
            for _, t in imported_modules(path, text, probes)
            if t.startswith("grasplog") and t != here
        )
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v] & graph.keys()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_no_module_imports_itself_round_a_cycle():
    assert import_cycles() == []


def test_the_check_sees_a_cycle():
    """Two probe modules that import each other are one cycle."""
    probes = {
        "grasplog.schemas.ground._cycle_a": "from grasplog.schemas.ground import _cycle_b\n",
        "grasplog.schemas.ground._cycle_b": (
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
            "    from grasplog.schemas.ground import _cycle_a\n"
        ),
    }
    cycle = ["grasplog.schemas.ground._cycle_a", "grasplog.schemas.ground._cycle_b"]
    assert cycle in import_cycles(probes)
    assert cycle not in import_cycles()


def test_no_module_is_over_800_lines():
    long = {
        str(p.relative_to(ROOT)): n
        for p in source_files()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert long == {}, f"split these by job: {long}"
