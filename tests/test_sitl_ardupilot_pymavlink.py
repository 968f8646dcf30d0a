"""ArduPilot (ArduCopter) flavour of the built-in SITL flown with pymavlink over real UDP, as in the reference
recording ardupilot_copter_pymavlink_session: streams only after SET_MESSAGE_INTERVAL, GUIDED, arming refused until
the (simulated) EKF is ready, auto-disarm without takeoff, NAV_TAKEOFF, streamed targets, GUID_TIMEOUT, LAND, and
a mission flown in AUTO after MISSION_START from the ground.

Waits are on telemetry and the simulated clock; wall-clock timeouts are only a safety net.
"""

from __future__ import annotations

import math
import time

import pytest
from netutil import free_udp_port

from mavshared.mavlink import mavutil
from sitl.server import SitlServer

SPEEDUP = 8.0
EKF_DELAY_S = 6.0
HOME = (31.2304, 121.4737, 10.0)


class Gcs:
    """pymavlink client that keeps reading (so its UDP buffer never overflows) and remembers the latest messages."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=255, source_component=190, dialect="ardupilotmega"
        )
        self.last: dict[str, object] = {}
        self.seen: list[tuple[float, object]] = []

    def pump(self, wall_s: float = 0.02) -> None:
        t_end = time.monotonic() + wall_s
        while True:
            m = self.conn.recv_match(blocking=True, timeout=max(0.0, t_end - time.monotonic()) or 0.001)
            if m is None:
                if time.monotonic() >= t_end:
                    return
                continue
            self.last[m.get_type()] = m
            self.seen.append((time.monotonic(), m))
            if time.monotonic() >= t_end:
                return

    def wait(self, pred, wall_timeout_s: float, what: str):
        t_end = time.monotonic() + wall_timeout_s
        while time.monotonic() < t_end:
            self.pump()
            v = pred()
            if v:
                return v
        raise AssertionError(f"timed out waiting for {what}")

    def command(self, cmd: int, *params: float, wall_timeout_s: float = 5.0):
        p = list(params) + [0.0] * (7 - len(params))
        n0 = len(self.seen)
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)

        def acked():
            for _, m in self.seen[n0:]:
                if m.get_type() == "COMMAND_ACK" and m.command == cmd:
                    return m
            return None

        return self.wait(acked, wall_timeout_s, f"COMMAND_ACK {cmd}")

    def texts_since(self, n0: int) -> list[str]:
        return [m.text for _, m in self.seen[n0:] if m.get_type() == "STATUSTEXT"]

    def heartbeat(self):
        n0 = len(self.seen)
        return self.wait(
            lambda: next((m for _, m in self.seen[n0:] if m.get_type() == "HEARTBEAT"), None), 5, "HEARTBEAT"
        )


@pytest.fixture
def ap_sitl():
    port = free_udp_port()
    srv = SitlServer(
        autopilot="ardupilot", speedup=SPEEDUP, out=f"udp:127.0.0.1:{port}", home=HOME, ekf_ready_delay_s=EKF_DELAY_S
    )
    srv.start()
    srv.wait_ready()
    gcs = Gcs(port)
    yield srv, gcs
    srv.stop()


def _request_streams(gcs: Gcs) -> None:
    # the recording's requests: LOCAL_POSITION_NED 20 Hz, GLOBAL_POSITION_INT 10 Hz, POSITION_TARGET_LOCAL_NED 10 Hz
    for msg_id, interval_us in ((32, 50000), (33, 100000), (85, 100000), (1, 500000), (24, 500000)):
        assert gcs.command(511, msg_id, interval_us).result == 0


def _wait_armable_and_arm(srv, gcs: Gcs) -> list[float]:
    """Try to arm every 0.5 s of SIM time like the recording's client; returns sim times of the refusals."""
    refusals = []
    while True:
        n0 = len(gcs.seen)
        t_cmd = srv.sim_time_s
        ack = gcs.command(400, 1)
        if ack.result == 0:
            return refusals
        assert ack.result == 4  # MAV_RESULT_FAILED, as ArduCopter answered in the recording
        gcs.wait(lambda: "Arm: Need Position Estimate" in gcs.texts_since(n0), 5, "refusal STATUSTEXT")
        refusals.append(t_cmd)
        t0 = srv.sim_time_s
        gcs.wait(lambda: srv.sim_time_s - t0 > 0.5, 5, "0.5 s sim")
        assert srv.sim_time_s < EKF_DELAY_S + 5, "arming never accepted"


