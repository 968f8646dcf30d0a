"""Camera standoff (paper eqs. 1-2) and the viewpoint of each vulnerable point.

Eq. 1: Fov(H|V) = d_C(H|V) / Om, so the optical magnification that frames the required object width is
Om = d_C,H / Fov_H. The working distance follows from the pinhole model: an object of width Fov_H at
distance d_work images onto d_C,H through focal length d_f, so d_work = d_f * Fov_H / d_C,H = d_f / Om.
(The paper prints eq. 2 as d_f * d_C / Fov; with eq. 1's Om = d_C / Fov that is d_f * Om, which has the wrong
dimension and the wrong trend, so we use the pinhole form, which both equations are meant to express.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavshared.errors import ConfigError, MissionError
from mission.config import Camera, CraneConfig, VulnerablePoint
from mission.crane_frame import crane_to_enu, crane_to_enu_rotation
from mission.planning.scene import CraneScene, segment_clearance_lower_bound


@dataclass(frozen=True)
class CameraModel:
    """Derived optics of the inspection camera (eqs. 1-2)."""

    optical_magnification: float
    fov_width_m: float
    fov_height_m: float
    working_distance_m: float
    hfov_rad: float
    vfov_rad: float


def camera_model(camera: Camera) -> CameraModel:
    """Eqs. 1-2: magnification, object-side field of view (H and V) and the working distance d_work."""
    om = camera.chip_width_mm / (camera.required_fov_width_m * 1000.0)
    fov_w = camera.chip_width_mm / om / 1000.0
    fov_h = camera.chip_height_mm / om / 1000.0
    d_work = camera.focal_length_mm / om / 1000.0
    return CameraModel(
        optical_magnification=om,
        fov_width_m=fov_w,
        fov_height_m=fov_h,
        working_distance_m=d_work,
        hfov_rad=2 * np.arctan(camera.chip_width_mm / (2 * camera.focal_length_mm)),
        vfov_rad=2 * np.arctan(camera.chip_height_mm / (2 * camera.focal_length_mm)),
    )


@dataclass(frozen=True)
class CaptureBounds:
    """How fast an image may be taken on the move (``planning.capture: fly_through``), from the optics.

    The ground sample distance at the working distance is the object width one pixel covers, GSD = Fov_H / N_H
    (eq. 1's Fov_H over the sensor's pixels across; the same as d_work * pixel pitch / focal length). Moving at v
    through an exposure t_e smears the image by v t_e / GSD pixels, so v <= max_blur_px * GSD / t_e. Turning the
    heading at omega smears it by f_px omega t_e pixels (f_px = focal length in pixels), so omega <= max_blur_px /
    (f_px t_e). Both use the one budget: the plan passes at ``PASS_SPEED_SHARE`` of the speed bound with the heading
    held (zero rate), the flight commands at most ``PASS_LIMIT_SHARE`` and ``PASS_YAW_LIMIT_SHARE`` of them through
    the pass, and the flight report adds the two smears of what was flown."""

    gsd_m: float  # ground sample distance at d_work (m per pixel)
    focal_px: float  # focal length in pixels
    exposure_s: float
    max_blur_px: float
    speed_m_s: float  # the pass speed bound
    yaw_rate_rad_s: float  # the heading-rate bound through the exposure
    latency_s: float  # IMAGE_START_CAPTURE to exposure

    @property
    def pass_speed_m_s(self) -> float:
        """The speed the plan passes each viewpoint at: a share of the bound, room for the vehicle's lag."""
        return PASS_SPEED_SHARE * self.speed_m_s

    @property
    def pass_limit_m_s(self) -> float:
        """The speed the flight may command through a pass, its feedback included (``PASS_LIMIT_SHARE``)."""
        return PASS_LIMIT_SHARE * self.speed_m_s

    @property
    def pass_yaw_limit_rad_s(self) -> float:
        """The yaw rate it may command there, its autopilot's own heading loop included (``PASS_YAW_LIMIT_SHARE``)."""
        return PASS_YAW_LIMIT_SHARE * self.yaw_rate_rad_s

    def blur_px(self, speed_m_s: float, yaw_rate_rad_s: float = 0.0) -> float:
        """The smear (px) an exposure at this speed and heading rate shows: motion plus turn."""
        return (abs(speed_m_s) / self.gsd_m + self.focal_px * abs(yaw_rate_rad_s)) * self.exposure_s


