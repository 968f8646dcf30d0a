"""The flights as the recording and the report read them (mission.flight.report.flightlog.FlightLog, read defensively: the
format is the flight stage's): logs from paths or results, tracks in site ENU, the inspection's time window, AUTO
re-timed onto the plan's trajectory time, and the SITL's true thrusts (a TruthLog, an .npz or a recording)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mavshared.frames import ned_to_enu
from mission.flight.report.mission_report import mission_inspection_window
from mission.flight.stream.setpoints import home_enu_of
from mission.outputs.recording.layout import TIMELINE
from mission.planning.pipeline import Plan


def as_flight_logs(flight_logs: Any) -> list[tuple[str, Any]]:
    """None | FlightLog | path | list | dict -> [(name, FlightLog)]."""
    if flight_logs is None:
        return []
    if isinstance(flight_logs, dict):
        items = list(flight_logs.items())
    elif isinstance(flight_logs, (list, tuple)):
        items = [(None, f) for f in flight_logs]
    else:
        items = [(None, flight_logs)]
    out = []
    for k, (name, log) in enumerate(items):
        if isinstance(log, (str, Path)):
            from mission.flight.report.flightlog import FlightLog

            log = FlightLog.load(log)
        if hasattr(log, "log") and not hasattr(log, "records"):  # a FlightResult
            log = log.log
        if not getattr(log, "records", None) and getattr(log, "path", None) is not None:
            from mission.flight.report.flightlog import FlightLog  # written to its file only (not kept in memory)

            log = FlightLog.load(log.path)
        meta = getattr(log, "meta", {}) or {}
        out.append((name or f"{meta.get('what', 'flight')}_{k + 1}", log))
    return out


def home_of(plan: Plan, meta: dict[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """(home ENU about the site, home in the vehicle's local NED) from a flight log's meta records."""
    home_local = np.asarray(meta.get("home_local_ned_m", np.zeros(3)), dtype=float)
    if "home_enu_m" in meta:
        return np.asarray(meta["home_enu_m"], dtype=float), home_local
    home = meta.get("home") or meta.get("mission_home")
    if not isinstance(home, dict) or "lat_deg" not in home:
        return None
    local = np.asarray(home.get("local_ned_m", home_local), dtype=float)
    return home_enu_of({"alt_m": plan.config.site.ground_altitude_amsl_m, **home}, plan), local


def flight_track_enu(plan: Plan, log: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(t_s, pos_enu_m) of a flight log's LOCAL_POSITION_NED track in site ENU, or None without a home."""
    t, p_ned, _ = log.positions_ned()
    homes = home_of(plan, log.meta)
    if homes is None or len(t) == 0:
        return None
    home_enu, home_local = homes
    return np.asarray(t, dtype=float), home_enu + ned_to_enu(p_ned - home_local)


def inspection_start_s(log: Any) -> float | None:
    """Autopilot time at which the offboard inspection trajectory (tau = 0) started, if the log has it."""
    for r in log.of("event"):
        if r.get("text") == "inspection scheduled" and r.get("t_inspection_s") is not None:
            return float(r["t_inspection_s"])
    return None


def inspection_window(plan: Plan, log: Any, t_s: np.ndarray, pos_enu_m: np.ndarray) -> np.ndarray:
    """Mask of a mission flight's samples of the inspection proper (``mission_report.mission_inspection_window``,
    by MISSION_CURRENT). Without MISSION_CURRENT records: between the first and last pass within 1 m of the
    trajectory's start/end point; all samples if neither is known."""
    window = mission_inspection_window(log, t_s)
    if window is not None:
        return window
    near = np.flatnonzero(np.linalg.norm(pos_enu_m - plan.start_enu_m, axis=1) <= 1.0)
    if len(near) < 2:
        return np.ones(len(t_s), dtype=bool)
    mask = np.zeros(len(t_s), dtype=bool)
    mask[near[0] : near[-1] + 1] = True
    return mask


def thrusts_from_recording(path: str | Path) -> dict[str, np.ndarray]:
    """{"t_s": (N,), "motor_thrust_n": (N, 4)} read back from a recording's plots/thrust/m1..m4 (what the SITL's
    TruthLog gave when it was made): the demo keeps its truth log in the recording only."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    series: dict[int, tuple[list[float], list[float]]] = {}  # motor -> (times s, thrusts N) as they came
    for chunk in RrdReader(Path(path)).stream():
        m = re.fullmatch(r"/?plots/thrust/m(\d+)", str(chunk.entity_path))
        if not m or TIMELINE not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        if "Scalars:scalars" not in batch.schema.names:
            continue
        t = batch.column(TIMELINE).cast(pa.int64()).to_numpy() / 1e9
        v = [x[0] for x in batch.column("Scalars:scalars").to_pylist()]
        ts, vs = series.setdefault(int(m.group(1)), ([], []))
        ts.extend(t.tolist())
        vs.extend(v)
    if not series:
        raise MissionError(f"{path}: no motor thrusts (plots/thrust) in this recording")
    keys = sorted(series)
    t = np.asarray(series[keys[0]][0], dtype=float)
    order = np.argsort(t, kind="stable")
    cols = []
    for k in keys:  # each motor's thrusts in time order; on the first motor's times where it has other samples
        times_s = np.asarray(series[k][0], dtype=float)
        by_time = np.argsort(times_s, kind="stable")
        thrusts_n = np.asarray(series[k][1], dtype=float)[by_time]
        cols.append(np.interp(t[order], times_s[by_time], thrusts_n) if len(times_s) != len(t) else thrusts_n)
    return {"t_s": t[order], "motor_thrust_n": np.column_stack(cols)}


def truth_arrays(truth_log: Any) -> dict[str, np.ndarray] | None:
    if truth_log is None:
        return None
    if isinstance(truth_log, (str, Path)) and str(truth_log).endswith(".rrd"):
        return thrusts_from_recording(truth_log)
    if isinstance(truth_log, (str, Path)):  # an .npz of TruthLog.as_arrays()
        try:
            with np.load(truth_log) as z:
                return {k: z[k] for k in z.files}
        except OSError as exc:
            raise MissionError(f"truth log {truth_log}: cannot read ({exc})") from None
    if isinstance(truth_log, dict):
        return truth_log
    if hasattr(truth_log, "as_arrays"):
        arrays: dict[str, np.ndarray] = truth_log.as_arrays()  # a sitl TruthLog
        return arrays
    raise MissionError(f"truth_log: expected a sitl TruthLog or its as_arrays() dict, got {type(truth_log).__name__}")


def auto_time_map(
    plan: Plan, t_s: np.ndarray, pos_enu_m: np.ndarray, window: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Knots (flight time s, trajectory time s) mapping an AUTO flight onto the plan's trajectory time: the
    autopilot flies the waypoints on its own timing, so the plan's timed reference is re-timed to it. Each
    viewpoint's hover centre (``viewpoint_times_s + hold_s/2``) is put where the flight, in order, was nearest that
    viewpoint (the middle of the samples within 10 cm of that nearest distance); the window's ends map to 0 and
    the trajectory's duration. Interpolate linearly between knots (``np.interp``)."""
    t_s, pos = np.asarray(t_s, dtype=float), np.asarray(pos_enu_m, dtype=float)
    idx = np.flatnonzero(window) if window is not None else np.arange(len(t_s))
    if len(idx) < 2:
        return np.array([0.0, 1.0]), np.array([0.0, plan.after.duration_s])
    hold = plan.hold_s
    knots_t, knots_tau = [t_s[idx[0]]], [0.0]
    lo = 0
    for vp, tv in zip(plan.viewpoints, plan.viewpoint_times_s):
        d = np.linalg.norm(pos[idx[lo:]] - vp.position_enu_m, axis=1)
        if not len(d):
            break
        near = np.flatnonzero(d <= d.min() + 0.1)
        first = near[0]
        run = near[: np.searchsorted(np.diff(near) > 1, True) + 1] if len(near) > 1 else near
        k = lo + int(run[(len(run) - 1) // 2]) if run[0] == first else lo + int(first)
        tk = t_s[idx[k]]
        if tk > knots_t[-1]:
            knots_t.append(tk)
            knots_tau.append(float(tv) + hold / 2)
        lo = k
    if t_s[idx[-1]] > knots_t[-1]:
        knots_t.append(t_s[idx[-1]])
        knots_tau.append(plan.after.duration_s)
    return np.array(knots_t), np.array(knots_tau)


def trajectory_time(plan: Plan, log: Any, t_s: np.ndarray, pos_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """(tau_s, mask, how) for a flight's samples: trajectory time and the samples of the inspection proper.
    Offboard: tau = t - the inspection start (the setpoints' own clock); AUTO: ``auto_time_map``'s re-timing over
    ``inspection_window``."""
    t0 = inspection_start_s(log)
    sp = log.setpoints("inspection") if hasattr(log, "setpoints") else {"t_s": np.zeros(0)}
    if t0 is None and len(sp["t_s"]):
        t0 = float(sp["t_s"][0] - sp["tau_s"][0])
    if t0 is not None:
        tau = t_s - t0
        return tau, (tau >= 0) & (tau <= plan.after.duration_s), "offboard"
    window = inspection_window(plan, log, t_s, pos_enu_m)
    kt, ktau = auto_time_map(plan, t_s, pos_enu_m, window)
    return np.interp(t_s, kt, ktau), window, "auto"
