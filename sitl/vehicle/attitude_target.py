"""The attitude and thrust a controller asks of the vehicle, and the rotation that points the thrust along a desired
force with a desired heading (Lee et al. 2010, eq. 5-6's R_d)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class AttitudeTarget:
    """Controller's attitude target (for MAVLink ATTITUDE_TARGET)."""

    quat_wxyz: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    body_rate_frd_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    thrust_n: float = 0.0
    thrust_normalized: float = 0.0  # thrust_n / (4 f_max), MAVLink convention 0..1


def as_list(v) -> list[float] | None:
    """3-vector (numpy array, list or tuple) as a list of floats; None stays None."""
    if v is None:
        return None
    return v.tolist() if isinstance(v, np.ndarray) else [float(v[0]), float(v[1]), float(v[2])]


def as_list_zero(v) -> list[float]:
    """3-vector as floats with None -> zeros and NaN components -> 0 (ignored fields)."""
    if v is None:
        return [0.0, 0.0, 0.0]
    out = v.tolist() if isinstance(v, np.ndarray) else [float(v[0]), float(v[1]), float(v[2])]
    if out[0] != out[0] or out[1] != out[1] or out[2] != out[2]:
        out = [0.0 if x != x else x for x in out]
    return out


def float_or_zero(v) -> float:
    return 0.0 if v is None or v != v else float(v)


def desired_rotation(fn: float, fe: float, fd: float, yaw: float) -> tuple:
    """Mellinger-Kumar R_d (row-major 9-tuple) from a thrust force vector (NED) and yaw."""
    n = math.sqrt(fn * fn + fe * fe + fd * fd)
    if n < 1e-9:
        zn, ze, zd = 0.0, 0.0, 1.0
    else:
        zn, ze, zd = -fn / n, -fe / n, -fd / n
    yc_n, yc_e = -math.sin(yaw), math.cos(yaw)
    # x = y_C x z
    xn = yc_e * zd
    xe = -yc_n * zd
    xd = yc_n * ze - yc_e * zn
    nx = math.sqrt(xn * xn + xe * xe + xd * xd)
    xn, xe, xd = xn / nx, xe / nx, xd / nx
    # y = z x x
    yn = ze * xd - zd * xe
    ye = zd * xn - zn * xd
    yd = zn * xe - ze * xn
    return (xn, yn, zn, xe, ye, ze, xd, yd, zd)
