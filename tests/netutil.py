"""Shared test helpers for real sockets on loopback: the free ports of mission/flight/session/sitl_process.py, and a relay
that loses one image's record."""

import socket

from mavshared.mavlink import common as mavlink
from mission.flight.session.sitl_process import free_port, free_udp_port
from sitl.link.relay import LossyRelay, mavlink_frames

#: CAMERA_IMAGE_CAPTURED's message id, as a MAVLink 2 header carries it (3 bytes, little-endian, at offset 7)
IMAGE_CAPTURED_ID = mavlink.MAVLINK_MSG_ID_CAMERA_IMAGE_CAPTURED.to_bytes(3, "little")
#: the relay's receive buffer: PX4's onboard link at speed-up 5 sends about 1 MB/s; the default (~200 kB) lets the
#: kernel drop datagrams whenever the relay's thread waits for a CPU, records of images among them
RELAY_RCVBUF_BYTES = 8 << 20

__all__ = ["ImageLosingRelay", "free_port", "free_udp_port"]


class ImageLosingRelay(LossyRelay):
    """A clean relay that loses the first CAMERA_IMAGE_CAPTURED of image ``index`` on its way down (the vehicle's
    camera took it; its record never reached the client), and counts what it lost."""

    def __init__(self, index: int, listen: str = "udp:127.0.0.1:0", **kw):
        super().__init__(listen, "udp:127.0.0.1:0", **kw)
        self.index = index
        self.lost = 0
        self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RELAY_RCVBUF_BYTES)

    def _admit(self, direction: str, data: bytes) -> None:
        if direction == "down" and not self.lost and self._holds_the_image(data):
            self.lost += 1
            return
        super()._admit(direction, data)

    def _holds_the_image(self, data: bytes) -> bool:
        """Whether the datagram carries image ``index``'s CAMERA_IMAGE_CAPTURED. Only frames of that id are decoded
        (PX4 packs several frames in a datagram): decoding every frame of PX4's stream in Python fell behind it on
        a loaded machine, and the kernel dropped what the relay did not read in time."""
        for frame in mavlink_frames(data)[0]:
            if frame[0] != 0xFD or frame[7:10] != IMAGE_CAPTURED_ID:
                continue
            try:
                msg = mavlink.MAVLink(None).decode(bytearray(frame))
            except mavlink.MAVError:
                continue
            if msg.image_index == self.index:
                return True
        return False
