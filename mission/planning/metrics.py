"""Plan metrics (definitions in docs/metrics.md): deviation from the pruned A* path, length, clearance, limits.

Sampling is uniform in time at ``dt`` chosen so that consecutive samples are at most ``spacing_m`` apart.
Clearance is continuous, not sampled: the distance field is 1-Lipschitz, so min(sample clearance) - h/2 is a
certified lower bound for the whole curve (h = the largest sample spacing); the lowest local minima are then
refined by golden-section search (Kiefer 1953), all brackets in one vectorised pass, to give the actual minimum.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavshared.geometry import point_to_polyline_distance
from mission.planning.scene import CraneScene
from mission.planning.trajectory import PiecewisePolynomial


@dataclass(frozen=True)
class TrajectoryMetrics:
    avg_deviation_m: float
    max_deviation_m: float
    length_m: float
    min_clearance_m: float
    min_clearance_lower_bound_m: float
    collision_free: bool
    margin_respected: bool
    peak_speed_m_s: float
    peak_acceleration_m_s2: float
    speed_limit_m_s: float
    acceleration_limit_m_s2: float
    duration_s: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def sample_times(traj: PiecewisePolynomial, spacing_m: float, max_speed_m_s: float) -> NDArray[np.float64]:
    dt = spacing_m / max(max_speed_m_s, 1e-6)
    n = max(2, int(np.ceil(traj.duration_s / dt)) + 1)
    return np.linspace(0.0, traj.duration_s, n)


_INV_PHI = (np.sqrt(5.0) - 1.0) / 2.0


def golden_section_min(
    f: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    xatol: float = 1e-9,
) -> NDArray[np.float64]:
    """Minimum of ``f`` over each bracket [lo_k, hi_k], all brackets at once (one call of ``f`` per step).

    Golden-section search (Kiefer 1953): the bracket shrinks by 1/phi per step to ``xatol``; the end points are
    evaluated too, so a minimum at a bracket's end is found. ``f`` maps (K,) times to (K,) values.
    """
    a, b = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if len(a) == 0:
        return np.zeros(0)
    best = np.minimum(f(a), f(b))
    c, e = b - _INV_PHI * (b - a), a + _INV_PHI * (b - a)
    fc, fe = f(c), f(e)
    steps = int(np.ceil(np.log(max(float((b - a).max()), xatol) / xatol) / -np.log(_INV_PHI)))
    for _ in range(steps):
        left = fc < fe  # the minimum is in [a, e]: e <- c and a new c; else in [c, b]: c <- e and a new e
        a, b = np.where(left, a, c), np.where(left, e, b)
        x = np.where(left, b - _INV_PHI * (b - a), a + _INV_PHI * (b - a))
        fx = f(x)
        c, e, fc, fe = np.where(left, x, e), np.where(left, c, x), np.where(left, fx, fe), np.where(left, fc, fx)
    out: NDArray[np.float64] = np.minimum(best, np.minimum(fc, fe))
    return out


def coarse_clearance(
    scene: CraneScene, positions_m: NDArray[np.float64], stride: int = 16
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The signed distance at every ``stride``-th sample and the last (their indices, (C,)), and from it a lower bound
    (M,) at every sample: the field is 1-Lipschitz, so a sample is at least as far from the crane as either coarse
    neighbour less its distance from that neighbour (exact at the coarse samples themselves)."""
    p = np.asarray(positions_m, dtype=float)
    n = len(p)
    coarse = np.unique(np.concatenate([np.arange(0, n, stride), [n - 1]]))
    d_coarse = scene.signed_distance(p[coarse])
    before = np.minimum(np.arange(n) // stride, len(coarse) - 1)
    after = np.minimum(before + 1, len(coarse) - 1)
    lower = np.maximum(
        d_coarse[before] - np.linalg.norm(p - p[coarse[before]], axis=1),
        d_coarse[after] - np.linalg.norm(p - p[coarse[after]], axis=1),
    )
    lower[coarse] = d_coarse
    return coarse, lower


def continuous_min_clearance(
    scene: CraneScene,
    traj: PiecewisePolynomial,
    t_s: NDArray[np.float64],
    positions_m: NDArray[np.float64],
    refine: int = 8,
) -> tuple[float, float]:
    """(refined minimum clearance, certified lower bound) of the trajectory against the crane.

    The sampled distance is evaluated exactly only where its lower bound (``coarse_clearance``) is at most a
    threshold, raised until ``refine`` local minima lie below it: then its minimum and its ``refine`` lowest local
    minima are those of every sample's exact distance (a sample above the threshold is no lower minimum, and does
    not change whether a sample below it is a local minimum)."""
    spacing = np.linalg.norm(np.diff(positions_m, axis=0), axis=1).max(initial=0.0)
    coarse, d = coarse_clearance(scene, positions_m)
    exact = np.zeros(len(d), dtype=bool)
    exact[coarse] = True
    below = float(np.sort(d[coarse])[min(refine, len(coarse) - 1)])
    while True:
        todo = ~exact & (d <= below)
        d[todo] = scene.signed_distance(positions_m[todo])
        exact |= todo
        known = exact & (d <= below)
        interior = np.flatnonzero(known[1:-1] & (d[1:-1] <= d[:-2]) & (d[1:-1] <= d[2:])) + 1
        if len(interior) >= refine or np.all(exact):
            break
        below += 2.0 * max(below - float(d.min()), float(spacing), 1e-3)
    if np.all(exact):
        interior = np.flatnonzero((d[1:-1] <= d[:-2]) & (d[1:-1] <= d[2:])) + 1
    lower = float(d.min() - spacing / 2)
    # refine around the lowest local minima of the sampled clearance
    cands = np.concatenate([interior, [0, len(d) - 1]])
    cands = cands[np.argsort(d[cands], kind="stable")][:refine]
    lo = t_s[np.maximum(cands - 1, 0)]
    hi = t_s[np.minimum(cands + 1, len(t_s) - 1)]
    keep = hi > lo
    refined = golden_section_min(lambda t: scene.signed_distance(traj.evaluate(t)), lo[keep], hi[keep])
    best = float(min(d.min(), refined.min(initial=np.inf)))
    return best, lower


def trajectory_metrics(
    traj: PiecewisePolynomial,
    astar_path_m: NDArray[np.float64],
    scene: CraneScene,
    margin_m: float,
    speed_limit_m_s: float,
    acceleration_limit_m_s2: float,
    spacing_m: float = 0.05,
) -> TrajectoryMetrics:
    """The paper's deviation measures (Table 3) plus length, clearance and dynamic limits.

    Deviation is the distance of each trajectory point from the pruned A* path, averaged over arc length
    (so hovering does not dilute it) and maximised over the samples.
    """
    t = sample_times(traj, spacing_m, max(speed_limit_m_s, 1.0) * 1.5)
    pos = traj.evaluate(t)
    speed = np.linalg.norm(traj.evaluate(t, 1), axis=1)
    acc = np.linalg.norm(traj.evaluate(t, 2), axis=1)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    dev = point_to_polyline_distance(pos, astar_path_m)
    dev_mid = 0.5 * (dev[1:] + dev[:-1])
    length = float(step.sum())
    avg_dev = float((dev_mid * step).sum() / length) if length > 0 else 0.0
    clearance, lower = continuous_min_clearance(scene, traj, t, pos)
    return TrajectoryMetrics(
        avg_deviation_m=avg_dev,
        max_deviation_m=float(dev.max()),
        length_m=length,
        min_clearance_m=clearance,
        min_clearance_lower_bound_m=lower,
        collision_free=bool(lower > 0.0),
        margin_respected=bool(clearance >= margin_m - 1e-6),
        peak_speed_m_s=float(speed.max()),
        peak_acceleration_m_s2=float(acc.max()),
        speed_limit_m_s=speed_limit_m_s,
        acceleration_limit_m_s2=acceleration_limit_m_s2,
        duration_s=traj.duration_s,
    )
