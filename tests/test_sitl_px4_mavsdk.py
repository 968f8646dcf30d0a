"""PX4 flavour of the built-in SITL flown by the real C++ MAVSDK (``mavsdk`` 4.x native binding) and by pymavlink,
over real UDP sockets on free ports. No mocks: the SITL runs in-process in its thread, the clients talk UDP.

Waits are on the vehicle's state (telemetry) and the simulated clock; wall-clock timeouts are only a safety net.
"""

from __future__ import annotations

import contextlib
import math
import time

import pytest
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.offboard import Offboard, PositionNedYaw, VelocityNedYaw
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry
from netutil import free_udp_port

from mavshared.mavlink import mavutil
from sitl.server import SitlServer

SPEEDUP = 5.0
HOME = (31.2304, 121.4737, 10.0)

#: the autopilot-true PX4 flavour flies like PX4 SIH: its true position wanders from its estimate (and so from where it
#: is told to go) by 0.85 m RMS, as the real one's does against SIH's ground truth (docs/sitl.md, PX4 flavour), and
#: its offboard tracking error reaches 1-2 m (the real one's on the default crane: 1.03-2.10 m)
PX4_WANDER_M = 2.5
PX4_TRACKING_M = 2.0


def wait_until(pred, wall_timeout_s: float, what: str, poll_s: float = 0.02):
    """Poll ``pred`` (vehicle state / sim clock) until true; the wall timeout is only a safety net."""
    t_end = time.monotonic() + wall_timeout_s
    while time.monotonic() < t_end:
        v = pred()
        if v:
            return v
        time.sleep(poll_s)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def px4_sitl():
    port = free_udp_port()
    srv = SitlServer(autopilot="px4", speedup=SPEEDUP, out=f"udp:127.0.0.1:{port}", home=HOME)
    srv.start()
    srv.wait_ready()
    yield srv, port
    srv.stop()


def _mission_items_available() -> bool:
    try:
        import sitl.mission.executor  # noqa: F401
        import sitl.mission.server  # noqa: F401
    except ImportError:
        return False
    return True


@contextlib.contextmanager
def mavsdk_autopilot(port: int):
    """A MAVSDK ground station listening on ``port``; yields the SITL autopilot it discovers, destroyed after."""
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert mav.add_any_connection(f"udpin://0.0.0.0:{port}").name == "SUCCESS"
        system = mav.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover the SITL autopilot"
        yield system
    finally:
        mav.destroy()