#: the blur budget of a pass (blur / max_blur_px = v / v_max + omega / omega_max <= 1), shared out from what the real
#: PX4 SIH did (docs/flight.md, "Capture on the move"). Beyond the planned speed's share the vehicle adds blur of its
#: own (EKF2's velocity error chased by the position loops, yaw disturbances): through 18 passes planned at 0.8 of
#: the speed bound 0.25 px median, 0.59 p90, 0.87 at worst; with the commanded speed and yaw rate bounded through
#: the pass (``PASS_LIMIT_SHARE``) and the capture gated, planned at 0.3 and at 0.4, 0.15-0.22 median, 0.35-0.43
#: p90, 0.49-0.51 at worst. So the plan passes at ``PASS_SPEED_SHARE`` of the speed bound with the heading held,
#: 0.1 px under 1 - 0.5 (a lower share costs little: the default crane's fly-through 169.2 s at 0.8, 171.2 s at 0.4,
#: 171.9 s at 0.3)
PASS_SPEED_SHARE = 0.4
#: the flight may command up to ``PASS_LIMIT_SHARE`` of the speed bound through a pass, its feedback and the
#: autopilot's own P term included (mission/flight/stream/setpoint_stream.py), and ``PASS_YAW_LIMIT_SHARE`` of the
#: heading-rate bound: 0.6 px commanded at most, 0.4 px left for what the vehicle adds on its own
PASS_LIMIT_SHARE = 0.5
PASS_YAW_LIMIT_SHARE = 0.1
#: the capture on the move is sent at the first moment within the pass's last ``CAPTURE_GATE_S`` before its
#: exposure time that the vehicle's state predicts at most this share of the blur bound
#: (mission/flight/stream/capture_gate.py), else at the exposure time
CAPTURE_GATE_BLUR_SHARE = 0.6


def capture_bounds(camera: Camera) -> CaptureBounds:
    """The speed and heading-rate bounds of an exposure on the move (see ``CaptureBounds``)."""
    res_w = camera.resolution_px[0]
    gsd = camera_model(camera).fov_width_m / res_w
    focal_px = camera.focal_length_mm * res_w / camera.chip_width_mm
    return CaptureBounds(
        gsd_m=gsd,
        focal_px=focal_px,
        exposure_s=camera.exposure_s,
        max_blur_px=camera.max_blur_px,
        speed_m_s=camera.max_blur_px * gsd / camera.exposure_s,
        yaw_rate_rad_s=camera.max_blur_px / (focal_px * camera.exposure_s),
        latency_s=camera.capture_latency_s,
    )


@dataclass(frozen=True)
class Viewpoint:
    """Where the UAV hovers to photograph one vulnerable point (ENU metres)."""

    name: str
    part: str
    target_enu_m: NDArray[np.float64]
    position_enu_m: NDArray[np.float64]
    outward_enu: NDArray[np.float64]  # unit, the configured direction
    working_distance_m: float
    adjusted_deg: float  # angle between the configured outward direction and the one used
    clearance_m: float  # certified lower bound of the viewpoint's distance to the crane

    @property
    def yaw_enu_rad(self) -> float:
        """Heading (ENU, counter-clockwise from east) that points the camera at the target."""
        d = self.target_enu_m - self.position_enu_m
        return float(np.arctan2(d[1], d[0]))

    @property
    def gimbal_pitch_rad(self) -> float:
        """Camera pitch (negative down) that points at the target."""
        d = self.target_enu_m - self.position_enu_m
        return float(np.arctan2(d[2], np.hypot(d[0], d[1])))


