"""The house rules of docs/architecture.md, read from the source with ``ast``: which package may import which, no
import cycle, no module or folder too big to read, the harness out of the product, one copy of each shared helper.

Imports are every ``import`` / ``from ... import`` in a module, inside functions too (a lazy import that dodges a
cycle is still a cycle), except under ``if TYPE_CHECKING:``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PRODUCT = ("mavshared", "mission", "sitl")
PACKAGES = (*PRODUCT, "harness")
MAX_LINES = 400
MAX_MODULES_PER_FOLDER = 15
#: modules over MAX_LINES that are being split where they are owned; each must still exist and still be too big
TOO_BIG_FOR_NOW: set[str] = set()
#: the one module that may import pymavlink directly: it sets MAVLINK20 before the import
PYMAVLINK_GATE = "mavshared.mavlink"
#: work-log talk and dates, never in the product's code or help text (docs/architecture.md "No history")
HISTORY = re.compile(r"session [0-9]|this session|20[0-9]{2}-[0-9]{2}-[0-9]{2}", re.IGNORECASE)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
            out[name] = path
    return out


MODULES = _modules()
TREES = {name: ast.parse(path.read_text(), str(path)) for name, path in MODULES.items()}


def _resolve(name: str) -> str | None:
    """The module of ours an imported name lives in (``sitl.link.relay.x`` -> ``sitl.link.relay``), None if not ours."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _type_only(tree: ast.AST) -> set[int]:
    return {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for n in ast.walk(node)
    }


def _imported_names(tree: ast.AST) -> list[str]:
    """Every dotted name a module imports (``from a.b import c`` gives ``a.b.c``), type-only imports left out."""
    skip = _type_only(tree)
    out: list[str] = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out += [f"{node.module}.{a.name}" for a in node.names]
    return out


IMPORTS = {name: {r for n in _imported_names(tree) if (r := _resolve(n))} - {name} for name, tree in TREES.items()}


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
    """The vehicle stands alone; ``mission`` may start it as a process (mission/flight/session/sitl_process.py)."""
    assert _offences("sitl", ("mission",)) == []


def test_shared_package_imports_neither_side():
    assert _offences("mavshared", ("mission", "sitl")) == []


@pytest.mark.parametrize("package", PRODUCT)
def test_the_product_never_imports_the_harness(package):
    assert _offences(package, ("harness",)) == []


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


def test_no_module_over_400_lines():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in MODULES.values()}
    assert {p: n for p, n in sizes.items() if n > MAX_LINES and p not in TOO_BIG_FOR_NOW} == {}
    assert {p for p in TOO_BIG_FOR_NOW if sizes.get(p, 0) <= MAX_LINES} == set(), "split: take it off TOO_BIG_FOR_NOW"


def test_no_folder_over_15_modules():
    folders: dict[str, int] = {}
    for path in MODULES.values():
        if path.name != "__init__.py":
            key = str(path.parent.relative_to(ROOT))
            folders[key] = folders.get(key, 0) + 1
    assert {f: n for f, n in folders.items() if n > MAX_MODULES_PER_FOLDER} == {}


def _definitions(names: set[str]) -> dict[str, list[str]]:
    """Where each of ``names`` is defined (a function, class or module-level assignment), over the whole product."""
    where: dict[str, list[str]] = {n: [] for n in names}
    for module, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.ClassDef) and node.name in names:
                where[node.name].append(module)
            elif isinstance(node, ast.Assign):
                for target in node.targets:
                    if isinstance(target, ast.Name) and target.id in names:
                        where[target.id].append(module)
    return where


def test_one_mission_item():
    assert _definitions({"MissionItem"}) == {"MissionItem": ["mavshared.mission_item"]}


@pytest.mark.parametrize(
    "name", ["wrap_pi", "LocalTangentPlane", "enu_to_ned", "ned_to_enu", "enu_to_geodetic", "geodetic_to_enu"]
)
def test_one_copy_of_each_frame_helper(name):
    assert _definitions({name}) == {name: ["mavshared.frames"]}


def test_no_second_angle_wrap_under_another_name():
    wraps = [
        f"{module}.{node.name}"
        for module, tree in TREES.items()
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef) and re.fullmatch(r"_*wrap_?(pi|180|2pi|angle)", node.name, re.IGNORECASE)
    ]
    assert wraps == ["mavshared.frames.wrap_pi"]


def test_mav_result_values_come_from_pymavlink():
    """No MAV_RESULT number is written out by hand: pymavlink's dialect has them all."""
    by_hand = [
        f"{module}: {ast.unparse(node)}"
        for module, tree in TREES.items()
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign)
        and isinstance(node.value, ast.Constant)
        and any(isinstance(t, ast.Name) and t.id.startswith("MAV_RESULT_") for t in node.targets)
    ]
    assert by_hand == []


def test_pymavlink_is_imported_through_the_one_gate():
    """``mavshared/mavlink.py`` sets MAVLINK20 before pymavlink reads it; nothing else imports pymavlink's mavutil or
    dialects, or sets MAVLINK20, so no import order can fall back to MAVLink 1."""
    direct = [
        f"{module} imports {name}"
        for module, tree in TREES.items()
        if module != PYMAVLINK_GATE
        for name in _imported_names(tree)
        if _under(name, "pymavlink.mavutil") or _under(name, "pymavlink.dialects")
    ]
    assert direct == []
    setters = [m for m, p in MODULES.items() if m != PYMAVLINK_GATE and "MAVLINK20" in p.read_text()]
    assert setters == []


def test_no_history_in_the_product():
    """Comments, docstrings and help text state today's facts: no work periods, no dates."""
    hits = [
        f"{path.relative_to(ROOT)}:{i}: {line.strip()}"
        for module, path in MODULES.items()
        if module.split(".")[0] in PRODUCT
        for i, line in enumerate(path.read_text().splitlines(), 1)
        if HISTORY.search(line)
    ]
    assert hits == []


def test_the_module_index_is_the_codes():
    """docs/architecture.md's "One line per module" is what the modules' docstrings say (docs/module_index.py)."""
    import subprocess
    import sys

    run = subprocess.run([sys.executable, str(ROOT / "docs" / "module_index.py"), "--check"], capture_output=True)
    assert run.returncode == 0, run.stderr.decode()