@pytest.mark.timeout(120)
def test_mavsdk_takeoff_mission_offboard_circle_land(px4_sitl):
    """MAVSDK: health_all_ok, arm, takeoff, mission_raw upload + fly to completion (needs sitl.mission.server /
    sitl.mission.executor from the mission-server engineer), offboard circle with set_position_velocity_ned, land."""
    srv, port = px4_sitl
    ap = srv.autopilot
    with mavsdk_autopilot(port) as system:
        tel, act, off, mis = Telemetry(system), Action(system), Offboard(system), MissionRaw(system)

        wait_until(tel.health_all_ok, 20, "health_all_ok")
        # PX4 refuses arming until its estimate is ready (sitl.autopilot.arming): MAVSDK says when
        wait_until(lambda: tel.health().is_armable, 20, "is_armable")
        h = tel.health()
        assert h.is_global_position_ok and h.is_home_position_ok and h.is_local_position_ok and h.is_armable
        home = tel.home()
        assert abs(home.latitude_deg - HOME[0]) < 1e-5 and abs(home.longitude_deg - HOME[1]) < 1e-5

        act.arm()
        wait_until(tel.armed, 10, "armed")
        act.takeoff()
        wait_until(lambda: tel.flight_mode() == FlightMode.TAKEOFF, 10, "TAKEOFF mode")
        wait_until(lambda: tel.flight_mode() == FlightMode.HOLD, 30, "HOLD after takeoff")
        assert abs(tel.position().relative_altitude_m - 2.5) < 0.4  # MIS_TAKEOFF_ALT default
        # EXTENDED_SYS_STATE (landed state) may trail the mode change by a message period on a busy run
        wait_until(lambda: tel.landed_state() == LandedState.IN_AIR, 5, "landed state IN_AIR")

        # ---- mission (mission-server engineer's modules) ----
        if _mission_items_available():
            lat0, lon0 = HOME[0], HOME[1]
            dlat = 15.0 / 111_320.0
            dlon = 15.0 / (111_320.0 * math.cos(math.radians(lat0)))
            items = [
                MissionItem(0, 6, 16, 1, 1, 0.0, 0.0, 0.0, math.nan, int((lat0 + dlat) * 1e7), int(lon0 * 1e7), 6.0, 0),
                MissionItem(
                    1, 6, 16, 0, 1, 0.0, 0.0, 0.0, math.nan, int((lat0 + dlat) * 1e7), int((lon0 + dlon) * 1e7), 6.0, 0
                ),
            ]
            mis.upload_mission(items)
            downloaded = mis.download_mission()
            assert [(i.seq, i.command, i.x, i.y) for i in downloaded] == [(i.seq, i.command, i.x, i.y) for i in items]
            progress = []
            mis.subscribe_mission_progress(lambda p, _ud: progress.append((p.current, p.total)))
            mis.start_mission()
            wait_until(lambda: tel.flight_mode() == FlightMode.MISSION, 10, "MISSION mode")
            # pause (MAVSDK: HOLD) after the first waypoint, then resume: the leg restarts from where it stopped
            wait_until(lambda: any(c >= 1 for c, _ in progress), 60, "first waypoint reached")
            mis.pause_mission()
            wait_until(lambda: tel.flight_mode() == FlightMode.HOLD, 10, "HOLD on pause")
            t_pause = srv.sim_time_s
            wait_until(lambda: srv.sim_time_s - t_pause > 3.0, 10, "3 s sim in HOLD")
            v = tel.position_velocity_ned().velocity
            assert math.hypot(v.north_m_s, v.east_m_s) < 0.5
            mis.start_mission()
            wait_until(lambda: tel.flight_mode() == FlightMode.MISSION, 10, "MISSION mode again")
            # finished = the last item reported reached (MAVSDK: current == total after MISSION_ITEM_REACHED)
            wait_until(lambda: any(c == t == 2 for c, t in progress), 60, "mission finished")

            # reached within NAV_ACC_RAD (2 m, PX4's multicopter default), then the vehicle holds (mission executor's choice of
            # hold point: where the last item was accepted)
            def holding_near_last_wp():
                pv = tel.position_velocity_ned()
                p, v = pv.position, pv.velocity
                return math.hypot(p.north_m - 15.0, p.east_m - 15.0) < 2.5 and math.hypot(v.north_m_s, v.east_m_s) < 0.3

            wait_until(holding_near_last_wp, 30, "holding near the last waypoint")
            assert tel.flight_mode() == FlightMode.MISSION
        else:
            pytest.fail("sitl.mission.server / sitl.mission.executor not importable: mission part not flown")

        # ---- offboard circle (radius 5 m about the current point, 2 m/s) ----
        pv = tel.position_velocity_ned().position
        c_n, c_e, alt_d = pv.north_m - 5.0, pv.east_m, -6.0
        radius, speed = 5.0, 2.0
        omega = speed / radius

        def circle_sp(t):
            a = omega * t
            return (
                PositionNedYaw(c_n + radius * math.cos(a), c_e + radius * math.sin(a), alt_d, 0.0),
                VelocityNedYaw(-speed * math.sin(a), speed * math.cos(a), 0.0, 0.0),
            )

        off.set_position_velocity_ned(*circle_sp(0.0))
        off.start()
        wait_until(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 10, "OFFBOARD mode")
        t0 = srv.sim_time_s
        period = 2 * math.pi / omega
        errs = []
        while srv.sim_time_s - t0 < period:
            t = srv.sim_time_s - t0
            off.set_position_velocity_ned(*circle_sp(t))
            p = tel.position_velocity_ned().position
            if t > 3.0:
                errs.append(abs(math.hypot(p.north_m - c_n, p.east_m - c_e) - radius))
            time.sleep(0.02)
        assert errs and max(errs) < PX4_TRACKING_M, f"circle radius error {max(errs):.2f} m"
        assert tel.flight_mode() == FlightMode.OFFBOARD
        off.stop()
        wait_until(lambda: tel.flight_mode() == FlightMode.HOLD, 10, "HOLD after offboard.stop")

        act.land()
        wait_until(lambda: tel.flight_mode() == FlightMode.LAND, 10, "LAND mode")
        wait_until(lambda: tel.landed_state() == LandedState.ON_GROUND, 60, "on ground")
        wait_until(lambda: not tel.armed(), 30, "auto-disarm after landing")
        assert ap.mode == "AUTO.LAND"  # PX4 keeps the last mode across landing


