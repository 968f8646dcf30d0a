"""The MAVLink camera component inside the built-in SITL's process, on the SITL's own link, as real PX4 plus
``sitl camera`` on its onboard link gives it to a ground station."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from sitl.tools.mavlink_camera import COMPONENT_ID, MavlinkCamera


class _BytesOut:
    """The file a pymavlink encoder writes to: the SITL link's ``send_bytes``."""

    def __init__(self, send_bytes: Callable[[bytes], None]):
        self.write = send_bytes


class _SharedLink:
    """What MavlinkCamera uses of a connection (its ``mav``) when the camera shares the built-in SITL's link."""

    def __init__(self, mav: Any):
        self.mav = mav

    def close(self) -> None:
        pass


class OnboardCamera(MavlinkCamera):
    """The same camera component inside the built-in SITL's process, on the SITL's own link: what real PX4 plus
    ``sitl camera`` on its onboard link gives a ground station (the camera's HEARTBEAT, ACKs and images, PX4 forwarding
    both ways), without a socket or thread of its own. The SITL feeds it (``handle``) the commands addressed to it and
    the vehicle's own estimate (GLOBAL_POSITION_INT, ATTITUDE_QUATERNION, as PX4's onboard link streams them to a
    camera: it asks for nothing), and calls ``tick`` once per control period; it sends as component 100 through
    ``send_bytes``. ``dialect``: the link's pymavlink dialect module."""

    def __init__(self, dialect: Any, send_bytes: Callable[[bytes], None], system_id: int = 1, **kw: Any):
        super().__init__("onboard", system_id=system_id, **kw)
        self.conn = _SharedLink(dialect.MAVLink(_BytesOut(send_bytes), srcSystem=system_id, srcComponent=COMPONENT_ID))
        self.autopilot_component = 1
        self._streams_acked = True  # the autopilot's estimate comes to it directly

    def connect(self, stop: threading.Event | None = None) -> bool:
        return True

    def handle(self, msg: Any) -> None:
        """One message the camera receives (a command for it, or the autopilot's telemetry)."""
        self._handle(msg)

    @property
    def capturing(self) -> bool:
        """An interval capture is running (it wants the vehicle's estimate every tick)."""
        return self._schedule.capturing

    def tick(self) -> None:
        """HEARTBEAT at 1 Hz of the vehicle's clock and due interval images."""
        self._housekeeping()
