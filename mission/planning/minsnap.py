"""Minimum-snap trajectories through fixed waypoints (Tang et al. 2022, eqs. 7-15).

Three pure functions and one report:

- `min_snap`: the unconstrained problem of eqs. 10-14 (minimise the integral of squared snap of a 7th-order
  piecewise polynomial through the waypoints, at rest at both ends). The paper removes the equality constraints
  by the A^-1 b substitution of Richter et al. 2016 (eq. 13), which needs a dense solve. We use the equivalent
  optimality conditions of Wang et al. 2022 (MINCO, Thm. 2 for s = 4): the optimum is the unique 7th-order
  spline that interpolates the waypoints, is C6 at interior joints and satisfies the end conditions. Those
  8N conditions form one banded linear system (9 diagonals), solved for the three axes at once, so the cost is
  linear in the number of segments.
- `allocate_durations` / `scale_to_limits`: segment times from speed and acceleration limits (3D, and climb /
  descent / vertical acceleration separately: `KinematicLimits`); `stretch_needed` / `stretch` for re-timing.
- `corridor_min_snap`: eq. 15 generalised to 3D convex polytopes per segment, solved as a sparse QP with OSQP.
  Containment holds for the whole curve (not only at sample times as in eq. 15) because each segment is written
  in the Bernstein basis and a Bezier curve lies in the convex hull of its control points.

All positions are in the frame of the waypoints (the planner uses local ENU metres), times in seconds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from math import comb, factorial

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from mavshared.errors import MissionError
from mission.planning.trajectory import PiecewisePolynomial

DEGREE = 7  # 2s - 1 for s = 4 (snap), eq. 7
NCOEF = DEGREE + 1
SNAP = 4
# Banded system layout (see _minco_banded): lower and upper bandwidths of the 8N x 8N matrix.
_LOWER, _UPPER = 5, 3


class CorridorInfeasibleError(MissionError):
    """OSQP found no trajectory inside the corridor (or gave up); the message names the solver status."""


# ---------------------------------------------------------------------------------------------------------
# input checks


def _check_waypoints(waypoints_m) -> np.ndarray:
    waypoints_m = np.asarray(waypoints_m, dtype=float)
    if waypoints_m.ndim != 2 or waypoints_m.shape[1] != 3:
        raise ValueError(f"waypoints_m must have shape (N+1, 3), got {waypoints_m.shape}")
    if waypoints_m.shape[0] < 2:
        raise ValueError(f"waypoints_m needs at least 2 waypoints, got {waypoints_m.shape[0]}")
    if not np.all(np.isfinite(waypoints_m)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(waypoints_m), axis=1))[0])
        raise ValueError(f"waypoints_m contains NaN or inf (first at waypoint {bad})")
    return waypoints_m


def _check_waypoints_durations(waypoints_m, durations_s) -> tuple[np.ndarray, np.ndarray]:
    waypoints_m = _check_waypoints(waypoints_m)
    durations_s = np.asarray(durations_s, dtype=float)
    n_seg = waypoints_m.shape[0] - 1
    if durations_s.ndim != 1 or durations_s.shape[0] != n_seg:
        raise ValueError(f"durations_s must have shape ({n_seg},) for {n_seg + 1} waypoints, got {durations_s.shape}")
    if np.any(np.isnan(durations_s)):
        bad = int(np.flatnonzero(np.isnan(durations_s))[0])
        raise ValueError(f"durations_s contains NaN (first at segment {bad})")
    if np.any(~np.isfinite(durations_s)) or np.any(durations_s <= 0):
        bad = int(np.flatnonzero(~np.isfinite(durations_s) | (durations_s <= 0))[0])
        raise ValueError(f"durations_s must be finite and > 0 (segment {bad} has {durations_s[bad]})")
    return waypoints_m, durations_s


# ---------------------------------------------------------------------------------------------------------
# unconstrained minimum snap (eqs. 10-14) via the MINCO banded system


def _minco_banded(durations_s: np.ndarray) -> np.ndarray:
    """The 8N x 8N MINCO matrix for s = 4 in LAPACK band storage, shape (9, 8N).

    Unknowns: per segment i the coefficients a_ik of p_i(u) = sum_k a_ik u^k in NORMALISED time u = tau / T_i
    (better conditioned than the power basis in seconds). Rows, in order:
      0..3            start: d-th derivative at u = 0 (divided by d!/T^d), i.e. a_0d = start state
      4+8j            joint j: p_j(1) = waypoint j+1
      4+8j+1+d        joint j, d = 0..6: continuity of the d-th derivative, scaled by min(T_j, T_j+1)^d / d!:
                      sum_{k>=d} C(k,d) (T_min/T_j)^d a_jk - (T_min/T_j+1)^d a_j+1,d = 0
      8N-4..8N-1      end: d-th derivative at u = 1, d = 0..3
    Row 4+8j+1+d touches columns 8j+d .. 8j+8+d only, so the lower/upper bandwidths are 5 and 3. The block
    pattern repeats every 8 rows/columns, so each band entry is filled for all joints by one strided slice.
    """
    n_seg = durations_s.shape[0]
    n = NCOEF * n_seg
    ab = np.zeros((_LOWER + _UPPER + 1, n))

    def put(row_in_block: int, col_in_block: int, values) -> None:
        # entry (4 + 8j + row_in_block, 8j + col_in_block) for every joint j = 0..N-2
        ab[_UPPER + 4 + row_in_block - col_in_block, col_in_block : col_in_block + NCOEF * (n_seg - 1) : NCOEF] = values

    ab[_UPPER, 0:4] = 1.0  # start rows: a_0d
    for d in range(4):  # end rows: sum_{k>=d} C(k, d) a_{N-1,k}
        for k in range(d, NCOEF):
            ab[_UPPER + 4 + d - k, n - NCOEF + k] = comb(k, d)
    if n_seg > 1:
        t_min = np.minimum(durations_s[:-1], durations_s[1:])
        r_left = t_min / durations_s[:-1]
        r_right = t_min / durations_s[1:]
        for k in range(NCOEF):  # waypoint rows
            put(0, k, 1.0)
        for d in range(DEGREE):  # continuity rows
            s_left = r_left**d
            for k in range(d, NCOEF):
                put(1 + d, k, comb(k, d) * s_left)
            put(1 + d, NCOEF + d, -(r_right**d))
    return ab


def _minco_rhs(waypoints_m: np.ndarray) -> np.ndarray:
    n_seg = waypoints_m.shape[0] - 1
    b = np.zeros((NCOEF * n_seg, 3))
    b[0] = waypoints_m[0]
    b[4 + NCOEF * np.arange(n_seg - 1)] = waypoints_m[1:-1]
    b[-4] = waypoints_m[-1]
    return b


def _normalised_to_local(a: np.ndarray, durations_s: np.ndarray) -> np.ndarray:
    """(N, 8, 3) coefficients in u = tau/T to the power basis in tau (seconds): c_k = a_k / T^k."""
    return a / durations_s[:, None, None] ** np.arange(a.shape[1])[None, :, None]


def min_snap(waypoints_m, durations_s) -> PiecewisePolynomial:
    """Minimum-snap 7th-order trajectory through waypoints_m (N+1, 3) with segment durations_s (N,).

    Passes through waypoint i at the cumulative time sum(durations_s[:i]); velocity, acceleration and jerk are
    zero at both ends; position..6th derivative are continuous at interior joints (the natural optimality
    conditions, which include the C3 continuity of eq. 14). Minimises the sum of eq. 12. Closed form: one banded
    LU solve (Wang et al. 2022, MINCO; bandwidths 5 and 3), O(N) time and memory.
    """
    waypoints_m, durations_s = _check_waypoints_durations(waypoints_m, durations_s)
    ab = _minco_banded(durations_s)
    b = _minco_rhs(waypoints_m)
    x = scipy.linalg.solve_banded((_LOWER, _UPPER), ab, b, overwrite_ab=True, overwrite_b=True, check_finite=False)
    if not np.all(np.isfinite(x)):
        raise ValueError("min_snap: the linear system is singular for these durations (check for extreme ratios)")
    coeffs = _normalised_to_local(x.reshape(-1, NCOEF, 3), durations_s)
    return PiecewisePolynomial(coeffs=coeffs, durations_s=durations_s.copy())


def snap_cost(traj: PiecewisePolynomial) -> float:
    """Integral of squared snap summed over the three axes (eqs. 10-12: sum_j p_j^T Q_j p_j), exact."""
    c = traj.coeffs
    if c.shape[1] <= SNAP:
        return 0.0
    k = np.arange(SNAP, c.shape[1])
    f = np.array([factorial(i) / factorial(i - SNAP) for i in k])
    e = k[:, None] + k[None, :] - (2 * SNAP - 1)  # exponent of T after integration
    q = f[:, None] * f[None, :] / e  # (K, K)
    t_pow = traj.durations_s[:, None, None] ** e[None]  # (N, K, K)
    hi = c[:, SNAP:, :]  # (N, K, 3)
    return float(np.einsum("nka,nkl,nla->", hi, q[None] * t_pow, hi))


# ---------------------------------------------------------------------------------------------------------
# time allocation


@dataclass(frozen=True)
class KinematicLimits:
    """Speed, acceleration and jerk limits a trajectory must respect (None: no limit). Frame: ENU, z up.

    ``speed_m_s`` / ``accel_m_s2`` bound the 3D norm; ``*_xy_*`` the horizontal norm; climb/descent the vertical
    speed up/down (both positive numbers); ``accel_up``/``accel_down`` the vertical acceleration up/down; jerk the
    horizontal norm and the vertical magnitude (ArduCopter shapes its target with PSC_JERK_XY / PSC_JERK_Z)."""

    speed_m_s: float | None = None
    speed_xy_m_s: float | None = None
    climb_m_s: float | None = None
    descent_m_s: float | None = None
    accel_m_s2: float | None = None
    accel_xy_m_s2: float | None = None
    accel_up_m_s2: float | None = None
    accel_down_m_s2: float | None = None
    jerk_xy_m_s3: float | None = None
    jerk_z_m_s3: float | None = None

    def __post_init__(self) -> None:
        for name, val in self.items():
            if not np.isfinite(val) or val <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {val}")

    def items(self) -> list[tuple[str, float]]:
        """The limits that are set, (name, value)."""
        return [(k, float(v)) for k, v in self.__dict__.items() if v is not None]

    def scaled(self, factor: float) -> KinematicLimits:
        """Every limit times ``factor`` (a margin: 0.9 keeps 10 % below each)."""
        return KinematicLimits(**{k: v * factor for k, v in self.items()})

    def tightest(self, other: KinematicLimits) -> KinematicLimits:
        """The smaller of both, limit by limit."""
        out = {}
        for k in self.__dict__:
            a, b = getattr(self, k), getattr(other, k)
            out[k] = b if a is None else (a if b is None else min(a, b))
        return KinematicLimits(**out)


#: how each limit scales with a uniform time stretch k: speed 1/k, acceleration 1/k^2, jerk 1/k^3
_LIMIT_ORDER = {
    "speed_m_s": 1,
    "speed_xy_m_s": 1,
    "climb_m_s": 1,
    "descent_m_s": 1,
    "accel_m_s2": 2,
    "accel_xy_m_s2": 2,
    "accel_up_m_s2": 2,
    "accel_down_m_s2": 2,
    "jerk_xy_m_s3": 3,
    "jerk_z_m_s3": 3,
}


def peak_kinematics(traj: PiecewisePolynomial, samples_per_segment: int = 64) -> dict[str, float]:
    """Peaks of the quantities ``KinematicLimits`` bounds, from a dense uniform per-segment sampling (joints
    included). Sampling can only under-estimate a peak; on random 40-segment problems 64 samples per segment came
    within 5e-4 (relative) of a 20,000-sample reference, which the margins of the callers cover."""
    u = np.linspace(0.0, 1.0, samples_per_segment)
    t = (traj.segment_times_s[:-1, None] + u[None, :] * traj.durations_s[:, None]).ravel()
    v, a, j = traj.evaluate(t, 1), traj.evaluate(t, 2), traj.evaluate(t, 3)
    return {
        "speed_m_s": float(np.linalg.norm(v, axis=1).max()),
        "speed_xy_m_s": float(np.linalg.norm(v[:, :2], axis=1).max()),
        "climb_m_s": float(max(v[:, 2].max(), 0.0)),
        "descent_m_s": float(max(-v[:, 2].min(), 0.0)),
        "accel_m_s2": float(np.linalg.norm(a, axis=1).max()),
        "accel_xy_m_s2": float(np.linalg.norm(a[:, :2], axis=1).max()),
        "accel_up_m_s2": float(max(a[:, 2].max(), 0.0)),
        "accel_down_m_s2": float(max(-a[:, 2].min(), 0.0)),
        "jerk_xy_m_s3": float(np.linalg.norm(j[:, :2], axis=1).max()),
        "jerk_z_m_s3": float(np.abs(j[:, 2]).max()),
    }


def stretch_needed(traj: PiecewisePolynomial, limits: KinematicLimits) -> tuple[float, str | None]:
    """(k, limit) : the uniform time stretch k that brings every peak of ``traj`` to its limit or below (the
    largest of peak/limit, sqrt and cbrt of it for acceleration and jerk), and the name of the limit that needs it.
    k < 1 means there is room to speed up; k = 0 for a trajectory that does not move."""
    peaks = peak_kinematics(traj)
    k, which = 0.0, None
    for name, lim in limits.items():
        r = (peaks[name] / lim) ** (1.0 / _LIMIT_ORDER[name])
        if r > k:
            k, which = r, name
    return k, which


def stretch(traj: PiecewisePolynomial, k: float) -> PiecewisePolynomial:
    """``traj`` run k times slower (same geometry): durations x k, the coefficient of tau^n / k^n. For rest-to-rest
    minimum snap the stretched curve is exactly the minimum-snap solution for the stretched durations."""
    powers = np.arange(traj.coeffs.shape[1])
    return PiecewisePolynomial(traj.coeffs / k ** powers[None, :, None], traj.durations_s * k)


def _check_limits(v_max_m_s: float, a_max_m_s2: float) -> None:
    for name, val in (("v_max_m_s", v_max_m_s), ("a_max_m_s2", a_max_m_s2)):
        if not np.isfinite(val) or val <= 0:
            raise ValueError(f"{name} must be finite and > 0, got {val}")


def _limits_of(v_max_m_s: float, a_max_m_s2: float, vertical: KinematicLimits | None) -> KinematicLimits:
    base = KinematicLimits(speed_m_s=v_max_m_s, accel_m_s2=a_max_m_s2)
    return base if vertical is None else base.tightest(vertical)


def _peak_speed_accel(traj: PiecewisePolynomial, samples_per_segment: int = 64) -> tuple[float, float]:
    """Peak |velocity| and |acceleration| (see ``peak_kinematics``)."""
    pk = peak_kinematics(traj, samples_per_segment)
    return pk["speed_m_s"], pk["accel_m_s2"]


def scale_to_limits(
    traj: PiecewisePolynomial,
    v_max_m_s: float,
    a_max_m_s2: float,
    margin: float = 0.01,
    vertical: KinematicLimits | None = None,
) -> PiecewisePolynomial:
    """Uniformly time-scale traj so its peak speed and acceleration just meet the limits (with margin).

    Stretching all durations by k divides velocity by k and acceleration by k^2; for rest-to-rest minimum snap
    the stretched curve is exactly the minimum-snap solution for the stretched durations, so no re-solve is
    needed. k = (1 + margin) * max(v_peak / v_max, sqrt(a_peak / a_max), and the same for every limit of
    ``vertical``: climb, descent, vertical acceleration); k < 1 speeds the trajectory up.
    """
    _check_limits(v_max_m_s, a_max_m_s2)
    k, _ = stretch_needed(traj, _limits_of(v_max_m_s, a_max_m_s2, vertical))
    if k <= 0:  # all waypoints identical: nothing moves
        return traj
    return stretch(traj, (1.0 + margin) * k)


def vertical_limits(climb_m_s: float, descent_m_s: float, accel_z_m_s2: float) -> KinematicLimits:
    """The vertical part of a ``KinematicLimits`` (config.vehicle's climb, descent and vertical acceleration)."""
    return KinematicLimits(
        climb_m_s=climb_m_s, descent_m_s=descent_m_s, accel_up_m_s2=accel_z_m_s2, accel_down_m_s2=accel_z_m_s2
    )


def allocate_durations(
    waypoints_m,
    v_max_m_s: float,
    a_max_m_s2: float,
    min_distance_m: float = 1e-3,
    vertical: KinematicLimits | None = None,
) -> np.ndarray:
    """Segment durations (N,) s so that min_snap(waypoints_m, durations) respects v_max and a_max (and the
    climb / descent / vertical acceleration limits of ``vertical``).

    Rule: each segment first gets the time of a rest-to-rest trapezoidal (bang-coast-bang) profile over its
    length d: d/v + v/a if d >= v^2/a, else 2 sqrt(d/a) (the relative times), where v and a are the limits along
    the segment's direction (a climbing or descending segment: the vertical limit divided by the vertical share
    |dz|/d, if that is tighter); lengths below min_distance_m are raised to it so no duration is zero. The min-snap
    curve with those times is then uniformly time-scaled (scale_to_limits) so the peak of whichever limit binds
    sits 1% under it.
    """
    waypoints_m = _check_waypoints(waypoints_m)
    _check_limits(v_max_m_s, a_max_m_s2)
    delta = np.diff(waypoints_m, axis=0)
    d = np.maximum(np.linalg.norm(delta, axis=1), min_distance_m)
    v_seg = np.full(len(d), float(v_max_m_s))
    a_seg = np.full(len(d), float(a_max_m_s2))
    if vertical is not None:
        share = np.abs(delta[:, 2]) / d  # vertical share of the direction
        up = delta[:, 2] > 0
        for lim_v, lim_a, mask in (
            (vertical.climb_m_s, vertical.accel_up_m_s2, up),
            (vertical.descent_m_s, vertical.accel_down_m_s2, ~up),
        ):
            with np.errstate(divide="ignore"):
                if lim_v is not None:
                    v_seg = np.where(mask & (share > 0), np.minimum(v_seg, lim_v / np.maximum(share, 1e-9)), v_seg)
                if lim_a is not None:
                    a_seg = np.where(mask & (share > 0), np.minimum(a_seg, lim_a / np.maximum(share, 1e-9)), a_seg)
    d_ramp = v_seg**2 / a_seg
    durations_s = np.where(d >= d_ramp, d / v_seg + v_seg / a_seg, 2.0 * np.sqrt(d / a_seg))
    return scale_to_limits(min_snap(waypoints_m, durations_s), v_max_m_s, a_max_m_s2, vertical=vertical).durations_s


# ---------------------------------------------------------------------------------------------------------
# corridor-constrained minimum snap (eq. 15) with OSQP


def _bernstein_to_power() -> np.ndarray:
    """M (8, 8): power coefficients in u in [0, 1] = M @ Bezier control points (degree 7)."""
    n = DEGREE
    m = np.zeros((NCOEF, NCOEF))
    for k in range(NCOEF):
        for j in range(k + 1):
            m[k, j] = comb(n, k) * comb(k, j) * (-1) ** (k - j)
    return m


_B2P = _bernstein_to_power()
_P2B = np.linalg.inv(_B2P)


def control_points_m(traj: PiecewisePolynomial) -> np.ndarray:
    """(N, 8, 3) Bezier control points of each 7th-order segment (its curve lies in their convex hull)."""
    if traj.order != DEGREE:
        raise ValueError(f"control_points_m needs degree-{DEGREE} segments, got degree {traj.order}")
    a = traj.coeffs * traj.durations_s[:, None, None] ** np.arange(NCOEF)[None, :, None]  # to u-basis
    return np.einsum("jk,nka->nja", _P2B, a)


def _snap_hessian_u() -> np.ndarray:
    """H (8, 8): integral over u in [0,1] of (d^4 p/du^4)^2 = P^T H P for control points P (one axis)."""
    q = np.zeros((NCOEF, NCOEF))
    for k in range(SNAP, NCOEF):
        for l in range(SNAP, NCOEF):
            q[k, l] = (factorial(k) / factorial(k - SNAP)) * (factorial(l) / factorial(l - SNAP)) / (k + l - 7)
    return _B2P.T @ q @ _B2P


_H_U = _snap_hessian_u()


@dataclass(frozen=True)
class CorridorReport:
    """What the corridor QP did. contained is checked on the returned curve's control points, not trusted."""

    contained: bool
    max_violation_m: float  # max over segments and control points of A_i p - b_i (<= 0 when strictly inside)
    max_continuity_error: float  # max scaled jump of derivatives 1..continuity_order at the joints
    solver_status: str
    polish_status: str
    iterations: int
    solve_ms: float  # wall time of building the QP, OSQP setup and solve


def _check_halfspaces(halfspaces, n_seg: int) -> list[tuple[np.ndarray, np.ndarray]]:
    if len(halfspaces) != n_seg:
        raise ValueError(f"halfspaces must have one (A, b) entry per segment: {n_seg} expected, got {len(halfspaces)}")
    out = []
    for i, hs in enumerate(halfspaces):
        try:
            a_i, b_i = hs
        except (TypeError, ValueError):
            raise ValueError(f"halfspaces[{i}] must be a tuple (A (k, 3), b (k,))") from None
        a_i = np.asarray(a_i, dtype=float)
        b_i = np.asarray(b_i, dtype=float).reshape(-1)
        if a_i.ndim != 2 or a_i.shape[1] != 3 or a_i.shape[0] < 1 or b_i.shape != (a_i.shape[0],):
            raise ValueError(f"halfspaces[{i}]: A must be (k, 3) and b (k,), got {a_i.shape} and {b_i.shape}")
        if not (np.all(np.isfinite(a_i)) and np.all(np.isfinite(b_i))):
            raise ValueError(f"halfspaces[{i}] contains NaN or inf")
        out.append((a_i, b_i))
    return out


def _continuity_rows(durations_s: np.ndarray, order: int):
    """COO rows of the C1..C`order` joint conditions on control points, scaled by min(T_j, T_j+1)^d.

    d-th derivative at u = 1 of segment j is n!/(n-d)! T_j^-d sum_m (-1)^(d-m) C(d,m) P_j,n-d+m, at u = 0 of j+1
    the same with P_j+1,m. Returns (rows, cols, vals, n_rows) for variable index 24 i + 3 k + axis.
    """
    n_seg = durations_s.shape[0]
    if n_seg < 2 or order < 1:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0), 0
    j = np.arange(n_seg - 1)
    t_min = np.minimum(durations_s[:-1], durations_s[1:])
    rows, cols, vals = [], [], []
    row0 = 0
    for d in range(1, order + 1):  # loop over derivative orders only; vectorised over joints and axes
        m = np.arange(d + 1)
        w = np.array([(-1) ** (d - mm) * comb(d, mm) for mm in m], dtype=float)
        s_l = (t_min / durations_s[:-1]) ** d
        s_r = (t_min / durations_s[1:]) ** d
        ax = np.arange(3)
        r = row0 + 3 * j[:, None, None] + ax[None, None, :]  # (J, 1, 3)
        r = np.broadcast_to(r, (j.size, d + 1, 3))
        c_l = 3 * NCOEF * j[:, None, None] + 3 * (DEGREE - d + m)[None, :, None] + ax[None, None, :]
        c_r = 3 * NCOEF * (j + 1)[:, None, None] + 3 * m[None, :, None] + ax[None, None, :]
        v_l = np.broadcast_to(s_l[:, None, None] * w[None, :, None], r.shape)
        v_r = np.broadcast_to(-s_r[:, None, None] * w[None, :, None], r.shape)
        rows += [r.ravel(), r.ravel()]
        cols += [c_l.ravel(), c_r.ravel()]
        vals += [v_l.ravel(), v_r.ravel()]
        row0 += 3 * j.size
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), row0


