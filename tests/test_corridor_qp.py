"""corridor_min_snap (eq. 15 in 3D, Bernstein control points in convex polytopes, OSQP)."""

from math import comb, factorial

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from mission.planning.corridor import segment_box
from mission.planning.minsnap import (
    CorridorInfeasibleError,
    control_points_m,
    corridor_min_snap,
    min_snap,
    snap_cost,
)


def box(p0, p1, half_width_m, end_margin_m):
    """Oriented box around p0-p1 as 6 halfspaces: the planner's own corridor box."""
    return segment_box(p0, p1, half_width_m, end_margin_m).halfspaces()


def zigzag(n_seg):
    i = np.arange(n_seg + 1)
    return np.c_[4.0 * i, np.where(i % 2 == 0, 0.0, 3.0), 10.0 + np.sin(i)]


def sampled_violation(traj, halfspaces, per_segment=400):
    worst = -np.inf
    u = np.linspace(0, 1, per_segment)
    for i, (a, b) in enumerate(halfspaces):
        p = traj.evaluate(traj.segment_times_s[i] + u * traj.durations_s[i])
        worst = max(worst, float(np.max(p @ a.T - b)))
    return worst


def cp_violation(traj, halfspaces):
    cps = control_points_m(traj)
    return max(float(np.max(cps[i] @ a.T - b)) for i, (a, b) in enumerate(halfspaces))


def seg_derivative(traj, i, tau, d):
    r = np.array([factorial(k) / factorial(k - d) * tau ** (k - d) if k >= d else 0.0 for k in range(8)])
    return r @ traj.coeffs[i]


@pytest.fixture(scope="module")
def zigzag_case():
    w = zigzag(20)
    dur = np.full(20, 2.5)
    hs = [box(w[i], w[i + 1], 0.3, 0.3) for i in range(20)]
    return w, dur, hs


def test_unconstrained_violates_constrained_contains(zigzag_case):
    w, dur, hs = zigzag_case
    free = min_snap(w, dur)
    assert sampled_violation(free, hs) > 0.05  # the test corridor really binds
    traj, rep = corridor_min_snap(w, dur, hs)
    assert rep.contained and rep.max_violation_m <= 1e-6
    assert sampled_violation(traj, hs) <= 1e-6
    assert cp_violation(traj, hs) <= 1e-6
    assert rep.solver_status.startswith("solved")
    assert rep.iterations > 0 and rep.solve_ms > 0
    assert snap_cost(traj) >= snap_cost(free) * (1 - 1e-9)


def test_joints_ends_and_continuity_through_snap(zigzag_case):
    w, dur, hs = zigzag_case
    traj, rep = corridor_min_snap(w, dur, hs)
    np.testing.assert_allclose(traj.evaluate(traj.segment_times_s), w, atol=1e-7)
    for d in (1, 2, 3):
        np.testing.assert_allclose(seg_derivative(traj, 0, 0.0, d), 0.0, atol=1e-7)
        np.testing.assert_allclose(seg_derivative(traj, len(dur) - 1, dur[-1], d), 0.0, atol=1e-7)
    for i in range(len(dur) - 1):
        for d in range(5):
            left = seg_derivative(traj, i, dur[i], d)
            right = seg_derivative(traj, i + 1, 0.0, d)
            np.testing.assert_allclose(left, right, atol=1e-6, err_msg=f"joint {i} derivative {d}")
    assert rep.max_continuity_error < 1e-6


def test_wide_corridor_gives_the_unconstrained_optimum():
    rng = np.random.default_rng(3)
    w = np.cumsum(rng.normal(scale=3.0, size=(9, 3)), axis=0)
    dur = rng.uniform(1.0, 2.0, 8)
    hs = [box(w[i], w[i + 1], 1e3, 1e3) for i in range(8)]
    traj, rep = corridor_min_snap(w, dur, hs)
    free = min_snap(w, dur)
    t = np.linspace(0, free.duration_s, 300)
    np.testing.assert_allclose(traj.evaluate(t), free.evaluate(t), atol=1e-5)
    assert snap_cost(traj) == pytest.approx(snap_cost(free), rel=1e-5)


def _dense_power_basis_problem(w, dur, hs, order):
    """Independent dense formulation in power-basis coefficients (N*8*3 variables): cost matrix, equality and
    inequality rows. Control points via P_j = sum_{k<=j} C(j,k)/C(7,k) c_k T^k (written out here, not imported)."""
    n_seg = len(dur)
    nv = 8 * n_seg * 3

    def idx(i, k, a):
        return (i * 8 + k) * 3 + a

    q = np.zeros((nv, nv))
    for i, t in enumerate(dur):
        for k in range(4, 8):
            for l in range(4, 8):
                v = factorial(k) / factorial(k - 4) * factorial(l) / factorial(l - 4) * t ** (k + l - 7) / (k + l - 7)
                for a in range(3):
                    q[idx(i, k, a), idx(i, l, a)] = v
    eq_rows, eq_rhs = [], []

    def drow(i, tau, d, a, sign=1.0):
        r = np.zeros(nv)
        for k in range(d, 8):
            r[idx(i, k, a)] = sign * factorial(k) / factorial(k - d) * tau ** (k - d)
        return r

    for a in range(3):
        for i, t in enumerate(dur):
            eq_rows += [drow(i, 0.0, 0, a), drow(i, t, 0, a)]
            eq_rhs += [w[i, a], w[i + 1, a]]
        for d in (1, 2, 3):
            eq_rows += [drow(0, 0.0, d, a), drow(n_seg - 1, dur[-1], d, a)]
            eq_rhs += [0.0, 0.0]
        for i in range(n_seg - 1):
            for d in range(1, order + 1):
                eq_rows.append(drow(i, dur[i], d, a) + drow(i + 1, 0.0, d, a, -1.0))
                eq_rhs.append(0.0)
    in_rows, in_rhs = [], []
    for i, (ah, bh) in enumerate(hs):
        for j in range(8):
            for h in range(ah.shape[0]):
                r = np.zeros(nv)
                for k in range(j + 1):
                    for a in range(3):
                        r[idx(i, k, a)] += ah[h, a] * comb(j, k) / comb(7, k) * dur[i] ** k
                in_rows.append(r)
                in_rhs.append(bh[h])
    return q, np.array(eq_rows), np.array(eq_rhs), np.array(in_rows), np.array(in_rhs)


