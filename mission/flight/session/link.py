"""A MAVLink connection to one autopilot, opened with pymavlink.

pymavlink comes through ``mavshared/mavlink.py``, which sets MAVLink 2 first (with MAVLink 1 dialects
`mission_type`, a MAVLink 2 extension field, is silently dropped, so fence and rally transfers would turn into
mission transfers; https://mavlink.io/en/services/mission.html "Mission Types").

What `connect()` does, in the order a GCS must do it (https://mavlink.io/en/services/heartbeat.html):
1. open the pymavlink connection (dialect `common` for PX4, `ardupilotmega` for ArduPilot),
2. start our own GCS heartbeat at 1 Hz from a background thread (sysid 255, compid 190
   MAV_COMP_ID_MISSIONPLANNER by default): a vehicle on a `udpin` port only learns our address from
   our first packet, and PX4/ArduPilot treat a GCS without heartbeat as lost (GCS failsafe),
3. wait for the autopilot's heartbeat — ignoring GCSs and non-autopilot components — and take the
   target system/component and the autopilot flavour from it.

Signing (``signing_key``, https://mavlink.io/en/guide/message_signing.html, mavshared/signing.py): everything
we send is signed, and only frames signed with the key (or a radio's RADIO_STATUS) are taken; a vehicle that answers
only unsigned, or with another key, is named in one line. Without a key, a vehicle whose heartbeat is signed is asked
one command: no answer means it ignores unsigned senders, said in one line instead of a timeout later.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from mavshared.errors import MissionError

#: pymavlink's MAVLink 2 `ardupilotmega` dialect module (a superset of `common`), pinned here for
#: constants and enum names (MAV_FRAME_*, MAV_CMD_*, MAV_MISSION_*). Not `mavutil.mavlink`: that global
#: is swapped by every `mavlink_connection(dialect=...)` call (and is `all` by default in pymavlink
#: 2.4.50). Encode messages with the connection's own `link.mav`.
from mavshared.mavlink import ardupilotmega as mavlink
from mavshared.mavlink import mavutil

FLAVOUR_PX4 = "px4"
FLAVOUR_ARDUPILOT = "ardupilot"
#: Anything else that is an autopilot (MAV_AUTOPILOT_GENERIC, e.g. MAVSDK's autopilot-side server).
FLAVOUR_GENERIC = "generic"
FLAVOURS = (FLAVOUR_PX4, FLAVOUR_ARDUPILOT, FLAVOUR_GENERIC)

_DIALECT_BY_FLAVOUR = {FLAVOUR_PX4: "common", FLAVOUR_ARDUPILOT: "ardupilotmega", FLAVOUR_GENERIC: "common"}

GCS_SYSTEM_ID_DEFAULT = 255
GCS_COMPONENT_ID_DEFAULT = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190
HEARTBEAT_PERIOD_S = 1.0  # https://mavlink.io/en/services/heartbeat.html: "typically 1 Hz"


class SigningRequired(MissionError):
    """The vehicle signs its messages and ignores our unsigned ones (we have no key)."""


def flavour_of_autopilot(autopilot: int) -> str:
    """MAV_AUTOPILOT of a HEARTBEAT -> "px4" (12), "ardupilot" (3) or "generic" (anything else)."""
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return FLAVOUR_PX4
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return FLAVOUR_ARDUPILOT
    return FLAVOUR_GENERIC


def is_autopilot_heartbeat(msg: Any) -> bool:
    """True for a HEARTBEAT sent by a flight controller, not a GCS or a camera/gimbal/companion.

    Per https://mavlink.io/en/services/heartbeat.html a component that is not a flight controller
    reports MAV_AUTOPILOT_INVALID, and ground stations report MAV_TYPE_GCS.
    """
    return (
        msg.get_type() == "HEARTBEAT"
        and msg.type != mavlink.MAV_TYPE_GCS
        and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
    )


def is_signed_frame(msg: Any) -> bool:
    """The frame carried a signature (incompat flag 0x01), checked or not: pymavlink's ``get_signed()`` is True
    only for a signature it verified, i.e. never on a link without a key."""
    return bool(msg.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED)


def pymavlink_device(connection_string: str) -> tuple[str, int | None]:
    """Our connection string -> (pymavlink device, serial baud or None).

    Accepted (pymavlink's own syntax, plus the MAVSDK/QGC `scheme://` spellings):
    - `udp:HOST:PORT` / `udpin:HOST:PORT` / `udp://HOST:PORT` / `udpin://HOST:PORT`: listen on that port,
      as QGC and MAVSDK do for PX4 SITL (which sends to 14540/14550),
    - `udpout:HOST:PORT` / `udpout://HOST:PORT`: send to a vehicle listening there,
    - `tcp:HOST:PORT` / `tcp://HOST:PORT`: TCP client (ArduPilot SITL's 5760),
    - serial: `/dev/ttyACM0`, `/dev/ttyACM0:57600`, `/dev/ttyUSB0,921600`, `serial:///dev/ttyUSB0:57600`, `COM3:57600`.
    """
    s = connection_string.strip()
    if not s:
        raise MissionError("empty MAVLink connection string (expected e.g. udp:127.0.0.1:14540)")
    for scheme, prefix in (
        ("udpin://", "udpin:"),
        ("udp://", "udpin:"),
        ("udpout://", "udpout:"),
        ("tcp://", "tcp:"),
        ("serial://", "serial:"),
    ):
        if s.startswith(scheme):
            s = prefix + s[len(scheme) :]
            break
    if s.startswith("udp:"):
        s = "udpin:" + s[4:]
    if s.startswith(("udpin:", "udpout:", "tcp:")):
        host_port = s.split(":", 1)[1]
        host, _, port = host_port.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise MissionError(
                f"bad MAVLink connection string {connection_string!r}: expected HOST:PORT after the scheme"
            )
        return s, None
    if s.startswith("serial:"):
        s = s[len("serial:") :]
    if s.startswith("/dev/") or s.upper().startswith("COM"):
        for sep in (",", ":"):
            dev, _, baud = s.rpartition(sep)
            if dev and baud.isdigit():
                return dev, int(baud)
        return s, 57600
    raise MissionError(
        f"bad MAVLink connection string {connection_string!r}: expected udp:HOST:PORT (listen), "
        "udpout:HOST:PORT, tcp:HOST:PORT or a serial device like /dev/ttyACM0:57600"
    )


@dataclass
class Link:
    """One open MAVLink connection to one autopilot (pymavlink `mavfile` + the ids to address it).

    `target_system`/`target_component` are the autopilot's, taken from its heartbeat; `source_*` are ours.
    Send only through `send()` (one lock for this thread and the heartbeat thread: pymavlink's
    sequence counter and socket writes are not thread-safe). Receive only from one thread.
    """

    conn: Any
    connection_string: str
    target_system: int = 0
    target_component: int = 0
    flavour: str = FLAVOUR_GENERIC
    source_system: int = GCS_SYSTEM_ID_DEFAULT
    source_component: int = GCS_COMPONENT_ID_DEFAULT
    _send_lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _stop: threading.Event = field(default_factory=threading.Event, repr=False)
    _hb_thread: threading.Thread | None = field(default=None, repr=False)
    #: the link's signing state (mavshared/signing.py ClockedSigning) or None: unsigned
    signing: Any = field(default=None, repr=False)

    @property
    def mav(self) -> Any:
        """The connection's pymavlink MAVLink encoder (use its `*_encode` methods, then `send`)."""
        return self.conn.mav

    def send(self, msg: Any) -> None:
        """Send one encoded message (thread-safe)."""
        with self._send_lock:
            self.conn.mav.send(msg)

    def send_heartbeat(self) -> None:
        """Our GCS heartbeat: MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, state ACTIVE."""
        self.send(
            self.mav.heartbeat_encode(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            )
        )

    def start_heartbeat(self, period_s: float = HEARTBEAT_PERIOD_S) -> None:
        """Send our heartbeat now and then every `period_s` from a daemon thread until `close()`."""
        if self._hb_thread is not None:
            return

        def run() -> None:
            while True:
                try:
                    self.send_heartbeat()
                except (OSError, ValueError):  # socket closed under us: close() is running
                    return
                if self._stop.wait(period_s):
                    return

        self._hb_thread = threading.Thread(target=run, name=f"gcs-heartbeat {self.connection_string}", daemon=True)
        self._hb_thread.start()

    def drain(self) -> None:
        """Drop whatever is already queued (stale answers of an earlier transfer must not be taken for new ones)."""
        while self.conn.recv_match(blocking=False) is not None:
            pass

    def recv_match(
        self,
        types: str | Iterable[str],
        timeout_s: float,
        condition: Callable[[Any], bool] | None = None,
        *,
        from_target: bool = True,
    ) -> Any | None:
        """Wait up to `timeout_s` for a message of one of `types`; None on timeout (never raises on timeout).

        With `from_target` only messages sent by our autopilot (`target_system`/`target_component`) and
        addressed to us (or broadcast: target 0) count, so a second GCS on the same link (QGC, MAVSDK) or
        another vehicle cannot be mistaken for our peer. `condition(msg)` filters further. Blocking
        select() with the remaining time: no sleeps, returns as soon as the message is there.
        """
        wanted = {types} if isinstance(types, str) else set(types)
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            msg = self.conn.recv_match(type=wanted, blocking=True, timeout=remaining)
            if msg is None:
                continue  # pymavlink returned early (idle hook, partial packet): re-check the deadline
            if from_target and not self._is_from_target_to_us(msg):
                continue
            if condition is not None and not condition(msg):
                continue
            return msg

    def _is_from_target_to_us(self, msg: Any) -> bool:
        if self.target_system and msg.get_srcSystem() != self.target_system:
            return False
        if self.target_component and msg.get_srcComponent() != self.target_component:
            return False
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.source_system) and tc in (0, self.source_component)

    def wait_heartbeat(self, timeout_s: float = 10.0, target_system: int | None = None) -> Any:
        """Wait for an autopilot heartbeat; set target ids and flavour from it; return it.

        Heartbeats from GCSs (MAV_TYPE_GCS) and from components that are no autopilot
        (MAV_AUTOPILOT_INVALID: cameras, gimbals, companions) are skipped. With `target_system`, only
        that system counts. Raises MissionError (one line, naming the connection string) on timeout.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            self._check_signing_refusals()
            if remaining <= 0:
                who = f"system {target_system}" if target_system else "any autopilot"
                raise MissionError(
                    f"no autopilot heartbeat on {self.connection_string} within {timeout_s:g} s (waited for {who}; "
                    "check the connection string, that the vehicle/SITL is running and the port is not used by another program)"
                )
            # short waits with signing: refused heartbeats are told after three (3 s), not after the whole timeout
            msg = self.conn.recv_match(
                type="HEARTBEAT", blocking=True, timeout=min(remaining, 0.5) if self.signing is not None else remaining
            )
            if msg is None or not is_autopilot_heartbeat(msg):
                continue
            if msg.get_srcSystem() == self.source_system and msg.get_srcComponent() == self.source_component:
                continue  # our own echo
            if target_system and msg.get_srcSystem() != target_system:
                continue
            self.target_system = msg.get_srcSystem()
            self.target_component = msg.get_srcComponent()
            self.flavour = flavour_of_autopilot(msg.autopilot)
            return msg

    def enable_signing(self, key: bytes, link_id: int = 0) -> None:
        """From now on sign what we send with ``key`` and take only what is signed with it (or RADIO_STATUS)."""
        from mavshared.signing import CLIENT_ACCEPT_UNSIGNED, ClockedSigning, install

        with self._send_lock:
            self.signing = install(
                self.conn.mav, ClockedSigning(key, link_id=link_id, accept_unsigned=CLIENT_ACCEPT_UNSIGNED)
            )

    def _check_signing_refusals(self, heartbeats: int = 3) -> None:
        """With signing: raise once ``heartbeats`` HEARTBEATs were refused, unsigned or wrongly signed, and no frame
        at all came signed with our key (another station's unsigned heartbeats are not the vehicle's)."""
        sg = self.signing
        if sg is None or sg.goodsig_count:  # something on the link signs with our key: wait for its heartbeat
            return
        if sg.refused_unsigned[0] >= heartbeats:
            raise MissionError(
                f"{self.connection_string}: the vehicle answers unsigned: it has no signing key set (set it over a "
                "trusted link with mission signing-setup; PX4 752ecd3d1b has no MAVLink signing), or drop the key"
            )
        if sg.refused_bad_signature[0] >= heartbeats:
            raise MissionError(
                f"{self.connection_string}: the vehicle signs with another key (or replays old "
                "frames): check the signing key"
            )

    def probe_unsigned(self, attempts: int = 3, timeout_s: float = 1.0) -> bool:
        """True if the vehicle answers an unsigned request (MAV_CMD_REQUEST_MESSAGE for AUTOPILOT_VERSION: any
        COMMAND_ACK counts). ArduPilot takes unsigned frames on SERIAL0/USB (GCS_Signing.cpp, channel 0) while it
        signs; elsewhere a signing vehicle drops them."""
        cmd = mavlink.MAV_CMD_REQUEST_MESSAGE
        for _ in range(attempts):
            self.send(
                self.mav.command_long_encode(
                    self.target_system,
                    self.target_component,
                    cmd,
                    0,
                    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
            )
            if self.recv_match("COMMAND_ACK", timeout_s, lambda m: m.command == cmd) is not None:
                return True
        return False

    def close(self) -> None:
        """Stop the heartbeat thread and close the socket/port. Idempotent."""
        self._stop.set()
        if self._hb_thread is not None and self._hb_thread is not threading.current_thread():
            self._hb_thread.join(timeout=2.0)
        with self._send_lock:
            try:
                self.conn.close()
            except OSError:
                pass

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_connection(
    connection_string: str,
    *,
    flavour: str | None = None,
    source_system: int = GCS_SYSTEM_ID_DEFAULT,
    source_component: int = GCS_COMPONENT_ID_DEFAULT,
    signing_key: bytes | None = None,
    link_id: int = 0,
) -> Link:
    """Open the pymavlink connection only (no heartbeat thread, no wait): for tests and tools.

    The dialect is `common` for PX4, `ardupilotmega` for ArduPilot; when the flavour is not known yet
    (None) `ardupilotmega` is used, a superset of `common` that parses both autopilots' messages.
    `signing_key` (32 bytes): sign what we send with `link_id`, take only what is signed with it.
    """
    if flavour is not None and flavour not in FLAVOURS:
        raise MissionError(f"unknown autopilot flavour {flavour!r}: expected one of {', '.join(FLAVOURS)}")
    if not 1 <= source_system <= 255 or not 0 <= source_component <= 255:
        raise MissionError(f"bad GCS ids sysid={source_system} compid={source_component}: sysid 1..255, compid 0..255")
    device, baud = pymavlink_device(connection_string)
    dialect = _DIALECT_BY_FLAVOUR.get(flavour or "", "ardupilotmega")
    kwargs: dict[str, Any] = dict(source_system=source_system, source_component=source_component, dialect=dialect)
    if baud is not None:
        kwargs["baud"] = baud
    try:
        # pymavlink's TCP client prints its retries ("[Errno 111] Connection refused sleeping") on stdout, where a
        # --json command's report goes: they go to stderr
        with contextlib.redirect_stdout(sys.stderr):
            conn = mavutil.mavlink_connection(device, **kwargs)
    except (OSError, ValueError) as exc:
        raise MissionError(f"cannot open MAVLink connection {connection_string}: {exc}") from None
    link = Link(
        conn=conn,
        connection_string=connection_string,
        flavour=flavour or FLAVOUR_GENERIC,
        source_system=source_system,
        source_component=source_component,
    )
    if signing_key is not None:
        link.enable_signing(signing_key, link_id)
    return link


def connect(
    connection_string: str,
    *,
    flavour: str | None = None,
    timeout_s: float = 10.0,
    target_system: int | None = None,
    source_system: int = GCS_SYSTEM_ID_DEFAULT,
    source_component: int = GCS_COMPONENT_ID_DEFAULT,
    heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
    signing_key: bytes | None = None,
) -> Link:
    """Open `connection_string`, start our 1 Hz GCS heartbeat, wait for the autopilot's heartbeat.

    `flavour` (None = detect) picks the dialect; the flavour detected from the heartbeat must agree
    with it, or this raises (a PX4 plan sent to ArduPilot would be misread, e.g. seq 0 is home there).
    `signing_key`: MAVLink 2 signing (module docstring). Without one, a vehicle that signs its heartbeat and
    does not answer an unsigned request is refused here, in one line.
    """
    link = open_connection(
        connection_string,
        flavour=flavour,
        source_system=source_system,
        source_component=source_component,
        signing_key=signing_key,
    )
    try:
        link.start_heartbeat(heartbeat_period_s)
        hb = link.wait_heartbeat(timeout_s, target_system=target_system)
        if signing_key is None and is_signed_frame(hb) and not link.probe_unsigned():
            raise SigningRequired(
                f"{connection_string}: vehicle did not answer: it signs its messages and ignores "
                "unsigned ones (MAVLink 2 signing): give its key (--signing-key-file FILE or "
                "MISSION_SIGNING_KEY)"
            )
        if flavour is not None and link.flavour != flavour:
            detected = link.flavour
            raise MissionError(
                f"{connection_string}: expected a {flavour} autopilot but system {link.target_system} "
                f"reports {detected} in its heartbeat"
            )
    except BaseException:
        link.close()
        raise
    return link


__all__ = [
    "FLAVOURS",
    "FLAVOUR_ARDUPILOT",
    "FLAVOUR_GENERIC",
    "FLAVOUR_PX4",
    "Link",
    "SigningRequired",
    "connect",
    "flavour_of_autopilot",
    "is_autopilot_heartbeat",
    "is_signed_frame",
    "mavlink",
    "mavutil",
    "open_connection",
    "pymavlink_device",
]
