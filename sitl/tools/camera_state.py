"""The state of `sitl.tools.mavlink_camera.MavlinkCamera` that its mixins (camera_commands, camera_messages) share,
declared once for the type checker: the base class of each mixin and of the camera. ``MavlinkCamera.__init__`` sets
each attribute; the camera's methods the mixins call are declared under TYPE_CHECKING. At run time the class holds
nothing."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl.autopilot.camera_trigger import CaptureSchedule
    from sitl.tools.camera_commands import _Cmd
    from sitl.tools.camera_fix import Image
    from sitl.tools.mavlink_camera import CameraSpec


class CameraState:
    """What every mixin of `sitl.tools.mavlink_camera.MavlinkCamera` may read and write (the module docstring)."""

    conn: Any  # the pymavlink connection (its ``mav`` encodes; pymavlink is untyped)
    spec: CameraSpec
    images: list[Image]
    _pos: Any  # the newest usable GLOBAL_POSITION_INT of the autopilot (None before one)
    _schedule: CaptureSchedule
    _vehicle_ms: int | None  # newest time_boot_ms of the autopilot's telemetry on this link
    _last_single_seq: tuple[int, int] | None  # (sequence number, vehicle ms) of the last single shot
    _last_result: int  # the MAV_RESULT of the command answered last
    #: per (command, sender system, sender component): the last one done, its MAV_RESULT and the vehicle ms it came
    _done: dict[tuple[int, int, int], tuple[_Cmd, int, int]]

    if TYPE_CHECKING:
        # sitl/tools/mavlink_camera.py
        def _send(self, msg: Any) -> None: ...
        def _time_ms(self) -> int: ...
        def _capture(self) -> Image: ...

        # sitl/tools/camera_messages.py
        def _message(self, msg_id: int, index: float) -> Any: ...
