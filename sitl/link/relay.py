"""A lossy UDP relay between a MAVLink vehicle and its client, on loopback: the field's bad links, seeded.

    vehicle --udp--> [listen socket] LossyRelay [forward socket] --udp--> client (to)
    vehicle <--udp-- [listen socket]            [forward socket] <--udp-- client

The vehicle sends to the relay's `listen` address (the SITL's ``--out``, PX4's 14540) and gets the client's
datagrams back from that same address, so it never sees the client's port; the client listens on `to` as it would
for the vehicle itself and answers the relay's forward socket (pymavlink's udpin answers the last sender). Every
datagram is one MAVLink frame on these links (pymavlink, PX4 and the SITL send one message per datagram), so a
dropped datagram is a lost message, as on a radio whose CRC rejected it.

Each direction (``up`` = client -> vehicle, ``down`` = vehicle -> client) has its own `LinkImpairment`: loss,
duplication, reordering (a datagram held back by ``reorder_extra_ms`` so later ones overtake it) and a base delay
with jitter (which keeps the order: only ``reorder`` reorders), drawn from its own seeded random generator, so a run is repeatable for a given traffic order.
``pause()`` drops everything both ways (an outage: out of range, a radio reboot) until ``resume()``.

Why our own: `tc netem` needs root and a real interface; the real autopilots' network namespaces (harness/real_sitl.py) have
only loopback, where this runs as well (open it inside ``ns.entered()``).
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from dataclasses import asdict, dataclass

from sitl.link.endpoint import parse_url


@dataclass(frozen=True)
class LinkImpairment:
    """What one direction of the relay does to each datagram (probabilities in [0, 1], times in ms)."""

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    reorder_extra_ms: float = 30.0

    def __post_init__(self) -> None:
        for name in ("loss", "dup", "reorder"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"--{name}: {v} must be within 0..1")
        for name in ("delay_ms", "jitter_ms", "reorder_extra_ms"):
            v = getattr(self, name)
            if not 0.0 <= v < 60_000.0:
                raise ValueError(f"--{name.replace('_', '-')}: {v} must be within 0..60000 ms")


@dataclass
class DirectionStats:
    """Datagrams seen, dropped (loss or outage), duplicated and reordered in one direction."""

    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


def _addr(text: str) -> tuple[str, int]:
    """``udp:HOST:PORT`` / ``udpin:`` / ``udpout:`` / ``HOST:PORT`` -> (host, port), parsed as every link URL is
    (sitl/link/endpoint.py ``parse_url``; PORT 0: any free one)."""
    s = text.strip()
    url = parse_url(s if s.split(":", 1)[0].lower() in ("udp", "udpin", "udpout") else "udp:" + s)
    return url.host, url.port


class LossyRelay:
    """The relay in a daemon thread: ``LossyRelay(listen, to, up=..., down=..., seed=N).start()``; ``stop()``.

    `listen`: where the vehicle sends (``udp:127.0.0.1:P``, 0 = any free port: read `listen_url`), or
    ``tcp:HOST:PORT`` for a vehicle that serves TCP (ArduCopter's 5760): the relay connects to it and cuts its
    byte stream into MAVLink frames (`mavlink_frames`), each then lost, duplicated or delayed alone; `to`: where
    the client listens (port 0: a free one, read `client_url`). `both` applies to each direction unless `up` /
    `down` is given.
    """

    def __init__(
        self,
        listen: str,
        to: str,
        *,
        both: LinkImpairment | None = None,
        up: LinkImpairment | None = None,
        down: LinkImpairment | None = None,
        seed: int = 0,
    ):
        both = both or LinkImpairment()
        self.up_impairment = up or both
        self.down_impairment = down or both
        self._tcp: socket.socket | None = None  # the vehicle's TCP server (ArduCopter's SERIAL0), when listen is tcp:
        self._tcp_buf = b""
        if listen.startswith("tcp:"):
            self._tcp = socket.create_connection(_addr(listen[4:]), timeout=10.0)
            self._tcp.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # unused, keeps one code path
            self._listen.bind(("127.0.0.1", 0))
        else:
            self._listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._listen.bind(_addr(listen))
        self._forward = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._forward.bind((self._listen.getsockname()[0], 0))
        self._to = _addr(to)
        if self._to[1] == 0:  # any free port for the client: one the OS just handed out
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
                probe.bind((self._to[0], 0))
                self._to = probe.getsockname()[:2]
        self._vehicle: tuple[str, int] | None = None  # learnt from its first datagram
        self._rng = {"up": random.Random(f"{seed}-up"), "down": random.Random(f"{seed}-down")}
        self.stats = {"up": DirectionStats(), "down": DirectionStats()}
        self._queue: list[tuple[float, int, str, bytes]] = []  # (due monotonic, order, direction, data)
        self._last_due = {"up": 0.0, "down": 0.0}
        self._order = 0
        self._paused = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-relay", daemon=True)
        self._lock = threading.Lock()

    # --- control ---------------------------------------------------------------------------------------------
    @property
    def listen_address(self) -> tuple[str, int]:
        return self._listen.getsockname()[:2]

    @property
    def listen_url(self) -> str:
        host, port = self.listen_address
        return f"udp:{host}:{port}"

    @property
    def client_url(self) -> str:
        """Where the client listens (``udp:`` = pymavlink's udpin), e.g. for ``mission upload --connect``."""
        return f"udp:{self._to[0]}:{self._to[1]}"

    def start(self) -> LossyRelay:
        self._thread.start()
        return self

    def pause(self) -> None:
        """An outage: every datagram either way is dropped (and counted) until `resume()`."""
        self._paused.set()

    def resume(self) -> None:
        self._paused.clear()

    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    def set_impairment(
        self,
        both: LinkImpairment | None = None,
        *,
        up: LinkImpairment | None = None,
        down: LinkImpairment | None = None,
    ) -> None:
        """Change the link's quality while it runs (a vehicle flying out of range)."""
        with self._lock:
            self.up_impairment = up or both or self.up_impairment
            self.down_impairment = down or both or self.down_impairment

    def stats_dict(self) -> dict:
        return {k: v.as_dict() for k, v in self.stats.items()}

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        for s in (self._listen, self._forward, self._tcp):
            if s is None:
                continue
            try:
                s.close()
            except OSError:
                pass

    def __enter__(self) -> LossyRelay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- the loop --------------------------------------------------------------------------------------------
    def _admit(self, direction: str, data: bytes) -> None:
        st = self.stats[direction]
        st.received += 1
        with self._lock:
            imp = self.up_impairment if direction == "up" else self.down_impairment
        rng = self._rng[direction]
        if self._paused.is_set() or rng.random() < imp.loss:
            st.dropped += 1
            return
        copies = 2 if rng.random() < imp.dup else 1
        st.duplicated += copies - 1
        now = time.monotonic()
        for _ in range(copies):
            due = now + (imp.delay_ms + (rng.uniform(0.0, imp.jitter_ms) if imp.jitter_ms else 0.0)) / 1000.0
            if rng.random() < imp.reorder:
                due += imp.reorder_extra_ms / 1000.0  # held back: later datagrams overtake it
                st.reordered += 1
            else:
                # jitter keeps the order, as a radio's or a router's queue does: only `reorder` reorders
                due = max(due, self._last_due[direction])
                self._last_due[direction] = due
            self._order += 1
            heapq.heappush(self._queue, (due, self._order, direction, data))

    def _deliver_due(self) -> None:
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._queue)
            try:
                if direction == "down":
                    self._forward.sendto(data, self._to)
                elif self._tcp is not None:
                    self._tcp.sendall(data)
                elif self._vehicle is not None:
                    self._listen.sendto(data, self._vehicle)
                else:
                    continue
                self.stats[direction].delivered += 1
            except OSError:
                pass  # nobody listening (ECONNREFUSED on loopback): lost, as on a radio

    def _run(self) -> None:
        socks = [self._listen, self._forward] + ([self._tcp] if self._tcp is not None else [])
        while not self._stop.is_set():
            timeout = 0.05
            if self._queue:
                timeout = max(0.0, min(timeout, self._queue[0][0] - time.monotonic()))
            try:
                readable, _, _ = select.select(socks, [], [], timeout)
            except (OSError, ValueError):
                return  # closed under us by stop()
            for s in readable:
                if s is self._tcp:
                    try:
                        chunk = s.recv(65536)
                    except OSError:
                        chunk = b""
                    if not chunk:
                        return  # the vehicle closed its port
                    frames, self._tcp_buf = mavlink_frames(self._tcp_buf + chunk)
                    for frame in frames:
                        self._admit("down", frame)
                    continue
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self._listen:
                    self._vehicle = addr
                    self._admit("down", data)
                elif addr[:2] == self._to:
                    self._admit("up", data)
            self._deliver_due()


def mavlink_frames(buf: bytes) -> tuple[list[bytes], bytes]:
    """Whole MAVLink frames at the start of `buf` and the rest (an incomplete frame). MAVLink 2: 0xFD, payload
    length, incompat flags (bit 0: signed, +13 bytes), 10-byte header + payload + 2 CRC; MAVLink 1: 0xFE, 6 + payload
    + 2 (mavlink.io/en/guide/serialization.html). Bytes before a start marker are dropped (line noise)."""
    frames: list[bytes] = []
    i = 0
    while True:
        j1, j2 = buf.find(b"\xfd", i), buf.find(b"\xfe", i)
        starts = [j for j in (j1, j2) if j >= 0]
        if not starts:
            return frames, b""
        i = min(starts)
        if len(buf) - i < 3:
            return frames, buf[i:]
        n = buf[i + 1]
        size = (12 + n + (13 if buf[i + 2] & 1 else 0)) if buf[i] == 0xFD else 8 + n
        if len(buf) - i < size:
            return frames, buf[i:]
        frames.append(buf[i : i + size])
        i += size


def main_relay(args) -> int:
    """``sitl relay``: run until Ctrl-C, print the counts on exit (stderr)."""
    import json
    import sys

    imp = LinkImpairment(
        loss=args.loss, dup=args.dup, reorder=args.reorder, delay_ms=args.delay_ms, jitter_ms=args.jitter_ms
    )
    relay = LossyRelay(args.listen, args.to, both=imp, seed=args.seed).start()
    print(
        f"sitl relay: {relay.listen_url} <-> {args.to} (loss {imp.loss:g}, dup {imp.dup:g}, reorder "
        f"{imp.reorder:g}, delay {imp.delay_ms:g} ms each way, seed {args.seed})",
        file=sys.stderr,
    )
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        relay.stop()
        print(json.dumps(relay.stats_dict()), file=sys.stderr)
    return 0


__all__ = ["DirectionStats", "LinkImpairment", "LossyRelay", "main_relay", "mavlink_frames"]