@pytest.mark.parametrize("order", [3, 4])
def test_solution_satisfies_kkt_of_independent_formulation(order):
    """Optimality certificate: feasibility plus multipliers (free for equalities, >= 0 for active inequalities)
    with 2 Q x + A_eq^T lam + A_act^T mu = 0, found by bounded least squares."""
    w = np.array([[0, 0, 5], [4, 0, 5], [4, 3, 6], [8, 3, 6]], dtype=float)
    dur = np.array([2.0, 2.0, 2.0])
    hs = [box(w[i], w[i + 1], 0.2, 0.2) for i in range(3)]
    traj, rep = corridor_min_snap(w, dur, hs, continuity_order=order)
    assert rep.contained
    q, a_eq, b_eq, a_in, b_in = _dense_power_basis_problem(w, dur, hs, order)
    x = traj.coeffs.reshape(-1)
    np.testing.assert_allclose(a_eq @ x, b_eq, atol=1e-6)
    slack = b_in - a_in @ x
    assert slack.min() >= -1e-6
    active = slack < 1e-6
    assert active.any()  # the corridor binds, so this is not just the unconstrained optimum
    grad = 2 * q @ x
    m = np.hstack([a_eq.T, a_in[active].T])
    lo = np.concatenate([np.full(a_eq.shape[0], -np.inf), np.zeros(int(active.sum()))])
    sol = lsq_linear(m, -grad, bounds=(lo, np.full(m.shape[1], np.inf)), method="bvls", tol=1e-14)
    assert np.linalg.norm(m @ sol.x + grad) <= 1e-5 * np.linalg.norm(grad)
    # and the corridor made it dearer than the unconstrained optimum
    assert snap_cost(traj) > snap_cost(min_snap(w, dur))


def test_tilted_3d_polytope_whole_curve_contained():
    w = np.array([[0, 0, 0], [3, 3, 3], [6, 0, 6], [9, 3, 3]], dtype=float)
    dur = np.array([2.0, 2.0, 2.0])
    hs = [box(w[i], w[i + 1], 0.25, 0.25) for i in range(3)]
    assert sampled_violation(min_snap(w, dur), hs) > 0
    traj, rep = corridor_min_snap(w, dur, hs)
    assert rep.contained
    assert sampled_violation(traj, hs, per_segment=2000) <= 1e-6


def test_infeasible_corridor_raises():
    # a 90 degree corner with boxes ending exactly at the corner: with C4 the snap at the joint would have to be
    # parallel to both legs, which no curve inside the boxes can do
    w = np.array([[0, 0, 0], [5, 0, 0], [5, 5, 0]], dtype=float)
    hs = [box(w[i], w[i + 1], 0.01, 0.0) for i in range(2)]
    with pytest.raises(CorridorInfeasibleError, match="infeasible"):
        corridor_min_snap(w, np.array([3.0, 3.0]), hs, continuity_order=4)


def test_bad_inputs(zigzag_case):
    w, dur, hs = zigzag_case
    with pytest.raises(ValueError, match="one \\(A, b\\) entry per segment"):
        corridor_min_snap(w, dur, hs[:-1])
    with pytest.raises(ValueError, match=r"halfspaces\[2\]"):
        corridor_min_snap(w, dur, hs[:2] + [(np.zeros((4, 2)), np.zeros(4))] + hs[3:])
    with pytest.raises(ValueError, match="waypoint 1 lies"):
        shifted = [box(w[i], w[i + 1], 0.3, 0.3) for i in range(len(dur))]
        a0, b0 = shifted[0]
        shifted[0] = (a0, b0 - np.array([1.0, 0, 0, 0, 0, 0]))  # cut the far end off segment 0's box
        corridor_min_snap(w, dur, shifted)
    with pytest.raises(ValueError, match="continuity_order"):
        corridor_min_snap(w, dur, hs, continuity_order=0)
    with pytest.raises(ValueError, match="durations_s"):
        corridor_min_snap(w, -dur, hs)


def test_fifty_segments_is_fast():
    w = zigzag(50)
    dur = np.full(50, 2.5)
    hs = [box(w[i], w[i + 1], 0.3, 0.3) for i in range(50)]
    traj, rep = corridor_min_snap(w, dur, hs)
    assert rep.contained
    assert rep.solve_ms < 1000.0  # target is <= 100 ms on the dev machine; loose here for slow CI
