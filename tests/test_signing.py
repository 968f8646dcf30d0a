"""MAVLink 2 signing (#12) over real UDP sockets against the built-in SITL: unsigned, wrongly signed, MAVLink 1 and
replayed senders change nothing on a signing vehicle (no arm, no mode change, no mission change, no setpoint, no
parameter set, no GCS heartbeat); a forged far-future frame does not lock a genuine stream out (pymavlink's own
check does); a signed ground client drops a fake vehicle's unsigned and wrongly signed frames; a signed client uploads
and flies; ``mission upload`` without the key, or with another, fails in one
line; keys never show in any output or log; bad keys are refused in one line without repeating them.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import secrets
import socket
import struct
import subprocess
import sys
import types
from pathlib import Path

import pytest
from netutil import free_udp_port
from realutil import plan_short

from mavshared.mavlink import common as mavlink2
from mavshared.signing import ClockedSigning, install, timestamp_now
from mission.flight.session.connect import open_connection
from mission.flight.session.sitl_process import SitlProcess, project_env
from sitl.server import SitlServer

REPO = Path(__file__).resolve().parents[1]
PARAM = "MPC_XY_CRUISE"  # values within PX4's range 3..20 m/s (the SITL refuses others, as QGC)
BARRIER = "COM_OF_LOSS_T"
PX4_OFFBOARD = 6 << 16  # PX4 custom_mode: main mode 6 (OFFBOARD)
HOME = (31.2304, 121.4737, 10.0)


def _encoder(key: bytes | None, sysid: int = 255, compid: int = 190, link_id: int = 0):
    enc = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        install(enc, ClockedSigning(key, link_id=link_id))
    return enc


def _frame(enc, msg, mavlink1: bool = False) -> bytes:
    buf = msg.pack(enc, force_mavlink1=mavlink1)
    enc.seq = (enc.seq + 1) % 256
    return buf


def _attacks(enc) -> list[bytes]:
    """Everything a ground station could do to the vehicle, as frames of encoder ``enc``."""
    m = enc
    msgs = [
        m.heartbeat_encode(6, 8, 0, 0, 4),
        m.command_long_encode(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0),  # arm (forced)
        m.command_long_encode(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0),  # DO_SET_MODE offboard
        m.set_mode_encode(1, 1, PX4_OFFBOARD),
        m.param_set_encode(1, 1, PARAM.encode(), 11.25, 9),
        m.mission_clear_all_encode(1, 1, 0),
        m.mission_count_encode(1, 1, 1, 0),
        m.mission_item_int_encode(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 312304000, 1214737000, 20.0, 0),
        m.set_position_target_local_ned_encode(0, 1, 1, 1, 0, 1.0, 2.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0),
    ]
    return [_frame(enc, x) for x in msgs] + [_frame(enc, msgs[1], mavlink1=True)]


class _Vehicle:
    """A signing built-in SITL (PX4 flavour) and the signed ground station that watches it."""

    def __init__(self, key: bytes):
        self.gcs_port = free_udp_port()
        self.srv = SitlServer(
            autopilot="px4", speedup=10.0, out=f"udp:127.0.0.1:{self.gcs_port}", home=HOME, signing_key=key
        )
        self.srv.start()
        assert self.srv.wait_ready()
        self.gcs = open_connection(f"udp:127.0.0.1:{self.gcs_port}", flavour="px4", signing_key=key)
        self.gcs.target_system, self.gcs.target_component = 1, 1
        # pymavlink's udpin answers the last address it heard from: nothing goes out before the first packet in
        assert self.gcs.recv_match("HEARTBEAT", 10.0) is not None and self.gcs.signing.goodsig_count > 0
        self.addr = ("127.0.0.1", self.srv.local_address[1])
        self.socks: list[socket.socket] = []

    def sender(self) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socks.append(s)
        return s

    def param(self) -> float:
        """PARAM as the vehicle has it, after a barrier: a PARAM_REQUEST_READ of another parameter over the signed
        link, answered only once every datagram that reached the SITL's socket before it has been handled."""
        self.gcs.drain()
        for _ in range(5):
            self.gcs.send(self.gcs.mav.param_request_read_encode(1, 1, BARRIER.encode(), -1))
            if self.gcs.recv_match("PARAM_VALUE", 2.0, lambda m: m.param_id == BARRIER) is not None:
                return self.srv.autopilot.params[PARAM]
        raise AssertionError("the signed ground station got no PARAM_VALUE")

    def wait_sim(self, seconds: float) -> None:
        """Let ``seconds`` of the vehicle's own clock pass (an arm or mode change would show by then)."""
        t_end = self.srv.sim_time_s + seconds
        while self.srv.sim_time_s < t_end:
            self.gcs.recv_match("HEARTBEAT", 0.2)

    def close(self) -> None:
        for s in self.socks:
            s.close()
        self.gcs.close()
        self.srv.stop()


