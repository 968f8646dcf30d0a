"""The crane scene configuration: structure, vulnerable points, site, camera and planning limits.

Loaded from YAML and validated with pydantic so that every bad field is reported as one line naming it
(``ConfigError``, exit code 2 at the CLI). Geometry is given in the *crane frame*: metres, origin at the centre
of the portal on the rail level, x along the boom (the slewing direction the crane is parked in), y to the
left of the boom, z up. ``site.heading_deg`` rotates the crane frame into local ENU about ``site`` (see
``mavshared.frames``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, InstanceOf, SerializeAsAny, field_validator, model_validator

from mavshared.yaml_config import read_yaml, validate
from mission.cranes.parts import CraneType
from mission.cranes.spec import expand_crane

#: the largest coordinate or size a config may give, in metres: a port crane is under 200 m, a site a few km; a
#: bigger number is a typo (or 1e12) that would otherwise end in a voxel map of terabytes
MAX_EXTENT_M = 5000.0
#: NaN and inf are refused everywhere (``allow_inf_nan=False``): they pass every comparison and fail much later
Metres = Annotated[float, Field(ge=-MAX_EXTENT_M, le=MAX_EXTENT_M)]
Vec3 = tuple[Metres, Metres, Metres]
Direction = tuple[float, float, float]
Positive = Annotated[float, Field(gt=0)]
Length = Annotated[float, Field(gt=0, le=MAX_EXTENT_M)]


class _Strict(BaseModel):
    # defer_build: each model's validator is built with the config's on its first validation, not one by one at
    # import (0.04-0.06 s of every command's start)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, defer_build=True)


class BoxSolid(_Strict):
    """An oriented box: centre, full size along its own axes, rotated by yaw (about z) then pitch (about y)."""

    kind: Literal["box"]
    name: str
    center_m: Vec3
    size_m: tuple[Length, Length, Length]
    yaw_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    pitch_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0


class CylinderSolid(_Strict):
    """A cylinder between two end points with a radius (rods, legs, the slewing ring)."""

    kind: Literal["cylinder"]
    name: str
    start_m: Vec3
    end_m: Vec3
    radius_m: Length

    @model_validator(mode="after")
    def _distinct_ends(self) -> CylinderSolid:
        if math.dist(self.start_m, self.end_m) < 1e-6:
            raise ValueError("start_m and end_m coincide")
        return self


class Placement(_Strict):
    """Where a file's own frame sits in the crane frame: a translation then yaw (about z), pitch (about y), roll
    (about x), intrinsic z-y'-x'' as aircraft, or a 4x4 homogeneous ``matrix`` (row-major) instead."""

    translation_m: Vec3 = (0.0, 0.0, 0.0)
    yaw_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    pitch_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    roll_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    matrix: tuple[tuple[float, float, float, float], ...] | None = None

    @model_validator(mode="after")
    def _matrix_alone(self) -> Placement:
        if self.matrix is None:
            return self
        if len(self.matrix) != 4 or [round(v, 9) for v in self.matrix[3]] != [0.0, 0.0, 0.0, 1.0]:
            raise ValueError("matrix must be 4 rows, the last [0, 0, 0, 1]")
        if any((self.translation_m != (0.0, 0.0, 0.0), self.yaw_deg, self.pitch_deg, self.roll_deg)):
            raise ValueError("give either matrix or translation_m / yaw_deg / pitch_deg / roll_deg")
        return self


#: the mesh formats trimesh reads that carry triangles, and the point cloud formats (laspy for LAS / LAZ)
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".gltf", ".glb")
POINT_CLOUD_SUFFIXES = (".ply", ".las", ".laz", ".xyz", ".txt", ".csv")


class _FileSolid(_Strict):
    name: str
    file: str = Field(description="path of the file, relative to the config's folder")
    scale: Annotated[float, Field(gt=0, le=1000)] = Field(
        default=1.0, description="the file's unit in metres (0.001 for millimetres)"
    )
    transform: Placement = Placement()

    def _suffix_in(self, suffixes: tuple[str, ...]) -> None:
        if Path(self.file).suffix.lower() not in suffixes:
            raise ValueError(f"file: '{self.file}' is not one of {', '.join(suffixes)}")


class MeshSolid(_FileSolid):
    """A triangle mesh (STL, OBJ, PLY, glTF/GLB) in the crane frame after ``scale`` and ``transform``; a file of
    several parts (glTF nodes, OBJ objects or groups) keeps their names as '<name>/<part>'. What is repaired and
    what is refused: ``mission/planning/surfaces/mesh_io.py``."""

    kind: Literal["mesh"]

    @model_validator(mode="after")
    def _format(self) -> MeshSolid:
        self._suffix_in(MESH_SUFFIXES)
        return self