# ---------------------------------------------------------------------------------------------- pymavlink checks
def _gcs(port: int):
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=245, source_component=190, dialect="common"
    )
    # A test that waits on the sim clock does not read the socket meanwhile; at 5x the SITL sends ~1400
    # datagrams/s, so drain before every command (_cmd) or the ACK can be dropped by a full receive buffer.
    return conn


def _cmd(gcs, command: int, *params: float):
    """Drain the receive buffer, send COMMAND_LONG, return its COMMAND_ACK."""
    _drain(gcs)
    p = list(params) + [0.0] * (7 - len(params))
    gcs.mav.command_long_send(1, 1, command, 0, *p)
    return _ack(gcs, command)


def _ack(gcs, command: int, wall_timeout_s: float = 5.0):
    t_end = time.monotonic() + wall_timeout_s
    while time.monotonic() < t_end:
        m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if m is not None and m.command == command:
            return m
    raise AssertionError(f"no COMMAND_ACK for {command}")


def _heartbeat_mode(gcs, wall_timeout_s: float = 5.0):
    """The autopilot's next HEARTBEAT (component 1; the vehicle's camera, component 100, sends its own)."""
    t_end = time.monotonic() + wall_timeout_s
    while time.monotonic() < t_end:
        m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=max(0.01, t_end - time.monotonic()))
        if m is not None and m.get_srcComponent() == 1:
            return m
    raise AssertionError("no autopilot HEARTBEAT")


def _drain(gcs):
    while gcs.recv_match(blocking=False) is not None:
        pass


def _wait_armable(gcs, wall_timeout_s: float = 20.0) -> None:
    """Until SYS_STATUS says the pre-arm checks pass (the PREARM_CHECK bit's health, as PX4's Commander sets it):
    PX4 refuses arming before its estimate is ready."""
    t_end = time.monotonic() + wall_timeout_s
    while time.monotonic() < t_end:
        m = gcs.recv_match(type="SYS_STATUS", blocking=True, timeout=0.2)
        if m is not None and m.onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK:
            return
    raise AssertionError("the pre-arm checks never passed")


def _arm_takeoff(srv, gcs, alt_m=5.0):
    hb = _heartbeat_mode(gcs)
    assert (hb.autopilot, hb.type, hb.base_mode, hb.custom_mode, hb.system_status) == (12, 2, 29, 50593792, 3)
    _wait_armable(gcs)
    assert _cmd(gcs, 400, 1, 0, 0, 0, 0, 0, 0).result == 0
    assert _cmd(gcs, 22, 0, 0, 0, 0, 0, 0, HOME[2] + alt_m).result == 0
    wait_until(lambda: srv.autopilot.mode == "AUTO.LOITER" and not srv.autopilot.landed, 30, "hold after takeoff")


