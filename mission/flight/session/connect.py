"""Opening a link to an autopilot: a connection string to a pymavlink device (UDP, TCP, serial), our GCS heartbeat
started, the autopilot's heartbeat awaited, signing checked.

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
from typing import Any

from mavshared.errors import MissionError
from mavshared.mavlink import mavutil
from mission.flight.session.link import (
    _DIALECT_BY_FLAVOUR,
    FLAVOUR_GENERIC,
    FLAVOURS,
    GCS_COMPONENT_ID_DEFAULT,
    GCS_SYSTEM_ID_DEFAULT,
    HEARTBEAT_PERIOD_S,
    Link,
    SigningRequired,
    is_signed_frame,
)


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
