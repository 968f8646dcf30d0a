"""Shared test helpers for real sockets on loopback: the free ports of mission/flight/session/sitl_process.py, and a relay
that loses one image's record."""

from mavshared.mavlink import common as mavlink
from mission.flight.session.sitl_process import free_port, free_udp_port
from sitl.link.relay import LossyRelay

__all__ = ["ImageLosingRelay", "free_port", "free_udp_port"]


class ImageLosingRelay(LossyRelay):
    """A clean relay that loses the first CAMERA_IMAGE_CAPTURED of image ``index`` on its way down (the vehicle's
    camera took it; its record never reached the client), and counts what it lost."""

    def __init__(self, index: int, listen: str = "udp:127.0.0.1:0", **kw):
        super().__init__(listen, "udp:127.0.0.1:0", **kw)
        self.index = index
        self.lost = 0
        self._parser = mavlink.MAVLink(None)

    def _admit(self, direction: str, data: bytes) -> None:
        if direction == "down" and not self.lost:
            try:
                msgs = self._parser.parse_buffer(data) or []
            except mavlink.MAVError:
                msgs = []
            if any(m.get_type() == "CAMERA_IMAGE_CAPTURED" and m.image_index == self.index for m in msgs):
                self.lost += 1
                return
        super()._admit(direction, data)
