"""sitl.link.endpoint / sitl.server / sitl.cli over real sockets: PX4-style udp out + answering the peer, udpin, tcpin,
garbage bytes and malformed frames ignored without crashing, clean stop, speed-up pacing, CLI errors."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from netutil import free_port

from mavshared.mavlink import common as mavlink2
from mavshared.mavlink import mavutil
from sitl.link.endpoint import EndpointError, MavlinkEndpoint, parse_url
from sitl.server import SitlServer


def _recv_until(ep: MavlinkEndpoint, pred, wall_timeout_s=3.0):
    t_end = time.monotonic() + wall_timeout_s
    got = []
    while time.monotonic() < t_end:
        ep.wait_readable(0.05)
        for m in ep.poll():
            got.append(m)
            if pred(m):
                return m, got
    raise AssertionError(f"not received; got {[m.get_type() for m in got]}")


def test_parse_url_forms_and_errors():
    assert parse_url("udp:127.0.0.1:14540").kind == "udpout"
    assert parse_url("udpin:0.0.0.0:14550").kind == "udpin"
    assert parse_url("udpin://0.0.0.0:14550").port == 14550
    assert parse_url("tcpin:127.0.0.1:5760").kind == "tcpin"
    for bad in ("serial:/dev/ttyS0", "udp:host", "udp:host:x", "14540", "udp:1.2.3.4:70000"):
        with pytest.raises(EndpointError):
            parse_url(bad)


def test_udp_out_answers_learned_peer_and_ignores_garbage():
    """PX4 style: sends to the configured port AND answers a second peer that talks to it; garbage is dropped."""
    gcs_port = free_port()
    gcs = MavlinkEndpoint(f"udpin:127.0.0.1:{gcs_port}", source_system=245, source_component=190)
    veh = MavlinkEndpoint(f"udp:127.0.0.1:{gcs_port}")
    other = MavlinkEndpoint(f"udp:127.0.0.1:{veh.local_address[1]}", source_system=246)
    try:
        veh.send(veh.mav.heartbeat_encode(2, 12, 29, 0, 3))
        _recv_until(gcs, lambda m: m.get_type() == "HEARTBEAT")
        # garbage, a truncated MAVLink 2 frame, a frame with a bad CRC, then a good message
        other.send_bytes(os.urandom(300))
        other.send_bytes(b"\xfd\x09\x00\x00\x00\x01\x01")
        good = other.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(other.mav)
        other.send_bytes(good[:-2] + bytes([good[-2] ^ 0xFF, good[-1]]))
        other.send(other.mav.heartbeat_encode(6, 8, 0, 0, 0))
        m, _ = _recv_until(veh, lambda m: m.get_type() == "HEARTBEAT")
        assert m.get_srcSystem() == 246
        assert veh.bad_packets >= 1
        # the vehicle now answers the learned peer too
        veh.send(veh.mav.heartbeat_encode(2, 12, 29, 0, 3))
        _recv_until(other, lambda m: m.get_type() == "HEARTBEAT")
        _recv_until(gcs, lambda m: m.get_type() == "HEARTBEAT")
    finally:
        for e in (gcs, veh, other):
            e.close()


def test_tcpin_serves_a_client():
    port = free_port(socket.SOCK_STREAM)
    veh = MavlinkEndpoint(f"tcpin:127.0.0.1:{port}", flavour="ardupilot")
    try:
        cli = socket.create_connection(("127.0.0.1", port), timeout=2)
        mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        # junk that opens a bogus MAVLink 1 frame (0xFE, length 0xFD): the stream must resynchronise
        hb = mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav)
        cli.sendall(b"junk\x00\xfe\xfd" + hb * 30)
        _recv_until(veh, lambda m: m.get_type() == "HEARTBEAT")
        veh.send(veh.mav.heartbeat_encode(2, 3, 89, 0, 3))
        cli.settimeout(2)
        data = cli.recv(1024)
        parser = mavlink2.MAVLink(None)
        msgs = parser.parse_buffer(data)
        assert msgs and msgs[0].get_type() == "HEARTBEAT" and msgs[0].autopilot == 3
        cli.close()
        veh.poll()  # client gone: dropped without raising
    finally:
        veh.close()


@pytest.mark.timeout(30)
def test_server_survives_garbage_and_stops_cleanly():
    port = free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245, source_component=190)
    srv = SitlServer(speedup=10.0, out=f"udp:127.0.0.1:{port}")
    srv.start()
    assert srv.wait_ready()
    try:
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None and hb.autopilot == 12
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(50):
            raw.sendto(os.urandom(int.from_bytes(os.urandom(1), "little") + 1), ("127.0.0.1", srv.local_address[1]))
        # a well-formed COMMAND_LONG with NaN/huge params for every handled command must not crash the loop
        cmds = (400, 22, 21, 20, 176, 300, 511, 512, 179, 192, 178)
        for cmd in cmds:
            gcs.mav.command_long_send(1, 1, cmd, 0, math.nan, 1e30, -1e30, math.nan, math.inf, -math.inf, math.nan)
        # ... and each is answered with a COMMAND_ACK (a GCS would otherwise time out and retry), except as PX4's
        # Commander does: ARM_DISARM with a param1 that is not 0/1 (here NaN) gets a critical STATUSTEXT, no ACK
        acked: set[int] = set()
        texts: list[str] = []
        answered = set(cmds) - {400}
        t_end = time.monotonic() + 5.0  # keep reading so the client's UDP buffer does not overflow
        while time.monotonic() < t_end and not (answered <= acked and texts):
            m = gcs.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.05)
            if m is not None and m.get_type() == "COMMAND_ACK":
                acked.add(m.command)
            elif m is not None and m.text.startswith("Unsupported ARM_DISARM param: nan"):
                texts.append(m.text)
        assert answered <= acked, f"no COMMAND_ACK for {sorted(answered - acked)}"
        assert 400 not in acked and texts == ["Unsupported ARM_DISARM param: nan\t"]
        raw.close()
        gcs.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
        t_end = time.monotonic() + 5
        got = None
        while time.monotonic() < t_end and got is None:
            m = gcs.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=0.2)
            got = m
        assert got is not None, "SITL stopped answering after garbage"
        assert srv.running and srv.error is None
        assert srv.endpoint.bad_packets > 0
    finally:
        srv.stop()
    assert not srv.running
    assert srv.endpoint.closed


@pytest.mark.timeout(30)
def test_speedup_paces_sim_time():
    """Sim time runs K times wall time; timestamps in telemetry are sim time."""
    port = free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245, source_component=190)
    with SitlServer(speedup=4.0, out=f"udp:127.0.0.1:{port}") as srv:
        gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        # never faster than 4x in any second; 4x in at least one of three (a machine whose other cores a real PX4
        # SIH's SCHED_FIFO threads or a stray process hold can starve one second: 2.95x once in CI)
        ratios = []
        for _ in range(3):
            w0, s0 = time.monotonic(), srv.sim_time_s
            time.sleep(1.0)
            ratios.append((srv.sim_time_s - s0) / (time.monotonic() - w0))
            if ratios[-1] > 3.2:
                break
        assert max(ratios) < 4.4 and ratios[-1] > 3.2, ratios
        last = None
        t_end = time.monotonic() + 1.0  # read continuously; the kernel buffer holds older messages
        while time.monotonic() < t_end:
            m = gcs.recv_match(type="SYSTEM_TIME", blocking=True, timeout=0.1)
            last = m or last
        assert last is not None and abs(last.time_boot_ms / 1000.0 - srv.sim_time_s) < 1.5
        # truth log is exposed for the recorder
        assert len(srv.truth_log) > 10


def test_local_geodesy_matches_pymap3d():
    """The fast local-tangent-plane conversion agrees with pymap3d's exact one to < 1 cm within 2 km."""
    import pymap3d

    from mavshared.frames import LocalTangentPlane

    plane = LocalTangentPlane(31.2304, 121.4737, 10.0)  # the autopilot's default origin (AutopilotConfig)
    for ned in ((0, 0, 0), (500, -300, -40), (-2000, 0, -100), (1400, 1400, 0)):
        lat, lon, alt = plane.ned_to_geodetic(ned)
        n, e, d = pymap3d.geodetic2ned(lat, lon, alt, 31.2304, 121.4737, 10.0)
        assert math.dist((n, e, d), ned) < 0.01


