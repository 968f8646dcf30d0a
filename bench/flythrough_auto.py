"""Capture on the move in AUTO against the hover (issue #26): the default crane planned with ``planning.capture: hover``
and ``fly_through``, each exported as the crew's file, uploaded and flown in AUTO (harness/fidelity_auto.py) on the
built-in SITL or, with ``--real``, on a freshly booted real autopilot (its camera as a crew sets it up). Prints one
JSON object: per capture mode the inspection time (MISSION_CURRENT window, the autopilot's clock), the viewpoints
hovered at instead of passed (mission/flight/items/passes.py), images, and the exposures as the AUTO report judges them
(mission/flight/report/exposures.py: distance from the viewpoint, working distance, speed, blur); and the
fly-through's inspection time over the hover's.

    python bench/flythrough_auto.py [--autopilot px4|ardupilot] [--speed 5] [--only fly_through] [--real] [--keep DIR]
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's `mission`, whichever one is installed


def main() -> None:
    from bench.flythrough import _plan, arguments, exposure_figures

    args = arguments(__doc__ or "").parse_args()
    from harness.fidelity_auto import auto_figures, fly_auto_builtin, fly_auto_real
    from mission.flight.items.passes import mission_passes

    out: dict = {"autopilot": args.autopilot, "vehicle": "real" if args.real else "built-in", "speed": args.speed}
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for capture in ("hover", "fly_through"):
            if args.only and capture != args.only:
                continue
            plan = _plan(capture, work / capture)
            log = work / f"{capture}.jsonl"
            fly = fly_auto_real if args.real else fly_auto_builtin
            flight = fly(work / capture, args.autopilot, args.speed, log)
            rep = flight.get("report") or {}
            fig = auto_figures(flight, plan) or {}
            out[capture] = {
                "exit": flight.get("exit"),
                "error": flight.get("error"),
                "stage": flight.get("stage"),
                "planned_s": round(plan.after.duration_s, 2),
                "inspection_s": rep.get("inspection_duration_s"),
                "tracking_max_m": None,  # AUTO: no setpoints to track (line_deviation_m in the report)
                "hovered": sorted(n for n, p in mission_passes(plan, args.autopilot).items() if p.hover)
                if capture == "fly_through"
                else None,
                "images": rep.get("images_captured"),
                "viewpoints_reached": fig.get("viewpoints_reached"),
                "worst_clock_rate": fig.get("worst_clock_rate"),
                **exposure_figures(rep, "t_s"),
            }
    h, f = out.get("hover", {}).get("inspection_s"), out.get("fly_through", {}).get("inspection_s")
    if h and f:
        out["fly_through_over_hover"] = round(f / h, 4)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