@pytest.mark.timeout(60)
def test_px4_offboard_refused_without_stream_then_loss_failsafe(px4_sitl):
    """OFFBOARD is refused in the air without setpoints (TEMPORARILY_REJECTED + PX4's STATUSTEXT); with a stream it
    is accepted; when the stream stops the vehicle fails safe 5.0 s (SIM time) after the last setpoint, as the real
    SIH did (4.92-5.30 s in 5 runs, whatever COM_OF_LOSS_T 1-3 s and COM_FAIL_ACT_T 2-5 s), "Failsafe activated";
    COM_OBL_RC_ACT 4 (Land, not measured): Hold, then Land after COM_FAIL_ACT_T."""
    srv, port = px4_sitl
    ap = srv.autopilot
    gcs = _gcs(port)
    _arm_takeoff(srv, gcs)
    _drain(gcs)
    ack = _cmd(gcs, 176, 129, 6, 0, 0, 0, 0, 0)
    assert ack.result == 1  # MAV_RESULT_TEMPORARILY_REJECTED
    texts = [t for _, _, t in ap.statustexts]
    assert "Switching to Offboard is currently not available" in texts
    assert ap.mode == "AUTO.LOITER"

    # failsafe action Land after a 2 s hold delay (INT32 param bytewise-encoded, as MAVSDK/QGC send it to PX4)
    import struct

    gcs.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", struct.unpack("<f", struct.pack("<i", 4))[0], 6)
    gcs.mav.param_set_send(1, 1, b"COM_FAIL_ACT_T", 2.0, 9)
    wait_until(lambda: ap.p("COM_OBL_RC_ACT") == 4 and ap.p("COM_FAIL_ACT_T") == 2.0, 5, "failsafe params")
    # stream position setpoints at ~10 Hz of SIM time (mask 3576: position only)
    mask = 0b0000110111111000
    t_next = srv.sim_time_s
    sent = 0
    accepted = False
    last_sent_sim_s = None
    while True:
        now = srv.sim_time_s
        if now >= t_next:
            gcs.mav.set_position_target_local_ned_send(0, 1, 1, 1, mask, 3.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
            last_sent_sim_s = srv.sim_time_s
            sent += 1
            t_next = now + 0.1
            if sent == 3:
                accepted = _cmd(gcs, 176, 129, 6, 0, 0, 0, 0, 0).result == 0
            if sent >= 40:
                break
        time.sleep(0.002)
    assert accepted
    assert ap.mode == "OFFBOARD"
    # last setpoint sent; the failsafe must come 5 s after it, on the sim clock
    wait_until(lambda: ap.mode != "OFFBOARD", 20, "offboard loss failsafe")
    t_switch = next(t for t, e in reversed(ap.events) if e.startswith("mode OFFBOARD ->"))
    delay = t_switch - last_sent_sim_s
    assert 4.95 <= delay <= 5.15, f"failsafe {delay:.3f} s after the last setpoint"
    assert "Failsafe activated" in [t for _, _, t in ap.statustexts]
    assert ap.mode == "AUTO.LOITER"  # Hold first (PX4 failsafe hold delay COM_FAIL_ACT_T)
    hb = wait_until(
        lambda: (lambda m: m if m.custom_mode == 50593792 else None)(_heartbeat_mode(gcs)),
        10,
        "HEARTBEAT with AUTO.LOITER",
    )
    assert hb.base_mode == 157
    wait_until(lambda: ap.mode == "AUTO.LAND", 10, "failsafe action Land")
    t_land = next(t for t, e in reversed(ap.events) if e == "mode AUTO.LOITER -> AUTO.LAND")
    assert abs(t_land - t_switch - 2.0) < 0.05


def test_px4_offboard_loss_position_action_without_rc_descends_and_lands(px4_sitl):
    """Real PX4 SIH, COM_OBL_RC_ACT 0 (Position, the default) and no RC: HEARTBEAT OFFBOARD and the vehicle holding
    for ~5 s after the last setpoint, "Failsafe activated", then POSCTL shown while it descends (0.6-0.7 m/s) and
    lands, "Landing detected", "Disarmed by landing" 2 s later, and disarmed it shows OFFBOARD again."""
    srv, port = px4_sitl
    ap = srv.autopilot
    gcs = _gcs(port)
    _arm_takeoff(srv, gcs, alt_m=3.0)
    mask = 0b0000110111111000  # position only
    for k in range(30):
        gcs.mav.set_position_target_local_ned_send(0, 1, 1, 1, mask, 0.0, 0.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0)
        t_last = srv.sim_time_s
        if k == 3:
            assert _cmd(gcs, 176, 129, 6, 0, 0, 0, 0, 0).result == 0
        t0 = srv.sim_time_s
        wait_until(lambda: srv.sim_time_s >= t0 + 0.1, 5, "0.1 s")
    assert ap.mode == "OFFBOARD"
    wait_until(lambda: srv.sim_time_s >= t_last + 4.8, 20, "4.8 s")
    assert ap.mode == "OFFBOARD" and srv.sim.state.pos_ned_m[2] < -1.5 and not ap.landed  # still flying it
    wait_until(lambda: ap.mode == "POSCTL", 5, "the failsafe action")
    z0, t1 = float(srv.sim.state.pos_ned_m[2]), srv.sim_time_s
    wait_until(lambda: srv.sim_time_s >= t1 + 1.5, 5, "1.5 s")
    assert 0.4 <= (float(srv.sim.state.pos_ned_m[2]) - z0) / (srv.sim_time_s - t1) <= 1.2  # descending
    wait_until(lambda: not ap.armed, 30, "landed and disarmed")
    texts = [t for _, _, t in ap.statustexts]
    assert texts.index("Failsafe activated") < texts.index("Landing detected") < texts.index("Disarmed by landing")
    assert ap.mode == "OFFBOARD"
    hb = wait_until(
        lambda: (lambda m: m if not m.base_mode & 128 else None)(_heartbeat_mode(gcs)), 10, "a disarmed HEARTBEAT"
    )
    assert hb.custom_mode == 6 << 16


@pytest.mark.timeout(60)
def test_px4_protocol_basics(px4_sitl):
    """REQUEST_MESSAGE(148) -> AUTOPILOT_VERSION (recorded capabilities) then ACK; SET_MESSAGE_INTERVAL; unknown
    command -> UNSUPPORTED; PARAM read/set; time_boot_ms follows the SIM clock."""
    srv, port = px4_sitl
    gcs = _gcs(port)
    _heartbeat_mode(gcs)
    _drain(gcs)
    gcs.mav.command_long_send(1, 1, 512, 0, 148, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)
    av = gcs.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=5)
    assert av is not None and av.capabilities == 59647 and av.uid == 5283920058631409231
    assert _ack(gcs, 512).result == 0
    # EXTENDED_SYS_STATE at 1 Hz (MAVSDK's first SET_MESSAGE_INTERVAL) -> 5 Hz
    assert _cmd(gcs, 511, 245, 200000, 0, 0, 0, 0, 0).result == 0
    _drain(gcs)
    t0 = srv.sim_time_s
    n = 0
    while srv.sim_time_s - t0 < 2.0:
        if gcs.recv_match(type="EXTENDED_SYS_STATE", blocking=True, timeout=0.2) is not None:
            n += 1
    assert 8 <= n <= 13, n
    assert _cmd(gcs, 511, 245, -1, 0, 0, 0, 0, 0).result == 0
    _drain(gcs)
    t0 = srv.sim_time_s
    msgs = []
    while srv.sim_time_s - t0 < 2.0:  # read continuously (a sleeping client overflows its UDP buffer at 5x)
        m = gcs.recv_match(blocking=True, timeout=0.1)
        if m is not None:
            msgs.append(m.get_type())
    assert "EXTENDED_SYS_STATE" not in msgs and "HEARTBEAT" in msgs
    assert _cmd(gcs, 31000, 0, 0, 0, 0, 0, 0, 0).result == 3  # MAV_RESULT_UNSUPPORTED
    # parameters
    gcs.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
    pv = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
    assert pv.param_id == "MIS_TAKEOFF_ALT" and abs(pv.param_value - 2.5) < 1e-6
    gcs.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.0, 9)
    pv = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
    assert pv.param_id == "COM_OF_LOSS_T" and abs(pv.param_value - 2.0) < 1e-6
    assert srv.autopilot.p("COM_OF_LOSS_T") == 2.0
    gcs.mav.param_request_list_send(1, 1)
    names = {}
    n_params = len(srv.autopilot.params)
    t_end = time.monotonic() + 5
    while time.monotonic() < t_end and len(names) < n_params:
        m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is not None:
            names[m.param_id] = m
    assert {
        "COM_OF_LOSS_T",
        "COM_OBL_RC_ACT",
        "MIS_TAKEOFF_ALT",
        "MPC_XY_CRUISE",
        "RTL_RETURN_ALT",
        "NAV_ACC_RAD",
    } <= set(names)
    assert names["COM_OBL_RC_ACT"].param_type == 6  # INT32, bytewise-encoded like PX4
    import struct

    as_float = struct.unpack("<f", struct.pack("<i", 4))[0]  # what MAVSDK sends for set_param_int(.., 4) on PX4
    gcs.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", as_float, 6)
    wait_until(lambda: srv.autopilot.p("COM_OBL_RC_ACT") == 4, 5, "int param set bytewise")
    # the mission executor's parameters are the autopilot's: a PARAM_SET reaches the next mission
    gcs.mav.param_set_send(1, 1, b"MPC_YAWRAUTO_MAX", 30.0, 9)
    wait_until(lambda: srv.autopilot.p("MPC_YAWRAUTO_MAX") == 30.0, 5, "MPC_YAWRAUTO_MAX set")
    assert math.isclose(srv.autopilot._make_executor().yaw_rate_rad_s, math.radians(30.0))
    # timestamps are simulated time
    att = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=5)
    assert abs(att.time_boot_ms / 1000.0 - srv.sim_time_s) < 0.5