@pytest.fixture
def key() -> bytes:
    return secrets.token_bytes(32)


@pytest.fixture
def vehicle(key):
    v = _Vehicle(key)
    yield v
    v.close()


def _unchanged(v: _Vehicle, param_before: float) -> None:
    ap = v.srv.autopilot
    assert not ap.armed
    assert ap.mode == "AUTO.LOITER"
    assert ap.mission_items == []
    assert ap._ext is None  # no offboard setpoint stored
    assert ap.gcs_heartbeat_s is None  # no ground station heard
    assert v.param() == param_before


def test_unsigned_wrongly_signed_and_mavlink1_senders_change_nothing(vehicle, key):
    v = vehicle
    before = v.param()
    wrong = bytearray(key)
    wrong[0] ^= 1
    for enc in (_encoder(None), _encoder(bytes(wrong)), _encoder(secrets.token_bytes(32), sysid=254)):
        s = v.sender()
        for _ in range(3):
            for buf in _attacks(enc):
                s.sendto(buf, v.addr)
    v.param()  # barrier: all of it handled
    v.wait_sim(1.0)
    _unchanged(v, before)
    sg = v.srv.endpoint.signing
    assert sum(sg.refused_unsigned.values()) >= 3 * 10 and sum(sg.refused_bad_signature.values()) >= 2 * 3 * 9
    # the same frames signed with the key do take effect: the refusals above are the signing's, not the frames'
    s = v.sender()
    for buf in _attacks(_encoder(key, link_id=7)):
        s.sendto(buf, v.addr)
    assert v.param() == pytest.approx(11.25)
    assert v.srv.autopilot._ext is not None and v.srv.autopilot.gcs_heartbeat_s is not None
    assert len(v.srv.autopilot.mission_items) == 1


def _param_set(enc, value: float) -> bytes:
    return _frame(enc, enc.param_set_encode(1, 1, PARAM.encode(), value, 9))


def _resigned(buf: bytes, key: bytes, ts: int) -> bytes:
    """``buf`` (a signed frame) with timestamp ``ts`` and a good signature for it (spec: sha256 of key + frame up to
    and including link id and timestamp, first 6 bytes)."""
    out = bytearray(buf)
    out[-12:-6] = struct.pack("<Q", ts)[:6]
    out[-6:] = hashlib.sha256(key + bytes(out[:-6])).digest()[:6]
    return bytes(out)


def test_replayed_frames_are_refused_from_any_address(vehicle, key):
    v = vehicle
    enc = _encoder(key, link_id=3)
    first = _param_set(enc, 11.5)
    s1, s2 = v.sender(), v.sender()
    s1.sendto(first, v.addr)
    assert v.param() == pytest.approx(11.5)
    s1.sendto(_param_set(enc, 12.5), v.addr)
    assert v.param() == pytest.approx(12.5)
    s1.sendto(first, v.addr)  # replayed on the same link
    s2.sendto(first, v.addr)  # ... and from another address (another peer of the SITL, another parser)
    assert v.param() == pytest.approx(12.5)
    assert v.srv.endpoint.signing.replayed >= 2
    # a correctly signed frame of a new stream, timestamped two minutes ago: outside the one-minute window;
    # the same frame timestamped 30 s ago is inside it
    now = timestamp_now()
    s1.sendto(_resigned(_param_set(_encoder(key, link_id=4), 13.5), key, now - 120 * 100_000), v.addr)
    assert v.param() == pytest.approx(12.5)
    s1.sendto(_resigned(_param_set(_encoder(key, link_id=6), 14.5), key, now - 30 * 100_000), v.addr)
    assert v.param() == pytest.approx(14.5)


def test_a_forged_far_future_frame_does_not_lock_out_the_genuine_stream(vehicle, key):
    """pymavlink 2.4.50's check_signature stores the timestamp before it checks the signature: this frame (bad
    signature, timestamp a year ahead, the genuine sender's stream) would make every later genuine frame 'old'."""
    v = vehicle
    enc = _encoder(key, link_id=5)
    s = v.sender()
    s.sendto(_param_set(enc, 11.75), v.addr)
    assert v.param() == pytest.approx(11.75)
    forged = bytearray(_param_set(enc, 19.0))
    ts = timestamp_now() + 365 * 86400 * 100_000
    forged[-12:-6] = struct.pack("<Q", ts)[:6]
    s.sendto(bytes(forged), v.addr)
    s.sendto(_param_set(enc, 12.75), v.addr)  # genuine, next timestamp of its stream
    assert v.param() == pytest.approx(12.75)


