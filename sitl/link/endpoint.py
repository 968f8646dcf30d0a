"""MAVLink 2 transport for the SITL over real sockets (UDP out/in, TCP in), built on pymavlink's codec.

Why our own sockets instead of ``mavutil.mavlink_connection``: PX4's SITL link behaves as
"send to a configured address AND answer whoever talks to us" (PX4 ``mavlink start -o 14540``
plus learning the remote address from incoming packets); mavutil's udpout/udpin modes each do
only one half. We keep pymavlink for what it is good at: packing and parsing MAVLink 2.

URL forms (the first is PX4's default offboard link, see docs/sitl.md):

* ``udp:HOST:PORT`` / ``udpout:HOST:PORT`` - bind an ephemeral local port (or ``bind_port``),
  send to HOST:PORT, and also answer every peer that sends to us.
* ``udpin:HOST:PORT`` - listen on HOST:PORT, answer the peers learned from incoming packets.
* ``tcpin:HOST:PORT`` - listen for TCP clients (like ArduPilot's SERIAL0 on 5760); every client
  receives everything sent.

Signing (``signing_key``): every frame sent is signed; a frame received counts only if it carries a good
signature and a fresh timestamp (mavshared/signing.py, one state shared by every peer's parser, so a frame
replayed from another address is refused too), or is one of the few a signing autopilot of that flavour takes
unsigned (``signing.ACCEPT_UNSIGNED``: radio status reports); the others are dropped and counted in ``bad_packets``
and in ``signing.refused_*``.

Robustness: garbage bytes and malformed/unknown messages never raise; they are counted in
``bad_packets`` and dropped (pymavlink ``robust_parsing`` plus a try/except per datagram).
"""

from __future__ import annotations

import select
import socket
import threading
from dataclasses import dataclass
from typing import Any

from mavshared.mavlink import ardupilotmega as _ardupilotmega
from mavshared.mavlink import common as _common

DIALECTS = {"px4": _common, "common": _common, "ardupilot": _ardupilotmega, "ardupilotmega": _ardupilotmega}

_MAX_DATAGRAM = 65535
#: UDP peers answered at once; a new one beyond evicts the one heard from least recently. Every peer gets all the
#: telemetry, so datagrams from thousands of source ports (anyone on the network can send them) would otherwise
#: multiply the loop's sends until it cannot keep its clock. PX4 answers only its last sender.
MAX_UDP_PEERS = 16


class EndpointError(ValueError):
    """Bad endpoint URL (the message names the cause)."""


@dataclass(frozen=True)
class EndpointUrl:
    """A parsed link URL: ``kind`` is ``udpout``, ``udpin`` or ``tcpin``."""

    kind: str
    host: str
    port: int


def parse_url(url: str) -> EndpointUrl:
    """Parse ``udp:127.0.0.1:14540`` style URLs (also accepts ``udp://`` forms)."""
    text = url.strip()
    if "://" in text:
        scheme, rest = text.split("://", 1)
    elif ":" in text:
        scheme, rest = text.split(":", 1)
    else:
        raise EndpointError(f"endpoint '{url}': expected SCHEME:HOST:PORT, e.g. udp:127.0.0.1:14540")
    scheme = scheme.lower()
    kinds = {"udp": "udpout", "udpout": "udpout", "udpin": "udpin", "tcpin": "tcpin"}
    if scheme not in kinds:
        raise EndpointError(f"endpoint '{url}': unsupported scheme '{scheme}' (use udp, udpout, udpin or tcpin)")
    if ":" not in rest:
        raise EndpointError(f"endpoint '{url}': missing port")
    host, port_text = rest.rsplit(":", 1)
    host = host or "0.0.0.0"
    try:
        port = int(port_text)
    except ValueError:
        raise EndpointError(f"endpoint '{url}': port '{port_text}' is not an integer") from None
    if not 0 <= port <= 65535:
        raise EndpointError(f"endpoint '{url}': port {port} out of range 0..65535")
    return EndpointUrl(kinds[scheme], host, port)


def _new_parser(dialect: Any, signing: Any = None) -> Any:
    """A robust pymavlink parser, keyed with the endpoint's signing state when it has one."""
    parser = dialect.MAVLink(None)
    parser.robust_parsing = True
    if signing is not None:
        from mavshared.signing import install

        install(parser, signing)
    return parser


class _Peer:
    """One remote: its address and its own parser (stream state must not mix between peers)."""

    def __init__(self, dialect: Any, addr: Any, sock: socket.socket | None = None, signing: Any = None):
        self.addr = addr
        self.sock = sock  # TCP only
        self.parser = _new_parser(dialect, signing)
        self.last_rx = 0  # the endpoint's packets_in when it last heard this peer


