"""Flying the uploaded mission in AUTO from the ground: PX4 arm in AUTO.LOITER + MISSION_START (AUTO.MISSION);
ArduPilot GUIDED, arm, MISSION_START (AUTO); followed until landed and disarmed, MISSION_CURRENT / ITEM_REACHED and
the images logged."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mission.flight.report.flightlog import FlightLog
from mission.flight.session.autopilot_modes import MAV_RESULT_ACCEPTED, RESULT_NAMES
from mission.flight.session.camera_check import check_camera
from mission.flight.session.flight_options import FlightOptions, FlightResult
from mission.flight.session.link import FLAVOUR_PX4, Link, mavlink
from mission.flight.session.session import VehicleSession, start_session
from mission.flight.session.telemetry import LinkLost
from mission.flight.stream.setpoint_stream import no_gc_pauses


def fly_mission(
    link: Link,
    mission_set: Any,
    log: FlightLog,
    opts: FlightOptions | None = None,
    *,
    status: Callable[[str], None] | None = None,
    progress: Callable[[dict], None] | None = None,
    timeout_s: float = 1500.0,
) -> FlightResult:
    """Fly the uploaded mission in AUTO from the ground: PX4 arm + MISSION_START (AUTO.MISSION); ArduPilot GUIDED,
    arm, MISSION_START (AUTO). Waits until it has landed and disarmed (the mission ends in RTL or LAND), logging
    MISSION_CURRENT / ITEM_REACHED and CAMERA_IMAGE_CAPTURED."""
    opts = opts or FlightOptions()
    status = status or (lambda text: None)
    s = start_session(link, log, opts, status, "mission")
    with no_gc_pauses():
        return _fly_mission(s, link, mission_set, log, opts, status, progress, timeout_s)


def _fly_mission(
    s: VehicleSession,
    link: Link,
    mission_set: Any,
    log: FlightLog,
    opts: FlightOptions,
    status,
    progress,
    timeout_s: float,
) -> FlightResult:
    px4 = s.flavour == FLAVOUR_PX4
    seq_offset = 0 if px4 else 1  # ArduPilot's seq 0 is home
    log.record(
        "meta",
        s.now(),
        seq_offset=seq_offset,
        viewpoint_seqs=mission_set.viewpoint_seqs,
        capture_seqs=mission_set.capture_seqs,
        # the straight lines the items fly (site ENU m): the AUTO report's path deviation is measured from them
        checked_lines_enu_m=None
        if mission_set.checked_lines_enu_m is None
        else mission_set.checked_lines_enu_m.round(3).tolist(),
        n_items=len(mission_set.mission),
        # the take-off item: the inspection proper starts when the item after it is current
        takeoff_seq=next(
            (i for i, it in enumerate(mission_set.mission) if it.command == mavlink.MAV_CMD_NAV_TAKEOFF), None
        ),
    )
    # before anything arms: will the vehicle take the mission's images? (camera_check.py)
    capture = bool(mission_set.capture_seqs) and check_camera(s, opts.require_camera, True, status, log)
    try:
        # arm in a mode that holds on the ground (PX4 Hold; ArduCopter GUIDED: AUTO is not armable), then start
        s.arm_in("AUTO.LOITER" if px4 else "GUIDED", opts.arm_timeout_s)
        home = s.read_home()
        log.record(
            "meta",
            s.now(),
            mission_home=home,
            altitude_anchor_amsl_m=getattr(mission_set, "altitude_anchor_amsl_m", None),
        )
        if capture:
            s.note_first_image()
        result = s.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
        if result != MAV_RESULT_ACCEPTED:
            raise MissionError(f"MISSION_START refused ({RESULT_NAMES.get(result, result)}): {s.state.last_text}")
        want = "AUTO.MISSION" if px4 else "AUTO"
        s.wait(lambda: s.state.mode in (want, "AUTO.RTL"), 4.0, f"HEARTBEAT in {want}")
        t_started = s.now() or 0.0
        log.record("event", t_started, text="mission started")
        last = [-1.0]
        total = len(mission_set.mission)

        def done() -> bool:
            now = s.now() or 0.0
            if progress is not None and now - last[0] >= 0.5:
                last[0] = now
                cur = s.state.mission_current
                progress({"seq": None if cur is None else cur - seq_offset, "total": total, "images": s.state.images})
            return s.state.landed_state == 1 and not s.state.armed

        s.wait(done, timeout_s, "the mission to end with the vehicle landed and disarmed")
        log.record("event", s.now(), text="mission flown")
        duration = (s.now() or t_started) - t_started  # MISSION_START to landed and disarmed
        # a CAMERA_IMAGE_CAPTURED lost on the way (real PX4 under load: 2 of 18 forwarded images never
        # came, the camera had taken all 18): asked for again by index, as the camera protocol provides
        if capture:
            s.recover_images(len(mission_set.capture_seqs))
        return FlightResult(
            log, s.flavour, None, np.array(home["local_ned_m"]), t_started, duration, True, s.state.images, 0
        )
    except KeyboardInterrupt:
        s.hold("interrupted (Ctrl-C or SIGTERM)")
        raise
    except LinkLost:
        raise
    except MissionError:
        if s.state.armed:
            s.hold("error")
        raise
