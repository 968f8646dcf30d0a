"""The planner's Lipschitz shortcuts decide exactly what evaluating every point decides: the voxel map (each solid's
distance on a coarse lattice, exact only near the inflation level set) against the distance at every cell centre,
and the trajectory's clearance (exact only below a threshold) against the distance at every sample. The references
here evaluate every point with ``CraneScene.signed_distance``; the definitions are those of voxel.py's docstring
(a cell is blocked when its centre is closer than the inflation) and docs/metrics.md (the certified bound is the
sampled minimum less half the largest spacing)."""

from pathlib import Path

import numpy as np
import pytest

from mission.config import load_config
from mission.planning.metrics import continuous_min_clearance, golden_section_min, sample_times
from mission.planning.pipeline import hover, plan_mission
from mission.planning.scene import CraneScene
from mission.planning.trajectory import PiecewisePolynomial
from mission.planning.voxel import build_voxel_map

ROOT = Path(__file__).resolve().parents[1]


def _crane(name):
    config = load_config(ROOT / "configs" / f"{name}.yaml")
    return config, CraneScene.from_config(config)


@pytest.fixture(scope="module", params=["portal_crane", "sts_crane"])
def crane(request):
    return _crane(request.param)


# the default crane at its own voxel and a coarse one (odd lattice remainders), the STS crane (long slender solids)
@pytest.mark.parametrize("name, voxel_m", [("portal_crane", 0.5), ("portal_crane", 1.3), ("sts_crane", 1.1)])
def test_voxel_map_is_every_cell_evaluated(name, voxel_m):
    config, scene = _crane(name)
    p = config.planning
    lo, hi = scene.bounds_enu_m()
    vmap = build_voxel_map(scene, voxel_m, p.safety_margin_m, p.min_altitude_m, np.array([lo, hi]), 3.0)
    idx = np.indices(vmap.shape).reshape(3, -1).T
    centres = vmap.center(idx)
    d = np.concatenate([scene.signed_distance(c) for c in np.array_split(centres, 64)])
    expected = (d >= p.safety_margin_m + voxel_m * np.sqrt(3) / 2) & (centres[:, 2] >= p.min_altitude_m)
    assert vmap.inflation_m == pytest.approx(p.safety_margin_m + voxel_m * np.sqrt(3) / 2)
    blocked = int((~expected).sum())
    assert 0 < blocked < len(expected)  # the map has both kinds of cell, so the comparison can fail either way
    assert np.array_equal(vmap.free.reshape(-1), expected)


def _every_sample(scene, traj, t_s, pos, refine=8):
    """The clearance with every sample evaluated: the sampled minimum, its lowest local minima refined by golden
    section over their neighbouring samples' interval, and the certified bound."""
    d = scene.signed_distance(pos)
    spacing = np.linalg.norm(np.diff(pos, axis=0), axis=1).max(initial=0.0)
    interior = np.flatnonzero((d[1:-1] <= d[:-2]) & (d[1:-1] <= d[2:])) + 1
    cands = np.concatenate([interior, [0, len(d) - 1]])
    cands = cands[np.argsort(d[cands], kind="stable")][:refine]
    lo, hi = t_s[np.maximum(cands - 1, 0)], t_s[np.minimum(cands + 1, len(t_s) - 1)]
    keep = hi > lo
    refined = golden_section_min(lambda t: scene.signed_distance(traj.evaluate(t)), lo[keep], hi[keep])
    return float(min(d.min(), refined.min(initial=np.inf))), float(d.min() - spacing / 2)


def _line(a, b, duration_s):
    """A straight constant-speed flight from a to b (a one-segment linear polynomial)."""
    coeffs = np.zeros((1, 8, 3))
    coeffs[0, 0], coeffs[0, 1] = a, (np.asarray(b) - np.asarray(a)) / duration_s
    return PiecewisePolynomial(coeffs, np.array([duration_s]))


def test_min_clearance_is_every_sample_evaluated(crane):
    config, scene = crane
    plan = plan_mission(config)
    lo, hi = scene.bounds_enu_m()
    centre = (lo + hi) / 2
    trajectories = {
        "before": plan.before,
        "after": plan.after,
        # one minimum only (a straight pass beside the structure): the threshold has to rise to every sample
        "pass": _line(centre + [-60.0, 0.0, 5.0], centre + [60.0, 0.0, 5.0], 40.0),
        "hover": hover(plan.start_enu_m, 3.0),  # no spacing at all
        "two samples": _line(plan.start_enu_m, plan.start_enu_m + 0.01, 0.001),
    }
    for name, traj in trajectories.items():
        t = sample_times(traj, 0.05, max(config.vehicle.max_speed_m_s, 1.0) * 1.5)
        pos = traj.evaluate(t)
        best, lower = continuous_min_clearance(scene, traj, t, pos)
        ref_best, ref_lower = _every_sample(scene, traj, t, pos)
        assert lower == ref_lower, name
        assert best == pytest.approx(ref_best, abs=1e-9), name
        assert lower <= best <= scene.signed_distance(pos).min(), name
