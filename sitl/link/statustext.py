"""STATUSTEXT out, the way each autopilot sends it: one sender for the autopilot, its mission server and its mission
executor, so ids and formatting agree.

PX4 (events-backed texts) ends every text with a tab and counts ``id`` up (recording px4_sih_mavsdk_session);
ArduPilot sends id 0 and no tab (ardupilot_copter_pymavlink_session). A text longer than the field's 50 bytes goes
out in chunks (``id``, ``chunk_seq``) as each autopilot splits it (mavshared/statustext.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mavshared.statustext import chunks

SEV_CRITICAL = 2
SEV_WARNING = 4
SEV_INFO = 6


class StatusTextSender:
    """``sender(text, severity)`` sends one STATUSTEXT; ``sent`` keeps (t_s, severity, text) of each."""

    def __init__(self, send: Callable[[Any], None], mav: Any, flavour: str, now_s: Callable[[], float]):
        self._send = send
        self._mav = mav
        self._px4 = flavour == "px4"
        self._now_s = now_s
        self._id = 0
        self.sent: list[tuple[float, int, str]] = []

    def __call__(self, text: str, severity: int = SEV_INFO, *, px4_event: bool = True) -> None:
        """``px4_event``: PX4 sends it through its events interface, whose STATUSTEXT ends in a tab; a False one is
        a plain mavlink_log message (no tab), e.g. the geofence's "Geofence: approaching or outside geofence"."""
        self.sent.append((self._now_s(), severity, text))
        wire = text + "\t" if self._px4 and px4_event else text
        data = wire.encode()
        if self._px4 or len(data) > 50:  # PX4: every text takes an id; ArduPilot: a text of chunks, never 0
            self._id = (self._id + 1) & 0xFFFF or 1
        for part, text_id, seq in chunks(data, "px4" if self._px4 else "ardupilot", self._id):
            self._send(self._mav.statustext_encode(severity, part, text_id, seq))
