"""What every part of a recording sends: time columns on the ``sim_time`` timeline, scalar series, the vehicle
moving along a track with its camera, and the time range the recording covers."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from mission.outputs.recording.layout import (
    FRUSTUM_LENGTH_M,
    TIMELINE,
    VEHICLE_HZ,
    camera_rotation,
    current_target_index,
)
from mission.planning.pipeline import Plan

if TYPE_CHECKING:
    import rerun as rr
    from rerun.components import MarkerShapeLike
    from rerun.encodings import Rgba32ArrayLike


def time_columns(t_s: np.ndarray) -> list[rr.TimeColumn]:
    import rerun as rr

    return [rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, dtype=float))]


def log_scalars(
    rec: rr.RecordingStream,
    path: str,
    t_s: np.ndarray,
    values: ArrayLike,
    name: str | None = None,
    points: bool = False,
    color: Rgba32ArrayLike | None = None,
    marker: MarkerShapeLike | None = None,
) -> None:
    import rerun as rr

    if len(t_s) == 0:
        return
    style: rr.SeriesPoints | rr.SeriesLines
    if points:
        style = rr.SeriesPoints(names=name, colors=color, markers=marker, marker_sizes=4.0)
    else:
        style = rr.SeriesLines(names=name, colors=color, widths=1.5)
    rec.log(path, style, static=True)
    rec.send_columns(
        path, indexes=time_columns(t_s), columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float))
    )


def log_vehicle(
    rec: rr.RecordingStream,
    plan: Plan,
    path: str,
    t_s: np.ndarray,
    pos_enu_m: np.ndarray,
    tau_s: np.ndarray,
    color: Rgba32ArrayLike,
) -> None:
    """A vehicle that moves with the time cursor: ``path`` (Transform3D over time, VEHICLE_HZ) with a body marker
    (a box and two arms) and ``path/camera`` (its frustum, aimed at the vulnerable point of the viewpoint being
    approached or photographed at trajectory time ``tau_s``)."""
    import rerun as rr

    if len(t_s) < 2:
        return
    keep = np.unique(np.searchsorted(t_s, np.arange(t_s[0], t_s[-1], 1.0 / VEHICLE_HZ)).clip(0, len(t_s) - 1))
    t, pos, tau = t_s[keep], pos_enu_m[keep], tau_s[keep]
    if t[0] > 0.0:  # from the timeline's start at its first place (else it would sit at the origin until then)
        t, pos, tau = np.r_[0.0, t], np.vstack([pos[:1], pos]), np.r_[tau[0], tau]
    rec.send_columns(path, indexes=time_columns(t), columns=rr.Transform3D.columns(translation=pos))
    arm = 0.8  # drawn larger than the vehicle, to be seen at the default zoom
    rec.log(
        f"{path}/body",
        rr.Boxes3D(half_sizes=[[0.3, 0.3, 0.15]], colors=color, fill_mode="solid"),
        rr.LineStrips3D([[[-arm, -arm, 0], [arm, arm, 0]], [[-arm, arm, 0], [arm, -arm, 0]]], colors=color, radii=0.08),
        static=True,
    )
    targets = np.array([v.target_enu_m for v in plan.viewpoints])[current_target_index(plan, tau)]
    rot = camera_rotation(pos, targets)
    rec.send_columns(f"{path}/camera", indexes=time_columns(t), columns=rr.Transform3D.columns(mat3x3=rot))
    cam = plan.camera
    # the frustum as lines in the camera's RDF frame (rerun 0.41 draws a Pinhole's image plane as a filled disc
    # that hides the vehicle)
    d = FRUSTUM_LENGTH_M
    tx, ty = math.tan(cam.hfov_rad / 2) * d, math.tan(cam.vfov_rad / 2) * d
    c = [[-tx, -ty, d], [tx, -ty, d], [tx, ty, d], [-tx, ty, d]]
    rec.log(
        f"{path}/camera",
        rr.LineStrips3D([[[0.0, 0.0, 0.0], q] for q in c] + [c + c[:1]], colors=color, radii=0.03),
        rr.TransformAxes3D(0.0),
        static=True,
    )


def extend_time(seen: dict[str, Any], t0_s: float, t1_s: float) -> None:
    lo, hi = seen.get("t_range", (math.inf, -math.inf))
    seen["t_range"] = (min(lo, float(t0_s)), max(hi, float(t1_s)))