class PointCloudSolid(_FileSolid):
    """A scan (PLY, LAS/LAZ, XYZ text): the steel lies within ``allowance_m`` of its points, where the allowance is
    the largest gap between neighbouring points of the scan plus three standard deviations of its noise."""

    kind: Literal["point_cloud"]
    point_spacing_m: Annotated[float, Field(gt=0, le=5)] = Field(
        description="the largest distance from any point of the surface to its nearest scan point"
    )
    noise_m: Annotated[float, Field(ge=0, le=1)] = Field(default=0.0, description="the scan's noise, 1 sigma")

    @model_validator(mode="after")
    def _format(self) -> PointCloudSolid:
        self._suffix_in(POINT_CLOUD_SUFFIXES)
        return self

    @property
    def allowance_m(self) -> float:
        return self.point_spacing_m + 3.0 * self.noise_m


Solid = Annotated[BoxSolid | CylinderSolid | MeshSolid | PointCloudSolid, Field(discriminator="kind")]


class VulnerablePoint(_Strict):
    """A point of the structure to photograph (paper Fig. 1) and the outward direction to photograph it from."""

    name: str
    part: str
    position_m: Vec3
    outward: Direction

    @field_validator("outward")
    @classmethod
    def _non_zero(cls, v: Vec3) -> Vec3:
        if math.hypot(*v) < 1e-9:
            raise ValueError("outward direction must be non-zero")
        return v


class Site(_Strict):
    """Geodetic origin of the crane frame (WGS84) and the crane's heading."""

    latitude_deg: Annotated[float, Field(ge=-90, le=90)]
    longitude_deg: Annotated[float, Field(ge=-180, le=180)]
    ground_altitude_amsl_m: Annotated[float, Field(ge=-500, le=9000)]
    heading_deg: Annotated[
        float,
        Field(
            ge=-360,
            le=720,
            description="compass heading of the crane's +x axis "
            "(boom), clockwise from north; outside "
            "[0, 360) a warning",
        ),
    ]


class Camera(_Strict):
    """HD camera (paper Fig. 3): CCD chip size, focal length and the field of view each image must cover."""

    chip_width_mm: Annotated[float, Field(gt=0, le=100)]
    chip_height_mm: Annotated[float, Field(gt=0, le=100)]
    focal_length_mm: Annotated[float, Field(gt=0, le=2000)]
    required_fov_width_m: Annotated[
        float, Field(gt=0, le=100, description="object width one image must cover (Fov_H of eq. 1)")
    ]
    # the blur bound on the move (planning/camera.py); defaults: the 1-inch 20 MP sensor at 1/1000 s, 1 px, no lag
    resolution_px: tuple[Annotated[int, Field(gt=0, le=100000)], Annotated[int, Field(gt=0, le=100000)]] = (5472, 3648)
    exposure_s: Annotated[float, Field(gt=0, le=1)] = 0.001
    max_blur_px: Annotated[float, Field(gt=0, le=100, description="smear an image may show (motion + turn)")] = 1.0
    capture_latency_s: Annotated[
        float, Field(ge=0, le=5, description="IMAGE_START_CAPTURE to exposure: the capture is sent this early")
    ] = 0.0


#: vertical speed limits when a config gives none: ArduCopter's WPNAV_SPEED_UP / WPNAV_SPEED_DN defaults (250 / 150
#: cm/s, AC_WPNav.cpp) and PX4's MPC_Z_VEL_MAX_DN default (1.5 m/s, multicopter_position_control_limits_params.yaml):
#: a descent faster than that is refused by both autopilots' own limits (PX4 clips its velocity setpoint to it)
DEFAULT_MAX_CLIMB_M_S = 2.5
DEFAULT_MAX_DESCENT_M_S = 1.5