@pytest.mark.parametrize(
    "args, needle",
    [
        (["serve", "--autopilot", "inav"], "--autopilot"),
        (["serve", "--speedup", "0"], "--speedup"),
        (["serve", "--home", "95,0,0"], "--home"),
        (["serve", "--out", "serial:/dev/ttyS0"], "unsupported scheme"),
        (["serve", "--config", "/nonexistent.yaml"], "--config"),
        (["serve", "--wind", "/nonexistent.yaml"], "--wind"),
        (["serve", "--wind", "pyproject.toml"], "pyproject.toml"),
        (["serve", "--param", "CAM1_TYPE"], "--param"),
        (["serve", "--param", "CAM1_TYPE=x"], "--param"),
        (["serve", "--speedup", "max", "--param", "CAM9_TYPE=1"], "CAM9_TYPE"),
    ],
)
def test_cli_bad_input_one_line_exit_2(args, needle):
    r = subprocess.run([sys.executable, "-m", "sitl.cli", *args], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr


def test_home_from_config_block_and_override(tmp_path):
    """configs/quadrotor.yaml may carry a `home:` block (the SITL removes it before the vehicle schema sees it);
    the `home=` argument / --home wins; a bad block is a one-line error naming the field."""
    import yaml

    from sitl.vehicle.config import DEFAULT_CONFIG_PATH

    data = yaml.safe_load(DEFAULT_CONFIG_PATH.read_text())
    data["home"] = {"lat_deg": 22.3, "lon_deg": 114.1, "alt_m": 5.0}
    cfg = tmp_path / "q.yaml"
    cfg.write_text(yaml.safe_dump(data))
    assert SitlServer(config_path=cfg).home == (22.3, 114.1, 5.0)
    assert SitlServer(config_path=cfg, home=(1.0, 2.0, 3.0)).home == (1.0, 2.0, 3.0)
    data["home"] = {"lat_deg": 122.3}
    cfg.write_text(yaml.safe_dump(data))
    r = subprocess.run(
        [sys.executable, "-m", "sitl.cli", "serve", "--config", str(cfg)], capture_output=True, text=True, timeout=30
    )
    assert r.returncode == 2 and r.stderr.strip() == f"sitl: {cfg}: home.lat_deg: 122.3 outside -90..90"


@pytest.mark.timeout(30)
def test_ardupilot_over_tcpin_like_serial0():
    """The ArduPilot recording's link: TCP (SERIAL0, 5760 style) with a pymavlink tcp: client."""
    port = free_port(socket.SOCK_STREAM)
    with SitlServer(autopilot="ardupilot", speedup=5.0, out=f"tcpin:127.0.0.1:{port}") as srv:
        gcs = mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{port}", source_system=255, source_component=190, dialect="ardupilotmega"
        )
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None and (hb.autopilot, hb.custom_mode) == (3, 0)
        gcs.mav.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        assert ack is not None and ack.command == 176 and ack.result == 0
        assert srv.autopilot.mode == "GUIDED"
        gcs.close()


def test_wind_file_replaces_the_vehicle_configs_wind():
    """`sitl serve --wind configs/wind_5ms.yaml` / SitlServer(wind_path=...): 5 m/s steady (plus gusts)."""
    import numpy as np

    from sitl.server import SitlServer

    calm = SitlServer(out=f"udp:127.0.0.1:{free_port()}")
    windy = SitlServer(
        out=f"udp:127.0.0.1:{free_port()}", wind_path=Path(__file__).resolve().parents[1] / "configs" / "wind_5ms.yaml"
    )
    for srv in (calm, windy):
        srv.sim.step(None, 500)  # 1 s on the ground, disarmed: the wind model runs
    assert np.linalg.norm(calm.sim.wind_ned_m_s) == 0.0
    assert 3.0 < np.linalg.norm(windy.sim.wind_ned_m_s) < 7.0
