"""Setpoint stream timing: achieved rate and send-interval jitter of our offboard streamer against the built-in SITL.

Streams a hold setpoint (PX4 flavour, armed on the ground is not needed: PX4 takes setpoints in any mode) at
``--rate`` Hz for ``--seconds`` of autopilot time at ``--speedup`` (default 1: real time), and prints JSON:
- ``achieved_rate_hz``: setpoints sent / autopilot time;
- ``interval_wall_ms``: p50 / p99 / max of the intervals between sends (wall clock), and the jitter
  |interval - 1/rate| p50 / p99 (target p99 <= 5 ms at 50 Hz, speed-up 1);
- ``interval_autopilot_ms``: the same on the autopilot's clock (the due times: gaps show skipped setpoints);
- ``late_skipped``: setpoints skipped because the loop woke up more than a period late.

``--sitl process`` runs the SITL as a separate process (``sitl serve``), ``inprocess`` (default) in this one, as
``mission fly --sitl`` does (sharing the interpreter lock). ``--full`` instead flies the full 18-viewpoint
inspection with ``mission fly --sitl --json`` and prints its report (tracking errors of the whole inspection).

    python bench/stream.py                      # 20 s at 50 Hz, speed-up 1, in-process SITL
    python bench/stream.py --sitl process
    python bench/stream.py --full --speedup 5   # the whole inspection, no wind / --wind
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _stats(intervals_s: np.ndarray, period_s: float) -> dict:
    if len(intervals_s) == 0:
        return {}
    ms = intervals_s * 1000
    jit = np.abs(intervals_s - period_s) * 1000
    return {
        "p50": round(float(np.percentile(ms, 50)), 3),
        "p99": round(float(np.percentile(ms, 99)), 3),
        "max": round(float(ms.max()), 3),
        "jitter_p50": round(float(np.percentile(jit, 50)), 3),
        "jitter_p99": round(float(np.percentile(jit, 99)), 3),
    }


def stream_bench(rate_hz: float, seconds: float, speedup: float, sitl_mode: str) -> dict:
    from mission.commands.builtin_sitl import SITL_QUIET_STREAMS
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.session.connect import connect
    from mission.flight.session.link import mavlink
    from mission.flight.session.session import VehicleSession
    from mission.flight.session.sitl_process import free_udp_port
    from mission.flight.stream.setpoint_sources import HoldSource
    from mission.flight.stream.setpoint_stream import no_gc_pauses

    srv = proc = None
    port = free_udp_port()
    url = f"udp:127.0.0.1:{port}"
    if sitl_mode == "inprocess":
        from sitl.server import SitlServer

        sys.setswitchinterval(0.001)  # as mission fly --sitl
        srv = SitlServer(autopilot="px4", speedup=speedup, out=url, truth_log=False).start()
        srv.wait_ready()
    else:
        proc = subprocess.Popen(
            [sys.executable, "-m", "sitl.cli", "serve", "--autopilot", "px4", "--speedup", str(speedup), "--out", url],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
        )
    link = connect(url, flavour="px4", timeout_s=20.0)
    log = FlightLog.create(None)
    try:
        s = VehicleSession(link, log, rate_hz=rate_hz, speedup_hint=speedup)
        s.request_streams()
        for msg_id in SITL_QUIET_STREAMS:
            s.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), -1.0)
        s.wait(lambda: s.clock.started and s.state.pos_ned_m is not None, 10.0, "telemetry")
        with no_gc_pauses():
            t0 = s.start_stream(HoldSource("bench", s.state.pos_ned_m, 0.0))
            s.wait(lambda: s.stream_age_s() >= seconds, seconds + 10.0, f"{seconds:g} s of streaming")
            s.stop_stream()
    finally:
        link.close()
        if srv is not None:
            srv.stop()
        if proc is not None:
            proc.terminate()
            proc.wait(5)
    sp = log.setpoints("bench")
    period = 1.0 / rate_hz
    wall = np.diff(sp["wall_s"])
    ap = np.diff(sp["t_s"])
    span = float(sp["t_s"][-1] - sp["t_s"][0]) if len(sp["t_s"]) > 1 else 0.0
    return {
        "bench": "setpoint stream",
        "sitl": sitl_mode,
        "autopilot": "px4",
        "rate_hz": rate_hz,
        "speedup": speedup,
        "autopilot_seconds": round(span, 2),
        "setpoints": int(len(sp["t_s"])),
        "achieved_rate_hz": round((len(sp["t_s"]) - 1) / span, 3) if span > 0 else 0.0,
        "interval_wall_ms": _stats(wall, period / speedup),  # wall clock; nominal period / speed-up
        "interval_autopilot_ms": _stats(ap, period),
        "late_skipped": s.late_skipped,
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "t0": round(t0, 3),
    }


def full_bench(speedup: float, wind: bool, autopilot: str) -> dict:
    import tempfile

    from mission.config import load_config
    from mission.planning.pipeline import plan_mission
    from mission.planning.plan_io import save_plan

    with tempfile.TemporaryDirectory() as d:
        save_plan(plan_mission(load_config(REPO / "configs" / "portal_crane.yaml")), d)
        cmd = [
            sys.executable,
            "-m",
            "mission",
            "fly",
            d,
            "--sitl",
            "--json",
            "--autopilot",
            autopilot,
            "--speedup",
            str(speedup),
        ] + (["--wind"] if wind else [])
        t = time.perf_counter()
        res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
        if res.returncode != 0:
            raise SystemExit(res.stderr.strip().splitlines()[-1] if res.stderr.strip() else "mission fly failed")
        rep = json.loads(res.stdout)
        wall = time.perf_counter() - t
    vp = rep["viewpoints"]
    return {
        "bench": "full inspection, offboard",
        "autopilot": autopilot,
        "speedup": speedup,
        "wind": wind,
        "tracking": rep["tracking"],
        "tracking_time_shifted": rep["tracking_time_shifted"],
        "astar_deviation_m": rep["astar_deviation_m"],
        "flown_length_m": rep["flown_length_m"],
        "planned_length_m": rep.get("planned_length_m"),
        "late_setpoints_skipped": rep["late_setpoints_skipped"],
        "viewpoints_reached": sum(v["reached"] for v in vp),
        "viewpoints": len(vp),
        "max_working_distance_error_pct": round(
            max(abs(v["working_distance_m"] / v["d_work_m"] - 1) for v in vp) * 100, 3
        ),
        "wall_s": round(wall, 1),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--speedup", type=float, default=None, help="default 1 (stream) / 5 (--full)")
    ap.add_argument("--sitl", choices=("inprocess", "process"), default="inprocess")
    ap.add_argument("--full", action="store_true", help="fly the full inspection and print its tracking report")
    ap.add_argument("--wind", action="store_true", help="with --full: configs/wind_5ms.yaml")
    ap.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    a = ap.parse_args()
    if a.full:
        out = full_bench(a.speedup or 5.0, a.wind, a.autopilot)
    else:
        out = stream_bench(a.rate, a.seconds, a.speedup or 1.0, a.sitl)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
