"""Each autopilot's way from the ground to the trajectory's start (measured on the real PX4 / ArduCopter SITLs,
docs/flight.md). PX4: leave a stale OFFBOARD, stream the current position >= 1 s, arm in OFFBOARD, climb
along the stream. ArduPilot: arm in GUIDED (refused until the position estimate is ready: retried with the reason
shown), NAV_TAKEOFF, then a transfer along the stream. Every mode change is confirmed from the HEARTBEAT."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mission.flight.session.autopilot_modes import MAV_RESULT_ACCEPTED, RESULT_NAMES
from mission.flight.session.flight_options import FlightOptions
from mission.flight.session.link import mavlink
from mission.flight.session.session import VehicleSession
from mission.flight.stream.setpoint_sources import HoldSource, Setpoint, TableSource, quintic_transfer


def px4_home(s: VehicleSession, status) -> dict:
    """PX4 on the ground: out of a stale OFFBOARD, then its home (it arms only once the stream runs)."""
    if s.state.mode == "OFFBOARD":  # a stale OFFBOARD without a stream blocks arming
        status("leaving a stale OFFBOARD: AUTO.LOITER first")
        s.set_mode("AUTO.LOITER")
    return s.read_home()


def ardupilot_home(s: VehicleSession, opts: FlightOptions) -> dict:
    """ArduPilot on the ground: armed in GUIDED first (waits for the position estimate, visibly), then its home,
    which is where it armed."""
    s.arm_in("GUIDED", opts.arm_timeout_s)  # waits for the position estimate, visibly
    return s.read_home()  # ArduPilot's home is where it armed


def px4_takeoff(s: VehicleSession, opts: FlightOptions, start: Setpoint, vlim: Any) -> TableSource:
    """Stream where the vehicle is, arm in OFFBOARD; returns the climb to ``start`` (not yet streamed)."""
    assert s.state.pos_ned_m is not None  # the flight waited for LOCAL_POSITION_NED before PX4's home
    p0, yaw0 = s.state.pos_ned_m.copy(), float(s.state.yaw_ned_rad or 0.0)
    s.start_stream(HoldSource("ground", p0, yaw0))  # first setpoint = where the vehicle is
    s.wait(lambda: s.stream_age_s() >= opts.pre_stream_s, opts.pre_stream_s + 5.0, "the setpoint pre-stream")
    s.arm_in("OFFBOARD", opts.arm_timeout_s)  # OFFBOARD first (the stream runs), then arm in it
    return quintic_transfer(
        "climb",
        p0,
        yaw0,
        start.pos_ned_m,
        start.yaw_ned_rad,
        v_max_m_s=opts.climb_speed_m_s,
        a_max_m_s2=min(1.0, vlim.max_acceleration_m_s2),
        rate_hz=opts.rate_hz,
    )


def ardupilot_takeoff(
    s: VehicleSession, opts: FlightOptions, start: Setpoint, home_local: np.ndarray, status
) -> TableSource:
    """NAV_TAKEOFF to ``start``'s altitude (armed in GUIDED), waited for at rest; returns the transfer to ``start``."""
    alt_rel = float(home_local[2] - start.pos_ned_m[2])
    if alt_rel < 1.0:
        raise MissionError(f"the trajectory starts {alt_rel:.1f} m above home: too low for NAV_TAKEOFF")
    s.require_mode("GUIDED", "NAV_TAKEOFF")
    result = s.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt_rel)
    if result != MAV_RESULT_ACCEPTED:
        raise MissionError(f"NAV_TAKEOFF refused ({RESULT_NAMES.get(result, result)}): {s.state.last_text}")
    status(f"taking off to {alt_rel:.1f} m")
    target_z = float(start.pos_ned_m[2])
    s.wait(
        lambda: (
            s.state.pos_ned_m is not None
            and s.state.vel_ned_m_s is not None  # set with the position (LOCAL_POSITION_NED)
            and abs(s.state.pos_ned_m[2] - target_z) < 0.3
            and np.linalg.norm(s.state.vel_ned_m_s) < 0.3
        ),
        60.0,
        "the take-off altitude",
    )
    assert s.state.pos_ned_m is not None  # the wait above returned on a position
    p0, yaw0 = s.state.pos_ned_m.copy(), float(s.state.yaw_ned_rad or 0.0)
    return quintic_transfer(
        "transfer",
        p0,
        yaw0,
        start.pos_ned_m,
        start.yaw_ned_rad,
        v_max_m_s=opts.climb_speed_m_s,
        a_max_m_s2=1.0,
        rate_hz=opts.rate_hz,
    )
