"""EGM96 geoid heights (mission/geoid.py) against NGA's published EGM96 test values.

The six points and undulations are NGA's EGM96 check set (INTPT.DAT in, OUTINTPT.DAT out, from the spherical
harmonic model to degree 360), which GeographicLib's GeoidEval documentation also quotes; the 15' grid interpolated
bilinearly by PROJ comes within a few centimetres of them.
"""

from __future__ import annotations

import numpy as np
import pytest

from mavshared.errors import MissionError
from mission.geoid import amsl_to_ellipsoidal_m, ellipsoidal_to_amsl_m, undulation_m

#: latitude deg, longitude deg (0-360 as NGA writes them), N m
NGA_EGM96 = np.array(
    [
        [38.6281550, 269.7791550, -31.628],
        [-14.6212170, 305.0211140, -2.969],
        [46.8743190, 102.4487290, -43.575],
        [-23.6174460, 133.8747120, 15.871],
        [38.6254730, 359.9995000, 50.066],
        [-0.4667440, 0.0023000, 17.329],
    ]
)
#: bilinear interpolation of the 15' grid, at these points (measured: 0.056 m at worst)
TOL_M = 0.08


def test_undulation_matches_nga_published_values():
    n = undulation_m(NGA_EGM96[:, 0], NGA_EGM96[:, 1])
    err = np.abs(n - NGA_EGM96[:, 2])
    print(f"EGM96 15' grid vs NGA: max {err.max():.3f} m, per point {np.round(err, 3)}")
    assert err.max() < TOL_M
    # one point at a time and with the longitude given in (-180, 180] are the same
    assert undulation_m(NGA_EGM96[0, 0], NGA_EGM96[0, 1] - 360.0) == pytest.approx(n[0], abs=1e-9)


def test_amsl_and_ellipsoidal_heights_round_trip():
    lat, lon = 31.2304, 121.4737  # the portal crane's site (configs/portal_crane.yaml)
    h = amsl_to_ellipsoidal_m(lat, lon, np.array([10.0, 52.35]))
    assert h - [10.0, 52.35] == pytest.approx(np.full(2, float(undulation_m(lat, lon))))
    assert ellipsoidal_to_amsl_m(lat, lon, h) == pytest.approx([10.0, 52.35], abs=1e-9)


def test_no_grid_is_one_line(monkeypatch, tmp_path):
    monkeypatch.setenv("MISSION_EGM96_GRID", str(tmp_path / "egm96_15.gtx"))
    with pytest.raises(MissionError, match=r"^MISSION_EGM96_GRID: .*egm96_15.gtx: no such file$"):
        undulation_m(0.0, 0.0)
    with pytest.raises(MissionError, match="latitude outside"):
        monkeypatch.delenv("MISSION_EGM96_GRID")
        undulation_m(91.0, 0.0)