def corridor_min_snap(
    waypoints_m,
    durations_s,
    halfspaces,
    continuity_order: int = 4,
    tolerance_m: float = 1e-6,
    eps: float = 1e-7,
    max_iter: int = 50000,
) -> tuple[PiecewisePolynomial, CorridorReport]:
    """Minimum snap with every point of segment i inside the polytope {p : A_i p <= b_i} (eq. 15, 3D).

    halfspaces: one (A_i (k_i, 3), b_i (k_i,)) per segment. The joints stay at the waypoints (the planner's
    corrected path points), the ends are at rest (vel, acc, jerk = 0), derivatives 1..continuity_order (default
    4, through snap; eq. 14 asks for 3) are continuous at the joints. Each segment's 8 Bezier control points are
    the QP variables and are constrained inside its polytope, which guarantees containment of the whole curve.
    The QP (sparse P and A) is solved with OSQP, warm-started from the unconstrained min_snap solution.

    Raises ValueError for bad inputs or a waypoint outside its segment's polytope, CorridorInfeasibleError if
    OSQP reports infeasible or stops without a solution. Containment is re-checked on the result.
    """
    t_start = time.perf_counter()
    waypoints_m, durations_s = _check_waypoints_durations(waypoints_m, durations_s)
    n_seg = durations_s.shape[0]
    hs = _check_halfspaces(halfspaces, n_seg)
    if not 1 <= continuity_order <= 6:
        raise ValueError(f"continuity_order must be in 1..6, got {continuity_order}")
    for i, (a_i, b_i) in enumerate(hs):
        for w_idx in (i, i + 1):
            viol = float(np.max(a_i @ waypoints_m[w_idx] - b_i))
            if viol > tolerance_m:
                raise ValueError(
                    f"waypoint {w_idx} lies {viol:.3g} m outside the corridor of segment {i}; "
                    "the corridor must contain both ends of its segment"
                )

    nv = 3 * NCOEF * n_seg  # variable 24 i + 3 k + axis = control point k of segment i
    seg_idx = np.arange(n_seg)
    ax = np.arange(3)

    # objective: sum_i T_i^-7 P_i^T H P_i per axis, normalised by the largest weight (argmin unchanged)
    w = durations_s ** (-7.0)
    w = w / w.max()
    kk, ll = np.meshgrid(np.arange(NCOEF), np.arange(NCOEF), indexing="ij")
    upper = kk <= ll
    ku, lu = kk[upper], ll[upper]
    p_rows = (3 * NCOEF * seg_idx[:, None, None] + 3 * ku[None, :, None] + ax[None, None, :]).ravel()
    p_cols = (3 * NCOEF * seg_idx[:, None, None] + 3 * lu[None, :, None] + ax[None, None, :]).ravel()
    p_vals = (w[:, None, None] * _H_U[ku, lu][None, :, None] * np.ones(3)[None, None, :]).ravel()
    p_mat = sp.csc_matrix((p_vals, (p_rows, p_cols)), shape=(nv, nv))

    # equality: fixed control points (waypoints at both ends of each segment, rest at the trajectory's ends)
    fixed_var, fixed_val = [], []
    for k, src in ((0, waypoints_m[:-1]), (DEGREE, waypoints_m[1:])):
        fixed_var.append((3 * NCOEF * seg_idx[:, None] + 3 * k + ax[None, :]).ravel())
        fixed_val.append(src.ravel())
    for k in (1, 2, 3):  # v = a = j = 0 at t = 0  <=>  P0 = P1 = P2 = P3
        fixed_var.append(3 * k + ax)
        fixed_val.append(waypoints_m[0])
    for k in (4, 5, 6):  # ... and P4 = .. = P7 at the end
        fixed_var.append(3 * NCOEF * (n_seg - 1) + 3 * k + ax)
        fixed_val.append(waypoints_m[-1])
    fixed_var = np.concatenate(fixed_var)
    fixed_val = np.concatenate(fixed_val)

    c_rows, c_cols, c_vals, n_cont = _continuity_rows(durations_s, continuity_order)

    # inequality: A_i P_ik <= b_i for every control point k of segment i
    k_counts = np.array([a_i.shape[0] for a_i, _ in hs])
    a_all = np.vstack([a_i for a_i, _ in hs])  # (K, 3)
    b_all = np.concatenate([b_i for _, b_i in hs])  # (K,)
    seg_of_row = np.repeat(seg_idx, k_counts)  # (K,)
    n_hs = a_all.shape[0]
    # row 8 h + k: halfspace row h applied to control point k of its segment
    h_idx = np.arange(n_hs)
    cp = np.arange(NCOEF)
    i_rows = np.broadcast_to((NCOEF * h_idx[:, None] + cp[None, :])[:, :, None], (n_hs, NCOEF, 3))
    i_cols = 3 * NCOEF * seg_of_row[:, None, None] + 3 * cp[None, :, None] + ax[None, None, :]
    i_vals = np.broadcast_to(a_all[:, None, :], (n_hs, NCOEF, 3))
    # Eliminate the fixed control points: x = x_fix + S z over the free ones (smaller, better scaled QP).
    x_fix = np.zeros(nv)
    x_fix[fixed_var] = fixed_val
    free = np.ones(nv, dtype=bool)
    free[fixed_var] = False
    a_cont = sp.csc_matrix((c_vals, (c_rows, c_cols)), shape=(n_cont, nv))
    a_ineq = sp.csc_matrix((i_vals.ravel(), (i_rows.ravel(), i_cols.ravel())), shape=(NCOEF * n_hs, nv))
    b_ineq = np.repeat(b_all, NCOEF)
    # inequality rows on a fixed control point are constant (the waypoint check above covers them): drop them
    keep = np.diff(a_ineq[:, free].tocsr().indptr) > 0
    a_red = sp.vstack([a_cont[:, free], a_ineq[keep][:, free]], format="csc")
    lower = np.concatenate([-(a_cont @ x_fix), np.full(int(keep.sum()), -np.inf)])
    upper_b = np.concatenate([-(a_cont @ x_fix), b_ineq[keep] - a_ineq[keep] @ x_fix])
    p_full = p_mat + sp.triu(p_mat, k=1).T
    p_red = sp.triu(p_full[free][:, free], format="csc")
    q_red = p_full[free] @ x_fix

    x0 = control_points_m(min_snap(waypoints_m, durations_s)).reshape(-1)[free]

    prob = osqp.OSQP()
    prob.setup(
        p_red,
        q_red,
        a_red,
        lower,
        upper_b,
        eps_abs=eps,
        eps_rel=eps,
        polishing=True,
        polish_refine_iter=10,
        max_iter=max_iter,
        verbose=False,
    )
    prob.warm_start(x=x0)
    iterations = 0
    for attempt in range(2):
        res = prob.solve(raise_error=False)
        iterations += int(res.info.iter)
        status = str(res.info.status)
        if res.info.status_val not in (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE):
            raise CorridorInfeasibleError(
                f"corridor QP not solved: OSQP status '{status}' after {iterations} iterations "
                f"({n_seg} segments, continuity_order={continuity_order}); widen the corridor (give the boxes some "
                "room past the joints at sharp corners), lower continuity_order to 3, or change the durations"
            )
        slack = np.max(a_red @ res.x - upper_b) if a_red.shape[0] else 0.0
        if res.info.status_polish == 1 or slack <= 0.1 * tolerance_m or attempt == 1:
            break
        # polishing failed and the ADMM point is not tight enough: continue from it with 100x tighter eps
        prob.update_settings(eps_abs=eps * 1e-2, eps_rel=eps * 1e-2)
    x_sol = x_fix.copy()
    x_sol[free] = res.x
    cps = x_sol.reshape(n_seg, NCOEF, 3)
    coeffs = _normalised_to_local(np.einsum("kj,nja->nka", _B2P, cps), durations_s)
    traj = PiecewisePolynomial(coeffs=coeffs, durations_s=durations_s.copy())

    # verify on what we return: control points recomputed from the power coefficients
    cp_out = control_points_m(traj)  # (N, 8, 3)
    viol = np.einsum("hc,hkc->hk", a_all, cp_out[seg_of_row]) - b_all[:, None]
    max_violation = float(viol.max())
    x_out = cp_out.reshape(-1)
    cont_res = float(np.max(np.abs(a_cont @ x_out))) if n_cont else 0.0
    report = CorridorReport(
        contained=bool(max_violation <= tolerance_m),
        max_violation_m=max_violation,
        max_continuity_error=cont_res,
        solver_status=status,
        polish_status={1: "successful", 0: "not performed", -1: "unsuccessful"}.get(
            int(res.info.status_polish), str(res.info.status_polish)
        ),
        iterations=iterations,
        solve_ms=(time.perf_counter() - t_start) * 1e3,
    )
    return traj, report
