"""Fuzzing (issue #12): the built-in SITL and ``mission``'s link take random, corrupted and hostile MAVLink without a
crash or a hang (a short run of bench/fuzz.py's campaigns, sitl/tools/fuzz.py), and one regression test per crash the
fuzzer found. Real sockets, the SITL in its own process for the campaigns; waits on the vehicle's clock or state.
"""

from __future__ import annotations

import math
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from netutil import free_udp_port
from realutil import plan_short

from mavshared.mavlink import mavutil
from sitl.link.endpoint import DIALECTS
from sitl.server import LoopHistogram, SitlServer
from sitl.tools.fuzz import KINDS, SITL_INPUT, Fuzzer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from fuzz_campaigns import SitlUnderTest, client_download, fuzz_sitl, health_check, run_client

FRAMES = 2000


def test_fuzzer_is_seeded_and_makes_every_kind():
    a = Fuzzer(DIALECTS["px4"], 7, SITL_INPUT)
    b = Fuzzer(DIALECTS["px4"], 7, SITL_INPUT)
    frames = [a.frame() for _ in range(500)]
    assert frames == [b.frame() for _ in range(500)]
    assert {k for k, _ in frames} == set(KINDS)
    # valid frames parse back as the messages the SITL acts on
    parser = DIALECTS["px4"].MAVLink(None)
    parser.robust_parsing = True
    names = {m.get_type() for _ in range(300) for m in (parser.parse_buffer(a.frame("valid")[1]) or [])}
    assert len(names & set(SITL_INPUT)) > 15


@pytest.mark.timeout(120)
@pytest.mark.parametrize("flavour,transport", [("px4", "udp"), ("ardupilot", "tcp")])
def test_sitl_serve_survives_fuzz_while_flying(flavour, transport):
    """2,000 frames at a flying ``sitl serve``; then it still answers HEARTBEAT, PARAM_REQUEST_READ and a mission
    upload, its clock runs at its speed-up, and no message made a handler raise."""
    run = fuzz_sitl(flavour, transport, FRAMES, seed=3, speedup=5.0)
    assert not run.setup, run.setup
    assert not run.crashed and not run.hung, (run.problems, run.max_gap_s, run.as_dict())
    assert run.problems == [] and run.handler_errors == {}, run.as_dict()
    assert run.frames == FRAMES and run.packets_in > 0 and run.bad_packets > 0


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    return plan_short(tmp_path_factory.mktemp("fuzz"))


@pytest.mark.timeout(120)
@pytest.mark.parametrize("command", ["upload", "fly"])
def test_mission_against_a_fuzzing_vehicle_fails_with_one_line(plan, command):
    """A "vehicle" that beats a valid HEARTBEAT and otherwise sends only fuzz (claiming its system id): the command
    ends with one ``mission: error:`` line, no traceback, well before its wall limit."""
    port = free_udp_port()
    argv = [command, str(plan), "--connect", f"udp:127.0.0.1:{port}"] + (["--json"] if command == "fly" else [])
    run = run_client(argv, port, seed=5, rate_hz=1000.0, limit_s=60.0, max_frames=FRAMES)
    assert run.ok and not run.crashed and not run.hung, run.as_dict()
    assert run.returncode == 1


@pytest.mark.timeout(60)
def test_download_against_a_fuzzing_vehicle_raises_only_mission_error():
    run = client_download(seed=6, rate_hz=1000.0, max_frames=FRAMES, limit_s=40.0)
    assert run.ok and not run.crashed and not run.hung, run.as_dict()


@pytest.mark.timeout(120)
def test_upload_succeeds_beside_a_noise_source(plan):
    """The built-in SITL and a noise source (other system ids, corrupted frames) on the client's port: the upload
    is verified as without the noise."""
    port = free_udp_port()
    sitl = SitlUnderTest("px4", "udp", 5.0, client_port=port).start()
    try:
        run = run_client(
            ["upload", str(plan), "--connect", f"udp:127.0.0.1:{port}"],
            port,
            seed=8,
            spoof=False,
            rate_hz=1000.0,
            limit_s=60.0,
            vehicle=sitl,
            max_frames=FRAMES,
            expect_ok=True,
        )
    finally:
        sitl.stop()
    assert run.ok and run.returncode == 0, run.as_dict()