def _cone_directions(
    axis: NDArray[np.float64], max_deg: float, step_deg: float = 5.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unit directions on rings around ``axis`` out to ``max_deg``, sorted by angle from the axis."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    dirs, angles = [axis], [0.0]
    for ang in np.arange(step_deg, max_deg + 1e-9, step_deg):
        n = max(8, int(round(360 * np.sin(np.radians(ang)) / step_deg)))
        phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
        a = np.radians(ang)
        ring = np.cos(a) * axis + np.sin(a) * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
        dirs.extend(ring)
        angles.extend([ang] * n)
    return np.array(dirs), np.array(angles)


def place_viewpoint(
    point: VulnerablePoint, config: CraneConfig, scene: CraneScene, d_work_m: float, required_clearance_m: float
) -> Viewpoint:
    """Eq. 2 standoff along the outward direction; if that spot is unsafe, the nearest safe direction in a cone.

    Safe means the viewpoint keeps ``required_clearance_m`` from the structure and the camera's whole line of sight
    to the target is clear (``sight_is_clear``).
    """
    heading = config.site.heading_deg
    target = crane_to_enu(np.array(point.position_m), heading)
    own = own_solids(scene, target)
    axis = crane_to_enu_rotation(heading) @ np.array(point.outward)
    axis /= np.linalg.norm(axis)
    dirs, angles = _cone_directions(axis, config.planning.standoff_cone_deg)
    best = None
    # ring by ring, nearest to the configured direction first (most viewpoints are fine on the axis itself)
    for ring in np.unique(angles):
        idx = np.flatnonzero(angles == ring)
        candidates = target + d_work_m * dirs[idx]
        clear = scene.signed_distance(candidates)
        ok = np.flatnonzero((clear >= required_clearance_m) & sight_is_clear(scene, candidates, target, own))
        if len(ok):
            best = idx[ok[np.argmax(clear[ok])]]
            break
    if best is None:
        raise MissionError(
            f"viewpoint {point.name}: no safe spot at d_work={d_work_m:.2f} m within "
            f"{config.planning.standoff_cone_deg:g} deg of its outward direction"
        )
    position = target + d_work_m * dirs[best]
    return Viewpoint(
        name=point.name,
        part=point.part,
        target_enu_m=target,
        position_enu_m=position,
        outward_enu=axis,
        working_distance_m=float(d_work_m),
        adjusted_deg=float(angles[best]),
        clearance_m=float(scene.signed_distance(position[None])[0]),
    )


#: a vulnerable point is on the surface of the solid(s) within this distance of it (m); deeper inside one is an error
POINT_ON_SURFACE_TOL_M = 0.05
#: a point farther than this from every surface (m) is probably mistyped: a warning
POINT_FAR_FROM_SURFACE_M = 0.5
#: the sight line is checked to within this of the target (m), sampled this finely (m)
_SIGHT_END_M = 0.02
_SIGHT_STEP_M = 0.01


def own_solids(scene: CraneScene, target_enu_m: NDArray[np.float64]) -> NDArray[np.intp]:
    """Indices of the solids the point is on (those whose surface is within ``POINT_ON_SURFACE_TOL_M`` of it)."""
    d = scene.per_solid_distance(np.asarray(target_enu_m)[None])[0]
    return np.flatnonzero(d <= max(float(d.min()), 0.0) + POINT_ON_SURFACE_TOL_M)


def sight_is_clear(
    scene: CraneScene, cameras_enu_m: NDArray[np.float64], target_enu_m: NDArray[np.float64], own: NDArray[np.intp]
) -> NDArray[np.bool_]:
    """(K,) whether each camera position sees the target along a straight line touching no steel: no other solid
    anywhere on the whole line, and the point's own solid(s) only at the point (the last ``_SIGHT_END_M``): a line
    that enters its own member first (an outward vector pointing into the structure) is blocked."""
    cams = np.atleast_2d(cameras_enu_m)
    direction = cams - target_enu_m
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    ends = np.broadcast_to(target_enu_m, cams.shape)
    others = np.setdiff1d(np.arange(len(scene.names)), own)
    other_clear = segment_clearance_lower_bound(scene, cams, ends, 0.05, solids=others) > 0.0
    # a scan's steel lies up to its allowance inside the scan's distance field: the line's end in that shell is the
    # target's own
    end_m = _SIGHT_END_M + max((scene.allowance_m(scene.names[k]) for k in own), default=0.0)
    own_clear = segment_clearance_lower_bound(scene, cams, ends + end_m * direction, _SIGHT_STEP_M, solids=own) > 0.0
    return other_clear & own_clear


def check_points_on_surfaces(config: CraneConfig, scene: CraneScene) -> list[str]:
    """Each vulnerable point must be on the structure's surface: inside a solid (deeper than the tolerance) is a
    ``ConfigError`` naming the point and the solid; far from every surface is a warning (returned)."""
    warnings = []
    for p in config.vulnerable_points:
        target = crane_to_enu(np.array(p.position_m), config.site.heading_deg)
        name, d = scene.nearest_solid(target)
        if d < -POINT_ON_SURFACE_TOL_M - scene.allowance_m(name):
            raise ConfigError(
                f"vulnerable_points[{p.name}].position_m: {-d:.2f} m inside solid '{name}' (a point "
                f"must be on the surface, within {POINT_ON_SURFACE_TOL_M:g} m)"
            )
        if d > POINT_FAR_FROM_SURFACE_M:
            warnings.append(
                f"vulnerable point {p.name} is {d:.2f} m from the nearest surface (solid '{name}'): is "
                "its position right?"
            )
    return warnings


def place_viewpoints(config: CraneConfig, scene: CraneScene, required_clearance_m: float) -> list[Viewpoint]:
    """Viewpoints of all vulnerable points in the configured visit order."""
    d_work = camera_model(config.camera).working_distance_m
    return [place_viewpoint(p, config, scene, d_work, required_clearance_m) for p in config.ordered_points()]
