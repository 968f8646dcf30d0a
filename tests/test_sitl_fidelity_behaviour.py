"""Issue #10: the built-in SITL's flavours behave at the MAVLink level as the real binaries do (measured on PX4 SIH
752ecd3d1b and ArduCopter 90700977c5 with ad-hoc pymavlink probes through harness.real_sitl.RealAutopilot,
speed-up 5; figures in docs/sitl.md "ArduCopter boot, readiness and RC mode switch" and "PX4 RTL safe points"):
ArduCopter's boot phases and RC mode switch, PX4's RTL safe-point frames. Real UDP, pymavlink GCS; waits on the
vehicle's messages and simulated clock (wall timeouts are safety nets only).
"""

from __future__ import annotations

import math

import pytest
from netutil import free_udp_port
from test_sitl_ardupilot_pymavlink import Gcs

from sitl.autopilot.ardupilot.boot import AP_BOOT_REAL_S
from sitl.server import SitlServer

HOME = (31.2304, 121.4737, 10.0)
GUIDED, STABILIZE = 4, 0
MAV_STATE_BOOT, MAV_STATE_STANDBY = 1, 3


def _sitl(flavour: str, speedup: float, **kw):
    """The GCS listens first: it hears the vehicle from its first HEARTBEAT (time_boot_ms 0)."""
    port = free_udp_port()
    gcs = Gcs(port)
    srv = SitlServer(autopilot=flavour, speedup=speedup, out=f"udp:127.0.0.1:{port}", home=HOME, **kw)
    srv.start()
    srv.wait_ready()
    return srv, gcs


def _phase_s(phase: str, ekf_delay_s: float) -> float:
    return ekf_delay_s * AP_BOOT_REAL_S[phase] / AP_BOOT_REAL_S["ready"]


def test_ardupilot_boot_heartbeat_no_space_and_a_guided_set_while_booting_is_lost():
    """Real ArduCopter, a client from power-on: HEARTBEAT system_status MAV_STATE_BOOT, MISSION_COUNT answered
    MAV_MISSION_NO_SPACE with "Only 0 items are supported", GUIDED accepted and shown, then STABILIZE once booted
    (init); a GUIDED after the RC switch's first reading stays."""
    delay = 10.0
    srv, gcs = _sitl("ardupilot", 1.0, ekf_ready_delay_s=delay)
    try:
        hb = gcs.heartbeat()
        assert hb.system_status == MAV_STATE_BOOT and srv.sim_time_s < _phase_s("boot_end", delay)
        n0 = len(gcs.seen)
        gcs.conn.mav.mission_count_send(1, 1, 3, 0)
        ack = gcs.wait(
            lambda: next((m for _, m in gcs.seen[n0:] if m.get_type() == "MISSION_ACK"), None), 5, "MISSION_ACK"
        )
        assert ack.type == 4  # MAV_MISSION_NO_SPACE
        gcs.wait(lambda: "Only 0 items are supported" in gcs.texts_since(n0), 5, "the STATUSTEXT")
        assert gcs.command(176, 1, GUIDED).result == 0 and srv.autopilot.mode == "GUIDED"
        assert srv.sim_time_s < _phase_s("boot_end", delay)
        booted = gcs.wait(
            lambda: next(
                (m for _, m in gcs.seen[n0:] if m.get_type() == "HEARTBEAT" and m.system_status == MAV_STATE_STANDBY),
                None,
            ),
            5,
            "booted HEARTBEAT",
        )
        assert booted.custom_mode == STABILIZE and "ArduPilot Ready" in gcs.texts_since(n0)
        gcs.wait(lambda: srv.sim_time_s > _phase_s("rc_switch", delay) + 0.05, 5, "the RC switch's reading")
        assert gcs.command(176, 1, GUIDED).result == 0
        n1 = len(gcs.seen)
        hb = gcs.wait(lambda: next((m for _, m in gcs.seen[n1:] if m.get_type() == "HEARTBEAT"), None), 5, "HB")
        assert hb.custom_mode == GUIDED
        # MISSION_COUNT is taken once booted
        n2 = len(gcs.seen)
        gcs.conn.mav.mission_count_send(1, 1, 2, 0)
        req = gcs.wait(
            lambda: next((m for _, m in gcs.seen[n2:] if m.get_type() in ("MISSION_REQUEST", "MISSION_ACK")), None),
            5,
            "req",
        )
        assert req.get_type() == "MISSION_REQUEST"
    finally:
        srv.stop()


