"""Planner speed: `mission plan configs/portal_crane.yaml` end to end (wall time of the command, imports included)
and the in-process stage timings of `plan_mission`. Prints one JSON object.

    python bench/plan.py [--repeats 5]

Target (issue 2): the command, A* included, in <= 3 s of wall time on a 2-core machine.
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


def command_wall_s(repeats: int) -> list[float]:
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "mission", "plan", str(CONFIG), "--out", tmp, "--json"],
                check=True,
                capture_output=True,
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
                    "target": 3.0,
                },
                "stages_best_ms": stage_ms(args.repeats),
                "load_average": os.getloadavg(),
            }
        )
    )


if __name__ == "__main__":
    main()
