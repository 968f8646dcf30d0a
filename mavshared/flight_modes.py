"""The autopilots' flight modes as MAVLink carries them in HEARTBEAT ``custom_mode`` and MAV_CMD_DO_SET_MODE: PX4's
main/sub mode numbers (px4_custom_mode.h) and ArduCopter's mode numbers (ArduCopter/mode.h), by the names QGC
shows. One table for the client (mission/flight/session/autopilot_modes.py) and the built-in vehicle (sitl/autopilot/flight_modes.py,
which flies a subset of them)."""

from __future__ import annotations

#: PX4 custom_mode = main << 16 | sub << 24 (px4_custom_mode.h): name -> (main, sub)
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0),
    "ALTCTL": (2, 0),
    "POSCTL": (3, 0),
    "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2),
    "AUTO.LOITER": (4, 3),
    "AUTO.MISSION": (4, 4),
    "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6),
    "ACRO": (5, 0),
    "OFFBOARD": (6, 0),
    "STABILIZED": (7, 0),
}
#: ArduCopter custom_mode numbers (ArduCopter/mode.h): name -> number
AP_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "POSHOLD": 16,
    "BRAKE": 17,
    "SMART_RTL": 21,
}
