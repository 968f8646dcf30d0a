"""The state of `sitl.mission.server.MissionServer` that its mixins (upload_handler, download_handler) share,
declared once for the type checker: the base class of each mixin and of the server. ``MissionServer.__init__`` sets
each attribute; the methods one side calls on another are declared under TYPE_CHECKING. At run time the class holds
nothing."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mavshared.mission_item import MissionItem
    from sitl.mission.download_handler import DownloadState
    from sitl.mission.upload_handler import UploadState


class MissionServerState:
    """What every mixin of `sitl.mission.server.MissionServer` may read and write (the module docstring)."""

    flavour: str  # "px4" or "ardupilot"
    _send: Callable[[Any], None]
    _now_s: Callable[[], float]  # simulated time
    _mav: Any  # the vehicle's pymavlink MAVLink encoder (pymavlink is untyped)
    _lists: dict[int, list[MissionItem]]  # mission type -> the stored list
    current_seq: int
    on_mission_changed: Callable[[], None] | None
    on_current_changed: Callable[[int], None] | None
    home_lat_lon_alt: tuple[float, float, float] | None  # deg, deg, m AMSL
    _int_mode: bool  # PX4: MISSION_REQUEST_INT (else MISSION_REQUEST)
    _upload: UploadState | None
    _download: DownloadState | None
    _last_upload_done: tuple[int, int, int, int] | None  # (sysid, compid, type, count) for a duplicate's ACK
    statustexts: list[str]
    _statustext_out: Callable[[str, int], None]

    if TYPE_CHECKING:
        # sitl/mission/server.py
        @staticmethod
        def _src(msg: Any) -> tuple[int, int]: ...
        def _ack(self, sysid: int, compid: int, result: int, mission_type: int) -> None: ...
        def _statustext(self, text: str, severity: int) -> None: ...

        # sitl/mission/download_handler.py
        def _home_item(self) -> MissionItem: ...