class PowerModel(_Strict):
    """Electrical power of a multirotor in flight (mission/planning/energy.py): the rotary-wing model of Zeng, Xu
    and Zhang 2019 (eq. 12: blade profile, induced and parasite power against forward speed), scaled with the thrust
    the acceleration asks for, plus climb power m g v_z / efficiency. Defaults: configs/quadrotor.yaml's 2.5 kg
    X500-class quadrotor on four 10-inch (0.127 m) rotors: ideal induced power (m g)^1.5 / sqrt(2 rho A) = 172 W at
    sea level, over a figure of merit of 0.65 and a motor and ESC efficiency of 0.85, 310 W at the battery; induced
    velocity in hover sqrt(m g / (2 rho A)) = 7.0 m/s."""

    mass_kg: Annotated[float, Field(gt=0, le=100)] = 2.5
    hover_power_w: Annotated[float, Field(gt=0, le=100000)] = 310.0
    profile_fraction: Annotated[
        float, Field(ge=0, le=1, description="share of the hover power spent on blade profile drag (P0 / P_hover)")
    ] = 0.35
    induced_velocity_m_s: Annotated[float, Field(gt=0, le=50, description="rotor induced velocity in hover v0")] = 7.0
    rotor_tip_speed_m_s: Annotated[float, Field(gt=0, le=400)] = 75.0
    flat_plate_area_m2: Annotated[
        float, Field(ge=0, le=10, description="fuselage equivalent flat-plate area d0 s A, parasite drag")
    ] = 0.04
    air_density_kg_m3: Annotated[float, Field(gt=0, le=2)] = 1.225
    climb_efficiency: Annotated[
        float, Field(gt=0, le=1, description="climb power is m g v_z / climb_efficiency on top of level flight")
    ] = 0.7
    descent_recovery: Annotated[
        float,
        Field(ge=0, le=1, description="share of m g |v_z| a descent saves on level flight (0: none, conservative)"),
    ] = 0.0


class Battery(_Strict):
    """What a sortie may spend: the battery's usable energy (``usable_energy_wh``) or its endurance in hover
    (``endurance_s``, times the power model's hover power), of which ``reserve`` (a fraction) is kept at landing."""

    usable_energy_wh: Annotated[float, Field(gt=0, le=100000)] | None = None
    endurance_s: Annotated[float, Field(gt=0, le=86400)] | None = None
    reserve: Annotated[float, Field(ge=0, lt=1)] = 0.25
    power: PowerModel = PowerModel()

    @model_validator(mode="after")
    def _one_capacity(self) -> Battery:
        if (self.usable_energy_wh is None) == (self.endurance_s is None):
            raise ValueError("give one of usable_energy_wh or endurance_s")
        return self

    @property
    def energy_j(self) -> float:
        """The whole usable energy, reserve included (J)."""
        if self.usable_energy_wh is not None:
            return self.usable_energy_wh * 3600.0
        assert self.endurance_s is not None
        return self.endurance_s * self.power.hover_power_w

    @property
    def sortie_energy_j(self) -> float:
        """What one sortie may spend: the usable energy less the reserve (J)."""
        return self.energy_j * (1.0 - self.reserve)


class Vehicle(_Strict):
    """The planner's kinematic limits. ``max_speed_m_s`` / ``max_acceleration_m_s2`` bound the 3D speed and
    acceleration; climb and descent (vertical speed, up / down) and the vertical acceleration have their own limits
    because the autopilots do (PX4 MPC_Z_VEL_MAX_UP/DN, MPC_ACC_UP/DOWN_MAX; ArduCopter WPNAV_SPEED_UP/DN,
    WPNAV_ACCEL_Z). Unset vertical limits: the defaults above, never above ``max_speed_m_s``; the vertical
    acceleration defaults to ``max_acceleration_m_s2``."""

    max_speed_m_s: Annotated[float, Field(gt=0, le=30)]
    max_acceleration_m_s2: Annotated[float, Field(gt=0, le=30)]
    max_climb_m_s: Annotated[float, Field(gt=0, le=30)] | None = None
    max_descent_m_s: Annotated[float, Field(gt=0, le=30)] | None = None
    max_vertical_acceleration_m_s2: Annotated[float, Field(gt=0, le=30)] | None = None
    battery: Battery | None = Field(default=None, description="energy per sortie; none: the plan is not split")

    @model_validator(mode="after")
    def _vertical_within_total(self) -> Vehicle:
        for name in ("max_climb_m_s", "max_descent_m_s"):
            v = getattr(self, name)
            if v is not None and v > self.max_speed_m_s:
                raise ValueError(f"{name} ({v:g}) exceeds max_speed_m_s ({self.max_speed_m_s:g})")
        a = self.max_vertical_acceleration_m_s2
        if a is not None and a > self.max_acceleration_m_s2:
            raise ValueError(
                f"max_vertical_acceleration_m_s2 ({a:g}) exceeds max_acceleration_m_s2 ({self.max_acceleration_m_s2:g})"
            )
        return self

    @property
    def climb_m_s(self) -> float:
        """The climb limit in effect (m/s up)."""
        return self.max_climb_m_s if self.max_climb_m_s is not None else min(DEFAULT_MAX_CLIMB_M_S, self.max_speed_m_s)

    @property
    def descent_m_s(self) -> float:
        """The descent limit in effect (m/s down, positive)."""
        if self.max_descent_m_s is not None:
            return self.max_descent_m_s
        return min(DEFAULT_MAX_DESCENT_M_S, self.max_speed_m_s)

    @property
    def vertical_acceleration_m_s2(self) -> float:
        a = self.max_vertical_acceleration_m_s2
        return a if a is not None else self.max_acceleration_m_s2


