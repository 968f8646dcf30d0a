"""min_snap (banded MINCO closed form) against a dense KKT reference QP, plus its constraints and time allocation."""

import time
from math import factorial

import numpy as np
import pytest

import mission
from mission.planning.minsnap import allocate_durations, min_snap, scale_to_limits, snap_cost
from mission.planning.trajectory import PiecewisePolynomial


def random_problem(n_seg, seed=0, t_lo=0.5, t_hi=2.0):
    rng = np.random.default_rng(seed)
    w = np.cumsum(rng.normal(scale=3.0, size=(n_seg + 1, 3)), axis=0)
    return w, rng.uniform(t_lo, t_hi, n_seg)


def deriv_row(tau, d):
    """Row r with r @ c = d-th derivative at tau of sum_k c_k tau^k (k = 0..7)."""
    r = np.zeros(8)
    for k in range(d, 8):
        r[k] = factorial(k) / factorial(k - d) * tau ** (k - d)
    return r


def reference_qp(w, durations):
    """The textbook problem of eqs. 11-14, dense: min sum c_i^T Q_i c_i s.t. waypoints, rest ends, C3 joints.

    Solved through its KKT system with numpy. Returns (coeffs (N, 8, 3), equality matrix A)."""
    n_seg = len(durations)
    n = 8 * n_seg
    q = np.zeros((n, n))
    for i, t in enumerate(durations):
        for k in range(4, 8):
            for l in range(4, 8):
                q[8 * i + k, 8 * i + l] = (
                    (factorial(k) / factorial(k - 4))
                    * (factorial(l) / factorial(l - 4))
                    * t ** (k + l - 7)
                    / (k + l - 7)
                )
    rows, rhs = [], []

    def add(entries, value):
        r = np.zeros(n)
        for col0, vec in entries:
            r[col0 : col0 + 8] += vec
        rows.append(r)
        rhs.append(value)

    for i, t in enumerate(durations):
        add([(8 * i, deriv_row(0.0, 0))], w[i])
        add([(8 * i, deriv_row(t, 0))], w[i + 1])
    for d in (1, 2, 3):
        add([(0, deriv_row(0.0, d))], np.zeros(3))
        add([(n - 8, deriv_row(durations[-1], d))], np.zeros(3))
        for i in range(n_seg - 1):
            add([(8 * i, deriv_row(durations[i], d)), (8 * i + 8, -deriv_row(0.0, d))], np.zeros(3))
    a = np.array(rows)
    b = np.array(rhs)
    m = a.shape[0]
    kkt = np.block([[2 * q, a.T], [a, np.zeros((m, m))]])
    sol = np.linalg.solve(kkt, np.vstack([np.zeros((n, 3)), b]))
    return sol[:n].reshape(n_seg, 8, 3), a


def seg_derivative(traj, i, tau, d):
    return deriv_row(tau, d) @ traj.coeffs[i]


@pytest.mark.parametrize("n_seg,seed", [(1, 0), (2, 1), (3, 2), (7, 3), (15, 4)])
def test_matches_dense_reference_qp(n_seg, seed):
    w, dur = random_problem(n_seg, seed)
    traj = min_snap(w, dur)
    ref, _ = reference_qp(w, dur)
    scale = np.abs(ref).max()
    np.testing.assert_allclose(traj.coeffs, ref, atol=1e-6 * max(scale, 1.0))
    t = np.linspace(0, traj.duration_s, 200)
    ref_traj = PiecewisePolynomial(ref, dur)
    np.testing.assert_allclose(traj.evaluate(t), ref_traj.evaluate(t), atol=1e-6)
    assert snap_cost(traj) == pytest.approx(snap_cost(ref_traj), rel=1e-8)


def test_matches_reference_with_uneven_durations():
    w, dur = random_problem(8, seed=5, t_lo=0.2, t_hi=6.0)
    traj = min_snap(w, dur)
    ref, _ = reference_qp(w, dur)
    t = np.linspace(0, traj.duration_s, 300)
    np.testing.assert_allclose(traj.evaluate(t), PiecewisePolynomial(ref, dur).evaluate(t), atol=1e-6)


def test_perturbed_feasible_solutions_cost_more():
    w, dur = random_problem(6, seed=6)
    traj = min_snap(w, dur)
    _, a = reference_qp(w, dur)
    # null space of the equality constraints: every feasible trajectory is ours + null-space combination
    _, s, vt = np.linalg.svd(a)
    null = vt[np.sum(s > 1e-9 * s[0]) :]
    assert null.shape[0] > 0
    j0 = snap_cost(traj)
    rng = np.random.default_rng(0)
    for _ in range(20):
        delta = (rng.normal(size=(null.shape[0], 3)).T @ null).T * 1e-2  # (8N, 3)
        pert = PiecewisePolynomial(traj.coeffs + delta.reshape(traj.coeffs.shape), dur)
        np.testing.assert_allclose(pert.evaluate(pert.segment_times_s), w, atol=1e-9)  # still feasible
        assert snap_cost(pert) > j0


def test_passes_waypoints_at_cumulative_times():
    w, dur = random_problem(40, seed=7)
    traj = min_snap(w, dur)
    t = np.concatenate(([0.0], np.cumsum(dur)))
    np.testing.assert_allclose(traj.evaluate(t), w, atol=1e-9)
    np.testing.assert_allclose(traj.waypoints_m, w, atol=1e-9)


