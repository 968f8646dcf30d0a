"""Does the built-in SITL predict the real autopilots? The same plans flown on both, tracking figures and ratios.

    python bench/sitl_fidelity.py [--autopilots px4,ardupilot] [--plans crane,fig8_2,fig8_3,short] [--speed 5]
                                  [--fidelity autopilot] [--no-real] [--repeats N]
    python bench/sitl_fidelity.py --mode auto [--autopilots px4,ardupilot]
                                  [--configs configs/portal_crane.yaml,configs/sts_crane.yaml] [--speed 5]
                                  [--no-real] [--repeats N] [--builtin-repeats N] [--sides builtin,real]

Plans: ``crane`` (configs/portal_crane.yaml, the whole inspection), ``short`` (its viewpoints L9 and R9 only: the
CI test's plan), ``fig8_V`` (two laps of a 12 x 6 m figure-eight
about the take-off point at V m/s peak, harness/fidelity.py). Each flight: a fresh vehicle, home at the plan's
take-off point, default parameters, ``mission fly PLAN --connect URL --json``; the built-in as ``sitl serve
--fidelity F`` in its own process, the real one from ../shared/autopilots in its own network namespace. Prints one
JSON object: per (autopilot, plan) the two tracking figures (max, RMS, yaw), their built-in / real ratios and whether
they are within the issue's bounds ([0.67, 1.5] for position, [0.5, 2] for yaw). ``--repeats N`` flies each N times
(built-in seeds 0..N-1, N fresh real boots), compares the medians and adds every flight's figures: PX4's estimate
wanders at random, so one flight is one draw. Flights run one after another: parallel flights on a 2-core machine
change the figures.

``--mode auto``: each crane config's whole mission flown in AUTO as a crew flies it (harness/fidelity_auto.py: the
crew's file exported and uploaded, ``mission fly --mode auto``), per firmware, built-in against real: inspection
duration, path deviation from the mission's lines (max, RMS), the distance from the lines the plan checked, closest
approach, their built-in / real ratios and whether they are within the issue's targets (duration [0.9, 1.1],
deviation max and RMS [0.67, 1.5]). A flight whose clock did not keep 90 % of the speed-up in every second (a
machine that starved it) is flown again, up to three times (tests/steadyclock.py's rule); the built-in's AUTO flights
are kept whatever their clock did (its figures do not depend on it: ``_fly_auto_side``), their clock rate reported.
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

from harness.fidelity import (
    compare,
    figure_eight_plan,
    fly_builtin,
    fly_real,
    median_tracking,
    short_crane_config,
    tracking_of,
)
from harness.real_sitl import unavailable_reason
from mission.config import load_config
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import save_plan

#: flights flown again at most, per side, when one did not keep its speed-up (tests/steadyclock.py)
MAX_UNSTEADY = 3


def make_plans(names: list[str], work: Path) -> dict[str, Path]:
    crane = plan_mission(load_config(REPO / "configs" / "portal_crane.yaml"))
    dirs = {}
    for name in names:
        if name == "crane":
            plan = crane
        elif name == "short":
            plan = plan_mission(load_config(short_crane_config(work / "short.yaml")))
        elif name.startswith("fig8_"):
            plan = figure_eight_plan(crane, float(name.split("_", 1)[1]))
        else:
            raise SystemExit(f"--plans: '{name}' is not crane or fig8_<speed>")
        dirs[name] = work / name
        save_plan(plan, dirs[name])
    return dirs


def _fly_side(repeats: int, fly) -> dict:
    """``fly(i)`` for i in 0..repeats-1: the median tracking, each flight's figures, exit and wall time."""
    flights, each = [], []
    for i in range(repeats):
        t0 = time.perf_counter()
        flights.append(fly(i))
        each.append(
            {
                "tracking": tracking_of(flights[-1]),
                "exit": flights[-1]["exit"],
                "error": flights[-1]["error"],
                "wall_s": round(time.perf_counter() - t0, 1),
            }
        )
    side = {
        "tracking": median_tracking(flights),
        "exit": max(f["exit"] for f in flights),
        "error": next((f["error"] for f in flights if f["error"]), None),
        "wall_s": sum(e["wall_s"] for e in each),
    }
    if repeats > 1:
        side["flights"] = each
    return side


