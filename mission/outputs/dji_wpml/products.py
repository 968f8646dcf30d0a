"""DJI aircraft and payloads a WPML wayline is written for: their enum values, lenses and gimbal pitch ranges.

Enum values: DJI Cloud API, "DJI WPML > Common Elements" (``wpml:droneInfo`` droneEnumValue / droneSubEnumValue,
``wpml:payloadInfo`` payloadEnumValue / payloadPositionIndex) and "Overview > Product Support" (Enumeration Values of
Aircraft, RC and Dock; Enumeration Values of Camera, type-subtype-gimbalindex). Pitch ranges (upright mount,
degrees, negative down): DJI Payload SDK, "Gimbal Management", gimbal limit angle table; the M30 series' [-120, 45]
is also WPML's ``orientedShoot`` ``gimbalPitchRotateAngle`` range. Lenses: the ``wpml:imageFormat`` /
``wpml:payloadLensIndex`` values ("wide", "zoom", "ir") each camera has.
"""

from __future__ import annotations

from dataclasses import dataclass

from mavshared.errors import MissionError


@dataclass(frozen=True)
class Payload:
    """A camera as WPML names it."""

    name: str  # the --payload value
    label: str
    enum_value: int  # wpml:payloadEnumValue
    pitch_range_deg: tuple[float, float]  # gimbal pitch the gimbal accepts, negative down
    lenses: tuple[str, ...]  # wpml:imageFormat / wpml:payloadLensIndex


@dataclass(frozen=True)
class Drone:
    """An aircraft as WPML names it, with the payloads it carries (the first is the default)."""

    name: str  # the --drone value
    label: str
    enum_value: int  # wpml:droneEnumValue
    sub_enum_value: int  # wpml:droneSubEnumValue
    payloads: tuple[Payload, ...]
    max_speed_m_s: float  # the product's maximum horizontal speed: wpml:waypointSpeed is in (0, this]
    takeoff_ref_point: bool  # wpml:takeOffRefPoint is read (Product Support: M30/M30T, M3E, M3D)


def _payload(name: str, label: str, enum_value: int, pitch: tuple[float, float], lenses: tuple[str, ...]) -> Payload:
    return Payload(name, label, enum_value, pitch, lenses)


M30_CAMERA = _payload("m30", "Matrice 30 camera", 52, (-120.0, 45.0), ("wide", "zoom"))
M30T_CAMERA = _payload("m30t", "Matrice 30T camera", 53, (-120.0, 45.0), ("wide", "zoom", "ir"))
#: Zenmuse payloads of the M300 RTK / M350 RTK (Product Support: H20/H20T, H20N, H30/H30T)
ZENMUSE = (
    _payload("h20t", "Zenmuse H20T", 43, (-120.0, 30.0), ("wide", "zoom", "ir")),
    _payload("h20", "Zenmuse H20", 42, (-120.0, 45.0), ("wide", "zoom")),
    _payload("h20n", "Zenmuse H20N", 61, (-120.0, 30.0), ("wide", "zoom", "ir")),
    _payload("h30t", "Zenmuse H30T", 83, (-120.0, 60.0), ("wide", "zoom", "ir")),
    _payload("h30", "Zenmuse H30", 82, (-120.0, 60.0), ("wide", "zoom")),
)
_H30_FIRST = (ZENMUSE[3], ZENMUSE[4], ZENMUSE[0], ZENMUSE[1], ZENMUSE[2])

DRONES = {
    d.name: d
    for d in (
        Drone("m30", "Matrice 30", 67, 0, (M30_CAMERA,), 23.0, True),
        Drone("m30t", "Matrice 30T", 67, 1, (M30T_CAMERA,), 23.0, True),
        Drone("m300", "Matrice 300 RTK", 60, 0, ZENMUSE, 23.0, False),
        Drone("m350", "Matrice 350 RTK", 89, 0, _H30_FIRST, 23.0, False),
    )
}
#: the payload's mounting position (wpml:payloadPositionIndex): 0 = the main gimbal (M30), the front left (M300/M350)
PAYLOAD_POSITION_INDEX = 0


def drone_and_payload(drone: str, payload: str | None = None) -> tuple[Drone, Payload]:
    """The drone and payload named on the command line; a ``MissionError`` naming the option otherwise."""
    if drone not in DRONES:
        raise MissionError(f"--drone: {drone!r} is not one of {', '.join(DRONES)}", exit_code=2)
    d = DRONES[drone]
    if payload is None:
        return d, d.payloads[0]
    for p in d.payloads:
        if p.name == payload:
            return d, p
    fits = ", ".join(p.name for p in d.payloads)
    raise MissionError(f"--payload: {payload!r} does not fit the {d.label} (it carries {fits})", exit_code=2)