def test_rest_at_both_ends():
    w, dur = random_problem(12, seed=8)
    traj = min_snap(w, dur)
    for d in (1, 2, 3):
        np.testing.assert_allclose(seg_derivative(traj, 0, 0.0, d), 0.0, atol=1e-9)
        np.testing.assert_allclose(seg_derivative(traj, traj.num_segments - 1, dur[-1], d), 0.0, atol=1e-9)


def test_c6_continuity_at_joints():
    w, dur = random_problem(20, seed=9)
    traj = min_snap(w, dur)
    for i in range(traj.num_segments - 1):
        for d in range(7):
            left = seg_derivative(traj, i, dur[i], d)
            right = seg_derivative(traj, i + 1, 0.0, d)
            scale = max(1.0, np.abs(left).max())
            np.testing.assert_allclose(left, right, atol=1e-7 * scale, err_msg=f"joint {i}, derivative {d}")


def test_snap_cost_matches_quadrature():
    w, dur = random_problem(5, seed=10)
    traj = min_snap(w, dur)
    total = 0.0
    x, wq = np.polynomial.legendre.leggauss(8)  # exact for the degree-6 integrand
    for i in range(traj.num_segments):
        t = traj.segment_times_s[i] + (x + 1) / 2 * dur[i]
        s = traj.evaluate(t, 4)
        total += dur[i] / 2 * np.sum(wq[:, None] * s**2)
    assert snap_cost(traj) == pytest.approx(total, rel=1e-9)


def test_large_problem_is_linear_time_and_accurate():
    w, dur = random_problem(10_000, seed=11)
    t0 = time.perf_counter()
    traj = min_snap(w, dur)
    elapsed = time.perf_counter() - t0
    assert elapsed < 2.0, f"10,000 segments took {elapsed:.2f} s"
    np.testing.assert_allclose(traj.evaluate(traj.segment_times_s), w, atol=1e-6)
    tj = traj.segment_times_s[1:-1]
    for d in range(5):
        jump = traj.evaluate(tj - 1e-9, d) - traj.evaluate(tj + 1e-9, d)
        assert np.abs(jump).max() < 1e-4 * max(1.0, np.abs(traj.evaluate(tj, d)).max())


def test_top_level_import():
    assert mission.min_snap is min_snap


def test_scale_to_limits_and_allocation_respect_limits():
    w, _ = random_problem(30, seed=12)
    v_max, a_max = 4.0, 2.5
    dur = allocate_durations(w, v_max, a_max)
    assert dur.shape == (30,) and np.all(dur > 0)
    traj = min_snap(w, dur)
    u = np.linspace(0, 1, 2000)
    t = (traj.segment_times_s[:-1, None] + u[None, :] * dur[:, None]).ravel()
    v = np.linalg.norm(traj.evaluate(t, 1), axis=1).max()
    a = np.linalg.norm(traj.evaluate(t, 2), axis=1).max()
    assert v <= v_max and a <= a_max
    assert max(v / v_max, a / a_max) > 0.97  # the binding limit is used, not a needlessly slow plan
    # time scaling is exact for min snap: scaled curve == re-solve on scaled durations
    slow = scale_to_limits(traj, v_max / 2, a_max / 4)
    resolved = min_snap(w, slow.durations_s)
    ts = np.linspace(0, slow.duration_s, 500)
    np.testing.assert_allclose(slow.evaluate(ts), resolved.evaluate(ts), atol=1e-7)


def test_allocate_handles_repeated_waypoint():
    w = np.array([[0, 0, 0], [5, 0, 0], [5, 0, 0], [5, 5, 0]], dtype=float)
    dur = allocate_durations(w, 3.0, 2.0)
    assert np.all(dur > 0) and np.all(np.isfinite(dur))


@pytest.mark.parametrize(
    "w,dur,match",
    [
        (np.zeros((3, 2)), np.ones(2), "waypoints_m must have shape"),
        (np.zeros((1, 3)), np.ones(0), "at least 2 waypoints"),
        (np.array([[0, 0, 0], [1, np.nan, 0]]), np.ones(1), "NaN"),
        (np.zeros((3, 3)), np.ones(3), "durations_s must have shape"),
        (np.zeros((3, 3)), np.array([1.0, 0.0]), "> 0"),
        (np.zeros((3, 3)), np.array([1.0, -2.0]), "> 0"),
        (np.zeros((3, 3)), np.array([1.0, np.nan]), "NaN"),
        (np.zeros((3, 3)), np.array([1.0, np.inf]), "finite"),
    ],
)
def test_bad_inputs_raise_clear_errors(w, dur, match):
    with pytest.raises(ValueError, match=match):
        min_snap(w, dur)


def test_bad_limits():
    with pytest.raises(ValueError, match="v_max_m_s"):
        allocate_durations(np.zeros((2, 3)) + [[0, 0, 0], [1, 0, 0]], 0.0, 1.0)
    with pytest.raises(ValueError, match="a_max_m_s2"):
        allocate_durations(np.array([[0, 0, 0], [1, 0, 0]], float), 1.0, np.nan)
