"""PiecewisePolynomial: evaluation (vs per-sample polyval and finite differences), bookkeeping, JSON round trip."""

import json

import numpy as np
import pytest

from mission.planning.trajectory import PiecewisePolynomial


def random_traj(n_seg=5, seed=0):
    rng = np.random.default_rng(seed)
    return PiecewisePolynomial(rng.normal(size=(n_seg, 8, 3)), rng.uniform(0.5, 2.0, n_seg))


def naive_eval(traj, t, d):
    """One sample at a time with np.polyval: the slow reference for the vectorised evaluate()."""
    bounds = traj.segment_times_s
    out = []
    for ti in np.clip(t, 0, bounds[-1]):
        i = min(max(np.searchsorted(bounds, ti, side="right") - 1, 0), traj.num_segments - 1)
        tau = ti - bounds[i]
        out.append(
            [
                np.polyval(np.polyder(traj.coeffs[i, ::-1, a], d) if d else traj.coeffs[i, ::-1, a], tau)
                for a in range(3)
            ]
        )
    return np.array(out)


@pytest.mark.parametrize("d", [0, 1, 2, 3, 4])
def test_evaluate_matches_per_sample_polyval(d):
    traj = random_traj()
    t = np.linspace(-0.5, traj.duration_s + 0.5, 301)
    np.testing.assert_allclose(traj.evaluate(t, d), naive_eval(traj, t, d), rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_derivatives_match_central_differences(d):
    traj = random_traj(seed=1)
    h = 1e-5
    # stay away from joints (derivatives of random segments jump there) and from the clamped ends
    inner = traj.segment_times_s[:-1, None] + traj.durations_s[:, None] * np.linspace(0.1, 0.9, 7)[None, :]
    t = inner.ravel()
    fd = (traj.evaluate(t + h, d - 1) - traj.evaluate(t - h, d - 1)) / (2 * h)
    exact = traj.evaluate(t, d)
    np.testing.assert_allclose(fd, exact, rtol=1e-5, atol=1e-5 * np.abs(exact).max())


def test_scalar_and_clamping():
    traj = random_traj()
    assert traj.evaluate(0.3).shape == (1, 3)
    np.testing.assert_allclose(traj.evaluate(-5.0), traj.evaluate(0.0))
    np.testing.assert_allclose(traj.evaluate(traj.duration_s + 5.0), traj.evaluate(traj.duration_s))
    assert traj.evaluate(np.array([0.1, 0.2]), 2).shape == (2, 3)


def test_bookkeeping():
    traj = random_traj(n_seg=4)
    assert traj.num_segments == 4
    assert traj.order == 7
    assert traj.segment_times_s.shape == (5,)
    assert traj.segment_times_s[0] == 0.0
    assert traj.duration_s == pytest.approx(traj.durations_s.sum())
    np.testing.assert_allclose(np.diff(traj.segment_times_s), traj.durations_s)
    w = traj.waypoints_m
    assert w.shape == (5, 3)
    np.testing.assert_allclose(w[:-1], traj.coeffs[:, 0, :])
    tau = traj.durations_s[-1] ** np.arange(8)
    np.testing.assert_allclose(w[-1], tau @ traj.coeffs[-1])


def test_segment():
    traj = random_traj(n_seg=3)
    seg = traj.segment(1)
    t0 = traj.segment_times_s[1]
    tau = np.linspace(0, traj.durations_s[1] * 0.999, 11)
    np.testing.assert_allclose(seg.evaluate(tau, 1), traj.evaluate(t0 + tau, 1), rtol=1e-10, atol=1e-10)
    with pytest.raises(IndexError):
        traj.segment(3)


def test_json_round_trip():
    traj = random_traj()
    back = PiecewisePolynomial.from_dict(json.loads(json.dumps(traj.to_dict())))
    np.testing.assert_array_equal(back.coeffs, traj.coeffs)
    np.testing.assert_array_equal(back.durations_s, traj.durations_s)


def test_bad_inputs():
    c = np.zeros((2, 8, 3))
    with pytest.raises(ValueError, match="coeffs"):
        PiecewisePolynomial(np.zeros((2, 8)), np.ones(2))
    with pytest.raises(ValueError, match="durations_s"):
        PiecewisePolynomial(c, np.ones(3))
    with pytest.raises(ValueError, match="durations_s"):
        PiecewisePolynomial(c, np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="durations_s"):
        PiecewisePolynomial(c, np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="derivative"):
        PiecewisePolynomial(c, np.ones(2)).evaluate(0.0, derivative=5)
    with pytest.raises(ValueError, match="NaN"):
        PiecewisePolynomial(c, np.ones(2)).evaluate(np.nan)
    with pytest.raises(ValueError, match="durations_s"):
        PiecewisePolynomial.from_dict({"coeffs": c.tolist()})