# ---------------------------------------------------------------------------------------------- regressions


class _Gcs:
    """pymavlink on the SITL's link; ``ack(cmd)`` waits for that command's COMMAND_ACK (from ``component``)."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=255, source_component=190, dialect="common"
        )
        self.mav = self.conn.mav
        assert self.conn.wait_heartbeat(timeout=10) is not None  # udpin answers only whom it heard

    def ack(self, command: int, component: int = 1, timeout_s: float = 5.0):
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            m = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if m is not None and m.command == command and m.get_srcComponent() == component:
                return m
        return None

    def wait_armable(self, timeout_s: float = 20.0) -> None:
        """Until SYS_STATUS's pre-arm bit says healthy: PX4 refuses arming before its estimate is ready."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            m = self.conn.recv_match(type="SYS_STATUS", blocking=True, timeout=0.2)
            if m is not None and m.onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK:
                return
        raise AssertionError("the pre-arm checks never passed")

    def cmd(self, command: int, *p: float, component: int = 1):
        """Send, and re-send (confirmation counting up, as a GCS does) until its COMMAND_ACK; None after 3."""
        p = list(p) + [0.0] * (7 - len(p))
        for confirmation in range(3):
            self.mav.command_long_send(1, component, command, confirmation, *p)
            ack = self.ack(command, component, timeout_s=3.0)
            if ack is not None:
                return ack
        return None


def _wait(pred, wall_s: float, what: str):
    t_end = time.monotonic() + wall_s
    while time.monotonic() < t_end:
        if pred():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def px4():
    port = free_udp_port()
    srv = SitlServer(autopilot="px4", speedup=5.0, out=f"udp:127.0.0.1:{port}")
    srv.start()
    srv.wait_ready()
    gcs = _Gcs(port)
    yield srv, gcs
    gcs.conn.close()
    srv.stop()


@pytest.mark.timeout(90)
def test_health_check_calls_a_clock_held_past_its_allowance_a_hang(monkeypatch):
    """The fuzz campaigns' health check waits out the built-in SITL's designed hold for a late client (up to
    CLOCK_HOLD_WALL_S), but a clock that stays stopped is a hang: here the SITL's own hold path is kept held (its
    late client never comes, its allowance raised to 60 s) and the check must say so."""
    import sitl.server
    from mission.flight.session.connect import connect

    monkeypatch.setattr(sitl.server, "CLIENT_WAIT_WALL_S", 60.0)
    port = free_udp_port()
    srv = SitlServer(autopilot="px4", speedup=5.0, out=f"udp:127.0.0.1:{port}")
    srv.start()
    srv.wait_ready()
    link = connect(f"udpin:127.0.0.1:{port}", flavour="px4", timeout_s=10.0)
    try:
        assert health_check(link, "px4", 5.0, timeout_s=2.0) == []  # a running clock passes
        late = object()
        srv.autopilot.late_client_setpoint = lambda: late  # the client it waits for never sends
        t0 = time.monotonic()
        problems = health_check(link, "px4", 5.0, timeout_s=2.0)
        assert any(p.startswith("clock at 0.00") for p in problems), problems
        assert srv.client_waits == 1 and time.monotonic() - t0 < 60.0
    finally:
        link.close()
        srv.stop()


