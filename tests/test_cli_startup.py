"""The CLI reads its arguments before it loads what a subcommand needs: ``mission --help`` (and a subcommand's own
``--help``) import neither numpy nor the solvers nor the planner or the flight stack. Checked on ``sys.modules`` in a
fresh interpreter, not on a clock (bench/plan.py times it)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "osqp", "tcod", "pydantic", "pymavlink", "pymap3d", "rerun", "mission.planning")
_PROBE = """
import contextlib, io, runpy, sys
sys.argv = ["mission", *sys.argv[1:]]
with contextlib.redirect_stdout(io.StringIO()):
    try:
        runpy.run_module("mission", run_name="__main__")
    except SystemExit:
        pass
print(" ".join(sorted(sys.modules)))
"""


@pytest.mark.parametrize("argv", [["--help"], ["plan", "--help"], ["fly", "--help"], ["export", "--help"]])
def test_help_loads_nothing_heavy(argv):
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, *argv], cwd=ROOT, capture_output=True, text=True, check=True, timeout=60
    )
    loaded = out.stdout.split()
    assert "mission.cli" in loaded  # the probe ran this checkout's CLI
    assert [m for m in loaded if m.partition(".")[0] in HEAVY or m.startswith(HEAVY)] == []


def test_a_crane_of_primitives_plans_without_the_mesh_libraries(tmp_path):
    """trimesh and libigl (about half a second to import) load with the first mesh or scan solid only; the crane
    types' modules with the first ``crane`` block."""
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, "plan", str(ROOT / "configs" / "portal_crane.yaml"), "--out", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    loaded = out.stdout.split()
    assert (tmp_path / "plan.json").is_file()  # the probe planned
    assert "mission.planning.pipeline" in loaded
    assert [m for m in loaded if m.partition(".")[0] in ("trimesh", "igl", "laspy", "networkx")] == []
    assert [m for m in loaded if m in ("mission.cranes.portal_jib", "mission.cranes.sts", "mission.cranes.rtg")] == []