def _fly_auto_side(fly, plan, repeats: int, speed: float, require_steady: bool = True) -> dict:
    """``repeats`` flights that kept their speed-up (``fly(k)`` for k = 0, 1, ...), up to MAX_UNSTEADY more for
    those that did not: the medians, each flight's figures and the ones set aside. ``require_steady`` False (the
    built-in): every flight that flew is kept, its clock rate reported. The built-in steps its vehicle on simulated
    time and nothing in its AUTO loop waits on the client, so a starved built-in flight flies the same mission: the
    PX4 flavour's seed 0 gave 267.9 s at worst clock rates 0.40, 1.36 and 2.99 (of 5), seed 3 247.9 s at 2.88 and
    4.59."""
    from harness.fidelity_auto import auto_figures, median_figures, steady

    kept, unsteady, failed = [], [], []
    for k in range(repeats + MAX_UNSTEADY):
        t0 = time.perf_counter()
        flight = fly(k)
        fig = auto_figures(flight, plan)
        entry = {"exit": flight["exit"], "error": flight["error"], "wall_s": round(time.perf_counter() - t0, 1)}
        if fig is None:
            failed.append(entry | {"stage": flight.get("stage")})
        elif steady(fig, speed) or not require_steady:
            kept.append(fig | entry)
        else:
            unsteady.append(fig | entry)
        if len(kept) == repeats:
            break
    return {"figures": median_figures(kept), "flights": kept, "unsteady": unsteady, "failed": failed}


def main_auto(args) -> int:
    from harness.fidelity_auto import compare_auto, fly_auto_builtin, fly_auto_real
    from mission.planning.plan_io import load_plan

    work = Path(tempfile.mkdtemp(prefix="bench-fidelity-auto-"))
    sides = args.sides.split(",")
    runs = []
    for cfg in args.configs.split(","):
        name = Path(cfg).stem
        plan_dir = work / name
        save_plan(plan_mission(load_config(REPO / cfg if not Path(cfg).is_absolute() else cfg)), plan_dir)
        plan = load_plan(plan_dir)
        for flavour in args.autopilots.split(","):
            run: dict = {"autopilot": flavour, "config": name}
            if "builtin" in sides:
                run["builtin"] = _fly_auto_side(
                    lambda k: fly_auto_builtin(
                        plan_dir, flavour, args.speed, work / f"{name}-{flavour}-builtin-{k}.jsonl", seed=k
                    ),
                    plan,
                    args.builtin_repeats or args.repeats,
                    args.speed,
                    require_steady=False,
                )
            why = None if args.no_real else unavailable_reason(flavour)
            if "real" not in sides or args.no_real or why:
                run["real"] = {"skipped": why or "--no-real / --sides"}
            else:
                run["real"] = _fly_auto_side(
                    lambda k: fly_auto_real(plan_dir, flavour, args.speed, work / f"{name}-{flavour}-real-{k}.jsonl"),
                    plan,
                    args.repeats,
                    args.speed,
                )
            if "builtin" in run and "figures" in run["real"]:
                run.update(compare_auto(run["builtin"]["figures"], run["real"]["figures"]))
            runs.append(run)
            print(json.dumps(run), file=sys.stderr, flush=True)
    out = {"mode": "auto", "speed": args.speed, "load_average": os.getloadavg(), "work": str(work), "runs": runs}
    print(json.dumps(out, indent=1))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", default="offboard", choices=("offboard", "auto"))
    ap.add_argument("--configs", default="configs/portal_crane.yaml,configs/sts_crane.yaml", help="--mode auto")
    ap.add_argument("--sides", default="builtin,real", help="--mode auto: the sides to fly")
    ap.add_argument("--builtin-repeats", type=int, help="--mode auto: built-in flights (seeds), default --repeats")
    ap.add_argument("--autopilots", default="px4,ardupilot")
    ap.add_argument("--plans", default="crane,fig8_2,fig8_3")
    ap.add_argument("--speed", type=float, default=5.0)
    ap.add_argument("--fidelity", default="autopilot", choices=("autopilot", "ideal"))
    ap.add_argument("--no-real", action="store_true", help="fly the built-in only")
    ap.add_argument("--repeats", type=int, default=1, help="flights of each plan on each side (medians compared)")
    args = ap.parse_args()
    if args.mode == "auto":
        return main_auto(args)
    work = Path(tempfile.mkdtemp(prefix="bench-fidelity-"))
    plans = make_plans(args.plans.split(","), work)
    runs = []
    for flavour in args.autopilots.split(","):
        why = None if args.no_real else unavailable_reason(flavour)
        for name, plan_dir in plans.items():
            run: dict = {"autopilot": flavour, "plan": name}
            run["builtin"] = _fly_side(
                args.repeats,
                lambda i: fly_builtin(
                    plan_dir,
                    flavour,
                    args.speed,
                    fidelity=args.fidelity,
                    seed=i,
                    log=work / f"{flavour}-{name}-builtin-{i}.jsonl",
                ),
            )
            run["builtin"]["fidelity"] = args.fidelity
            if args.no_real or why:
                run["real"] = {"skipped": "--no-real" if args.no_real else why}
            else:
                run["real"] = _fly_side(
                    args.repeats,
                    lambda i: fly_real(plan_dir, flavour, args.speed, log=work / f"{flavour}-{name}-real-{i}.jsonl"),
                )
                run.update(compare(run["builtin"]["tracking"], run["real"]["tracking"]))
            runs.append(run)
            print(json.dumps(run), file=sys.stderr, flush=True)
    print(json.dumps({"speed": args.speed, "load_average": os.getloadavg(), "work": str(work), "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
