"""Soak (issue #12): an hour of simulated flight on the built-in SITL; its memory and per-loop time must stay flat.

    python bench/soak.py [--sim-minutes 60] [--speedup 8] [--autopilot px4] [--plan DIR]

``sitl serve --stats FILE`` (its own process, home at the plan's take-off point) flown with ``mission fly PLAN
--connect URL --speedup K --json`` again and again (the default crane: identification, take-off, the 262 s
inspection, landing) until ``--sim-minutes`` of vehicle time have passed. Every simulated minute the SITL writes its
RSS and its cumulative loop-time histogram (0.1 ms bins: messages in, autopilot, physics, telemetry; not the pacing
sleep). Prints one JSON object: RSS first / after the first flight / last and growth %, loop time p50 / p99 / max bin
per 10-minute window, lag resets, each flight's tracking max error and wall time, and the load average.
Wall time is ``--sim-minutes`` / speed-up: choose a speed-up the machine holds (``lag_resets`` says when it did not).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mission.flight.session.sitl_process import SITL_CAMERA_PARAMS, SitlProcess, project_env
from mission.flight.stream.setpoints import takeoff_ground_lla
from mission.planning.plan_io import load_plan
from sitl.server import LoopHistogram


class Sampler(threading.Thread):
    """Reads the SITL's stats file each time it changes (every simulated minute) and keeps every sample."""

    def __init__(self, path: Path):
        super().__init__(daemon=True)
        self.path, self.samples, self.stop = path, [], threading.Event()

    def run(self) -> None:
        last = None
        while not self.stop.wait(0.2):
            try:
                d = json.loads(self.path.read_text())
            except (OSError, ValueError):
                continue
            if d["sim_time_s"] != last:
                last = d["sim_time_s"]
                self.samples.append(d)


def windows(samples: list[dict], minutes: float) -> list[dict]:
    """Loop-time percentiles per ``minutes`` of simulated time, from differences of the cumulative histograms."""
    out, start, w = [], samples[0], minutes * 60.0
    for s in samples[1:]:  # each sample is written at or just after a simulated minute, never before it
        if s["sim_time_s"] // w > start["sim_time_s"] // w or s is samples[-1]:
            diff = [b - a for a, b in zip(start["loop_hist"], s["loop_hist"])]
            top = max((i for i, c in enumerate(diff) if c), default=-1)
            out.append(
                {
                    "sim_min": [round(start["sim_time_s"] / 60, 1), round(s["sim_time_s"] / 60, 1)],
                    "loops": sum(diff),
                    "p50_ms": LoopHistogram.percentile_ms(diff, 0.5),
                    "p99_ms": LoopHistogram.percentile_ms(diff, 0.99),
                    "max_bin_ms": (top + 1) * s["loop_bin_ms"] if top >= 0 else None,
                    "rss_mb": round(s["rss_kb"] / 1024, 1),
                }
            )
            start = s
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-minutes", type=float, default=60.0)
    ap.add_argument("--speedup", type=float, default=8.0)
    ap.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    ap.add_argument("--plan", help="plan directory (default: the default crane, planned now)")
    ap.add_argument("--window-minutes", type=float, default=10.0)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-soak-"))
    if args.plan:
        plan_dir = Path(args.plan)
    else:
        from mission.config import load_config
        from mission.planning.pipeline import plan_mission
        from mission.planning.plan_io import save_plan

        plan_dir = work / "plan"
        save_plan(plan_mission(load_config(REPO / "configs" / "portal_crane.yaml")), plan_dir)
    stats = work / "stats.json"
    load0, t0 = os.getloadavg(), time.monotonic()
    flights = []
    with SitlProcess(
        args.autopilot,
        args.speedup,
        takeoff_ground_lla(load_plan(plan_dir)),
        stats=stats,
        params=SITL_CAMERA_PARAMS.get(args.autopilot),  # the vehicle's camera, as a crew sets it up
    ) as sitl:
        sampler = Sampler(stats)
        sampler.start()
        while not sampler.samples or sampler.samples[-1]["sim_time_s"] < args.sim_minutes * 60.0:
            argv = [
                sys.executable,
                "-m",
                "mission",
                "fly",
                str(plan_dir),
                "--connect",
                sitl.url,
                "--speedup",
                f"{args.speedup:g}",
                "--json",
                "--log",
                str(work / f"flight{len(flights)}.jsonl"),
            ]
            r = subprocess.run(argv, capture_output=True, text=True, cwd=REPO, env=project_env(), timeout=3600)
            f = {"exit": r.returncode, "wall_s": None, "max_error_m": None}
            if r.returncode in (0, 3):
                out = json.loads(r.stdout)
                f.update(
                    wall_s=out["wall_s"], max_error_m=out["tracking"]["max_error_m"], images=out.get("images_captured")
                )
            else:
                f["error"] = (r.stderr.strip().splitlines() or ["?"])[-1]
            flights.append(f)
            if len(flights) >= 3 and all(x["exit"] not in (0, 3) for x in flights[-3:]):
                break  # three failures in a row: the soak is over, say so
        sampler.stop.set()
        sampler.join()
    samples = sampler.samples
    first, last = samples[0], samples[-1]
    after_first = next((s for s in samples if s["sim_time_s"] >= 600.0), first)
    out = {
        "autopilot": args.autopilot,
        "speedup": args.speedup,
        "sim_minutes": round(last["sim_time_s"] / 60, 1),
        "wall_s": round(time.monotonic() - t0, 1),
        "samples": len(samples),
        "flights": len(flights),
        "rss_mb": {
            "first": round(first["rss_kb"] / 1024, 1),
            "at_10_min": round(after_first["rss_kb"] / 1024, 1),
            "last": round(last["rss_kb"] / 1024, 1),
            "growth_pct": round(100 * (last["rss_kb"] - first["rss_kb"]) / first["rss_kb"], 2),
            "growth_after_10_min_pct": round(100 * (last["rss_kb"] - after_first["rss_kb"]) / after_first["rss_kb"], 2),
        },
        "loop_ms": windows(samples, args.window_minutes),
        "lag_resets": last["lag_resets"],
        "handler_errors": last["handler_errors"],
        "flight_runs": flights,
        "load_before": [round(v, 2) for v in load0],
        "load_after": [round(v, 2) for v in os.getloadavg()],
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
