"""Corridor-constrained minimum snap (Tang et al. 2022, eq. 15, in 3D) as a sparse QP solved with OSQP.

Eq. 15 bounds the curve in an axis box at sample times; here each segment has a convex polytope {p : A_i p <= b_i}
and containment holds for the whole curve, because each segment is written in the Bernstein basis and a Bezier curve
lies in the convex hull of its control points. The control points are the QP variables; the fixed ones (waypoints,
rest at the ends) are eliminated before OSQP sees the problem (OSQP's form: minimise x'Px/2 + q'x subject to
l <= Ax <= u, P given as its upper triangle in CSC).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from math import comb, factorial

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from mavshared.errors import MissionError
from mission.planning.minsnap.closed_form import (
    DEGREE,
    NCOEF,
    SNAP,
    check_waypoints_durations,
    min_snap,
    normalised_to_local,
)
from mission.planning.trajectory import PiecewisePolynomial


class CorridorInfeasibleError(MissionError):
    """OSQP found no trajectory inside the corridor (or gave up); the message names the solver status."""


def _bernstein_to_power() -> NDArray[np.float64]:
    """M (8, 8): power coefficients in u in [0, 1] = M @ Bezier control points (degree 7)."""
    n = DEGREE
    m = np.zeros((NCOEF, NCOEF))
    for k in range(NCOEF):
        for j in range(k + 1):
            m[k, j] = comb(n, k) * comb(k, j) * (-1) ** (k - j)
    return m


_B2P = _bernstein_to_power()
_P2B = np.linalg.inv(_B2P)


def control_points_m(traj: PiecewisePolynomial) -> NDArray[np.float64]:
    """(N, 8, 3) Bezier control points of each 7th-order segment (its curve lies in their convex hull)."""
    if traj.order != DEGREE:
        raise ValueError(f"control_points_m needs degree-{DEGREE} segments, got degree {traj.order}")
    a = traj.coeffs * traj.durations_s[:, None, None] ** np.arange(NCOEF)[None, :, None]  # to u-basis
    cps: NDArray[np.float64] = np.einsum("jk,nka->nja", _P2B, a)
    return cps


def _snap_hessian_u() -> NDArray[np.float64]:
    """H (8, 8): integral over u in [0,1] of (d^4 p/du^4)^2 = P^T H P for control points P (one axis)."""
    q = np.zeros((NCOEF, NCOEF))
    for k in range(SNAP, NCOEF):
        for l in range(SNAP, NCOEF):
            q[k, l] = (factorial(k) / factorial(k - SNAP)) * (factorial(l) / factorial(l - SNAP)) / (k + l - 7)
    h: NDArray[np.float64] = _B2P.T @ q @ _B2P
    return h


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


def _check_halfspaces(
    halfspaces: Sequence[tuple[ArrayLike, ArrayLike]], n_seg: int
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    if len(halfspaces) != n_seg:
        raise ValueError(f"halfspaces must have one (A, b) entry per segment: {n_seg} expected, got {len(halfspaces)}")
    out = []
    for i, hs in enumerate(halfspaces):
        try:
            a_i, b_i = hs
        except (TypeError, ValueError):
            raise ValueError(f"halfspaces[{i}] must be a tuple (A (k, 3), b (k,))") from None
        a_arr = np.asarray(a_i, dtype=np.float64)
        b_arr = np.asarray(b_i, dtype=np.float64).reshape(-1)
        if a_arr.ndim != 2 or a_arr.shape[1] != 3 or a_arr.shape[0] < 1 or b_arr.shape != (a_arr.shape[0],):
            raise ValueError(f"halfspaces[{i}]: A must be (k, 3) and b (k,), got {a_arr.shape} and {b_arr.shape}")
        if not (np.all(np.isfinite(a_arr)) and np.all(np.isfinite(b_arr))):
            raise ValueError(f"halfspaces[{i}] contains NaN or inf")
        out.append((a_arr, b_arr))
    return out


def _continuity_rows(
    durations_s: NDArray[np.float64], order: int
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], int]:
    """COO rows of the C1..C`order` joint conditions on control points, scaled by min(T_j, T_j+1)^d.

    d-th derivative at u = 1 of segment j is n!/(n-d)! T_j^-d sum_m (-1)^(d-m) C(d,m) P_j,n-d+m, at u = 0 of j+1
    the same with P_j+1,m. Returns (rows, cols, vals, n_rows) for variable index 24 i + 3 k + axis.
    """
    n_seg = durations_s.shape[0]
    if n_seg < 2 or order < 1:
        return np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0), 0
    j = np.arange(n_seg - 1)
    t_min = np.minimum(durations_s[:-1], durations_s[1:])
    rows: list[NDArray[np.intp]] = []
    cols: list[NDArray[np.intp]] = []
    vals: list[NDArray[np.float64]] = []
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
    waypoints_m: ArrayLike,
    durations_s: ArrayLike,
    halfspaces: Sequence[tuple[ArrayLike, ArrayLike]],
    continuity_order: int = 4,
    tolerance_m: float = 1e-6,
    eps: float = 1e-7,
    max_iter: int = 50000,
    end_velocities_m_s: tuple[ArrayLike, ArrayLike] | None = None,
) -> tuple[PiecewisePolynomial, CorridorReport]:
    """Minimum snap with every point of segment i inside the polytope {p : A_i p <= b_i} (eq. 15, 3D).

    halfspaces: one (A_i (k_i, 3), b_i (k_i,)) per segment. The joints stay at the waypoints (the planner's
    corrected path points), the ends are at rest (vel, acc, jerk = 0), derivatives 1..continuity_order (default
    4, through snap; eq. 14 asks for 3) are continuous at the joints. Each segment's 8 Bezier control points are
    the QP variables and are constrained inside its polytope, which guarantees containment of the whole curve.
    The QP (sparse P and A) is solved with OSQP, warm-started from the unconstrained min_snap solution.

    Raises ValueError for bad inputs or a waypoint outside its segment's polytope, CorridorInfeasibleError if
    OSQP reports infeasible or stops without a solution. Containment is re-checked on the result.

    ``end_velocities_m_s`` (v0, v1): the ends pass at these velocities instead of resting, with zero acceleration
    and jerk (a viewpoint flown through: ``mission/planning/flythrough.py``). In the Bernstein basis v(0) = 7 (P1 -
    P0) / T, a(0) = 0 and j(0) = 0 fix P1, P2, P3 = P0 + (1, 2, 3) v0 T / 7, and the end's P6, P5, P4 likewise; fixed
    control points are not in the QP, so the caller keeps them in the corridor (``contained`` checks every one).
    """
    t_start = time.perf_counter()
    wp, dur = check_waypoints_durations(waypoints_m, durations_s)
    n_seg = dur.shape[0]
    hs = _check_halfspaces(halfspaces, n_seg)
    if not 1 <= continuity_order <= 6:
        raise ValueError(f"continuity_order must be in 1..6, got {continuity_order}")
    for i, (a_i, b_i) in enumerate(hs):
        for w_idx in (i, i + 1):
            viol = float(np.max(a_i @ wp[w_idx] - b_i))
            if viol > tolerance_m:
                raise ValueError(
                    f"waypoint {w_idx} lies {viol:.3g} m outside the corridor of segment {i}; "
                    "the corridor must contain both ends of its segment"
                )

    nv = 3 * NCOEF * n_seg  # variable 24 i + 3 k + axis = control point k of segment i
    seg_idx = np.arange(n_seg)
    ax = np.arange(3)

    # objective: sum_i T_i^-7 P_i^T H P_i per axis, normalised by the largest weight (argmin unchanged)
    w = dur ** (-7.0)
    w = w / w.max()
    kk, ll = np.meshgrid(np.arange(NCOEF), np.arange(NCOEF), indexing="ij")
    upper = kk <= ll
    ku, lu = kk[upper], ll[upper]
    p_rows = (3 * NCOEF * seg_idx[:, None, None] + 3 * ku[None, :, None] + ax[None, None, :]).ravel()
    p_cols = (3 * NCOEF * seg_idx[:, None, None] + 3 * lu[None, :, None] + ax[None, None, :]).ravel()
    p_vals = (w[:, None, None] * _H_U[ku, lu][None, :, None] * np.ones(3)[None, None, :]).ravel()
    p_mat = sp.csc_matrix((p_vals, (p_rows, p_cols)), shape=(nv, nv))

    # equality: fixed control points (waypoints at both ends of each segment, rest at the trajectory's ends)
    fixed_var_parts: list[NDArray[np.intp]] = []
    fixed_val_parts: list[NDArray[np.float64]] = []
    for k, src in ((0, wp[:-1]), (DEGREE, wp[1:])):
        fixed_var_parts.append((3 * NCOEF * seg_idx[:, None] + 3 * k + ax[None, :]).ravel())
        fixed_val_parts.append(src.ravel())
    v0, v1 = (np.zeros(3), np.zeros(3)) if end_velocities_m_s is None else map(np.asarray, end_velocities_m_s)
    for k in (1, 2, 3):  # v = v0, a = j = 0 at t = 0  <=>  P_k = P0 + k v0 T / 7 (rest: P0 = P1 = P2 = P3)
        fixed_var_parts.append(3 * k + ax)
        fixed_val_parts.append(wp[0] + k * v0 * dur[0] / DEGREE)
    for k in (4, 5, 6):  # ... and P_k = P7 - (7 - k) v1 T / 7 at the end
        fixed_var_parts.append(3 * NCOEF * (n_seg - 1) + 3 * k + ax)
        fixed_val_parts.append(wp[-1] - (DEGREE - k) * v1 * dur[-1] / DEGREE)
    fixed_var = np.concatenate(fixed_var_parts)
    fixed_val = np.concatenate(fixed_val_parts)

    c_rows, c_cols, c_vals, n_cont = _continuity_rows(dur, continuity_order)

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

    if not free.any():  # one segment with both ends' derivatives given: the curve is fixed
        return _report_on(x_fix, dur, a_all, b_all, seg_of_row, a_cont, n_cont, "fixed", -2, 0, t_start, tolerance_m)
    x0 = control_points_m(min_snap(wp, dur)).reshape(-1)[free]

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
    return _report_on(
        x_sol,
        dur,
        a_all,
        b_all,
        seg_of_row,
        a_cont,
        n_cont,
        status,
        int(res.info.status_polish),
        iterations,
        t_start,
        tolerance_m,
    )


def _report_on(
    x_sol: NDArray[np.float64],
    dur: NDArray[np.float64],
    a_all: NDArray[np.float64],
    b_all: NDArray[np.float64],
    seg_of_row: NDArray[np.intp],
    a_cont: sp.csc_matrix,
    n_cont: int,
    status: str,
    polish: int,
    iterations: int,
    t_start: float,
    tolerance_m: float,
) -> tuple[PiecewisePolynomial, CorridorReport]:
    """The trajectory of the control points ``x_sol`` and its report, checked on what is returned."""
    n_seg = dur.shape[0]
    cps = x_sol.reshape(n_seg, NCOEF, 3)
    coeffs = normalised_to_local(np.einsum("kj,nja->nka", _B2P, cps), dur)
    traj = PiecewisePolynomial(coeffs=coeffs, durations_s=dur.copy())

    # verify on what we return: control points recomputed from the power coefficients
    cp_out = control_points_m(traj)  # (N, 8, 3)
    viol = np.einsum("hc,hkc->hk", a_all, cp_out[seg_of_row]) - b_all[:, None]
    max_violation = float(viol.max())
    x_out = cp_out.reshape(-1)
    cont_res = float(np.max(np.abs(np.asarray(a_cont @ x_out)))) if n_cont else 0.0
    report = CorridorReport(
        contained=bool(max_violation <= tolerance_m),
        max_violation_m=max_violation,
        max_continuity_error=cont_res,
        solver_status=status,
        polish_status={1: "successful", 0: "not performed", -1: "unsuccessful", -2: "no free variable"}.get(
            polish, str(polish)
        ),
        iterations=iterations,
        solve_ms=(time.perf_counter() - t_start) * 1e3,
    )
    return traj, report
