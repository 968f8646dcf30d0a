"""Client-side position feedback on a real PX4 SIH hover: one fresh vehicle, a fixed offboard setpoint, segments of
``--segment-s`` vehicle seconds with the velocity feedforward v = K (setpoint - estimate) for each K of ``--gains``
in turn (mission/flight/stream/position_feedback.py does the same in flight); per segment the estimate's distance to the
setpoint (LOCAL_POSITION_NED vs setpoint), its first 5 s left out (the switch's transient).

    python bench/position_feedback.py [--gains 0,2,3,4,0,2,3,4] [--segment-s 40] [--speed 5]

Prints one JSON object. Needs ../shared/autopilots (harness/real_sitl.py). Alternating the gains in one flight compares
them on the same estimate's wander: two flights differ by more than the gains do.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np

from harness.real_sitl import RealAutopilot, unavailable_reason, wait_heartbeat
from mavshared.mavlink import mavutil
from mission.flight.stream.position_feedback import DEFAULT_LIMIT_M_S, feedback_velocity_ned

SETPOINT_NED_M = np.array([0.0, 0.0, -6.0])
TYPE_MASK_POS_VEL = 0b110111000000  # position and velocity; acceleration, yaw and yaw rate ignored
PX4_OFFBOARD = 6  # PX4 custom main mode


def hover(gains: list[float], segment_s: float, speed: float) -> list[dict]:
    state = {"p": None, "t": 0.0, "K": 0.0}
    rows: list[tuple[float, float, float, float, float]] = []
    stop = threading.Event()
    with RealAutopilot("px4", speed=speed) as ap:
        wait_heartbeat(ap)
        with ap.ns.entered():
            conn = mavutil.mavlink_connection("udpin:0.0.0.0:14540", source_system=255, source_component=190)
        conn.wait_heartbeat(timeout=30)

        def receive() -> None:
            while not stop.is_set():
                m = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2)
                if m is not None:
                    state["p"], state["t"] = np.array([m.x, m.y, m.z]), m.time_boot_ms / 1000.0
                    rows.append((state["t"], state["K"], m.x, m.y, m.z))

        def stream() -> None:  # 50 Hz of vehicle time, as mission fly streams
            while not stop.is_set():
                v = feedback_velocity_ned(SETPOINT_NED_M, state["p"], 0.0, state["K"], DEFAULT_LIMIT_M_S)
                conn.mav.set_position_target_local_ned_send(
                    0, 1, 1, 1, TYPE_MASK_POS_VEL, *SETPOINT_NED_M, *v, 0, 0, 0, 0, 0
                )
                time.sleep(1.0 / (50.0 * speed))

        def wait_vehicle_s(dt: float) -> None:
            t_end = state["t"] + dt
            while state["t"] < t_end:
                time.sleep(0.02)

        conn.mav.command_long_send(1, 1, 511, 0, 32, 1e6 / 50, 0, 0, 0, 0, 0)  # LOCAL_POSITION_NED at 50 Hz
        threading.Thread(target=receive, daemon=True).start()
        while state["p"] is None:
            time.sleep(0.05)
        wait_vehicle_s(15.0)  # GPS and EKF2 ready to arm
        threading.Thread(target=stream, daemon=True).start()
        wait_vehicle_s(1.0)
        for _ in range(40):
            conn.mav.command_long_send(1, 1, 176, 0, 1, PX4_OFFBOARD, 0, 0, 0, 0, 0)
            conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            wait_vehicle_s(1.0)
            hb = conn.messages.get("HEARTBEAT")
            if hb is not None and hb.base_mode & 128 and (hb.custom_mode >> 16) & 0xFF == PX4_OFFBOARD:
                break
        else:
            raise SystemExit("position_feedback: PX4 did not arm in OFFBOARD")
        wait_vehicle_s(20.0)  # climbed and settled
        segments = []
        for k in gains:
            state["K"], t0 = k, state["t"]
            wait_vehicle_s(segment_s)
            segments.append((k, t0 + 5.0, state["t"]))
        stop.set()
    r = np.array(rows)
    out = []
    for k, a, b in segments:
        m = (r[:, 0] >= a) & (r[:, 0] <= b) & (r[:, 1] == k)
        e = np.linalg.norm(r[m, 2:5] - SETPOINT_NED_M, axis=1)
        out.append(
            {
                "gain_per_s": k,
                "samples": int(m.sum()),
                "max_error_m": round(float(e.max()), 3),
                "rms_error_m": round(float(np.sqrt(np.mean(e**2))), 3),
            }
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", default="0,2,3,4,0,2,3,4")
    ap.add_argument("--segment-s", type=float, default=40.0)
    ap.add_argument("--speed", type=float, default=5.0)
    args = ap.parse_args(argv)
    why = unavailable_reason("px4")
    if why:
        raise SystemExit(f"position_feedback: {why}")
    gains = [float(g) for g in args.gains.split(",")]
    segments = hover(gains, args.segment_s, args.speed)
    print(
        json.dumps(
            {
                "speed": args.speed,
                "load_average": os.getloadavg(),
                "segment_s": args.segment_s,
                "feedback_cap_m_s": DEFAULT_LIMIT_M_S,
                "segments": segments,
            },
            indent=1,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
