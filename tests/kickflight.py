"""A hover with two kicks, flown by the product's own session and feedback: take off to 10 m, hold, then step the
held position 0.3 m down and 1.0 m north (local NED), holding each for ``HOLD_S`` of vehicle time. A step of the
setpoint is, to the loop around the vehicle, the same as a gust that moves the vehicle by as much: the feedback must
bring it back and stay there, not cycle (ArduCopter with the velocity form did: 1.8 m peak to peak after the 0.3 m).

    python tests/kickflight.py URL [K G K_YAW]     (gains default: the autopilot's own, flight_options.DEFAULT_GAINS)

Prints one JSON object: the gains flown and per kick its axis, step, the largest overshoot past the new setpoint and,
over the hold's last ``SETTLED_S``, the error's largest magnitude and its peak to peak (m)."""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from mission.flight.report.flightlog import FlightLog
from mission.flight.session.connect import connect
from mission.flight.session.flight_options import FlightOptions
from mission.flight.session.link import mavlink
from mission.flight.session.session import start_session
from mission.flight.session.takeoff import ardupilot_home, px4_home
from mission.flight.stream.setpoint_sources import ChainSource, HoldSource

KICKS_NED_M = (("z", np.array([0.0, 0.0, 0.3])), ("x", np.array([1.0, 0.0, 0.0])))
BEFORE_S = 5.0
HOLD_S = 20.0
SETTLED_S = 10.0
ALTITUDE_M = 10.0


def kick_flight(url: str, gains: tuple[float, float, float] | None = None) -> dict:
    link = connect(url, timeout_s=60.0)
    try:
        log = FlightLog.create(Path(tempfile.mkdtemp(prefix="kick-")) / "kick.jsonl")
        k, g, ky = gains if gains is not None else (None, None, None)
        opts = FlightOptions(
            speedup_hint=5.0, position_feedback_gain_per_s=k, position_offset_gain=g, yaw_feedback_gain_per_s=ky
        )
        s = start_session(link, log, opts, lambda text: None, "kick")
        s.wait(lambda: s.state.pos_ned_m is not None, 60.0, "LOCAL_POSITION_NED")
        if s.flavour == "ardupilot":
            ardupilot_home(s, opts)
            s.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, ALTITUDE_M)
            p_ground = s.read_home()["local_ned_m"]
        else:
            px4_home(s, lambda text: None)
            p_ground = s.state.pos_ned_m.copy()
            s.start_stream(HoldSource("ground", p_ground, 0.0))
            s.wait(lambda: s.stream_age_s() >= opts.pre_stream_s, opts.pre_stream_s + 5.0, "the pre-stream")
            s.arm_in("OFFBOARD", opts.arm_timeout_s)
            s.switch_stream(HoldSource("climb", np.asarray(p_ground) + [0.0, 0.0, -ALTITUDE_M], 0.0))
        z_up = float(p_ground[2]) - ALTITUDE_M + 0.3
        s.wait(
            lambda: s.state.pos_ned_m[2] < z_up and float(np.linalg.norm(s.state.vel_ned_m_s)) < 0.3,
            90.0,
            "the hover altitude",
        )
        p0, yaw = s.state.pos_ned_m.copy(), float(s.state.yaw_ned_rad or 0.0)
        targets = [p0]
        for _, step in KICKS_NED_M:
            targets.append(targets[-1] + step)
        holds = [HoldSource("before", p0, yaw, BEFORE_S)] + [
            HoldSource(name, p, yaw, HOLD_S) for (name, _), p in zip(KICKS_NED_M, targets[1:])
        ]
        chain = ChainSource(holds + [HoldSource("end", targets[-1], yaw)])
        t0 = s.switch_stream(chain)
        track: list[tuple[float, np.ndarray]] = []

        def flown() -> bool:
            track.append((s.now(), s.state.pos_ned_m.copy()))
            return s.now() >= t0 + BEFORE_S + HOLD_S * len(KICKS_NED_M)

        s.wait(flown, BEFORE_S + HOLD_S * len(KICKS_NED_M) + 30.0, "the kicks")
        s.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
        t = np.array([x[0] for x in track]) - t0
        p = np.array([x[1] for x in track])
        kicks = []
        for i, (axis, step) in enumerate(KICKS_NED_M):
            a = "xyz".index(axis)
            start = BEFORE_S + HOLD_S * i
            m = (t >= start) & (t < start + HOLD_S)
            err = (p[m, a] - targets[i + 1][a]) * np.sign(step[a])  # > 0: past the new setpoint
            late = err[t[m] >= start + HOLD_S - SETTLED_S]
            kicks.append(
                {
                    "axis": axis,
                    "step_m": float(step[a]),
                    "overshoot_m": round(float(max(err.max(), 0.0)), 3),
                    "settled_max_m": round(float(np.abs(late).max()), 3),
                    "settled_peak_to_peak_m": round(float(late.max() - late.min()), 3),
                }
            )
        return {
            "flavour": s.flavour,
            "gains": [s.position_feedback_gain_per_s, s.position_offset_gain, s.yaw_feedback_gain_per_s],
            "kicks": kicks,
        }
    finally:
        link.close()


if __name__ == "__main__":
    gains = tuple(float(x) for x in sys.argv[2:5]) if len(sys.argv) >= 5 else None
    print(json.dumps(kick_flight(sys.argv[1], gains)))
