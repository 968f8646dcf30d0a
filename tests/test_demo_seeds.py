"""`mission demo --seeds N` (issue #23): the demo's two flights once per built-in seed and the spread of their figures;
bad input refused in one line. The flights are the demo's own on the built-in SITL (a process of its own, real UDP),
of a two-viewpoint plan of the default crane (the hidden --config)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from realutil import REAL_SHORT_PLAN_MAX_ERROR_M

from harness.fidelity import short_crane_config

REPO = Path(__file__).resolve().parents[1]


def _demo(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mission", "demo", *argv], capture_output=True, text=True, cwd=REPO, timeout=900
    )


def test_seeds_below_one_are_refused_in_one_line(tmp_path):
    r = _demo("--seeds", "0", "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "--seeds" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_the_spread_over_seeds_of_the_demos_flights(tmp_path):
    config = short_crane_config(tmp_path / "short.yaml")
    r = _demo("--config", str(config), "--seeds", "2", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads((tmp_path / "out" / "seeds.json").read_text())
    assert out["seeds"] == [0, 1] and set(out["per_seed"]) == {"0", "1"}
    for name, f in out["spread"].items():
        vals = [s[name] for s in out["per_seed"].values()]
        assert (f["min"], f["max"]) == (min(vals), max(vals)) and f["min"] <= f["median"] <= f["max"], (name, f)
    n_vp = 2  # the short plan's viewpoints
    assert out["spread"]["offboard images"]["min"] == n_vp and out["spread"]["AUTO images"]["min"] == n_vp
    assert out["spread"]["offboard tracking max"]["max"] <= REAL_SHORT_PLAN_MAX_ERROR_M["px4"]
    # the PX4 flavour's estimate error is a random process: two seeds fly two different flights
    assert out["spread"]["offboard tracking max"]["min"] < out["spread"]["offboard tracking max"]["max"]
    assert "over seeds 0..1" in r.stdout and (tmp_path / "out" / "seed-1" / "flight_mission.jsonl").is_file()