def test_ardupilot_rc_mode_switch_puts_a_guided_back_in_stabilize_once():
    """Real ArduCopter: GUIDED accepted at 2.451 s of boot, the RC mode switch's first reading (FLTMODE6, STABILIZE,
    from copter.parm) put it back in STABILIZE at 2.642 s; later GUIDEDs stay. The client keeps asking for GUIDED
    (as mission fly's arm_in does): the switch reverts it once, at its reading."""
    delay = 10.0
    srv, gcs = _sitl("ardupilot", 1.0, ekf_ready_delay_s=delay)
    try:
        t_rc = _phase_s("rc_switch", delay)
        while srv.sim_time_s < t_rc + 0.3:
            gcs.conn.mav.command_long_send(1, 1, 176, 0, 1, GUIDED, 0, 0, 0, 0, 0)
            gcs.pump(0.01)
        reverts = [(t, text) for t, text in srv.autopilot.events if text == "mode GUIDED -> STABILIZE"]
        assert len(reverts) >= 2  # at the end of boot (init) and at the RC switch's reading
        assert reverts[-1][0] == pytest.approx(t_rc, abs=0.011)  # the 10 ms control period
        assert "RC mode switch" in [text for _, text in srv.autopilot.events]
        assert srv.autopilot.mode == "GUIDED"
    finally:
        srv.stop()


def test_ardupilot_readiness_phases_arming_refusals_and_home():
    """Real ArduCopter: arming refused in every mode until the EKF origin ("Arm: AHRS: waiting for home"; STABILIZE
    too), HOME_POSITION requests ACCEPTED but unanswered until then; at the origin GPS_GLOBAL_ORIGIN, HOME_POSITION and
    "EKF3 IMU0 origin set"; then STABILIZE arms while GUIDED is refused with "Arm: Need Position Estimate" until
    "EKF3 IMU0 is using GPS" (real: origin at 19.9 s, GPS at 41.3 s; here the same fractions of ekf_ready_delay_s)."""
    delay = 10.0
    srv, gcs = _sitl("ardupilot", 5.0, ekf_ready_delay_s=delay)
    try:
        gcs.wait(lambda: srv.sim_time_s > _phase_s("rc_switch", delay) + 0.1, 10, "booted")
        n0 = len(gcs.seen)
        ack = gcs.command(400, 1)
        assert ack.result == 4 and srv.sim_time_s < _phase_s("origin", delay)
        gcs.wait(lambda: "Arm: AHRS: waiting for home" in gcs.texts_since(n0), 5, "the refusal")
        assert gcs.command(512, 242).result == 0  # REQUEST_MESSAGE HOME_POSITION
        gcs.pump(0.2)
        assert not [m for _, m in gcs.seen[n0:] if m.get_type() in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN")]
        gcs.wait(lambda: "EKF3 IMU0 origin set" in gcs.texts_since(n0), 10, "the origin")
        gcs.pump(0.1)
        types = [m.get_type() for _, m in gcs.seen[n0:]]
        assert "GPS_GLOBAL_ORIGIN" in types and "HOME_POSITION" in types
        assert gcs.command(176, 1, GUIDED).result == 0
        n1 = len(gcs.seen)
        assert gcs.command(400, 1).result == 4
        gcs.wait(lambda: "Arm: Need Position Estimate" in gcs.texts_since(n1), 5, "GUIDED refusal")
        assert srv.sim_time_s < delay
        assert gcs.command(176, 1, STABILIZE).result == 0
        assert gcs.command(400, 1).result == 0  # STABILIZE needs no position estimate
        assert gcs.command(400, 0).result == 0
    finally:
        srv.stop()


def _upload_rally(gcs: Gcs, frame: int, lat: float, lon: float, alt_m: float) -> None:
    n0 = len(gcs.seen)
    gcs.conn.mav.mission_count_send(1, 1, 1, 2)
    sent = False
    while True:
        gcs.pump(0.02)
        msgs = [m for _, m in gcs.seen[n0:]]
        if any(m.get_type() == "MISSION_ACK" for m in msgs):
            assert [m.type for m in msgs if m.get_type() == "MISSION_ACK"] == [0]
            return
        if not sent and any(m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT") for m in msgs):
            gcs.conn.mav.mission_item_int_send(
                1, 1, 0, frame, 5100, 0, 1, 0, 0, 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)), alt_m, 2
            )
            sent = True


