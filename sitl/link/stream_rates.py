"""What each flavour streams by default and at which rates (simulated time), the message ids and ArduPilot's
REQUEST_DATA_STREAM groups, and the identity and sensor flags each sends, as the recordings show them."""

from __future__ import annotations

from mavshared.mavlink import ardupilotmega

# Rates in Hz of SIMULATED time. PX4 flavour: close to the PX4 SITL recording (onboard link, 14540).
PX4_DEFAULT_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 5.0,
    "EXTENDED_SYS_STATE": 1.0,
    "ATTITUDE": 100.0,
    "ATTITUDE_QUATERNION": 50.0,
    "LOCAL_POSITION_NED": 30.0,
    "GLOBAL_POSITION_INT": 50.0,
    "ATTITUDE_TARGET": 10.0,
    "POSITION_TARGET_LOCAL_NED": 10.0,
    "VFR_HUD": 10.0,
    "GPS_RAW_INT": 8.0,
    "SYSTEM_TIME": 1.0,
    "BATTERY_STATUS": 0.5,
    "HOME_POSITION": 0.5,
    "MISSION_CURRENT": 1.0,
    "ALTITUDE": 10.0,
    "ODOMETRY": 30.0,
    "ESTIMATOR_STATUS": 1.0,
}


# ArduCopter sends only HEARTBEAT (and STATUSTEXT) until streams are requested (AP recording).
AP_DEFAULT_RATES_HZ: dict[str, float] = {"HEARTBEAT": 1.0}


#: the streamed messages' ids, from pymavlink's generated dialect (the one both flavours speak)
MSG_IDS: dict[str, int] = {
    name: getattr(ardupilotmega, f"MAVLINK_MSG_ID_{name}")
    for name in (
        "HEARTBEAT",
        "SYS_STATUS",
        "SYSTEM_TIME",
        "GPS_RAW_INT",
        "ATTITUDE",
        "ATTITUDE_QUATERNION",
        "LOCAL_POSITION_NED",
        "GLOBAL_POSITION_INT",
        "MISSION_CURRENT",
        "NAV_CONTROLLER_OUTPUT",
        "VFR_HUD",
        "ATTITUDE_TARGET",
        "POSITION_TARGET_LOCAL_NED",
        "BATTERY_STATUS",
        "AUTOPILOT_VERSION",
        "EKF_STATUS_REPORT",
        "HOME_POSITION",
        "EXTENDED_SYS_STATE",
        "GPS_GLOBAL_ORIGIN",
        "ALTITUDE",
        "ODOMETRY",
        "ESTIMATOR_STATUS",
    )
}

#: PX4's messages that ArduCopter refuses to stream (SET_MESSAGE_INTERVAL answered DENIED on the real one)
PX4_ONLY_MESSAGES = frozenset({"ODOMETRY", "ESTIMATOR_STATUS"})


MSG_NAMES = {v: k for k, v in MSG_IDS.items()}


# ArduPilot REQUEST_DATA_STREAM groups (MAV_DATA_STREAM_*), roughly as ArduCopter's GCS_MAVLINK streams.
_AP_STREAM_GROUPS = {
    1: ["SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT", "NAV_CONTROLLER_OUTPUT", "EKF_STATUS_REPORT"],  # EXT_STATUS
    6: ["GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"],  # POSITION
    10: ["ATTITUDE"],  # EXTRA1
    11: ["VFR_HUD"],  # EXTRA2
    12: ["SYSTEM_TIME", "BATTERY_STATUS"],  # EXTRA3
}


# PX4 recording: AUTOPILOT_VERSION (PX4 main, July 2025, SIH)
PX4_AUTOPILOT_VERSION = dict(
    capabilities=59647,
    flight_sw_version=255,
    middleware_sw_version=255,
    os_sw_version=101854463,
    board_version=1,
    flight_custom_version=[0, 0, 0, 27, 61, 205, 46, 117],
    middleware_custom_version=[0, 0, 0, 27, 61, 205, 46, 117],
    os_custom_version=[0] * 8,
    vendor_id=0,
    product_id=0,
    uid=5283920058631409231,
)


# PX4 recording SYS_STATUS sensor bitmasks (health includes MAV_SYS_STATUS_PREARM_CHECK and GPS: MAVSDK's
# health flags are derived from these bits).
PX4_SENSORS = (50348079, 50413615, 320915519)


# ArduCopter recording SYS_STATUS before / after "EKF3 IMU0 is using GPS".
AP_SENSORS_NOT_READY = (1399979055, 1398930479, 1198652463)


AP_SENSORS_READY = (1399979055, 1398930479, 1467087919)
