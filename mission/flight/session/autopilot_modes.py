"""The autopilots' flight modes and command results as MAVLink carries them: HEARTBEAT custom_mode <-> mode name
for PX4 (px4_custom_mode.h) and ArduCopter (ArduCopter/mode.h), DO_SET_MODE's params, and the MAV_RESULT names."""

from __future__ import annotations

from mavshared.errors import MissionError
from mavshared.flight_modes import AP_MODES, PX4_MODES
from mavshared.mavlink import common as mavlink
from mission.flight.session.link import FLAVOUR_PX4

_PX4_BY_CODE = {v: k for k, v in PX4_MODES.items()}
_AP_BY_CODE = {v: k for k, v in AP_MODES.items()}

MAV_RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_FAILED = mavlink.MAV_RESULT_FAILED
#: MAV_RESULT value -> its name without the prefix ("ACCEPTED", "DENIED", ...), from pymavlink's dialect
RESULT_NAMES = {
    value: entry.name.removeprefix("MAV_RESULT_")
    for value, entry in mavlink.enums["MAV_RESULT"].items()
    if not entry.name.endswith("_ENUM_END")
}


def mode_name(flavour: str, custom_mode: int) -> str:
    """HEARTBEAT custom_mode -> mode name of that autopilot (``MODE_<n>`` if unknown)."""
    if flavour == FLAVOUR_PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return _PX4_BY_CODE.get((main, sub if main == 4 else 0), f"MODE_{main}.{sub}")
    return _AP_BY_CODE.get(int(custom_mode), f"MODE_{custom_mode}")


def mode_command_params(flavour: str, name: str, armed: bool = False) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE params 1-3 for ``name`` (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, | armed as MAVSDK sends)."""
    base = 1.0 + (128.0 if armed else 0.0)
    if flavour == FLAVOUR_PX4:
        if name not in PX4_MODES:
            raise MissionError(f"mode {name!r} is not a PX4 mode ({', '.join(PX4_MODES)})")
        main, sub = PX4_MODES[name]
        return base, float(main), float(sub)
    if name not in AP_MODES:
        raise MissionError(f"mode {name!r} is not an ArduCopter mode ({', '.join(AP_MODES)})")
    return base, float(AP_MODES[name]), 0.0