def _rtl_from(srv: SitlServer, gcs: Gcs, north: float) -> tuple[float, float]:
    """Take off (NAV_TAKEOFF then arm, as on the real SIH), hold ``north`` m north of home (DO_REPOSITION), RTL;
    where it landed (north, east m)."""
    assert gcs.command(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    assert gcs.command(400, 1).result == 0
    gcs.wait(lambda: srv.autopilot.mode == "AUTO.LOITER" and not srv.autopilot.landed, 20, "the take-off")
    lat = HOME[0] + north / 111_195.0
    assert gcs.command(192, -1, 1, 0, math.nan, lat, HOME[1], math.nan).result == 0
    gcs.wait(lambda: abs(srv.sim.state.pos_ned_m[0] - north) < 1.0, 30, "the reposition")
    assert gcs.command(20).result == 0
    gcs.wait(lambda: not srv.autopilot.armed, 30, "the RTL's landing")
    n, e = srv.sim.state.pos_ned_m[:2]
    return float(n), float(e)


def _frame_texts(srv: SitlServer, t_from: float, t_to: float) -> list[tuple[float, int]]:
    return [
        (t, sev)
        for t, sev, text in srv.autopilot.statustexts
        if text == "RTL: unsupported MAV_FRAME" and t_from <= t < t_to
    ]


def test_px4_rtl_safe_point_frames():
    """Real PX4 SIH (navigator rtl.cpp setSafepointAsDestination at 752ecd3d1b): a rally point in frame 6 gives the
    critical "RTL: unsupported MAV_FRAME" every 2.0 s of vehicle time (measured 2.00-2.02 s, disarmed and flying) and
    RTL does not use it; frames 0 and 3 give no complaint and RTL returns to the closest safe point (RTL_TYPE 0)."""
    srv, gcs = _sitl("px4", 20.0, params={"RTL_RETURN_ALT": 5.0})
    try:
        gcs.wait(lambda: srv.sim_time_s > 1.0, 5, "running")
        north = HOME[0] + 15.0 / 111_195.0  # 15 m north of home
        _upload_rally(gcs, 6, north, HOME[1], 5.0)
        t0 = srv.sim_time_s
        gcs.wait(lambda: srv.sim_time_s > t0 + 10.0, 10, "10 s of vehicle time")
        texts = _frame_texts(srv, t0, t0 + 10.0)
        assert len(texts) == 5 and {sev for _, sev in texts} == {2}
        assert [round(b - a, 3) for (a, _), (b, _) in zip(texts, texts[1:])] == [2.0] * 4
        assert "RTL: unsupported MAV_FRAME\t" in gcs.texts_since(0)  # on the wire too (PX4 ends its texts with a tab)
        # RTL ignores the frame-6 point: from 12 m north (3 m from the point) it goes home
        # (landing accuracy is the flavour's controller's: within 2.5 m here, the two places are 15 m apart)
        assert _rtl_from(srv, gcs, north=12.0) == pytest.approx((0.0, 0.0), abs=2.5)
        # frame 3: no complaint, and RTL lands at the point, the closest safe point
        _upload_rally(gcs, 3, north, HOME[1], 5.0)
        t1 = srv.sim_time_s
        assert _rtl_from(srv, gcs, north=12.0) == pytest.approx((15.0, 0.0), abs=2.5)
        assert _frame_texts(srv, t1 + 0.05, srv.sim_time_s) == []
    finally:
        srv.stop()


#: real PX4 SIH (752ecd3d1b) from a fresh boot, arming asked every 0.5 s of its clock: TEMPORARILY_REJECTED up to
#: 3.29 s, accepted from 3.80 s at speed-up 5 (4.04 and 4.15 s in two boots at speed-up 1), no STATUSTEXT heard
#: on the links without a ground station's heartbeat; Commander::arm's refusal text is
#: "Arming denied: Resolve system health failures first" (PX4 ends it with a tab)
PX4_REFUSED_UNTIL_S, PX4_ARMED_BY_S = 3.29, 4.15
PREARM_CHECK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK (MAVLink common.xml)


def test_px4_refuses_arming_until_its_estimate_is_ready():
    """A GCS that arms at once is refused (TEMPORARILY_REJECTED, Commander's text, SYS_STATUS's pre-arm bit clear)
    until the vehicle time at which the real PX4 SIH armed; asked again every 0.25 s it is accepted between the real
    one's last refusal and its latest acceptance."""
    srv, gcs = _sitl("px4", 5.0)
    try:
        gcs.wait(lambda: "SYS_STATUS" in gcs.last, 5, "SYS_STATUS")
        assert not gcs.last["SYS_STATUS"].onboard_control_sensors_health & PREARM_CHECK
        n0 = len(gcs.seen)
        ack = gcs.command(400, 1)
        assert ack.result == 1 and not srv.autopilot.armed  # MAV_RESULT_TEMPORARILY_REJECTED
        gcs.wait(lambda: any(t.startswith("Arming denied: ") for t in gcs.texts_since(n0)), 5, "the text on the wire")
        assert "Arming denied: Resolve system health failures first" in [t for _, _, t in srv.autopilot.statustexts]
        while True:
            t_asked = srv.sim_time_s
            if gcs.command(400, 1).result == 0:
                break
            assert t_asked < PX4_ARMED_BY_S
            gcs.wait(lambda: srv.sim_time_s > t_asked + 0.25, 5, "0.25 s of vehicle time")
        assert PX4_REFUSED_UNTIL_S <= t_asked <= PX4_ARMED_BY_S and srv.autopilot.armed
        n1 = len(gcs.seen)
        gcs.wait(lambda: any(m.get_type() == "SYS_STATUS" for _, m in gcs.seen[n1:]), 5, "SYS_STATUS")
        assert gcs.last["SYS_STATUS"].onboard_control_sensors_health & PREARM_CHECK
    finally:
        srv.stop()


def test_the_products_arming_waits_for_the_px4_estimate(tmp_path):
    """Our client's arm_in (mission/flight/session/vehicle_commands.py), started as soon as the vehicle is heard,
    retries the refusals on the vehicle's clock and arms once PX4 accepts: within one retry period (1 s of vehicle
    time) after the estimate is ready, never before."""
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.session.connect import connect
    from mission.flight.session.flight_options import FlightOptions
    from mission.flight.session.session import start_session
    from sitl.autopilot.arming import PX4_ESTIMATE_READY_S

    port = free_udp_port()
    srv = SitlServer(autopilot="px4", speedup=5.0, out=f"udp:127.0.0.1:{port}", home=HOME)
    srv.start()
    try:
        link = connect(f"udp:127.0.0.1:{port}", flavour="px4", timeout_s=15.0)
        try:
            log = FlightLog.create(tmp_path / "arm.jsonl", keep=True)
            s = start_session(link, log, FlightOptions(), lambda text: None, "arming")
            assert srv.sim_time_s < PX4_ESTIMATE_READY_S  # the client is up before the estimate
            s.arm_in("AUTO.LOITER", 30.0)
            armed_at = next(r["t"] for r in log.of("event") if r["text"] == "armed in AUTO.LOITER")
            # one retry period, one HEARTBEAT period (1 s: the armed state is confirmed from it), arm_in's 0.3 s look
            # at the mode it armed in, 0.2 s for the exchanges
            assert PX4_ESTIMATE_READY_S <= armed_at <= PX4_ESTIMATE_READY_S + 1.0 + 1.0 + 0.3 + 0.2
            s.disarm_on_ground()
        finally:
            link.close()
    finally:
        srv.stop()