@pytest.mark.timeout(90)
def test_ardupilot_guided_streams_timeout_land(ap_sitl):
    srv, gcs = ap_sitl
    ap = srv.autopilot
    hb = gcs.heartbeat()
    assert (hb.autopilot, hb.type, hb.base_mode, hb.custom_mode) == (3, 2, 81, 0)
    # nothing but HEARTBEAT / STATUSTEXT until streams are requested
    t0 = srv.sim_time_s
    gcs.wait(lambda: srv.sim_time_s - t0 > 1.5, 5, "1.5 s sim")
    assert {m.get_type() for _, m in gcs.seen} <= {"HEARTBEAT", "STATUSTEXT"}
    _request_streams(gcs)

    assert gcs.command(176, 1, 4).result == 0  # GUIDED
    hb = gcs.wait(lambda: (lambda m: m if m and m.custom_mode == 4 else None)(gcs.last.get("HEARTBEAT")), 5, "GUIDED")
    assert hb.base_mode == 89

    refusals = _wait_armable_and_arm(srv, gcs)
    assert refusals, "arming should be refused before the EKF is ready"
    assert all(t < EKF_DELAY_S + 0.05 for t in refusals)
    assert srv.sim_time_s >= EKF_DELAY_S
    gcs.wait(lambda: "LOCAL_POSITION_NED" in gcs.last and "GLOBAL_POSITION_INT" in gcs.last, 5, "position streams")

    # no takeoff -> ArduCopter disarms after DISARM_DELAY (10 s)
    t_arm = srv.sim_time_s
    gcs.wait(lambda: not ap.armed, 10, "auto-disarm")
    assert 9.5 <= srv.sim_time_s - t_arm <= 10.6

    assert gcs.command(400, 1).result == 0
    assert gcs.command(22, 0, 0, 0, 0, 0, 0, 10.0).result == 0
    gcs.wait(lambda: gcs.last["GLOBAL_POSITION_INT"].relative_alt > 9600, 20, "10 m")
    assert ap.mode == "GUIDED"
    hb = gcs.heartbeat()
    assert hb.base_mode == 217 and hb.system_status == 4

    # stream pos+vel targets north at 2 m/s (type_mask 3520, as the recording), 10 Hz of sim time, then stop
    x0 = gcs.last["LOCAL_POSITION_NED"].x
    t_start = srv.sim_time_s
    t_next = t_start
    last_sent = None
    while srv.sim_time_s - t_start < 4.0:
        now = srv.sim_time_s
        if now >= t_next:
            x = x0 + 2.0 * (now - t_start)
            gcs.conn.mav.set_position_target_local_ned_send(0, 1, 1, 1, 3520, x, 0.0, -10.0, 2.0, 0, 0, 0, 0, 0, 0, 0)
            last_sent = (srv.sim_time_s, x)
            t_next = now + 0.1
        gcs.pump(0.005)
    t_last, x_last = last_sent
    # GUID_TIMEOUT: the last velocity is flown on for 3 s, then the vehicle stops and holds
    gcs.wait(lambda: srv.sim_time_s - t_last > 2.5, 5, "2.5 s after the last target")
    lp = gcs.last["LOCAL_POSITION_NED"]
    assert abs(lp.vx - 2.0) < 0.3, f"still flying the last velocity: vx={lp.vx:.2f}"
    gcs.wait(lambda: any(e == "guided timeout" for _, e in ap.events), 5, "guided timeout")
    t_timeout = next(t for t, e in ap.events if e == "guided timeout")
    assert 2.95 <= t_timeout - t_last <= 3.15
    gcs.wait(lambda: srv.sim_time_s - t_last > 8.0, 10, "8 s after the last target")
    lp = gcs.last["LOCAL_POSITION_NED"]
    assert math.hypot(lp.vx, lp.vy) < 0.3
    assert 4.0 < lp.x - x_last < 10.0, f"stopped {lp.x - x_last:.1f} m past the last target (recording ~6 m)"

    # targets are ignored outside GUIDED
    assert gcs.command(176, 1, 5).result == 0  # LOITER
    x_hold = gcs.last["LOCAL_POSITION_NED"].x
    for _ in range(5):
        gcs.conn.mav.set_position_target_local_ned_send(0, 1, 1, 1, 3576, x_hold + 20, 0, -10, 0, 0, 0, 0, 0, 0, 0, 0)
        gcs.pump(0.02)
    t0 = srv.sim_time_s
    gcs.wait(lambda: srv.sim_time_s - t0 > 3.0, 5, "3 s sim")
    assert abs(gcs.last["LOCAL_POSITION_NED"].x - x_hold) < 1.0

    assert gcs.command(176, 1, 9).result == 0  # LAND
    gcs.wait(lambda: not ap.armed, 40, "landed and disarmed")
    assert gcs.last["GLOBAL_POSITION_INT"].relative_alt < 300
    # the first HEARTBEAT read after the disarm can be one sent before it (a loaded machine reads late): the one
    # that says disarmed must say LAND and standby
    n0 = len(gcs.seen)
    hb = gcs.wait(
        lambda: next((m for _, m in gcs.seen[n0:] if m.get_type() == "HEARTBEAT" and not m.base_mode & 128), None),
        5,
        "a disarmed HEARTBEAT",
    )
    assert (hb.base_mode, hb.custom_mode, hb.system_status) == (89, 9, 3)


