"""The fuzz campaigns (issue #12): sitl/tools/fuzz.py's frames at a flying ``sitl serve`` and at ``mission``'s client.

Used by bench/fuzz.py and tests/test_fuzz.py. Every wait is bounded by a wall deadline: a receiver that stops
answering is a hang, reported as such, never a test that waits forever.
"""

from __future__ import annotations

import json
import math
import os
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mavshared.errors import MissionError
from mavshared.mission_item import CMD_NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT_INT, MissionItem
from mission.flight.session.connect import connect
from mission.flight.session.link import mavlink
from mission.flight.session.sitl_process import free_port
from mission.flight.transfer.download import download
from mission.flight.transfer.verified_upload import upload_verified
from sitl.link.endpoint import DIALECTS
from sitl.tools.fuzz import CLIENT_INPUT, SITL_INPUT, Fuzzer

#: A parameter of each flavour the health check reads by name (sitl/autopilot/param_table.py).
PROBE_PARAM = {"px4": "MIS_TAKEOFF_ALT", "ardupilot": "WPNAV_SPEED"}


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}


class SitlUnderTest:
    """``sitl serve`` in its own process on ``transport`` "udp" (PX4 style: it sends to our port, we find its own
    port in its first line) or "tcp" (``tcpin:``, ArduPilot SERIAL0 style), with ``--stats`` for its loop's health."""

    def __init__(
        self,
        flavour: str,
        transport: str = "udp",
        speedup: float = 5.0,
        extra: Sequence[str] = (),
        client_port: int | None = None,
    ):
        if transport not in ("udp", "tcp"):
            raise ValueError(f"transport: '{transport}' is not udp or tcp")
        self.flavour, self.transport, self.speedup = flavour, transport, speedup
        self._dir = tempfile.TemporaryDirectory(prefix="sitl-fuzz-")
        self.stats_path = Path(self._dir.name) / "stats.json"
        if transport == "udp":
            self.client_port = client_port or free_port(socket.SOCK_DGRAM)
            out = f"udp:127.0.0.1:{self.client_port}"
            self.client_url = f"udpin:127.0.0.1:{self.client_port}"
        else:
            self.client_port = free_port(socket.SOCK_STREAM)
            out = f"tcpin:127.0.0.1:{self.client_port}"
            self.client_url = f"tcp:127.0.0.1:{self.client_port}"
        self.argv = [
            sys.executable,
            "-m",
            "sitl.cli",
            "serve",
            "--autopilot",
            flavour,
            "--speedup",
            f"{speedup:g}",
            "--out",
            out,
            "--stats",
            str(self.stats_path),
            "--ekf-delay",
            "0",
            *extra,
        ]
        self.proc: subprocess.Popen | None = None
        self.port = 0  # where the fuzzer sends (the SITL's own UDP port, or the TCP listener)
        self._stderr = tempfile.TemporaryFile(mode="w+")

    def start(self, timeout_s: float = 30.0) -> SitlUnderTest:
        self.proc = subprocess.Popen(
            self.argv, stdout=subprocess.PIPE, stderr=self._stderr, text=True, cwd=REPO, env=_env()
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            r, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if r:
                line = self.proc.stdout.readline()
                if "vehicle on" in line:
                    self.port = int(line.split("port ", 1)[1].split(")")[0])
                    return self
                if not line:
                    break
        self.stop()
        raise RuntimeError(f"sitl serve did not start: {self.stderr_tail()}")

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stats(self) -> dict:
        try:
            return json.loads(self.stats_path.read_text())
        except (OSError, ValueError):
            return {}

    def stderr_tail(self, n: int = 5) -> str:
        self._stderr.seek(0)
        return " | ".join(self._stderr.read().strip().splitlines()[-n:])

    def stop(self) -> int | None:
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc.stdout.close()
        return self.proc.returncode


class _Sender:
    """The fuzzer's socket toward a receiver: UDP datagrams or one TCP stream; whatever comes back is read and
    dropped (a TCP peer that stops reading is a peer the SITL may drop)."""

    def __init__(self, transport: str, port: int, bind_port: int = 0):
        self.transport = transport
        if transport == "udp":
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", bind_port))
        else:
            self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
        self.sock.setblocking(False)
        self.addr = ("127.0.0.1", port)
        self.errors = 0

    def send(self, data: bytes) -> None:
        try:
            if self.transport == "udp":
                self.sock.sendto(data, self.addr)
            else:
                self.sock.setblocking(True)
                self.sock.settimeout(2.0)
                self.sock.sendall(data)
                self.sock.setblocking(False)
        except OSError:
            self.errors += 1
        self.drain()

    def drain(self) -> None:
        while True:
            try:
                if not self.sock.recv(65535):
                    return
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return

    def close(self) -> None:
        self.sock.close()


def send_paced(
    sender: _Sender, fuzzer: Fuzzer, n: int, rate_hz: float, stop: threading.Event | None = None, between: Any = None
) -> int:
    """Send ``n`` frames at about ``rate_hz`` (in 10 ms batches); ``between()`` runs after each batch. Returns the
    number sent."""
    sent, t0 = 0, time.monotonic()
    batch = max(1, int(rate_hz / 100))
    while sent < n and not (stop is not None and stop.is_set()):
        for _ in range(min(batch, n - sent)):
            sender.send(fuzzer.frame()[1])
            sent += 1
        if between is not None:
            between()
        delay = t0 + sent / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return sent


class _Watch(threading.Thread):
    """Reads the client link while the fuzz runs: the longest wall gap between two messages from the vehicle, and the
    vehicle time (time_boot_ms) it last reported. A gap of seconds is a hung loop."""

    def __init__(self, link: Any):
        super().__init__(daemon=True, name="fuzz-watch")
        self.link, self.stop = link, threading.Event()
        self.max_gap_s, self.last_boot_ms, self.messages = 0.0, None, 0

    def run(self) -> None:
        last = time.monotonic()
        while not self.stop.is_set():
            m = self.link.conn.recv_match(blocking=True, timeout=0.2)
            now = time.monotonic()
            if m is None or m.get_srcSystem() != self.link.target_system:
                self.max_gap_s = max(self.max_gap_s, now - last)
                continue
            self.messages += 1
            self.max_gap_s = max(self.max_gap_s, now - last)
            last = now
            t = getattr(m, "time_boot_ms", None)
            if isinstance(t, int):
                self.last_boot_ms = t


def _vehicle_time_s(link: Any, timeout_s: float) -> tuple[float, float] | None:
    """(vehicle time, wall time) from a SYSTEM_TIME asked for with MAV_CMD_REQUEST_MESSAGE (the fuzz may have turned
    every stream off, so nothing is taken for granted), or None."""
    link.drain()
    link.send(link.mav.command_long_encode(link.target_system, link.target_component, 512, 0, 2, 0, 0, 0, 0, 0, 0))
    m = link.recv_match(
        "SYSTEM_TIME", timeout_s, from_target=False, condition=lambda m: m.get_srcSystem() == link.target_system
    )
    return None if m is None else (m.time_boot_ms / 1000.0, time.monotonic())


#: A fuzz frame may leave the vehicle busy by design, which the health check waits out rather than calls a hang:
#: a mission transfer opened by a fuzz sender (ArduPilot denies other GCSs until its 8 s upload timeout, PX4 answers
#: "Busy" until its 5 s protocol timeout; sitl/mission/server.py), and a fuzz setpoint stamped on the vehicle's
#: clock, which the built-in SITL holds its clock for once (sitl.server.CLIENT_WAIT_WALL_S, 3 s of wall time). That
#: hold starts one stream period after the setpoint's stamp, and a fuzz "period" (the gap between two stamped fuzz
#: setpoints) can be most of the run's 20 vehicle seconds: so the clock is given 10 s of wall time to show its rate
#: in one window (CI, 2026-12-24: one read of 1.32x of 5x inside a 4 s allowance, on a machine also flying PX4).
BUSY_VEHICLE_S = 12.0  # vehicle seconds: past either transfer timeout
CLOCK_HOLD_WALL_S = 10.0  # wall seconds: past a late start of the SITL's one hold for a late setpoint, and the hold


def _clock_rate(link: Any, timeout_s: float, window_s: float = 1.0) -> float | None:
    """The vehicle clock's rate against wall time over ``window_s``, from two SYSTEM_TIME answers; None if it did not
    answer."""
    a = _vehicle_time_s(link, timeout_s)
    if a is None:
        return None
    deadline = time.monotonic() + window_s
    while time.monotonic() < deadline:
        link.conn.recv_match(blocking=True, timeout=max(0.0, deadline - time.monotonic()))
    b = _vehicle_time_s(link, timeout_s)
    return None if b is None else (b[0] - a[0]) / (b[1] - a[1])


def health_check(link: Any, flavour: str, speedup: float, timeout_s: float = 10.0) -> list[str]:
    """What the vehicle no longer does after a fuzz run: [] when it answers a HEARTBEAT, a PARAM_REQUEST_READ, a
    three-item mission upload (read back and compared) and its clock runs at >= 30 % of its speed-up. The waits a
    fuzz frame starts by design (BUSY_VEHICLE_S, CLOCK_HOLD_WALL_S) are waited out: a vehicle still busy or still
    held after them is a problem (CI, 2026-12-23: the ArduPilot flavour under load, before these waits)."""
    problems = []
    link.drain()
    if link.recv_match("HEARTBEAT", timeout_s) is None:
        problems.append("no HEARTBEAT")
    name = PROBE_PARAM[flavour]
    link.drain()
    link.send(link.mav.param_request_read_encode(link.target_system, link.target_component, name.encode(), -1))
    if (
        link.recv_match(
            "PARAM_VALUE",
            timeout_s,
            from_target=False,
            condition=lambda m: m.get_srcSystem() == link.target_system and str(m.param_id).rstrip("\x00") == name,
        )
        is None
    ):
        problems.append(f"no PARAM_VALUE {name}")
    hold_ends = time.monotonic() + CLOCK_HOLD_WALL_S
    rates = [_clock_rate(link, timeout_s)]
    while rates[-1] is not None and rates[-1] < 0.3 * speedup and time.monotonic() < hold_ends:
        rates.append(_clock_rate(link, timeout_s))
    if rates[-1] is None:
        problems.append("no SYSTEM_TIME")
    elif rates[-1] < 0.3 * speedup:
        problems.append(
            f"clock at {', '.join(f'{r:.2f}' for r in rates)}x in {len(rates)} 1 s windows, speed-up {speedup:g}"
        )
    items = [
        MissionItem(
            seq=i,
            frame=FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=CMD_NAV_WAYPOINT,
            current=0,
            autocontinue=1,
            param1=0.0,
            param2=0.5,
            param3=0.0,
            param4=math.nan,
            x=312304000 + 100 * i,
            y=1214737000,
            z=10.0 + i,
        )
        for i in range(3)
    ]
    start = _vehicle_time_s(link, timeout_s)
    wall_end = time.monotonic() + BUSY_VEHICLE_S / max(0.3 * speedup, 1e-3) + timeout_s
    while True:
        try:
            link.drain()
            upload_verified(link, items, flavour=flavour)
            break
        except MissionError as exc:
            now = _vehicle_time_s(link, timeout_s)
            busy = getattr(exc, "result", None) in (mavlink.MAV_MISSION_DENIED, mavlink.MAV_MISSION_ERROR)
            waited_s = None if start is None or now is None else now[0] - start[0]
            if not busy or waited_s is None or waited_s > BUSY_VEHICLE_S or time.monotonic() > wall_end:
                problems.append(f"mission upload: {str(exc).splitlines()[0]}")
                break
            link.recv_match("HEARTBEAT", timeout_s)  # paced on the vehicle (1 Hz), as upload_verified's own retry
    return problems


@dataclass
class SitlRun:
    """One fuzz run at the SITL: what was sent, and what went wrong."""

    flavour: str
    transport: str
    seed: int
    frames: int = 0
    wall_s: float = 0.0
    crashed: bool = False
    hung: bool = False
    problems: list[str] = field(default_factory=list)
    setup: str = ""  # what went wrong before the fuzz (not counted as a crash or hang)
    handler_errors: dict = field(default_factory=dict)
    max_gap_s: float = 0.0
    kinds: dict = field(default_factory=dict)
    bad_packets: int = 0
    packets_in: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def takeoff(link: Any, flavour: str, alt_m: float = 5.0, timeout_s: float = 30.0) -> bool:
    """Arm and climb to ``alt_m`` (PX4: NAV_TAKEOFF then arm; ArduCopter: GUIDED, arm, NAV_TAKEOFF), so the fuzz meets
    a flying vehicle (setpoints, modes and commands then act). True once above half of ``alt_m``."""

    def cmd(command: int, *p: float) -> None:
        p = list(p) + [0.0] * (7 - len(p))
        link.send(link.mav.command_long_encode(link.target_system, link.target_component, command, 0, *p))
        link.recv_match("COMMAND_ACK", 5.0, condition=lambda m: m.command == command)

    deadline = time.monotonic() + timeout_s
    cmd(511, 33, 200000)  # GLOBAL_POSITION_INT at 5 Hz (ArduPilot streams nothing unasked)
    while time.monotonic() < deadline:
        if flavour == "px4":
            cmd(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
            cmd(400, 1)
        else:
            cmd(176, 1, 4)
            cmd(400, 1)
            cmd(22, 0, 0, 0, 0, 0, 0, alt_m)
        t_end = min(deadline, time.monotonic() + 10.0)
        while time.monotonic() < t_end:
            m = link.recv_match(
                "GLOBAL_POSITION_INT",
                1.0,
                from_target=False,
                condition=lambda m: m.get_srcSystem() == link.target_system,
            )
            if m is not None and m.relative_alt > 500 * alt_m:
                return True
    return False


def fuzz_sitl(
    flavour: str,
    transport: str,
    frames: int,
    seed: int,
    *,
    speedup: float = 5.0,
    rate_hz: float = 2000.0,
    fly: bool = True,
    gap_limit_s: float = 5.0,
    real_param_names: bool | None = None,
) -> SitlRun:
    """``frames`` fuzz frames at ``sitl serve`` (its own process) while our client's link (1 Hz GCS heartbeat) stays
    up; then the health check. A crash: the process exited or its loop stopped; a hang: no message from the vehicle
    for ``gap_limit_s`` of wall time, or a failed health check. ``real_param_names``: PARAM_SET names the flavour's
    own parameters (sitl/autopilot/param_table.py) most of the time, with random values; None: PX4 only (the ArduPilot
    flavour's ranges are not all known: random values of its parameters still stop its loop, docs/sitl.md)."""
    run = SitlRun(flavour, transport, seed)
    sitl = SitlUnderTest(flavour, transport, speedup).start()
    link = sender = None
    t0 = time.monotonic()
    try:
        link = connect(sitl.client_url, timeout_s=20.0)
        if fly and not takeoff(link, flavour):
            run.setup = "pre-fuzz takeoff failed"
        sender = _Sender(transport, sitl.port)
        names: tuple[str, ...] = ()
        if real_param_names is None:
            real_param_names = flavour == "px4"
        if real_param_names:
            from sitl.autopilot.param_table import AP_PARAMS, PX4_PARAMS

            names = tuple(PX4_PARAMS if flavour == "px4" else AP_PARAMS)
        fuzzer = Fuzzer(
            DIALECTS[flavour], seed, SITL_INPUT, target=(link.target_system, link.target_component), param_names=names
        )
        watch = _Watch(link)
        watch.start()
        t0 = time.monotonic()
        alive = [True]

        def check() -> None:
            if alive[0] and not sitl.alive():
                alive[0] = False

        run.frames = send_paced(sender, fuzzer, frames, rate_hz, between=check)
        run.wall_s = time.monotonic() - t0
        watch.stop.set()
        watch.join(2.0)
        run.max_gap_s = round(watch.max_gap_s, 3)
        run.kinds = dict(fuzzer.counts)
        run.crashed = not sitl.alive() or sitl.stats().get("running") is False
        if not run.crashed:
            run.problems += health_check(link, flavour, speedup)
            run.hung = run.max_gap_s > gap_limit_s or bool(run.problems)
    finally:
        if sender is not None:
            sender.close()
        if link is not None:
            link.close()
        code = sitl.stop()
        if code not in (0, None, -15):
            run.crashed = True
            run.problems.append(f"sitl serve exited {code}: {sitl.stderr_tail()}")
    stats = sitl.stats()  # its last word, written at stop
    run.handler_errors = stats.get("handler_errors", {})
    run.bad_packets, run.packets_in = stats.get("bad_packets", 0), stats.get("packets_in", 0)
    return run


# ---------------------------------------------------------------------------------------------- at the client


class FakeVehicle(threading.Thread):
    """A "vehicle" on the client's UDP port: a valid PX4 HEARTBEAT (system 1, component 1) every ``heartbeat_s``,
    and between them the fuzz stream at ``rate_hz``; it answers nothing. ``spoof``: the frames claim to be system 1
    (what an unsigned link lets anyone do); else they come from other systems and never as a HEARTBEAT, as noise
    beside a real vehicle (then ``heartbeat_s`` None: the real vehicle beats)."""

    def __init__(
        self,
        client_port: int,
        seed: int,
        *,
        rate_hz: float = 1000.0,
        spoof: bool = True,
        heartbeat_s: float | None = 1.0,
        max_frames: int | None = None,
    ):
        super().__init__(daemon=True, name="fake-vehicle")
        dialect = DIALECTS["ardupilot"]  # a superset of common: the client parses either
        if spoof:
            self.fuzzer = Fuzzer(dialect, seed, CLIENT_INPUT, target=(255, 190), source=(1, 1))
        else:
            msgs = tuple(m for m in CLIENT_INPUT if m != "HEARTBEAT")
            self.fuzzer = Fuzzer(dialect, seed, msgs, target=(255, 190), source=(42, 1), avoid_system=1)
        self.mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
        self.sender = _Sender("udp", client_port)
        self.rate_hz, self.heartbeat_s, self.max_frames = rate_hz, heartbeat_s, max_frames
        self.stop_event = threading.Event()
        self.sent = 0

    def _heartbeat(self) -> None:
        self.sender.send(bytes(self.mav.heartbeat_encode(2, 12, 29, 4 << 16 | 3 << 24, 3).pack(self.mav)))

    def run(self) -> None:
        next_hb = time.monotonic()
        t0, batch = time.monotonic(), max(1, int(self.rate_hz / 100))
        while not self.stop_event.is_set() and (self.max_frames is None or self.sent < self.max_frames):
            if self.heartbeat_s is not None and time.monotonic() >= next_hb:
                self._heartbeat()
                next_hb += self.heartbeat_s
            for _ in range(batch):
                self.sender.send(self.fuzzer.frame()[1])
                self.sent += 1
            delay = t0 + self.sent / self.rate_hz - time.monotonic()
            if delay > 0:
                self.stop_event.wait(delay)
        while not self.stop_event.is_set() and self.heartbeat_s is not None:  # frames done: beat on, quietly
            self._heartbeat()
            self.stop_event.wait(self.heartbeat_s)

    def close(self) -> None:
        self.stop_event.set()
        self.join(5.0)
        self.sender.close()


@dataclass
class ClientRun:
    """One ``mission`` command against a fuzzing vehicle: how it ended."""

    command: str
    seed: int
    spoof: bool
    frames: int = 0
    wall_s: float = 0.0
    returncode: int | None = None
    stderr_lines: list[str] = field(default_factory=list)
    crashed: bool = False  # a traceback, or an exit that is no error line
    hung: bool = False  # still running at its wall limit (killed)
    ok: bool = False

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def run_client(
    argv: Sequence[str],
    client_port: int,
    seed: int,
    *,
    spoof: bool = True,
    rate_hz: float = 1000.0,
    limit_s: float = 120.0,
    vehicle: SitlUnderTest | None = None,
    max_frames: int | None = None,
    expect_ok: bool = False,
) -> ClientRun:
    """``python -m mission ARGV`` (which must listen on udp ``client_port``) while a FakeVehicle fuzzes it.

    Without a ``vehicle`` it must fail with one ``mission: error:`` line within ``limit_s``; with one (``sitl
    serve`` sending to the same port) and ``expect_ok`` it must succeed (exit 0)."""
    run = ClientRun(argv[0], seed, spoof)
    fake = FakeVehicle(
        client_port,
        seed,
        rate_hz=rate_hz,
        spoof=spoof,
        heartbeat_s=None if vehicle is not None else 1.0,
        max_frames=max_frames,
    )
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mission", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env=_env(),
    )
    fake.start()
    try:
        _, err = proc.communicate(timeout=limit_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        run.hung = True
    run.wall_s = round(time.monotonic() - t0, 2)
    fake.close()
    run.frames = fake.sent
    run.returncode = proc.returncode
    run.stderr_lines = [ln for ln in err.splitlines() if ln.strip()]
    # one error line, last; before it only the command's own notices ("mission: ...", e.g. a fence it could not read)
    errors = [ln for ln in run.stderr_lines if ln.startswith("mission: error:")]
    one_error_line = (
        len(errors) == 1
        and run.stderr_lines[-1] == errors[0]
        and all(ln.startswith("mission: ") for ln in run.stderr_lines)
    )
    run.crashed = not run.hung and ("Traceback" in err or (proc.returncode != 0 and not one_error_line))
    run.ok = not run.hung and not run.crashed and (proc.returncode == 0 if expect_ok else one_error_line)
    return run


def client_download(
    seed: int, *, rate_hz: float = 1000.0, max_frames: int | None = None, limit_s: float = 60.0
) -> ClientRun:
    """``mission.flight.transfer.upload.download`` (what ``mission upload`` reads back with, and ``mission fly --mode auto``
    checks the vehicle's mission with) in this process against a spoofing FakeVehicle: it must end within
    ``limit_s`` with a MissionError (one line) and nothing else."""
    run = ClientRun("download", seed, True)
    port = free_port(socket.SOCK_DGRAM)
    fake = FakeVehicle(port, seed, rate_hz=rate_hz, max_frames=max_frames)
    outcome: list[BaseException | None] = []

    def body() -> None:
        try:
            link = connect(f"udp:127.0.0.1:{port}", timeout_s=10.0)
            try:
                download(link)
            finally:
                link.close()
            outcome.append(None)
        except BaseException as exc:  # judged below
            outcome.append(exc)

    t0 = time.monotonic()
    fake.start()
    th = threading.Thread(target=body, daemon=True)
    th.start()
    th.join(limit_s)
    run.wall_s = round(time.monotonic() - t0, 2)
    run.hung = th.is_alive()
    fake.close()
    run.frames = fake.sent
    if not run.hung:
        exc = outcome[0]
        run.stderr_lines = [] if exc is None else [f"{type(exc).__name__}: {exc}"]
        run.crashed = exc is not None and not isinstance(exc, MissionError)
        run.ok = not run.crashed and (exc is None or len(str(exc).splitlines()) == 1)
    return run
