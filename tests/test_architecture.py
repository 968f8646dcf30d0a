"""The house rules of the code (issue #14), read from the source with ``ast``: which package may import which, no
import cycle, no module too big to read, one MissionItem.

Imports are every ``import`` / ``from ... import`` in a module, inside functions too (a lazy import that dodges a
cycle is still a cycle), except under ``if TYPE_CHECKING:``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mavshared", "mission", "sitl")
MAX_LINES = 700
#: modules allowed over MAX_LINES for now (#14 split the last one, sitl/autopilot.py)
TOO_BIG_FOR_NOW: set[str] = set()


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
            out[name] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The module of ours an imported name lives in (``sitl.relay.x`` -> ``sitl.relay``), None if not ours."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    type_only = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for n in ast.walk(node)
    }
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in type_only:
            continue
        if isinstance(node, ast.Import):
            out.update(r for a in node.names if (r := _resolve(a.name)))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.update(r for a in node.names if (r := _resolve(f"{node.module}.{a.name}")))
    return out


IMPORTS = {name: _imports(path) - {name} for name, path in MODULES.items()}


def _under(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _offences(importer: str, forbidden: tuple[str, ...]) -> list[str]:
    return [
        f"{m} imports {t}"
        for m, targets in sorted(IMPORTS.items())
        if _under(m, importer)
        for t in sorted(targets)
        if any(_under(t, f) for f in forbidden)
    ]


def test_sitl_never_imports_mission():
    """The vehicle stands alone; ``mission`` may start it (mission/flight/sitl_process.py), never the other way."""
    assert _offences("sitl", ("mission",)) == []


def test_shared_package_imports_neither_side():
    assert _offences("mavshared", ("mission", "sitl")) == []


@pytest.mark.parametrize(
    "stage, above",
    [
        ("mission.planning", ("mission.flight", "mission.outputs", "mission.commands", "mission.cli")),
        ("mission.flight", ("mission.outputs", "mission.commands", "mission.cli")),
        ("mission.outputs", ("mission.commands", "mission.cli")),
        ("mission.commands", ("mission.cli",)),
    ],
)
def test_imports_point_down(stage, above):
    """CLI -> commands -> stages (planning -> flight -> outputs): nothing imports a layer above it."""
    assert _offences(stage, above) == []


def test_no_import_cycle():
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in IMPORTS[v]:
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

    for name in MODULES:
        if name not in index:
            visit(name)
    assert cycles == []


def test_no_module_over_700_lines():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in MODULES.values()}
    assert {p: n for p, n in sizes.items() if n > MAX_LINES and p not in TOO_BIG_FOR_NOW} == {}
    assert TOO_BIG_FOR_NOW <= set(sizes), "an allowed module is gone: take it off TOO_BIG_FOR_NOW"


def test_one_mission_item():
    where = [
        str(p.relative_to(ROOT))
        for p in MODULES.values()
        for node in ast.walk(ast.parse(p.read_text()))
        if isinstance(node, ast.ClassDef) and node.name == "MissionItem"
    ]
    assert len(where) == 1, where
