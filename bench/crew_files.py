"""What each crew tool keeps of our .plan / .waypoints, per crane config and firmware, as JSON.

For each loader of tests/loaders/readers.py (Mission Planner's .waypoints and .plan readers and QGroundControl's, as
emulated from their sources, and pymavlink's mavwp itself): items written and kept, lines dropped, lines changed
(mission.flight.transfer.readback.compare with the firmware's rules) and the certified clearance of the straight path through
the navigation items kept, against the safety margin.

    python bench/crew_files.py [--configs configs/portal_crane.yaml configs/sts_crane.yaml]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> int:
    from loaders.readers import measure

    from mission.config import load_config
    from mission.flight.items.build import build_mission
    from mission.planning.pipeline import plan_mission

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--configs", nargs="+", default=[str(ROOT / "configs/portal_crane.yaml"), str(ROOT / "configs/sts_crane.yaml")]
    )
    args = ap.parse_args()
    report = {}
    for cfg in args.configs:
        plan = plan_mission(load_config(cfg))
        for firmware in ("px4", "ardupilot"):
            report[f"{Path(cfg).stem}/{firmware}"] = measure(plan, build_mission(plan, flavour=firmware), firmware)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