# ---------------------------------------------------------------------------------------------- the CLI
def _mission(*argv: str, env: dict | None = None, process: bool = False, timeout_s: float = 120.0):
    """``mission ARGV``: in this process (``mission.cli.main``, its stdout/stderr captured), or with ``process`` as
    a child (what a crew runs: exit status, one line on stderr, no traceback)."""
    if process:
        return subprocess.run(
            [sys.executable, "-m", "mission", *argv],
            capture_output=True,
            text=True,
            cwd=REPO,
            env=env or project_env(),
            timeout=timeout_s,
        )
    from mission import cli

    out, err = io.StringIO(), io.StringIO()
    saved = dict(os.environ)
    os.environ.pop("MISSION_SIGNING_KEY", None)
    os.environ.update(env or {})
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(list(argv))
    finally:
        os.environ.clear()
        os.environ.update(saved)
    return types.SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())


def _one_line_error(r: subprocess.CompletedProcess, code: int, *words: str) -> None:
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], lines[0]


def _no_key_in(key: bytes, texts: list[str], folder: Path, key_files: set) -> None:
    forms = (key.hex(), key.hex().upper(), key.hex()[:16])
    for t in texts:
        for f in forms:
            assert f not in t
    for p in folder.rglob("*"):
        if p.is_file() and p not in key_files:
            data = p.read_bytes()
            assert key not in data and not any(f.encode() in data for f in forms), p


def test_mission_upload_and_fly_signed_and_refused_without_the_key(tmp_path, key):
    plan = plan_short(tmp_path)
    key_file = tmp_path / "vehicle.key"
    key_file.write_text(key.hex() + "\n")
    raw_file = tmp_path / "raw.key"
    raw_file.write_bytes(key)
    texts = []
    srv = SitlProcess("px4", 10.0, HOME, signing_key=key).start()
    try:
        r = _mission("upload", str(plan), "--connect", srv.url, "--timeout", "5", process=True)
        _one_line_error(r, 1, "vehicle did not answer", "signing")
        texts += [r.stdout, r.stderr]
        r = _mission("upload", str(plan), "--connect", srv.url, "--signing-key-file", str(key_file))
        assert r.returncode == 0, r.stderr
        assert "uploaded" in r.stdout
        texts += [r.stdout, r.stderr]
        r = _mission("upload", str(plan), "--connect", srv.url, "--json", env={"MISSION_SIGNING_KEY": key.hex()})
        assert r.returncode == 0, r.stderr
        texts += [r.stdout, r.stderr]
        other = tmp_path / "other.key"
        other.write_bytes(secrets.token_bytes(32))
        r = _mission("upload", str(plan), "--connect", srv.url, "--signing-key-file", str(other))
        _one_line_error(r, 1, "another key")
        texts += [r.stdout, r.stderr]
        assert srv.proc.poll() is None
    finally:
        srv.stop()
    srv._stderr.seek(0)
    texts.append(srv._stderr.read())
    # a signed flight: `mission fly --sitl` hands the key to its SITL in a private file and flies signed
    r = _mission(
        "fly",
        str(plan),
        "--sitl",
        "--speedup",
        "10",
        "--json",
        "--signing-key-file",
        str(raw_file),
        "--log",
        str(tmp_path / "flight.jsonl"),
        timeout_s=240,
    )
    assert r.returncode in (0, 3), r.stderr[-2000:]
    assert '"tracking"' in r.stdout
    texts += [r.stdout, r.stderr]
    _no_key_in(key, texts, tmp_path, {key_file, raw_file})