class MavlinkEndpoint:
    """Sends and receives MAVLink 2 messages on one link; not a MAVLink router (no forwarding)."""

    def __init__(
        self,
        url: str,
        flavour: str = "px4",
        source_system: int = 1,
        source_component: int = 1,
        bind_port: int = 0,
        signing_key: bytes | None = None,
    ):
        if flavour not in DIALECTS:
            raise EndpointError(f"flavour '{flavour}': expected px4 or ardupilot")
        self.url = parse_url(url)
        self.dialect = DIALECTS[flavour]
        # Encoder shared by all peers: it owns the outgoing sequence number.
        self.mav = self.dialect.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.signing = None
        if signing_key is not None:
            from mavshared.signing import ACCEPT_UNSIGNED, ClockedSigning, install

            self.signing = install(
                self.mav,
                ClockedSigning(
                    signing_key,
                    accept_unsigned=ACCEPT_UNSIGNED["ardupilot" if self.dialect is _ardupilotmega else "px4"],
                ),
            )
        self._lock = threading.Lock()
        self._peers: dict[Any, _Peer] = {}
        self._target: tuple[str, int] | None = None
        self._listen: socket.socket | None = None
        self.bad_packets = 0
        self.packets_in = 0
        self.packets_out = 0
        self.closed = False
        kind = self.url.kind
        if kind in ("udpout", "udpin"):
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if kind == "udpout":
                self._sock.bind(("0.0.0.0", bind_port))
                self._target = (self.url.host, self.url.port)
            else:
                self._sock.bind((self.url.host, self.url.port))
            self._sock.setblocking(False)
        else:
            self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._listen.bind((self.url.host, self.url.port))
            self._listen.listen(4)
            self._listen.setblocking(False)
            self._sock = self._listen

    # ----------------------------------------------------------------------------- info
    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()[:2]

    @property
    def peers(self) -> list[Any]:
        return list(self._peers)

    # ----------------------------------------------------------------------------- send
    def send(self, msg: Any) -> None:
        """Pack ``msg`` (a pymavlink message object) as MAVLink 2 and send it to every peer."""
        with self._lock:
            try:
                buf = msg.pack(self.mav)
            except Exception:  # a malformed outgoing message must not kill the loop
                self.bad_packets += 1
                return
            self.mav.seq = (self.mav.seq + 1) % 256
            self._send_bytes_locked(buf)

    def send_bytes(self, buf: bytes) -> None:
        with self._lock:
            self._send_bytes_locked(buf)

    def _send_bytes_locked(self, buf: bytes) -> None:
        if self.closed:
            return
        if self.url.kind == "tcpin":
            for key, peer in list(self._peers.items()):
                assert peer.sock is not None  # a TCP peer has its connection
                try:
                    peer.sock.sendall(buf)
                except OSError:
                    self._drop_peer(key)
            self.packets_out += 1
            return
        addrs = set(self._peers)
        if self._target is not None:
            addrs.add(self._target)
        for addr in addrs:
            try:
                self._sock.sendto(buf, addr)
            except OSError:
                pass  # nobody listening yet (ICMP unreachable) is normal for UDP
        self.packets_out += 1

    # ----------------------------------------------------------------------------- receive
    def fileno(self) -> int:
        return self._sock.fileno()

    def wait_readable(self, timeout_s: float) -> bool:
        """Block up to ``timeout_s`` until data may be read (lets the loop sleep yet answer at once)."""
        if self.closed:
            return False
        socks = [self._sock] + [p.sock for p in self._peers.values() if p.sock is not None]
        try:
            readable, _, _ = select.select(socks, [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            return False
        return bool(readable)

    def poll(self) -> list[Any]:
        """Return all messages that have arrived (non-blocking). Never raises on bad input."""
        if self.closed:
            return []
        out: list[Any] = []
        if self.url.kind == "tcpin":
            self._accept()
            for key, peer in list(self._peers.items()):
                assert peer.sock is not None  # a TCP peer has its connection
                while True:
                    try:
                        data = peer.sock.recv(_MAX_DATAGRAM)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        self._drop_peer(key)
                        break
                    if not data:
                        self._drop_peer(key)
                        break
                    out.extend(self._parse(peer, data))
            return out
        while True:
            try:
                data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue  # ICMP unreachable from an earlier sendto (Linux reports it here)
            except OSError:
                break
            sender = self._peers.get(addr)
            if sender is None:
                with self._lock:
                    if len(self._peers) >= MAX_UDP_PEERS:
                        del self._peers[min(self._peers, key=lambda a: self._peers[a].last_rx)]
                    sender = self._peers[addr] = _Peer(self.dialect, addr, signing=self.signing)
            out.extend(self._parse(sender, data))
            sender.last_rx = self.packets_in
        return out

    def _parse(self, peer: _Peer, data: bytes) -> list[Any]:
        self.packets_in += 1
        try:
            msgs = peer.parser.parse_buffer(data) or []
        except Exception:
            # pymavlink can raise on truncated/odd input even in robust mode: reset the stream.
            self.bad_packets += 1
            peer.parser = _new_parser(self.dialect, self.signing)
            return []
        if self.url.kind != "tcpin":
            # UDP: a datagram is a whole unit; a truncated frame must not swallow the next datagram's bytes
            p = peer.parser
            p.buf = bytearray()
            p.buf_index = 0
            p.expected_length = 8  # HEADER_LEN_V1 + 2, as after construction
            p.have_prefix_error = False
        good = []
        for m in msgs:
            if m is None or m.get_type() == "BAD_DATA" or m.get_type().startswith("UNKNOWN"):
                self.bad_packets += 1
                continue
            good.append(m)
        return good

    def _accept(self) -> None:
        assert self._listen is not None  # tcpin: the endpoint listens
        while True:
            try:
                conn, addr = self._listen.accept()
            except (BlockingIOError, InterruptedError, OSError):
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._peers[addr] = _Peer(self.dialect, addr, conn, signing=self.signing)

    def _drop_peer(self, key: Any) -> None:
        peer = self._peers.pop(key, None)
        if peer is not None and peer.sock is not None:
            try:
                peer.sock.close()
            except OSError:
                pass

    # ----------------------------------------------------------------------------- close
    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
            for key in list(self._peers):
                self._drop_peer(key)
            try:
                self._sock.close()
            except OSError:
                pass
