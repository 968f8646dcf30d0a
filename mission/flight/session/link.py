"""A MAVLink connection to one autopilot, opened with pymavlink.

pymavlink comes through ``mavshared/mavlink.py``, which sets MAVLink 2 first (with MAVLink 1 dialects
`mission_type`, a MAVLink 2 extension field, is silently dropped, so fence and rally transfers would turn into
mission transfers; https://mavlink.io/en/services/mission.html "Mission Types").

Opening one, and the order a GCS must do it in: mission/flight/session/connect.py.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from mavshared.errors import MissionError

#: pymavlink's MAVLink 2 `ardupilotmega` dialect module (a superset of `common`), pinned here for
#: constants and enum names (MAV_FRAME_*, MAV_CMD_*, MAV_MISSION_*). Not `mavutil.mavlink`: that global
#: is swapped by every `mavlink_connection(dialect=...)` call (and is `all` by default in pymavlink
#: 2.4.50). Encode messages with the connection's own `link.mav`.
from mavshared.mavlink import ardupilotmega as mavlink
from mavshared.mavlink import mavutil

if TYPE_CHECKING:
    from mission.flight.transfer.link_quality import LinkQuality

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
    #: what the mission client has measured of the link (mission/flight/transfer/link_quality.py quality_of)
    _mission_quality: LinkQuality | None = field(default=None, repr=False, compare=False)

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


__all__ = [
    "FLAVOURS",
    "FLAVOUR_ARDUPILOT",
    "FLAVOUR_GENERIC",
    "FLAVOUR_PX4",
    "Link",
    "SigningRequired",
    "flavour_of_autopilot",
    "is_autopilot_heartbeat",
    "is_signed_frame",
    "mavlink",
    "mavutil",
]