@pytest.mark.timeout(90)
def test_px4_global_int_offboard_then_rtl(px4_sitl):
    """SET_POSITION_TARGET_GLOBAL_INT (relative alt, position only) in OFFBOARD, COMMAND_INT DO_REPOSITION, then RTL
    with RTL_RETURN_ALT set through PARAM_SET: climb, return home, land, auto-disarm."""
    srv, port = px4_sitl
    ap = srv.autopilot
    gcs = _gcs(port)
    _arm_takeoff(srv, gcs, alt_m=5.0)
    gcs.mav.param_set_send(1, 1, b"RTL_RETURN_ALT", 8.0, 9)
    wait_until(lambda: ap.p("RTL_RETURN_ALT") == 8.0, 5, "param set")
    lat = int(round(HOME[0] * 1e7))
    lon = int(round((HOME[1] + 12.0 / (111_320.0 * math.cos(math.radians(HOME[0])))) * 1e7))
    mask = 0b0000110111111000  # position only
    t_next, sent = srv.sim_time_s, 0
    while True:
        now = srv.sim_time_s
        if now >= t_next:
            gcs.mav.set_position_target_global_int_send(0, 1, 1, 6, mask, lat, lon, 5.0, 0, 0, 0, 0, 0, 0, 0, 0)
            sent += 1
            t_next = now + 0.1
            if sent == 2:
                assert _cmd(gcs, 176, 129, 6, 0, 0, 0, 0, 0).result == 0
            s = srv.sim.state
            if sent > 2 and abs(s.pos_ned_m[1] - 12.0) < 0.3 and abs(s.pos_ned_m[2] + 5.0) < 0.3:
                break
            assert now < 60, "did not reach the global target"
        time.sleep(0.002)
    assert ap.mode == "OFFBOARD"
    # COMMAND_INT DO_REPOSITION (MAVSDK goto_location): 8 m north of home at 6 m relative -> AUTO.LOITER there;
    # PX4 (Commander.cpp) needs param2 = MAV_DO_REPOSITION_FLAGS_CHANGE_MODE to change mode, else UNSUPPORTED
    lat_n = int(round((HOME[0] + 8.0 / 111_320.0) * 1e7))
    _drain(gcs)
    gcs.mav.command_int_send(1, 1, 6, 192, 0, 0, -1, 0, 0, math.nan, lat_n, int(round(HOME[1] * 1e7)), 6.0)
    assert _ack(gcs, 192).result == 3 and ap.mode == "OFFBOARD"
    _drain(gcs)
    gcs.mav.command_int_send(1, 1, 6, 192, 0, 0, -1, 1, 0, math.nan, lat_n, int(round(HOME[1] * 1e7)), 6.0)
    assert _ack(gcs, 192).result == 0
    assert ap.mode == "AUTO.LOITER"
    wait_until(lambda: math.dist(srv.sim.state.pos_ned_m, (8.0, 0.0, -6.0)) < PX4_WANDER_M, 30, "reposition target")
    assert _cmd(gcs, 20, 0, 0, 0, 0, 0, 0, 0).result == 0
    assert ap.mode == "AUTO.RTL"
    wait_until(lambda: -srv.sim.state.pos_ned_m[2] > 7.7, 30, "RTL climb to RTL_RETURN_ALT")
    wait_until(lambda: not ap.armed, 60, "RTL landing and disarm")
    s = srv.sim.state
    assert math.hypot(s.pos_ned_m[0], s.pos_ned_m[1]) < PX4_WANDER_M and s.pos_ned_m[2] > -0.1
    assert ap.mode == "AUTO.RTL"


