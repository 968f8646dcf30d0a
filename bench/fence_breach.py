"""What an autopilot does when a vehicle is commanded across the geofence it holds: the reference for the built-in
SITL's fence failsafe (sitl/autopilot/fence_failsafe.py) and for docs/flight.md.

    python bench/fence_breach.py [--autopilots px4,ardupilot] [--target real|builtin] [--speed 5]
                                 [--param NAME=VALUE ...] [--past-m 25] [--speed-m-s 3]

Each run: a fresh vehicle (home at the default crane's take-off point), the short plan's mission, fence (the inclusion
polygon ``mission upload`` puts there) and rally point uploaded and verified, then a raw setpoint stream (our
session's streamer, with no fence guard: the product itself refuses such a setpoint) that climbs to the plan's start
and flies straight out at ``--speed-m-s``, due east, to a point ``--past-m`` beyond the fence. Printed as one JSON
object per run: the fence parameters the vehicle reports, every mode change and STATUSTEXT with the vehicle's signed
distance inside the fence (negative: outside) at that moment, the deepest excursion outside, and where it ended.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from harness.fidelity import FENCE_PARAMS, fly_across_fence


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--autopilots", default="px4,ardupilot")
    ap.add_argument("--target", default="real", choices=("real", "builtin"))
    ap.add_argument("--speed", type=float, default=5.0)
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--past-m", type=float, default=25.0)
    ap.add_argument("--speed-m-s", type=float, default=3.0)
    ap.add_argument(
        "--watch-s",
        type=float,
        default=15.0,
        help="how long the vehicle is followed after it left OFFBOARD/GUIDED (s of vehicle time)",
    )
    args = ap.parse_args()
    params = {}
    for p in args.param:
        name, _, value = p.partition("=")
        params[name] = float(value)
    work = Path(tempfile.mkdtemp(prefix="bench-fence-"))
    runs = []
    for flavour in args.autopilots.split(","):
        mine = {k: v for k, v in params.items() if k in FENCE_PARAMS[flavour] or not k.startswith(("GF_", "FENCE_"))}
        t = time.perf_counter()
        run = fly_across_fence(
            flavour,
            args.target,
            work,
            speed=args.speed,
            params=mine,
            past_m=args.past_m,
            speed_m_s=args.speed_m_s,
            watch_s=args.watch_s,
        )
        run["wall_s"] = round(time.perf_counter() - t, 1)
        runs.append(run)
        print(json.dumps(run), file=sys.stderr, flush=True)
    print(json.dumps({"speed": args.speed, "load_average": os.getloadavg(), "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
