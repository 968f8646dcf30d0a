"""A crane scan (PLY, LAS/LAZ, XYZ text) as a solid: the steel lies within ``allowance_m`` of the points, so the
clearance of a point is its distance to the nearest scan point minus that allowance (scipy's cKDTree).

The allowance (``PointCloudSolid.allowance_m``) is the scan's largest gap (``point_spacing_m``: no point of the
surface is farther than that from a scan point) plus three standard deviations of its noise. The distance to a
point set less a constant is 1-Lipschitz, as the planner's certified checks need; a scan has no inside, so it is
unsigned, and the inflated shell of points blocks the voxel map as a surface does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from mavshared.errors import ConfigError
from mission.config import PointCloudSolid
from mission.planning.surfaces.kdtree import query_workers
from mission.planning.surfaces.mesh_io import apply_matrix, check_extent, file_version_ns, placement_matrix


@dataclass(frozen=True, eq=False)
class ScanPart:
    """The scan's points in ENU metres and the allowance around each."""

    name: str
    points_enu_m: NDArray[np.float64]
    allowance_m: float
    _tree: cKDTree = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_tree", cKDTree(self.points_enu_m))

    @property
    def lower_enu_m(self) -> NDArray[np.float64]:
        lo: NDArray[np.float64] = self.points_enu_m.min(axis=0) - self.allowance_m
        return lo

    @property
    def upper_enu_m(self) -> NDArray[np.float64]:
        hi: NDArray[np.float64] = self.points_enu_m.max(axis=0) + self.allowance_m
        return hi

    def distance_bounds_m(self, points_enu_m: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The distance itself as both bounds: it costs no more."""
        d = self.distance_m(points_enu_m)
        return d, d

    def distance_m(self, points_enu_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance (M,) from each point to the nearest scan point, less the allowance."""
        p = np.asarray(points_enu_m, dtype=float).reshape(-1, 3)
        d, _ = self._tree.query(p, workers=query_workers(len(p)))
        return np.asarray(d, dtype=np.float64) - self.allowance_m


def _read_points(path: Path) -> NDArray[np.float64]:
    suffix = path.suffix.lower()
    try:
        if suffix in (".las", ".laz"):
            import laspy

            return np.asarray(laspy.read(path).xyz, dtype=float)
        if suffix == ".ply":
            import trimesh

            cloud = trimesh.load(path, process=False)
            return np.asarray(getattr(cloud, "vertices", np.zeros((0, 3))), dtype=np.float64)
        delimiter = "," if suffix == ".csv" else None
        data = np.loadtxt(path, delimiter=delimiter, ndmin=2, comments=("#", "//"))
    except Exception as exc:  # noqa: BLE001 (each reader raises its own kinds; one line here)
        raise ConfigError(f"{path}: cannot read the scan ({type(exc).__name__}: {exc})") from None
    if data.shape[1] < 3:
        raise ConfigError(f"{path}: a scan line needs x y z, found {data.shape[1]} column(s)")
    return np.asarray(data[:, :3], dtype=float)


@lru_cache(maxsize=8)
def load_scan(solid: PointCloudSolid, mtime_ns: int) -> NDArray[np.float64]:
    """The scan's points in the crane frame (``mtime_ns`` keys the cache to the file's version)."""
    path = Path(solid.file)
    points = apply_matrix(placement_matrix(solid.scale, solid.transform), _read_points(path))
    if len(points) == 0:
        raise ConfigError(f"{path}: the scan holds no points")
    check_extent(path.name, points)
    return points


def scan_points(solid: PointCloudSolid) -> NDArray[np.float64]:
    """The scan's points in the crane frame, read once per file version."""
    return load_scan(solid, file_version_ns(Path(solid.file), "scan"))