@pytest.mark.timeout(120)
def test_mavsdk_recorded_mission_from_ground_with_rtl(px4_sitl):
    """The recording's mission (NAV_TAKEOFF frame 6, NAV_WAYPOINT frame 6, NAV_RETURN_TO_LAUNCH frame 2) started from
    the ground with MAVSDK; MAVSDK's param plugin sets RTL_RETURN_ALT (float) and COM_OBL_RC_ACT (int, bytewise).
    PX4 switches to AUTO.RTL for the RTL item, lands at home and disarms."""
    from mavsdk.plugins.param import Param

    srv, port = px4_sitl
    ap = srv.autopilot
    with mavsdk_autopilot(port) as system:
        tel, act, mis, par = Telemetry(system), Action(system), MissionRaw(system), Param(system)
        wait_until(tel.health_all_ok, 20, "health_all_ok")
        # PX4 refuses arming until its estimate is ready (sitl.autopilot.arming): MAVSDK says when
        wait_until(lambda: tel.health().is_armable, 20, "is_armable")
        par.set_param_float("RTL_RETURN_ALT", 15.0)
        par.set_param_int("COM_OBL_RC_ACT", 5)
        # no cone (rtl.cpp computeReturnAltitude): the climb to RTL_RETURN_ALT wherever RTL starts; with the
        # default 45 deg it starts within RTL_MIN_DIST (10 m) of home here and would keep its 12 m
        par.set_param_int("RTL_CONE_ANG", 0)
        assert abs(par.get_param_float("RTL_RETURN_ALT") - 15.0) < 1e-6
        assert par.get_param_int("COM_OBL_RC_ACT") == 5 and ap.p("COM_OBL_RC_ACT") == 5
        items = [  # as in px4_sih_mavsdk_session (3.32 s)
            MissionItem(0, 6, 22, 1, 1, 0.0, 0.0, 0.0, math.nan, 312304000, 1214737000, 10.0, 0),
            MissionItem(1, 6, 16, 0, 1, 0.0, 0.0, 0.0, math.nan, 312305000, 1214737000, 12.0, 0),
            MissionItem(2, 2, 20, 0, 1, 0.0, 0.0, 0.0, math.nan, 0, 0, 0.0, 0),
        ]
        mis.upload_mission(items)
        act.arm()
        wait_until(tel.armed, 10, "armed")
        modes = set()
        mis.start_mission()
        wait_until(
            lambda: modes.add(tel.flight_mode()) or tel.flight_mode() == FlightMode.RETURN_TO_LAUNCH,
            60,
            "RTL after the mission",
        )
        assert FlightMode.MISSION in modes
        wait_until(lambda: not tel.armed(), 90, "landed at home and disarmed")
        p = tel.position_velocity_ned().position
        assert math.hypot(p.north_m, p.east_m) < PX4_WANDER_M and p.down_m > -1.0  # the estimate, landed
        assert ap.mode == "AUTO.RTL"
        track = srv.truth_log.as_arrays()["pos_ned_m"]
        # flew to the waypoint 11.1 m north: PX4 accepts it within NAV_ACC_RAD (2 m) of its estimate and goes on
        # (PositionSmoothing brakes into RTL from there); the truth is the estimate's 0.5 m away at most here
        assert track[:, 0].max() > 11.1 - 2.0 - 0.5
        assert -track[:, 2].max() > -0.5 and -track[:, 2].min() > 14.5  # RTL climbed to RTL_RETURN_ALT (15 m)


