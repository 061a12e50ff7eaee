"""The package's layers import one way, with no cycle, and no module grows past 600 lines.

Read from the source with ``ast`` (nothing is imported): every ``import`` and
``from ... import`` of a project module counts, those inside functions too;
only imports under ``if TYPE_CHECKING:`` (type hints) are left out. Third-party
imports are not checked here, except that the MADS solver imports nothing but
the standard library and numpy (it knows nothing of robots).
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest
from conftest import ROOT

PACKAGE = ROOT / "hdc_pin"

#: The layers, lowest first. A module may import modules of its own layer or of lower ones.
#: An entry names a module or a package (every module in it, unless a longer entry names it).
LAYERS = (
    ("version", "exceptions", "files", "options"),
    ("mads",),
    ("compose", "urdf_cache", "model", "momentum", "primitives", "collision"),
    ("rollout", "optimal"),
    ("timing", "timing.limits"),
    ("robot", "task", "scenario"),
    ("planfile", "planfile.format", "planfile.read"),
    ("goal_measures",),
    ("verify", "timing.retime", "timing.interpolation"),
    ("planfile.document", "planfile.retimed", "timing.export"),
    ("problem",),
    ("planfile.write",),
    ("search",),
    ("planner", "plan_result"),
    ("present",),
    ("reachability",),
    ("bench",),
    ("cli",),
)
#: Largest module [lines].
MAX_LINES = 600


def _modules() -> dict[str, Path]:
    """Every module of the package by dotted name relative to ``hdc_pin`` (a package by its own name)."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _layer(module: str) -> int | None:
    """The layer of a module: its longest entry in :data:`LAYERS` (None for the package's ``__init__``)."""
    best, rank = -1, None
    for k, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > best:
                best, rank = len(name), k
    return rank


#: The compiled extension modules setup.py builds (built or not, they are not Python code of ours).
EXTENSIONS = set(re.findall(r'Extension\(\s*"([\w.]+)"', (ROOT / "setup.py").read_text()))


def _is_extension(package: str, name: str) -> bool:
    """``from package import name`` names a compiled extension module of setup.py."""
    return f"{package}.{name}" in EXTENSIONS


def _type_checking_nodes(tree: ast.Module) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:``."""
    skipped = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return skipped


def _imports(module: str) -> list[tuple[str, int]]:
    """``(project module imported, line)`` of every import in ``module`` (relative imports resolved)."""
    path = MODULES[module]
    tree = ast.parse(path.read_text())
    skipped = _type_checking_nodes(tree)
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found = []
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1] if node.level > 1 else package
                base = ["hdc_pin", *base]
            else:
                base = []
            stem = ".".join(base + ([node.module] if node.module else []))
            # "from pkg import name": a submodule when there is one, else the module itself
            targets = [
                f"{stem}.{a.name}" if f"{stem}.{a.name}".removeprefix("hdc_pin.") in MODULES else stem
                for a in node.names
                if not _is_extension(stem, a.name)
            ]
        else:
            continue
        for target in targets:
            if target == "hdc_pin" or target.startswith("hdc_pin."):
                name = target.removeprefix("hdc_pin").removeprefix(".")
                while name and name not in MODULES:  # "hdc_pin.rollout.Segment" -> "rollout"
                    name = name.rpartition(".")[0]
                found.append((name, node.lineno))
    return found


def test_every_module_has_a_layer():
    missing = [m for m in MODULES if m and _layer(m) is None]
    assert not missing, f"modules without a layer in LAYERS: {missing}"


def test_every_folder_is_a_package():
    """A folder without ``__init__.py`` would be a namespace package, left out of a wheel."""
    folders = {p.parent for p in PACKAGE.rglob("*.py")}
    assert all((folder / "__init__.py").is_file() for folder in folders), sorted(str(f) for f in folders if not (f / "__init__.py").is_file())


def test_no_import_from_a_higher_layer():
    wrong = []
    for module in MODULES:
        if not module:  # hdc_pin/__init__.py re-exports (lazily, by name): it sits above everything
            continue
        for target, line in _imports(module):
            if target == "" or _layer(target) > _layer(module):
                wrong.append(f"{MODULES[module].name}:{line} ({module}, layer {_layer(module)}) imports "
                             f"{target or 'hdc_pin'} (layer {_layer(target) if target else 'top'})")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle():
    graph = {m: sorted({t for t, _ in _imports(m) if t != m}) for m in MODULES}
    state: dict[str, int] = {}  # 1 on the stack, 2 done

    def visit(module: str, stack: list[str]) -> list[str] | None:
        state[module] = 1
        for target in graph[module]:
            if state.get(target) == 1:
                return stack[stack.index(target):] + [module, target] if target in stack else [module, target]
            if state.get(target) is None:
                cycle = visit(target, stack + [module])
                if cycle:
                    return cycle
        state[module] = 2
        return None

    for module in MODULES:
        if state.get(module) is None:
            cycle = visit(module, [])
            assert cycle is None, f"import cycle: {' -> '.join(cycle)}"


def test_the_solver_imports_no_robot_code():
    """MADS sees plain functions: the standard library and numpy only."""
    allowed = {"numpy", "__future__", "math", "time", "collections", "dataclasses", "typing"}
    for module in (m for m in MODULES if m == "mads" or m.startswith("mads.")):
        tree = ast.parse(MODULES[module].read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module]
            else:
                continue
            assert all(n.split(".")[0] in allowed for n in names), (module, names)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_is_too_long(module):
    lines = len(MODULES[module].read_text().splitlines())
    assert lines <= MAX_LINES, f"{MODULES[module].relative_to(ROOT)} has {lines} lines (at most {MAX_LINES})"


def test_the_checker_sees_a_cycle_and_an_upward_import(tmp_path, monkeypatch):
    """The checks can fail: a cycle through a function-level import and an import from above are found."""
    assert EXTENSIONS == {"hdc_pin.rollout._compiled_rk4"}
    fake = {"model": tmp_path / "model.py", "planner": tmp_path / "planner.py"}
    fake["model"].write_text("def f():\n    from .planner import plan\n")
    fake["planner"].write_text("from .model import FloatingArm\n")
    monkeypatch.setattr(sys.modules[__name__], "MODULES", fake)
    assert ("planner", 2) in _imports("model") and _layer("planner") > _layer("model")
    with pytest.raises(AssertionError, match="import cycle: .*model.*planner|import cycle: .*planner.*model"):
        test_no_import_cycle()
    with pytest.raises(AssertionError, match="imports planner"):
        test_no_import_from_a_higher_layer()