@pytest.mark.timeout(90)
@pytest.mark.parametrize("last_cmd", [21, 20], ids=["NAV_LAND", "NAV_RETURN_TO_LAUNCH"])
def test_ardupilot_mission_start_from_ground(ap_sitl, last_cmd):
    """Recording's AUTO flow: upload (seq 0 home placeholder, NAV_TAKEOFF, NAV_WAYPOINT, NAV_LAND) answered with the
    old MISSION_REQUEST, arm in GUIDED, MAV_CMD_MISSION_START -> AUTO; flown to the landing (needs the mission-server
    engineer's sitl.mission.server / sitl.mission.executor)."""
    pytest.importorskip("sitl.mission.executor")
    srv, gcs = ap_sitl
    ap = srv.autopilot
    gcs.heartbeat()
    _request_streams(gcs)
    assert gcs.command(176, 1, 4).result == 0
    gcs.wait(lambda: srv.sim_time_s > EKF_DELAY_S, 5, "EKF ready")
    lat0, lon0 = HOME[0], HOME[1]
    lat1 = int(round((lat0 + 12.0 / 111_320.0) * 1e7))
    items = [
        (0, 0, 16, 0, 0, 0.0),
        (1, 6, 22, 0, 0, 6.0),
        (2, 6, 16, lat1, int(lon0 * 1e7), 6.0),
        (3, 6, 21, lat1, int(lon0 * 1e7), 0.0) if last_cmd == 21 else (3, 3, 20, 0, 0, 0.0),
    ]
    gcs.conn.mav.mission_count_send(1, 1, len(items), 0)
    sent = set()

    def upload_done():
        for _, m in gcs.seen:
            t = m.get_type()
            if t in ("MISSION_REQUEST", "MISSION_REQUEST_INT") and m.seq not in sent:
                seq, frame, cmd, x, y, z = items[m.seq]
                gcs.conn.mav.mission_item_int_send(1, 1, seq, frame, cmd, 0, 1, 0, 0, 0, 0, x, y, z, 0)
                sent.add(m.seq)
            if t == "MISSION_ACK":
                return m
        return None

    ack = gcs.wait(upload_done, 10, "MISSION_ACK")
    assert ack.type == 0
    assert any(m.get_type() == "MISSION_REQUEST" for _, m in gcs.seen)  # ArduPilot asks with the old message
    assert gcs.command(400, 1).result == 0
    assert gcs.command(300, 0, 0).result == 0
    hb = gcs.wait(lambda: (lambda m: m if m and m.custom_mode == 3 else None)(gcs.last.get("HEARTBEAT")), 5, "AUTO")
    assert hb.base_mode == 217
    gcs.wait(lambda: gcs.last["GLOBAL_POSITION_INT"].relative_alt > 5000, 30, "mission takeoff")
    reached = lambda: sorted({m.seq for _, m in gcs.seen if m.get_type() == "MISSION_ITEM_REACHED"})  # noqa: E731
    gcs.wait(lambda: 2 in reached(), 40, "waypoint reached")
    gcs.wait(lambda: not ap.armed, 60, "mission landing and disarm")
    lp = gcs.last["LOCAL_POSITION_NED"]
    assert (abs(lp.x - 12.0) if last_cmd == 21 else abs(lp.x)) < 2.0 and lp.z > -0.5
    assert ap.mode == "AUTO"  # ArduCopter flies LAND and RTL items inside AUTO


@pytest.mark.timeout(30)
def test_ardupilot_request_data_stream(ap_sitl):
    """MAVProxy-style REQUEST_DATA_STREAM (MAV_DATA_STREAM_POSITION at 5 Hz) starts GLOBAL_POSITION_INT."""
    srv, gcs = ap_sitl
    gcs.heartbeat()
    gcs.conn.mav.request_data_stream_send(1, 1, 6, 5, 1)
    gcs.wait(lambda: "GLOBAL_POSITION_INT" in gcs.last, 5, "GLOBAL_POSITION_INT")
    n0 = sum(1 for _, m in gcs.seen if m.get_type() == "GLOBAL_POSITION_INT")
    t0 = srv.sim_time_s
    gcs.wait(lambda: srv.sim_time_s - t0 > 4.0, 5, "4 s sim")
    n = sum(1 for _, m in gcs.seen if m.get_type() == "GLOBAL_POSITION_INT") - n0
    assert 16 <= n <= 24, n
    gcs.conn.mav.request_data_stream_send(1, 1, 6, 0, 0)
    gcs.pump(0.2)
    n1 = len(gcs.seen)
    t0 = srv.sim_time_s
    gcs.wait(lambda: srv.sim_time_s - t0 > 2.0, 5, "2 s sim")
    assert not any(m.get_type() == "GLOBAL_POSITION_INT" for _, m in gcs.seen[n1:])
