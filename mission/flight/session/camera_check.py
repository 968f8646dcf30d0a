"""Before take-off: will the vehicle take the images? A sortie flown without a camera is a battery wasted, and the
flight report would only say so after landing ("no confirmed image" at every viewpoint).

What each autopilot needs (docs/field_guide.md, "Camera: one confirmed image per viewpoint"):

- PX4 takes no picture itself: it passes camera commands to a MAVLink camera component (camera protocol v2), so a
  camera's HEARTBEAT (MAV_TYPE_CAMERA) must reach us. A camera sends it at 1 Hz (mavlink.io heartbeat), so 3 s of
  the vehicle's clock hear one even with a datagram lost.
- ArduPilot, AUTO: its own camera driver takes the mission's IMAGE_START_CAPTURE (AP_Mission -> AP_Camera); with
  ``CAM1_TYPE`` = 0 it answers FAILED and nothing is taken, a MAVLink camera on the link or not.
- ArduPilot, GUIDED: its driver (``CAM1_TYPE`` non-zero), or a MAVLink camera heard: we send the capture to it.
"""

from __future__ import annotations

from mavshared.errors import MissionError
from mission.flight.report.flightlog import NO_CAMERA
from mission.flight.session.link import FLAVOUR_PX4

#: vehicle seconds to listen for a camera's HEARTBEAT (it sends one per second)
CAMERA_HEARTBEAT_WAIT_S = 3.0
#: where the crew reads what to set
GUIDE = "docs/field_guide.md#camera-one-confirmed-image-per-viewpoint"
NO_CAMERA_HINT = "or fly without images with --no-camera"


def camera_readiness(session, auto: bool) -> str:
    """How the vehicle will take the images (for the log and the status line), or a one-line MissionError naming
    what to set. ``auto``: the uploaded mission flown in AUTO (the autopilot triggers), else offboard / GUIDED (we
    send IMAGE_START_CAPTURE)."""
    t_end: list[float | None] = [None]

    def heard_or_waited() -> bool:
        now = session.clock.now()
        if session.camera_component is not None:
            return True
        if now is None:
            return False
        if t_end[0] is None:
            t_end[0] = now + CAMERA_HEARTBEAT_WAIT_S
        return now >= t_end[0]

    session.wait(heard_or_waited, CAMERA_HEARTBEAT_WAIT_S + 5.0, "a camera HEARTBEAT")
    heard = session.camera_component
    if session.flavour == FLAVOUR_PX4:
        if heard is not None:
            return f"MAVLink camera (component {heard})"
        raise MissionError(
            f"no camera: PX4 takes images only through a MAVLink camera and none was heard in "
            f"{CAMERA_HEARTBEAT_WAIT_S:g} s (connect one on a forwarding MAVLink port, {GUIDE}), {NO_CAMERA_HINT}"
        )
    cam_type = session.read_params(["CAM1_TYPE"], 3.0).get("CAM1_TYPE")
    driver = cam_type is not None and int(cam_type) != 0
    if driver:
        return f"ArduPilot camera driver (CAM1_TYPE {int(cam_type)})" + (
            f", MAVLink camera (component {heard})" if heard is not None else ""
        )
    if heard is not None and not auto:
        return f"MAVLink camera (component {heard}), captures sent to it directly"
    what = "CAM1_TYPE = 0" if cam_type is not None else "no CAM1_TYPE answered"
    if heard is not None:  # AUTO with a MAVLink camera but no driver: ArduPilot answers the mission's captures FAILED
        raise MissionError(
            f"no camera for AUTO: {what}, so ArduPilot answers the mission's captures FAILED though a MAVLink "
            f"camera (component {heard}) is on the link: set CAM1_TYPE = 5 and reboot ({GUIDE}), {NO_CAMERA_HINT}"
        )
    raise MissionError(
        f"no camera: {what} and no MAVLink camera heard in {CAMERA_HEARTBEAT_WAIT_S:g} s: set CAM1_TYPE "
        f"(1 servo, 2 relay, 5 MAVLink camera) and reboot ({GUIDE}), {NO_CAMERA_HINT}"
    )


def check_camera(session, require_camera: bool, auto: bool, status, log) -> bool:
    """The pre-flight camera check of a flight (``camera_readiness``), said and logged (meta ``camera``); with
    ``require_camera`` False (``--no-camera``) no image is asked for or judged. Returns whether images are taken."""
    if not require_camera:
        status("--no-camera: no image is asked for, none is judged")
        log.record("meta", session.now(), camera=NO_CAMERA)
        return False
    how = camera_readiness(session, auto)
    status(f"camera: {how}")
    log.record("meta", session.now(), camera=how)
    return True