@pytest.mark.timeout(60)
def test_non_finite_offboard_setpoints_are_unset_not_flown(px4):
    """Found by the fuzzer: an inf yaw in SET_POSITION_TARGET_LOCAL_NED stopped the SITL's loop (math domain error
    in the attitude setpoint), an inf position turned the physics into NaN. PX4 takes a non-finite field as not
    set (PX4_ISFINITE): the vehicle keeps flying on the finite ones. Altitudes are the vehicle's estimate, which
    its controller holds (the true altitude differs from it by PX4's estimate error, 0.6 m seen)."""
    srv, gcs = px4
    assert gcs.cmd(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    gcs.wait_armable()
    assert gcs.cmd(400, 1).result == 0
    _wait(lambda: -srv.sim.estimate().pos_ned_m[2] > 2.0, 30, "takeoff")
    hold = [float(v) for v in srv.sim.estimate().pos_ned_m]
    sp = {"x": hold[0], "yaw": 0.0, "vx": 0.0}
    stop = threading.Event()

    def stream() -> None:  # 50 Hz, as a client streams, the whole time
        while not stop.is_set():
            gcs.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 0, sp["x"], hold[1], hold[2], sp["vx"], 0, 0, 0, 0, 0, sp["yaw"], 0
            )
            stop.wait(0.02)

    th = threading.Thread(target=stream, daemon=True)
    th.start()
    try:
        t0 = srv.sim_time_s
        _wait(lambda: srv.sim_time_s > t0 + 0.5, 10, "0.5 s of setpoints")
        ack = gcs.cmd(176, 1, 6)
        assert ack is not None and ack.result == 0 and srv.autopilot.mode == "OFFBOARD"
        sp.update(x=math.inf, yaw=math.inf, vx=-math.inf)
        t0 = srv.sim_time_s
        _wait(lambda: srv.sim_time_s > t0 + 2.0 or not srv.running, 10, "2 s of non-finite setpoints")
    finally:
        stop.set()
        th.join(2)
    assert srv.running, srv.error
    s = srv.sim.state
    assert np.all(np.isfinite(s.pos_ned_m)) and np.all(np.isfinite(s.quat_wxyz))
    assert srv.autopilot.mode == "OFFBOARD" and abs(srv.sim.estimate().pos_ned_m[2] - hold[2]) < 0.5


@pytest.mark.timeout(60)
def test_camera_commands_with_non_finite_integer_params_are_denied(px4):
    """Found by the fuzzer: IMAGE_START_CAPTURE with total images = inf, or REQUEST_MESSAGE of message id NaN, to
    the camera component raised (int(inf)) and went unanswered; now DENIED / UNSUPPORTED, as for any bad value."""
    srv, gcs = px4
    ack = gcs.cmd(2000, 0, 0, math.inf, 0, component=100)
    assert ack is not None and ack.result == 2  # MAV_RESULT_DENIED
    ack = gcs.cmd(512, math.nan, component=100)
    assert ack is not None and ack.result == 3  # MAV_RESULT_UNSUPPORTED
    assert srv.autopilot.handler_errors == {}


@pytest.mark.timeout(60)
def test_heartbeat_cannot_be_silenced(px4):
    """Found by the fuzzer: SET_MESSAGE_INTERVAL(HEARTBEAT, -1) stopped the SITL's heartbeat, and every client
    declared the vehicle lost. PX4 refuses it (MavlinkReceiver::set_message_interval)."""
    srv, gcs = px4
    assert gcs.cmd(511, 0, -1).result == 4  # MAV_RESULT_FAILED
    t0, beats = srv.sim_time_s, 0
    while srv.sim_time_s < t0 + 2.5:
        m = gcs.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        beats += m is not None and m.get_srcComponent() == 1
    assert beats >= 2, f"{beats} HEARTBEATs in 2.5 s of vehicle time"


@pytest.mark.timeout(60)
def test_set_home_outside_the_earth_is_denied(px4):
    """Found by the fuzzer: DO_SET_HOME at 1e9 m altitude was taken, and the next CAMERA_IMAGE_CAPTURED could not be
    packed (int32 mm); ArduPilot refuses what Location::check_latlng refuses."""
    srv, gcs = px4
    assert gcs.cmd(179, 0, 0, 0, 0, 31.0, 121.0, 1e9).result == 2  # MAV_RESULT_DENIED
    assert gcs.cmd(179, 0, 0, 0, 0, 95.0, 121.0, 10.0).result == 2
    assert gcs.cmd(179, 0, 0, 0, 0, 31.2304, 121.4737, 12.0).result == 0


