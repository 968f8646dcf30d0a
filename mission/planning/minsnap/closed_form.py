"""Unconstrained minimum snap (Tang et al. 2022, eqs. 10-14) in closed form.

Minimise the integral of squared snap of a 7th-order piecewise polynomial through the waypoints, at rest at both
ends. The paper removes the equality constraints by the A^-1 b substitution of Richter et al. 2016 (eq. 13), which
needs a dense solve. We use the equivalent optimality conditions of Wang et al. 2022 (MINCO, Thm. 2 for s = 4): the
optimum is the unique 7th-order spline that interpolates the waypoints, is C6 at interior joints and satisfies the
end conditions. Those 8N conditions form one banded linear system (9 diagonals), solved for the three axes at once,
so the cost is linear in the number of segments.
"""

from __future__ import annotations

from math import comb, factorial

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from mission.planning.trajectory import PiecewisePolynomial

DEGREE = 7  # 2s - 1 for s = 4 (snap), eq. 7
NCOEF = DEGREE + 1
SNAP = 4
# Banded system layout (see _minco_banded): lower and upper bandwidths of the 8N x 8N matrix.
_LOWER, _UPPER = 5, 3


# ---------------------------------------------------------------------------------------------------------
# input checks


def check_waypoints(waypoints_m: ArrayLike) -> NDArray[np.float64]:
    """(N+1, 3) finite waypoints as floats, or ValueError naming the problem."""
    wp = np.asarray(waypoints_m, dtype=np.float64)
    if wp.ndim != 2 or wp.shape[1] != 3:
        raise ValueError(f"waypoints_m must have shape (N+1, 3), got {wp.shape}")
    if wp.shape[0] < 2:
        raise ValueError(f"waypoints_m needs at least 2 waypoints, got {wp.shape[0]}")
    if not np.all(np.isfinite(wp)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(wp), axis=1))[0])
        raise ValueError(f"waypoints_m contains NaN or inf (first at waypoint {bad})")
    return wp


def check_waypoints_durations(
    waypoints_m: ArrayLike, durations_s: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Waypoints (N+1, 3) and their segment durations (N,) > 0 as floats, or ValueError naming the problem."""
    wp = check_waypoints(waypoints_m)
    dur = np.asarray(durations_s, dtype=np.float64)
    n_seg = wp.shape[0] - 1
    if dur.ndim != 1 or dur.shape[0] != n_seg:
        raise ValueError(f"durations_s must have shape ({n_seg},) for {n_seg + 1} waypoints, got {dur.shape}")
    if np.any(np.isnan(dur)):
        bad = int(np.flatnonzero(np.isnan(dur))[0])
        raise ValueError(f"durations_s contains NaN (first at segment {bad})")
    if np.any(~np.isfinite(dur)) or np.any(dur <= 0):
        bad = int(np.flatnonzero(~np.isfinite(dur) | (dur <= 0))[0])
        raise ValueError(f"durations_s must be finite and > 0 (segment {bad} has {dur[bad]})")
    return wp, dur


# ---------------------------------------------------------------------------------------------------------
# unconstrained minimum snap (eqs. 10-14) via the MINCO banded system


def _minco_banded(durations_s: NDArray[np.float64]) -> NDArray[np.float64]:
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

    def put(row_in_block: int, col_in_block: int, values: float | NDArray[np.float64]) -> None:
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


def _minco_rhs(waypoints_m: NDArray[np.float64]) -> NDArray[np.float64]:
    n_seg = waypoints_m.shape[0] - 1
    b = np.zeros((NCOEF * n_seg, 3))
    b[0] = waypoints_m[0]
    b[4 + NCOEF * np.arange(n_seg - 1)] = waypoints_m[1:-1]
    b[-4] = waypoints_m[-1]
    return b


def normalised_to_local(a: NDArray[np.float64], durations_s: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 8, 3) coefficients in u = tau/T to the power basis in tau (seconds): c_k = a_k / T^k."""
    out: NDArray[np.float64] = a / durations_s[:, None, None] ** np.arange(a.shape[1])[None, :, None]
    return out


def min_snap(waypoints_m: ArrayLike, durations_s: ArrayLike) -> PiecewisePolynomial:
    """Minimum-snap 7th-order trajectory through waypoints_m (N+1, 3) with segment durations_s (N,).

    Passes through waypoint i at the cumulative time sum(durations_s[:i]); velocity, acceleration and jerk are
    zero at both ends; position..6th derivative are continuous at interior joints (the natural optimality
    conditions, which include the C3 continuity of eq. 14). Minimises the sum of eq. 12. Closed form: one banded
    LU solve (Wang et al. 2022, MINCO; bandwidths 5 and 3), O(N) time and memory.
    """
    wp, dur = check_waypoints_durations(waypoints_m, durations_s)
    ab = _minco_banded(dur)
    b = _minco_rhs(wp)
    x = scipy.linalg.solve_banded((_LOWER, _UPPER), ab, b, overwrite_ab=True, overwrite_b=True, check_finite=False)
    if not np.all(np.isfinite(x)):
        raise ValueError("min_snap: the linear system is singular for these durations (check for extreme ratios)")
    coeffs = normalised_to_local(x.reshape(-1, NCOEF, 3), dur)
    return PiecewisePolynomial(coeffs=coeffs, durations_s=dur.copy())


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