class Planning(_Strict):
    safety_margin_m: Annotated[
        float, Field(gt=0, le=50, description="minimum distance from the UAV centre to any crane surface")
    ]
    voxel_m: Annotated[float, Field(ge=0.05, le=10)]
    corridor_half_width_m: Annotated[float, Field(gt=0, le=50)]
    min_altitude_m: Annotated[float, Field(ge=0, le=500)] = 2.0
    map_padding_m: Annotated[float, Field(gt=0, le=500)] = 12.0
    hold_s: Annotated[float, Field(ge=0, le=600)] = 3.0
    capture: Literal["hover", "fly_through"] = Field(
        default="hover", description="stop and hold hold_s, or pass within the blur bound (planning/flythrough.py)"
    )
    standoff_cone_deg: Annotated[float, Field(gt=0, le=90)] = 45.0
    max_corner_cut_m: Annotated[float, Field(gt=0, le=50)] = 3.0
    max_altitude_agl_m: Annotated[
        float,
        Field(
            gt=0,
            le=2000,
            description="viewpoints above this height over the "
            "ground get a warning (default 120 m, the "
            "usual legal ceiling)",
        ),
    ] = 120.0


#: the take-off point's name among the route's stops (its legs and messages)
TAKEOFF_NAME = "start"


class Route(_Strict):
    start_m: Vec3 = Field(description="take-off point on the ground, crane frame")
    takeoff_altitude_m: Annotated[float, Field(gt=0, le=500)]
    order: list[str] | None = Field(default=None, description="visit order by point name; default: listed order")
    optimise_order: bool = Field(
        default=False, description="fly the tour on A* flight times (mission/planning/tour.py) instead of the order"
    )


class CraneConfig(_Strict):
    name: str
    site: Site
    crane: SerializeAsAny[InstanceOf[CraneType]] | None = Field(
        default=None, description="a parametric crane: its solids and points (mission/cranes/), validated on expansion"
    )
    solids: Annotated[list[Solid], Field(min_length=1)]
    vulnerable_points: Annotated[list[VulnerablePoint], Field(min_length=1)]
    camera: Camera
    vehicle: Vehicle
    planning: Planning
    route: Route

    @model_validator(mode="before")
    @classmethod
    def _expand_crane(cls, data: object) -> object:
        return expand_crane(data)  # a ``crane`` block becomes its solids and vulnerable points

    @model_validator(mode="after")
    def _consistent(self) -> CraneConfig:
        names = [p.name for p in self.vulnerable_points]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"vulnerable_points: duplicate name(s) {', '.join(dupes)}")
        if TAKEOFF_NAME in names:  # the route's legs are known by the names of their ends
            raise ValueError(
                f"vulnerable_points: '{TAKEOFF_NAME}' names the take-off point in the route: rename the point"
            )
        if self.route.order is not None:
            unknown = [n for n in self.route.order if n not in names]
            if unknown:
                raise ValueError(f"route.order: unknown point(s) {', '.join(unknown)}")
            if len(set(self.route.order)) != len(self.route.order):
                raise ValueError("route.order: a point is listed twice")
        return self

    def ordered_points(self) -> list[VulnerablePoint]:
        """The vulnerable points in the configured visit order."""
        if self.route.order is None:
            return list(self.vulnerable_points)
        by_name = {p.name: p for p in self.vulnerable_points}
        return [by_name[n] for n in self.route.order]


def parse_config(data: object, source: str = "config") -> CraneConfig:
    """Validate already-parsed YAML data; raises ``ConfigError`` with one line naming the first bad field."""
    return validate(CraneConfig, data, source)


def _resolve_files(data: object, folder: Path) -> object:
    """The solids' ``file`` entries as absolute paths (given relative to the config's folder), so that the config a
    plan embeds still finds them."""
    if isinstance(data, dict) and isinstance(data.get("solids"), list):
        for solid in data["solids"]:
            if isinstance(solid, dict) and isinstance(solid.get("file"), str):
                solid["file"] = str((folder / solid["file"]).resolve())
    return data


def load_config(path: str | Path) -> CraneConfig:
    """Read and validate a crane config file (YAML)."""
    path = Path(path)
    return parse_config(_resolve_files(read_yaml(path), path.parent), str(path))
