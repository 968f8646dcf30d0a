"""EGM96 geoid heights: AMSL (orthometric, EGM96) <-> WGS84 ellipsoidal heights, h = H + N.

DJI WPML's ``executeHeightMode`` WGS84 wants ellipsoidal heights and its ``heightMode`` EGM96 the AMSL ones; the
crane's config gives the site's ground in AMSL. N comes from PROJ (pyproj) interpolating the NGA EGM96 15' grid
``egm96_15.gtx`` (PROJ's ``vgridshift``), read from a local file: Debian's ``proj-data`` installs it as
/usr/share/proj/egm96_15.gtx, pyproj's wheel ships no grids and nothing is downloaded. Against NGA's published EGM96
test values (its INTPT.DAT / OUTINTPT.DAT) it is within 6 cm (tests/test_geoid.py).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np

from mavshared.errors import MissionError

GRID_NAME = "egm96_15.gtx"
#: where the grid is looked for, first match wins: $MISSION_EGM96_GRID (a file), $PROJ_DATA / $PROJ_LIB (folders),
#: Debian's proj-data folder
DEFAULT_DIRS = ("/usr/share/proj", "/usr/local/share/proj")


def grid_path() -> Path:
    """The EGM96 grid file; a ``MissionError`` saying how to get it when there is none."""
    explicit = os.environ.get("MISSION_EGM96_GRID")
    if explicit:
        if not Path(explicit).is_file():
            raise MissionError(f"MISSION_EGM96_GRID: {explicit}: no such file")
        return Path(explicit)
    dirs = [d for var in ("PROJ_DATA", "PROJ_LIB") for d in os.environ.get(var, "").split(os.pathsep) if d]
    for d in [*dirs, *DEFAULT_DIRS]:
        if (Path(d) / GRID_NAME).is_file():
            return Path(d) / GRID_NAME
    raise MissionError(
        f"EGM96 geoid: {GRID_NAME} not found in {', '.join([*dirs, *DEFAULT_DIRS])} "
        "(apt-get install proj-data, or set MISSION_EGM96_GRID to the file)"
    )


@functools.lru_cache(maxsize=4)
def _transformer(path: str):
    from pyproj import Transformer

    # vgridshift: z_out = z_in + multiplier * grid; with multiplier 1 and z_in = 0 the output is N itself
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        f"+step +proj=vgridshift +grids={path} +multiplier=1 "
        "+step +proj=unitconvert +xy_in=rad +xy_out=deg"
    )


def undulation_m(lat_deg, lon_deg) -> np.ndarray:
    """Geoid height N (m) of EGM96 above the WGS84 ellipsoid at each (lat, lon), degrees; longitudes in any turn."""
    lat = np.asarray(lat_deg, dtype=float)
    lon = (np.asarray(lon_deg, dtype=float) + 180.0) % 360.0 - 180.0
    if not (np.all(np.isfinite(lat)) and np.all(np.abs(lat) <= 90.0) and np.all(np.isfinite(lon))):
        raise MissionError("EGM96 geoid: latitude outside [-90, 90] or not a number")
    lat, lon = np.broadcast_arrays(lat, lon)
    _, _, n = _transformer(str(grid_path())).transform(lon.ravel(), lat.ravel(), np.zeros(lat.size))
    n = np.asarray(n, dtype=float).reshape(lat.shape)
    if not np.all(np.isfinite(n)):
        raise MissionError("EGM96 geoid: the grid gave no value (unreadable grid file?)")
    return n


def amsl_to_ellipsoidal_m(lat_deg, lon_deg, amsl_m) -> np.ndarray:
    """WGS84 ellipsoidal height h = H + N of an AMSL (EGM96) height H."""
    return np.asarray(amsl_m, dtype=float) + undulation_m(lat_deg, lon_deg)


def ellipsoidal_to_amsl_m(lat_deg, lon_deg, ellipsoidal_m) -> np.ndarray:
    """AMSL (EGM96) height H = h - N of a WGS84 ellipsoidal height h."""
    return np.asarray(ellipsoidal_m, dtype=float) - undulation_m(lat_deg, lon_deg)
