"""The KMZ DJI Pilot 2 and FlightHub 2 import: a ZIP holding ``wpmz/template.kml`` and ``wpmz/waylines.wpml``
(DJI Cloud API, "DJI WPML > Overview": the route file is a ZIP with the ``.kmz`` suffix, its files named as the
spec names them, the route's name the file's name), written with the standard library's zipfile.

The archive is built in memory, then written to a temporary file beside ``out`` and renamed into place, so a
failure leaves nothing half-written.
"""

from __future__ import annotations

import io
import os
import tempfile
import time
import zipfile
from pathlib import Path

from mavshared.errors import MissionError
from mission.outputs.dji_wpml.documents import template_kml, waylines_wpml
from mission.outputs.dji_wpml.products import drone_and_payload
from mission.outputs.dji_wpml.wayline import Wayline, build_wayline
from mission.planning.pipeline import Plan

TEMPLATE_PATH = "wpmz/template.kml"
WAYLINES_PATH = "wpmz/waylines.wpml"


def kmz_bytes(wayline: Wayline, created_ms: int | None = None) -> bytes:
    """The KMZ archive of ``wayline`` (pure: no I/O)."""
    created = int(time.time() * 1000) if created_ms is None else int(created_ms)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr(TEMPLATE_PATH, template_kml(wayline, created))
        z.writestr(WAYLINES_PATH, waylines_wpml(wayline))
    return buf.getvalue()


def _replace_atomically(out: Path, data: bytes) -> Path:
    if out.is_dir():
        raise MissionError(f"{out}: is a directory, expected a file name for --out")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp", delete=False) as f:
            tmp = Path(f.name)
            f.write(data)
    except OSError as exc:
        raise MissionError(f"{out}: cannot write ({exc.strerror or exc})") from None
    try:
        tmp.chmod(0o644)
        os.replace(tmp, out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise MissionError(f"{out}: cannot write ({exc.strerror or exc})") from None
    return out


def write_kmz(
    plan: Plan,
    out: str | Path,
    drone: str,
    payload: str | None = None,
    height_mode: str = "relative",
    end: str = "land",
) -> tuple[Path, Wayline]:
    """Check ``plan`` against the drone and payload, build its wayline and write the KMZ to ``out``."""
    d, p = drone_and_payload(drone, payload)
    wayline = build_wayline(plan, d, p, height_mode, end)
    return _replace_atomically(Path(out), kmz_bytes(wayline)), wayline
