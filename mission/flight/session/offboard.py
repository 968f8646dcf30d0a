"""Flying the plan in OFFBOARD (PX4) / GUIDED (ArduPilot) with our own setpoint stream, from the ground to landed.

Why our own stream and not MAVSDK's offboard plugin: MAVSDK re-sends the last setpoint by itself, which hides a
stalled planner from the autopilot's loss failsafe. Here every SET_POSITION_TARGET_LOCAL_NED comes from the trajectory
source at the moment it is due on the autopilot's clock (mission/flight/stream/setpoint_stream.py); when the source has
nothing for that moment, the stream stops and the flight commands a hold (mission/flight/session/hold.py).

Setpoints: position, velocity, acceleration feedforward and yaw + yaw rate in MAV_FRAME_LOCAL_NED (type_mask 0 =
every field used), the plan converted with ``SetpointTable.local_ned(home_enu, home_local_ned)`` from the vehicle's
HOME_POSITION. A flight is one stream of segments: a climb or transfer to the trajectory's start (takeoff.py), the
feedforward's identification (feedforward_identification.py), a short settle, the trajectory (which hovers at every
viewpoint and ends at rest) and a final hold at zero velocity; then LAND (or RTL). PX4: stream loss -> PX4 failsafe
after COM_OF_LOSS_T.
- The vehicle's fence (read before the session, mission/flight/items/fence.py): a trajectory that leaves it is refused
  before anything flies, and every setpoint is checked again as it goes out (the first outside: not sent, hold).
- Ctrl-C, a lost link or a stalled source: stop the stream and hold (PX4 AUTO.LOITER; ArduPilot a zero-velocity
  setpoint at the current position, then LOITER: it would otherwise keep the last velocity for GUID_TIMEOUT).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mavshared.frames import enu_to_ned
from mission.flight.items.build import VIEWPOINT_ACCEPTANCE_M
from mission.flight.items.fence import FenceRefused, arm_fence_guard, vehicle_fence_items
from mission.flight.report.flightlog import FlightLog
from mission.flight.session.autopilot_modes import MAV_RESULT_ACCEPTED, RESULT_NAMES
from mission.flight.session.camera_check import check_camera
from mission.flight.session.flight_options import FlightOptions, FlightResult
from mission.flight.session.link import FLAVOUR_ARDUPILOT, FLAVOUR_PX4, Link, mavlink
from mission.flight.session.session import VehicleSession, start_session
from mission.flight.session.takeoff import ardupilot_home, ardupilot_takeoff, px4_home, px4_takeoff
from mission.flight.session.telemetry import LinkLost
from mission.flight.stream.capture_gate import CAPTURE_GATE_S, capture_ready
from mission.flight.stream.feedforward import feedforward_acceleration
from mission.flight.stream.feedforward_identification import identify_feedforward
from mission.flight.stream.limits import PX4_OWN_GAINS, fit_plan_to_vehicle
from mission.flight.stream.setpoint_sources import (
    ChainSource,
    HeadingLeadSource,
    HoldSource,
    PassSpeedSource,
    StallingSource,
    TableSource,
)
from mission.flight.stream.setpoint_stream import StreamStalled, no_gc_pauses
from mission.flight.stream.setpoints import (
    HEADING_HELD_S,
    home_altitude_discrepancy_m,
    home_enu_of,
    sample_setpoints,
    takeoff_ground_enu_m,
)
from mission.planning.camera import CAPTURE_GATE_BLUR_SHARE, capture_bounds

#: flown through: the setpoints this long (s) either side of an exposure hold the commanded speed to the camera's
#: pass limit (PassSpeedSource), the span the heading is held for
PASS_WINDOW_S = HEADING_HELD_S


def local_viewpoints(plan: Any, home_enu_m: np.ndarray, home_local_ned_m: np.ndarray) -> np.ndarray:
    """(N, 3) the plan's viewpoints in the vehicle's local NED (the frame of its LOCAL_POSITION_NED)."""
    enu = np.array([vp.position_enu_m for vp in plan.viewpoints], dtype=float).reshape(-1, 3)
    return enu_to_ned(enu - np.asarray(home_enu_m, dtype=float)) + np.asarray(home_local_ned_m, dtype=float)


def check_home(plan: Any, home_enu_m: np.ndarray, max_offset_m: float) -> float:
    """Horizontal distance from the vehicle's home to the plan's take-off point; raises if beyond the limit."""
    off = float(np.linalg.norm(np.asarray(home_enu_m)[:2] - takeoff_ground_enu_m(plan)[:2]))
    if off > max_offset_m:
        raise MissionError(
            f"vehicle home is {off:.1f} m from the plan's take-off point (limit {max_offset_m:g} m): "
            "move the vehicle to the take-off point or re-plan from where it is"
        )
    return off


def fly_offboard(
    link: Link,
    plan: Any,
    log: FlightLog,
    opts: FlightOptions | None = None,
    *,
    status: Callable[[str], None] | None = None,
    progress: Callable[[dict], None] | None = None,
) -> FlightResult:
    """Fly ``plan.after`` in OFFBOARD (PX4) / GUIDED (ArduPilot) with our streamer; see the module docstring."""
    opts = opts or FlightOptions()
    if opts.end not in ("land", "rtl"):
        raise MissionError(f"end: {opts.end!r} is not land or rtl")
    status = status or (lambda text: None)
    fence_items = vehicle_fence_items(link, status)
    s = start_session(link, log, opts, status, "offboard")
    with no_gc_pauses():
        return _fly_offboard(s, link, plan, log, opts, status, progress, fence_items)


def _fly_offboard(
    s: VehicleSession,
    link: Link,
    plan: Any,
    log: FlightLog,
    opts: FlightOptions,
    status,
    progress,
    fence_items: list | None = None,
) -> FlightResult:

    px4 = s.flavour == FLAVOUR_PX4
    flying_mode = "OFFBOARD" if px4 else "GUIDED"
    if s.flavour not in (FLAVOUR_PX4, FLAVOUR_ARDUPILOT):
        raise MissionError(
            f"{link.connection_string}: offboard flight needs a PX4 or ArduPilot autopilot, "
            f"the heartbeat says {s.flavour}"
        )

    plan, limits_info = fit_plan_to_vehicle(s, plan, status)  # the vehicle's own limits: re-timed legs, said so
    log.record("meta", s.now(), limits=limits_info)
    # before anything arms: will the vehicle take the images? (camera_check.py; --no-camera: none asked for)
    capture = check_camera(s, opts.require_camera, False, status, log) and opts.capture
    table = sample_setpoints(plan, opts.rate_hz)
    vlim = plan.config.vehicle
    s.position_feedback_speed_limit_m_s = vlim.max_speed_m_s  # the feedback never flies faster than the plan may
    if px4:  # PX4 adds its own P terms on the errors to the velocity and yaw rate we send: counted through a pass
        read = {**PX4_OWN_GAINS, **limits_info.get("read", {})}
        s.autopilot_position_gain_per_s = (read["MPC_XY_P"], read["MPC_XY_P"], read["MPC_Z_P"])
        s.autopilot_heading_gain_per_s = read["MC_YAW_P"]
    completed = False
    try:
        s.wait(lambda: s.state.pos_ned_m is not None or not px4, 10.0, "LOCAL_POSITION_NED")
        home = px4_home(s, status) if px4 else ardupilot_home(s, opts)
        home_enu = home_enu_of(home, plan)
        dz = home_altitude_discrepancy_m(home, plan)
        if abs(dz) > 5.0:
            status(
                f"home altitude {dz:+.1f} m from the plan's ground (GPS or site altitude): altitudes stay "
                "relative to where the vehicle sits"
            )
        home_local = np.array(home["local_ned_m"], dtype=float)
        try:
            off = check_home(plan, home_enu, opts.max_home_offset_m)
        except MissionError:
            if s.state.armed:
                s.disarm()
            raise
        local = table.local_ned(home_enu, home_local)
        try:
            limits_info["fence"] = arm_fence_guard(s, fence_items, home, table.t_s, local, status, log)
        except MissionError:
            if s.state.armed:
                s.disarm()
            raise
        planned = TableSource.from_local("inspection", table.t_s, local)
        log.record(
            "meta",
            s.now(),
            home_enu_m=home_enu,
            home_local_ned_m=home_local,
            home_offset_m=off,
            duration_s=planned.duration_s,
            plan_start_enu_m=plan.start_enu_m,
            viewpoints=[v.name for v in plan.viewpoints],
            viewpoint_times_s=list(map(float, plan.viewpoint_times_s)),
            hold_s=plan.hold_s,
            capture=plan.config.planning.capture,
            exposure_times_s=list(map(float, plan.exposure_times_s)),
        )
        start = planned.setpoint_at(0.0)
        if px4:
            first = px4_takeoff(s, opts, start, vlim)
        else:
            first = ardupilot_takeoff(s, opts, start, home_local, status)
        # feedforward (mission/flight/stream/feedforward.py): drag and acceleration lag identified on a short out-and-back
        # at the trajectory's start, then a(t + lead) + c v(t + lead) as the acceleration sent
        # the identification measures the vehicle's own response: with our feedback on, its loop would hide the
        # drag deficit (real PX4 crane: drag share 0, then 1.1-1.5 m behind on the 2.8 m/s legs once the feedback
        # was kept within the vehicle's speed); the feedback then corrects what the feedforward leaves
        gains = s.position_feedback_gain_per_s, s.position_offset_gain, s.yaw_feedback_gain_per_s
        s.position_feedback_gain_per_s = s.position_offset_gain = s.yaw_feedback_gain_per_s = 0.0
        try:
            ff = identify_feedforward(s, plan, first, start, home_enu, home_local, opts, status)
        finally:
            s.position_feedback_gain_per_s, s.position_offset_gain, s.yaw_feedback_gain_per_s = gains
        limits_info["feedforward"] = ff
        local_ff = dict(
            local,
            acc_ned_m_s2=feedforward_acceleration(
                table.t_s, local["vel_ned_m_s"], local["acc_ned_m_s2"], ff["c_per_s"], ff["lead_s"]
            ),
        )
        traj: TableSource | PassSpeedSource | HeadingLeadSource = TableSource.from_local(
            "inspection", table.t_s, local_ff
        )
        if plan.hold_s == 0 and len(plan.exposure_times_s):  # flown through: the speed bounded through each pass
            bounds = capture_bounds(plan.config.camera)
            traj = PassSpeedSource(
                traj, plan.exposure_times_s, PASS_WINDOW_S, bounds.pass_limit_m_s, bounds.pass_yaw_limit_rad_s
            )
        heading_lead_s = max(ff["heading_lead_s"] - s.send_ahead_s, 0.0)  # the whole setpoint goes out that early
        heading_accel_s2 = ff.get("heading_accel_lead_s2", 0.0)
        if heading_lead_s > 0 or heading_accel_s2 > 0:
            traj = HeadingLeadSource(traj, heading_lead_s, heading_accel_s2)
        log.record("meta", s.now(), feedforward=ff)
        inner = traj if opts.stall_after_tau_s is None else StallingSource(traj, opts.stall_after_tau_s)
        end = traj.setpoint_at(traj.duration_s)
        assert end is not None  # a table never stalls, nor a heading lead over one
        chain = ChainSource(
            [
                HoldSource("settle", start.pos_ned_m, start.yaw_ned_rad, opts.settle_s),
                inner,
                HoldSource("end", end.pos_ned_m, end.yaw_ned_rad),
            ]
        )
        if capture:
            s.note_first_image()
        t0 = s.switch_stream(chain, ff["next_segment_at_s"])  # at a moment of the vehicle's clock
        t_insp = t0 + chain.start_of("inspection")
        log.record("event", s.now(), text="inspection scheduled", t_inspection_s=t_insp)
        # each IMAGE_START_CAPTURE goes out the camera's latency before its exposure time (the middle of the hover,
        # or the pass when flown through), so that the image is taken there; flown through, from CAPTURE_GATE_S
        # before it as soon as the vehicle is near and quiet enough (capture_gate.py)
        lead_s = plan.config.camera.capture_latency_s
        gate_s = CAPTURE_GATE_S if plan.hold_s == 0 else 0.0
        bounds = capture_bounds(plan.config.camera)
        vp_local = local_viewpoints(plan, home_enu, home_local)
        captures = (
            []
            if not capture
            else [
                (t_insp + float(t) - lead_s - gate_s, t_insp + float(t) - lead_s, k, vp.name)
                for k, (t, vp) in enumerate(zip(plan.exposure_times_s, plan.viewpoints))
            ]
        )
        t_done = t_insp + traj.duration_s + opts.settle_s
        last_progress = [-1.0]

        def flown() -> bool:
            now = s.now() or 0.0
            if s.state.mode != flying_mode:
                raise MissionError(
                    f"the autopilot left {flying_mode} for {s.state.mode} during the flight"
                    + (f": {s.state.last_text}" if s.state.last_text else "")
                )
            while captures and now >= captures[0][0]:
                _, due, k, name = captures[0]
                early = now < due
                if early and not capture_ready(
                    now,
                    s.state.recent_pos,
                    s.state.recent_yaw,
                    vp_local[k],
                    bounds,
                    CAPTURE_GATE_BLUR_SHARE,
                    VIEWPOINT_ACCEPTANCE_M,
                ):
                    break
                captures.pop(0)
                # camera protocol: one image (param3 = 1), sequence number param4; no ACK wait (streaming goes on)
                s.send_command(mavlink.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, k + 1, target_component=s.camera_component)
                log.record("event", now, text="capture request", viewpoint=name, early_s=round(due - now, 3))
            if progress is not None and now - last_progress[0] >= 0.5:
                last_progress[0] = now
                progress({"tau_s": now - t_insp, "duration_s": traj.duration_s, "pos_ned_m": s.state.pos_ned_m})
            return now >= t_done

        s.wait(flown, t_done - (s.now() or 0.0) + 30.0, "the end of the trajectory")
        log.record("event", s.now(), text="inspection flown")
        if capture:
            s.recover_images(len(plan.viewpoints))
        if opts.end == "rtl":
            result = s.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            want = "AUTO.RTL" if px4 else "RTL"
        else:
            result = s.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
            want = "AUTO.LAND" if px4 else "LAND"
        if result != MAV_RESULT_ACCEPTED:
            raise MissionError(f"{want} refused ({RESULT_NAMES.get(result, result)}): {s.state.last_text}")
        s.wait(lambda: s.state.mode == want, 4.0, f"HEARTBEAT in {want}")
        s.stop_stream("mission end: " + want)
        completed = True
        if opts.wait_landed:
            s.wait(lambda: not s.state.armed, 400.0, "landing and disarm")
            log.record("event", s.now(), text="landed and disarmed")
        return FlightResult(
            log,
            s.flavour,
            home_enu,
            home_local,
            t_insp,
            traj.duration_s,
            completed,
            s.state.images,
            s.late_skipped,
            limits=limits_info,
            flown_plan=plan,
        )
    except KeyboardInterrupt:
        s.hold("interrupted (Ctrl-C or SIGTERM)")
        raise
    except LinkLost as exc:
        log.record("event", None, text="link lost")
        account = "the hold could not be sent"
        try:
            account = s.after_link_loss(flying_mode, opts.link_back_wait_s)
        except Exception:  # noqa: BLE001 - best effort: the flight is over either way
            pass
        raise LinkLost(f"{exc}; {account}") from None
    except StreamStalled as exc:
        s.hold("setpoint source stalled")
        raise MissionError(f"{exc}; the vehicle was commanded to hold") from None
    except FenceRefused as exc:
        if s.fence_guard is not None and s.state.armed:  # in flight (the guard is armed once the plan passed it)
            s.hold("setpoint outside the fence")
            raise FenceRefused(f"{exc}; the vehicle was commanded to hold") from None
        raise
    except MissionError:
        if s.state.armed and not completed:
            s.hold("error")
        raise