@pytest.mark.timeout(120)
def test_px4_command_results_as_commander_gives_them(px4_sitl):
    """PX4's Commander.cpp / Navigator results (not the recording, which has only ACCEPTED): ARM_DISARM rounds param1;
    a disarm in the air is TEMPORARILY_REJECTED; MISSION_START without a mission is DENIED with its text, and with
    one it arms; DO_SET_MODE AUTO without a sub mode means Mission, an unknown sub mode is TEMPORARILY_REJECTED;
    NAV_TAKEOFF below the vehicle does not descend."""
    from mavshared.mission_item import FRAME_GLOBAL_RELATIVE_ALT_INT, MISSION_TYPE_MISSION
    from mavshared.mission_item import MissionItem as OurItem
    from mission.flight.session.connect import connect
    from mission.flight.transfer.upload import upload

    srv, port = px4_sitl
    ap = srv.autopilot
    gcs = _gcs(port)
    _heartbeat_mode(gcs)
    assert _cmd(gcs, 300, 0, 0, 0, 0, 0, 0, 0).result == 2  # DENIED
    texts = lambda: [t for _, _, t in ap.statustexts]  # noqa: E731  (what went out as STATUSTEXT)
    assert "Mission start denied! No valid mission" in texts()
    assert _cmd(gcs, 176, 129, 4, 0, 0, 0, 0, 0).result == 1  # AUTO + sub 0 = Mission: no mission to switch to
    assert _cmd(gcs, 176, 129, 4, 9, 0, 0, 0, 0).result == 1
    assert "Unsupported auto mode" in texts()
    _wait_armable(gcs)
    assert _cmd(gcs, 400, 0.6, 0, 0, 0, 0, 0, 0).result == 0 and ap.armed  # lroundf(0.6) = 1: arm
    assert _cmd(gcs, 400, 0.4, 0, 0, 0, 0, 0, 0).result == 0 and not ap.armed
    _arm_takeoff(srv, gcs, alt_m=6.0)
    assert _cmd(gcs, 400, 0, 0, 0, 0, 0, 0, 0).result == 1 and ap.armed  # in the air: TEMPORARILY_REJECTED
    z_before = srv.sim.state.pos_ned_m[2]
    assert _cmd(gcs, 22, 0, 0, 0, math.nan, math.nan, math.nan, HOME[2] + 2.0).result == 0
    wait_until(lambda: "Already higher than takeoff altitude" in texts(), 5, "the text (it follows the ACK)")
    t0 = srv.sim_time_s
    wait_until(lambda: srv.sim_time_s > t0 + 3.0, 10, "3 s of sim time")
    assert srv.sim.state.pos_ned_m[2] < z_before + 0.2  # held its altitude (NED: down is +)
    assert _cmd(gcs, 21, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    wait_until(lambda: not ap.armed, 60, "landing and disarm")
    # with a mission on board, MISSION_START from the ground arms and starts it
    gcs.close()
    link = connect(f"udpin:127.0.0.1:{port}", flavour="px4", timeout_s=10.0)
    try:
        wp = OurItem(
            seq=0,
            frame=FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=16,
            current=1,
            autocontinue=1,
            param1=0.0,
            param2=0.5,
            param3=0.0,
            param4=math.nan,
            x=int(round(HOME[0] * 1e7)),
            y=int(round(HOME[1] * 1e7)),
            z=3.0,
            mission_type=MISSION_TYPE_MISSION,
        )
        upload(link, [wp], MISSION_TYPE_MISSION)
        link.mav.command_long_send(1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = link.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        assert ack is not None and ack.command == 300 and ack.result == 0
        assert ap.armed and ap.mode == "AUTO.MISSION"
        assert "Armed by mission start" in texts()
    finally:
        link.close()