def test_bad_keys_are_one_line_and_never_repeated(tmp_path):
    bad = "ab" * 31 + "zz"
    r = subprocess.run(
        [sys.executable, "-m", "sitl.cli", "serve", "--signing-key", bad],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=project_env(),
        timeout=60,
    )
    _one_line_error(r, 2, "--signing-key", "64 hex digits")
    assert bad not in r.stderr and "abab" not in r.stderr
    short = "cd" * 20
    r = _mission("upload", str(tmp_path), "--connect", "udp:127.0.0.1:1", "--signing-key", short)
    _one_line_error(r, 2, "--signing-key", "64 hex digits")
    assert "cdcd" not in r.stderr
    f = tmp_path / "k"
    f.write_bytes(b"\xff" * 31)
    r = _mission("fly", str(tmp_path), "--sitl", "--signing-key-file", str(f))
    _one_line_error(r, 2, "--signing-key-file")
    r = _mission("upload", str(tmp_path), "--connect", "udp:127.0.0.1:1", env={"MISSION_SIGNING_KEY": "12" * 16})
    _one_line_error(r, 2, "MISSION_SIGNING_KEY")
    assert "1212" not in r.stderr
    r = _mission(
        "upload",
        str(tmp_path),
        "--connect",
        "udp:127.0.0.1:1",
        "--signing-key",
        "ef" * 32,
        "--signing-key-file",
        str(f),
    )
    _one_line_error(r, 2, "give one of them")
    assert "efef" not in r.stderr


def test_a_signed_client_drops_unsigned_and_wrongly_signed_frames_of_a_fake_vehicle(key):
    """The ground side: a spoofed vehicle's unsigned or wrongly signed HEARTBEATs are not taken for the vehicle's."""
    port = free_udp_port()
    link = open_connection(f"udp:127.0.0.1:{port}", signing_key=key)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:

        def hb(enc, custom_mode: int) -> bytes:
            return _frame(enc, enc.heartbeat_encode(2, 12, 1, custom_mode, 3))

        fake, wrong, genuine = _encoder(None, 1, 1), _encoder(secrets.token_bytes(32), 1, 1), _encoder(key, 1, 1)
        for buf in (hb(fake, 111), hb(wrong, 222), hb(fake, 111), hb(wrong, 222), hb(genuine, 333)):
            s.sendto(buf, ("127.0.0.1", port))
        msg = link.wait_heartbeat(5.0)
        assert msg.custom_mode == 333 and msg.get_signed()
        assert link.signing.refused_unsigned[0] == 2 and link.signing.refused_bad_signature[0] == 2
    finally:
        s.close()
        link.close()


def _wait(pred, srv: SitlServer, sim_s: float = 20.0) -> bool:
    """Wait on the vehicle's clock (at most ``sim_s`` of it) until ``pred()``."""
    t_end = srv.sim_time_s + sim_s
    while not pred():
        if srv.sim_time_s > t_end or not srv.running:
            return False
        srv.endpoint.wait_readable(0.01)
    return True


def test_ardupilot_flavour_over_tcp_refuses_unsigned_clients(key):
    """The ArduPilot flavour on a TCP listener (SERIAL0 style): each client has its own parser, one signing state.
    It trusts no channel: unlike a real ArduPilot's SERIAL0, unsigned clients are refused here too."""
    from netutil import free_port

    port = free_port(socket.SOCK_STREAM)
    srv = SitlServer(autopilot="ardupilot", speedup=10.0, out=f"tcpin:127.0.0.1:{port}", home=HOME, signing_key=key)
    srv.start()
    assert srv.wait_ready()
    conns = []
    try:
        before = srv.autopilot.params["WPNAV_SPEED"]
        sg = srv.endpoint.signing
        for enc in (_encoder(None), _encoder(secrets.token_bytes(32))):
            c = socket.create_connection(("127.0.0.1", port))
            conns.append(c)
            for m in (
                enc.param_set_encode(1, 1, b"WPNAV_SPEED", 321.0, 9),
                enc.command_long_encode(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0),
                enc.set_mode_encode(1, 1, 4),  # GUIDED
                enc.mission_count_encode(1, 1, 1, 0),
            ):
                c.sendall(_frame(enc, m))
        assert _wait(
            lambda: sum(sg.refused_unsigned.values()) >= 4 and sum(sg.refused_bad_signature.values()) >= 4, srv
        ), (sg.refused_unsigned, sg.refused_bad_signature)
        ap = srv.autopilot
        assert not ap.armed and ap.mode == "STABILIZE" and ap.params["WPNAV_SPEED"] == before
        assert ap.mission_items == []
        c = socket.create_connection(("127.0.0.1", port))
        conns.append(c)
        enc = _encoder(key)
        c.sendall(_frame(enc, enc.param_set_encode(1, 1, b"WPNAV_SPEED", 321.0, 9)))
        assert _wait(lambda: ap.params["WPNAV_SPEED"] == 321.0, srv)
    finally:
        for c in conns:
            c.close()
        srv.stop()
