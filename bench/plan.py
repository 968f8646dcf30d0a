"""Planner speed: `mission plan configs/portal_crane.yaml` end to end (wall time of the command, imports included),
the in-process stage timings of `plan_mission`, and `mission --help` against a bare interpreter's start in the same
run (its ratio is what the CLI adds on this machine, whatever its load). Prints one JSON object.

    python bench/plan.py [--repeats 5]

Targets (issue 26): the command, A* cost matrix included, in < 1 s of wall time on a 2-core machine; `mission --help`
in < 0.3 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "portal_crane.yaml"


def _wall_s(argv: list[str], repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True, cwd=ROOT)
        times.append(time.perf_counter() - t0)
    return times


def help_wall_s(repeats: int) -> dict[str, float]:
    """`mission --help` and `python -c pass`, interleaved so both see the same load; best of ``repeats``."""
    help_s, bare_s = [], []
    for _ in range(repeats):
        help_s += _wall_s([sys.executable, "-m", "mission", "--help"], 1)
        bare_s += _wall_s([sys.executable, "-c", "pass"], 1)
    return {
        "best": round(min(help_s), 3),
        "median": round(sorted(help_s)[len(help_s) // 2], 3),
        "bare_interpreter_best": round(min(bare_s), 3),
        "ratio_to_bare": round(min(help_s) / min(bare_s), 2),
        "target": 0.3,
    }


def command_wall_s(repeats: int) -> list[float]:
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "mission", "plan", str(CONFIG), "--out", tmp, "--json"],
                check=True,
                capture_output=True,
                cwd=ROOT,  # this checkout's `mission`, whichever one is installed
            )
            times.append(time.perf_counter() - t0)
    return times


def stage_ms(repeats: int) -> dict[str, float]:
    from mission.config import load_config
    from mission.planning.pipeline import plan_mission

    config = load_config(CONFIG)
    best: dict[str, float] = {}
    for _ in range(repeats):
        plan = plan_mission(config)
        for k, v in plan.timings_ms.items():
            best[k] = min(best.get(k, float("inf")), v)
    best["total"] = round(sum(best.values()), 2)
    return best


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    wall = command_wall_s(args.repeats)
    print(
        json.dumps(
            {
                "command_wall_s": {
                    "best": round(min(wall), 3),
                    "median": round(sorted(wall)[len(wall) // 2], 3),
                    "target": 1.0,
                },
                "help_wall_s": help_wall_s(args.repeats),
                "stages_best_ms": stage_ms(args.repeats),
                "load_average": os.getloadavg(),
            }
        )
    )


if __name__ == "__main__":
    main()