def test_loop_histogram_percentiles():
    counts = [0] * 1000
    counts[9] = 98  # 1.0 ms
    counts[49] = 2  # 5.0 ms
    assert LoopHistogram.percentile_ms(counts, 0.5) == pytest.approx(1.0)
    assert LoopHistogram.percentile_ms(counts, 0.99) == pytest.approx(5.0)
    assert LoopHistogram.percentile_ms([0] * 1000, 0.5) is None


@pytest.mark.timeout(60)
def test_udp_peers_are_bounded_and_the_newest_answered(px4):
    """Datagrams from 400 source ports (any host on the network can send them): the SITL answers at most
    MAX_UDP_PEERS of them, the ones heard last, so its sends per message stay bounded and its clock holds (before:
    every one got all the telemetry, 200 ports slowed the clock from 5x to 2.6x, 1,000 to 0.7x: the rate with the
    flood is compared with the rate just before it)."""
    from sitl.link.endpoint import MAX_UDP_PEERS

    srv, gcs = px4
    port = srv.local_address[1]
    hb = gcs.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs.mav)
    # the clock's rate before the flood, on this machine under its load now: the flood's is compared with it (a
    # fixed share of the speed-up failed in a parallel suite run, 2.3x against 3x, with the peers bounded)
    t0, w0 = srv.sim_time_s, time.monotonic()
    _wait(lambda: srv.sim_time_s > t0 + 2.0, 10, "2 s of vehicle time")
    rate_before = (srv.sim_time_s - t0) / (time.monotonic() - w0)
    socks = []
    n0 = srv.endpoint.packets_in
    try:
        # in batches of 50, each heard before the next: 400 at once overflow the socket's receive buffer when the
        # SITL's thread is slow to read (a loaded machine), and the kernel drops the rest
        for batch in range(8):
            for _ in range(50):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.bind(("127.0.0.1", 0))
                s.sendto(hb, ("127.0.0.1", port))
                socks.append(s)
            _wait(lambda: srv.endpoint.packets_in >= n0 + 50 * (batch + 1), 10, f"{50 * (batch + 1)} datagrams in")
        t0, w0 = srv.sim_time_s, time.monotonic()
        _wait(lambda: srv.sim_time_s > t0 + 2.0, 10, "2 s of vehicle time")
        assert (srv.sim_time_s - t0) / (time.monotonic() - w0) > 0.6 * rate_before
        assert len(srv.endpoint.peers) <= MAX_UDP_PEERS == 16
        newest = socks[-1]
        newest.settimeout(5.0)
        assert newest.recv(65535), "the newest peer is answered"
    finally:
        for s in socks:
            s.close()


@pytest.mark.timeout(60)
def test_param_set_out_of_range_is_refused(px4):
    """Found by the fuzzer with the SITL's own parameter names: MPC_TKO_SPEED 0 stopped the loop (division by zero in
    the position smoother), an int parameter at -3.4e38 broke PARAM_REQUEST_LIST for good. Refused now (PX4's own
    metadata range), the current value answered; an in-range value is taken."""
    srv, gcs = px4

    def param_set(name: bytes, value: float) -> float:
        gcs.mav.param_set_send(1, 1, name, value, 9)
        t_end = time.monotonic() + 5
        while time.monotonic() < t_end:
            m = gcs.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if m is not None and m.param_id == name.decode():
                return m.param_value
        raise AssertionError(f"no PARAM_VALUE {name!r}")

    assert param_set(b"MPC_TKO_SPEED", 0.0) == pytest.approx(1.5)
    assert param_set(b"MPC_THR_HOVER", 0.0) == pytest.approx(0.5)
    assert param_set(b"MPC_YAW_MODE", -3.4e38) == 0.0
    assert param_set(b"MPC_TKO_SPEED", 2.0) == pytest.approx(2.0)
    assert gcs.cmd(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    gcs.wait_armable()
    assert gcs.cmd(400, 1).result == 0
    _wait(lambda: -srv.sim.state.pos_ned_m[2] > 1.0 or not srv.running, 30, "takeoff")
    assert srv.running, srv.error
    assert srv.autopilot.handler_errors == {}
