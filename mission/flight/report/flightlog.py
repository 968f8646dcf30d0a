"""The flight log: what the vehicle reported and what we sent, on the AUTOPILOT's clock, written as it flies.

One JSON object per line (JSONL), flushed as it goes, so a crash, a lost link or Ctrl-C keeps everything up to
the last message. Every record has ``k`` (kind) and ``t`` (autopilot time since boot, s, from the message's
``time_boot_ms``/``time_usec``, or the clock estimate for messages without one). Kinds:

- ``meta``: flavour, connection, plan summary, home (lat/lon/alt and local NED), home ENU about the site, ``camera``
  (how the images are taken: the pre-flight check, mission/flight/session/camera_check.py);
- ``pos``: LOCAL_POSITION_NED (``p`` NED m, ``v`` NED m/s); ``att``: ATTITUDE (``rpy`` rad, NED yaw);
- ``gpos``: GLOBAL_POSITION_INT (``lla`` deg, deg, m AMSL; ``rel`` m above home);
- ``cam``: CAMERA_IMAGE_CAPTURED (``lla``, ``rel``, ``idx`` image index, ``ok``; ``recovered`` 1 for one asked for
  again after its record was lost, timed when it was taken); ``camfb``: CAMERA_FEEDBACK (same fields, timed at
  receipt);
- ``odo``: ODOMETRY's position and velocity variances (``pv``, ``vv``: the covariances' diagonals, m^2, m^2/s^2);
  ``est``: ESTIMATOR_STATUS (``h``, ``v``: position accuracies, m); ``gps``: GPS_RAW_INT (``fix``, ``h``, ``v`` m,
  ``vel`` m/s: the receiver's accuracies, 0 not reported); ``ekf``: EKF_STATUS_REPORT (``vel``, ``ph``, ``pv``:
  normalised innovation test ratios, ``flags``): the estimate's uncertainty (mission/flight/report/uncertainty.py);
- ``cur``: MISSION_CURRENT seq; ``reached``: MISSION_ITEM_REACHED seq; ``mode``: a mode change from HEARTBEAT
  (``name``, ``armed``); ``text``: STATUSTEXT; ``ack``: COMMAND_ACK; ``event``: our own actions;
- ``clk``: the autopilot's time beside the wall time it came at (``w``, s), every 0.25 s of wall time;
- ``sp``: a setpoint sent (``tau`` trajectory time s, ``seg`` segment name, ``p``/``v``/``a`` NED, ``yaw`` NED rad,
  ``w`` wall send time s for the jitter figures).

Telemetry lines are flushed at least every 0.1 s, events at once. ``FlightLog.load(path)`` reads it back (a truncated last line, from a crash mid-write, is skipped).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from mavshared.errors import MissionError

#: telemetry and setpoints (tens per second) are flushed at least every FLUSH_PERIOD_S of wall time; everything
#: else (modes, events, captures, texts) at once. A flush per line costs ~0.1 ms, which the stream cannot spare.
FLUSH_PERIOD_S = 0.1
_BULK_KINDS = frozenset({"pos", "att", "gpos", "sp", "clk", "odo", "est", "gps", "ekf"})
#: latitude/longitude in degrees keep 8 decimals (1 mm); everything else 5 (10 um, 10 urad)
_LATLON_KEYS = frozenset({"lla", "lat_deg", "lon_deg", "home"})

#: the meta ``camera`` of a flight flown with --no-camera: no image asked for, none judged
NO_CAMERA = "none (--no-camera)"


def _round(v: Any, nd: int = 5) -> Any:
    if isinstance(v, float):
        return round(v, nd)
    if isinstance(v, (list, tuple)):
        return [_round(x, nd) for x in v]
    if isinstance(v, np.ndarray):
        return [_round(float(x), nd) for x in v.ravel()]
    if isinstance(v, np.floating):
        return round(float(v), nd)
    if isinstance(v, np.integer):
        return int(v)
    return v


@dataclass
class FlightLog:
    """All records of one flight, in arrival order; optionally appended to ``path`` as they come."""

    path: Path | None = None
    records: list[dict] = field(default_factory=list)
    _fh: IO[str] | None = field(default=None, repr=False)
    _flushed_s: float = field(default=0.0, repr=False)

    # ------------------------------------------------------------------------------------------ writing
    keep: bool = True  # keep the records in memory too (always without a path)

    @classmethod
    def create(cls, path: str | Path | None, keep: bool = False) -> FlightLog:
        """A new log; with ``path`` every record is appended to that file (parent directories created) and flushed,
        and by default NOT kept in memory (``FlightLog.load`` reads it back): a list of tens of thousands of dicts
        makes every full garbage collection a pause of tens of milliseconds, which the stream cannot afford."""
        log = cls(Path(path) if path is not None else None, keep=keep or path is None)
        if log.path is not None:
            try:
                log.path.parent.mkdir(parents=True, exist_ok=True)
                log._fh = open(log.path, "w", encoding="utf-8")
            except OSError as exc:
                raise MissionError(f"{log.path}: cannot write the flight log ({exc.strerror or exc})") from None
        return log

    def record(self, kind: str, t_s: float | None, **data: Any) -> dict:
        rec = {"k": kind, "t": None if t_s is None else round(float(t_s), 4)}
        rec.update({k: _round(v, 8 if k in _LATLON_KEYS else 5) for k, v in data.items()})
        if self.keep:
            self.records.append(rec)
        if self._fh is not None:
            self._fh.write(json.dumps(rec, separators=(",", ":")) + "\n")
            now = time.monotonic()
            if kind not in _BULK_KINDS or now - self._flushed_s >= FLUSH_PERIOD_S:
                self._fh.flush()
                self._flushed_s = now
        return rec

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> FlightLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------------ reading
    @classmethod
    def load(cls, path: str | Path) -> FlightLog:
        from mavshared.errors import MissionError

        p = Path(path)
        if not p.is_file():
            raise MissionError(f"flight log {p}: no such file")
        records = []
        with open(p, encoding="utf-8") as fh:
            for _n, line in enumerate(fh, 1):
                line = line.strip()
                if not line:
                    continue
                try:
                    records.append(json.loads(line))
                except json.JSONDecodeError:
                    break  # a line cut by a crash: keep what came before
        return cls(p, records)

    def of(self, kind: str) -> list[dict]:
        return [r for r in self.records if r["k"] == kind]

    @property
    def meta(self) -> dict:
        out: dict = {}
        for r in self.of("meta"):
            out.update({k: v for k, v in r.items() if k not in ("k", "t")})
        return out

    def positions_ned(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t_s (N,), pos_ned_m (N, 3), vel_ned_m_s (N, 3)) from LOCAL_POSITION_NED."""
        rs = self.of("pos")
        if not rs:
            return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
        return (
            np.array([r["t"] for r in rs]),
            np.array([r["p"] for r in rs], dtype=float),
            np.array([r["v"] for r in rs], dtype=float),
        )

    def yaw_ned(self) -> tuple[np.ndarray, np.ndarray]:
        """(t_s, yaw_ned_rad) from ATTITUDE."""
        rs = self.of("att")
        if not rs:
            return np.zeros(0), np.zeros(0)
        return np.array([r["t"] for r in rs]), np.array([r["rpy"][2] for r in rs], dtype=float)

    def setpoints(self, segment: str | None = None) -> dict[str, np.ndarray]:
        """Sent setpoints (optionally of one segment): t_s, tau_s, wall_s, pos/vel/acc NED, yaw NED."""
        rs = [r for r in self.of("sp") if segment is None or r.get("seg") == segment]
        if not rs:
            z = np.zeros(0)
            return {
                "t_s": z,
                "tau_s": z,
                "wall_s": z,
                "pos_ned_m": np.zeros((0, 3)),
                "vel_ned_m_s": np.zeros((0, 3)),
                "acc_ned_m_s2": np.zeros((0, 3)),
                "yaw_ned_rad": z,
            }
        return {
            "t_s": np.array([r["t"] for r in rs]),
            "tau_s": np.array([r["tau"] for r in rs]),
            "wall_s": np.array([r.get("w", np.nan) for r in rs], dtype=float),
            "pos_ned_m": np.array([r["p"] for r in rs], dtype=float),
            "vel_ned_m_s": np.array([r["v"] for r in rs], dtype=float),
            "acc_ned_m_s2": np.array([r["a"] for r in rs], dtype=float),
            "yaw_ned_rad": np.array([r["yaw"] for r in rs], dtype=float),
        }

    def captures(self) -> list[dict]:
        """The confirmed images (t, lla, rel, idx, ok; ``k`` says which kind): the camera's CAMERA_IMAGE_CAPTURED
        (``cam``) if any came, else the autopilot's CAMERA_FEEDBACK (``camfb``, ArduPilot's AP_Camera triggering a
        servo/relay camera). Not both: with a MAVLink camera ArduPilot reports each trigger once more by feedback.
        In time order: an image asked for again after the flight (``recovered``) is timed when it was taken."""
        return sorted(self.of("cam") or self.of("camfb"), key=lambda r: math.inf if r["t"] is None else r["t"])

    def events(self, kind: str = "event") -> list[tuple[float | None, str]]:
        return [(r["t"], r.get("text", "")) for r in self.of(kind)]

    def event_time(self, text: str) -> float | None:
        """Autopilot time of the first ``event`` record whose text is ``text``."""
        for r in self.of("event"):
            if r.get("text") == text:
                return r["t"]
        return None
