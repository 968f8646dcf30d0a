"""The same mission flown in AUTO on the built-in SITL and on a real autopilot, and how far apart their figures are.

A crew's flight: a fresh vehicle with home at the plan's take-off point and default parameters, the camera a crew
sets up (PX4: a MAVLink camera, ``sitl camera`` beside the real one, the built-in's own component; ArduCopter: its
servo camera driver), the crew's file exported and uploaded (``mission export``, ``mission upload FILE --connect
URL``: PX4 its `.plan`, ArduCopter its `.waypoints`, as tests/test_real_crew_files.py flies them) and flown in AUTO (``mission fly PLAN --connect URL --mode
auto --json --log``). Figures per flight (``auto_figures``): the report's inspection duration, its path deviation
from the mission's lines over the inspection (``line_deviation_m`` max, RMS), the airborne track's distance from the
lines ``build_mission`` checks (home, the climb, every corrected leg: tests/test_real_crew_files.py's
``off_checked_lines_m``), the closest approach to the crane, viewpoints and images, and how fast the vehicle's clock
ran as the client saw it (``worst_clock_rate``: a flight starved of CPU measures the machine, tests/steadyclock.py).
``compare_auto``: built-in / real of each, within the issue's targets (``AUTO_RATIO_BOUNDS``)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from harness.fidelity import _report
from harness.real_imaging import start_camera, stop_camera
from mission.flight.session.sitl_process import REPO, project_env

#: the issue's targets for built-in / real in AUTO
AUTO_RATIO_BOUNDS = {
    "inspection_duration_s": (0.9, 1.1),
    "line_deviation_max_m": (0.67, 1.5),
    "line_deviation_rms_m": (0.67, 1.5),
}
#: figures compared without a target (reported beside the ratios)
AUTO_COMPARED = (*AUTO_RATIO_BOUNDS, "off_checked_lines_max_m", "off_checked_lines_rms_m", "closest_to_crane_m")
#: the share of the speed-up a flight's clock must keep in every 1 s of the inspection (tests/steadyclock.py)
STEADY_CLOCK_SHARE = 0.9
#: what a crew sets for images on ArduCopter (docs/field_guide.md): its own servo camera driver
REAL_CAMERA_PARAMS: dict[str, dict[str, float]] = {"ardupilot": {"SERVO9_FUNCTION": 10}}


def _mission_argv(*argv: str) -> list[str]:
    return [sys.executable, "-m", "mission", *argv]


#: the crew file each firmware's crew loads (tests/test_real_crew_files.py FLIGHTS): QGroundControl's .plan for PX4,
#: Mission Planner's .waypoints for ArduCopter
CREW_FILE = {"px4": "plan", "ardupilot": "waypoints"}


def _upload_and_fly(run, url: str, flavour: str, plan_dir: Path, log: Path, timeout_s: float) -> dict:
    """``mission export`` the crew's file, ``mission upload FILE``, then ``mission fly --mode auto`` through ``run``
    (subprocess.run or a namespace's)."""
    kw = {"capture_output": True, "text": True, "cwd": REPO, "env": project_env(), "timeout": timeout_s}
    fmt = CREW_FILE[flavour]
    crew_file = log.with_suffix(f".{fmt}")
    ex = subprocess.run(
        _mission_argv("export", str(plan_dir), "--out", str(crew_file), "--format", fmt, "--autopilot", flavour), **kw
    )
    if ex.returncode != 0:
        return _report(ex) | {"stage": "export"}
    up = run(_mission_argv("upload", str(crew_file), "--connect", url, "--json"), **kw)
    if up.returncode != 0:
        return _report(up) | {"stage": "upload"}
    argv = _mission_argv("fly", str(plan_dir), "--connect", url, "--mode", "auto", "--json", "--log", str(log))
    return _report(run(argv, **kw)) | {"log": str(log)}


def fly_auto_builtin(plan_dir: Path, flavour: str, speed: float, log: Path, *, seed: int = 0,
                     timeout_s: float = 1800.0) -> dict:  # fmt: skip
    """``sitl serve`` (home at the plan's take-off point, the crew's camera) in its own process, then the mission
    uploaded and flown in AUTO."""
    from harness.real_sitl import nice_prefix
    from mission.flight.session.sitl_process import SITL_CAMERA_PARAMS, SitlProcess
    from mission.flight.stream.setpoints import takeoff_ground_lla
    from mission.planning.plan_io import load_plan

    home = takeoff_ground_lla(load_plan(plan_dir))
    prefix = tuple(nice_prefix())
    with SitlProcess(
        flavour, speed, home, seed=seed, params=SITL_CAMERA_PARAMS.get(flavour), argv_prefix=prefix
    ) as sitl:
        return _upload_and_fly(subprocess.run, sitl.url, flavour, plan_dir, log, timeout_s)


def fly_auto_real(plan_dir: Path, flavour: str, speed: float, log: Path, *, timeout_s: float = 1800.0) -> dict:
    """A freshly booted real autopilot (its own network namespace, home at the plan's take-off point, the crew's
    camera: ``sitl camera`` on its camera link, ArduCopter's servo driver), the mission uploaded and flown in AUTO."""
    from harness.real_sitl import RealAutopilot, wait_heartbeat
    from mission.flight.stream.setpoints import takeoff_ground_lla
    from mission.planning.plan_io import load_plan

    home = takeoff_ground_lla(load_plan(plan_dir))
    with RealAutopilot(flavour, speed=speed, home=home, params=REAL_CAMERA_PARAMS.get(flavour, {})) as ap:
        wait_heartbeat(ap)  # ArduCopter boots (and opens its camera port) once a client is on 5760
        cam = start_camera(ap)
        try:
            return _upload_and_fly(ap.ns.run, ap.url, flavour, plan_dir, log, timeout_s)
        finally:
            stop_camera(cam)


def worst_clock_rate(log_path: Path) -> float:
    """The slowest rate (autopilot s per wall s) of the vehicle's clock over any 1 s of wall time between the
    mission's start and its end, from the log's ``clk`` records (tests/steadyclock.py's rule, for a flight without
    setpoints)."""
    from mission.flight.report.flightlog import FlightLog

    log = FlightLog.load(log_path)
    t0, t1 = log.event_time("mission started"), log.event_time("mission flown")
    clk = [(r["t"], r["w"]) for r in log.of("clk") if r["t"] is not None]
    if not clk or t0 is None:
        return math.nan
    t, w = np.array(clk, dtype=float).T
    keep = (t >= t0) & (t <= (t1 if t1 is not None else math.inf))
    t, w = t[keep], w[keep]
    j = np.searchsorted(w, w + 1.0)
    i = np.flatnonzero(j < len(w))
    if not len(i):
        return math.nan
    j = j[i]
    return float(np.min((t[j] - t[i]) / (w[j] - w[i])))


def off_checked_lines(log_path: Path, plan) -> tuple[float, float]:
    """(max, RMS) of the airborne track's distance (m) from the straight lines ``build_mission`` checks (home, the
    climb, the start, every corrected leg), in the frame the mission's items are flown in."""
    from mavshared.geometry import point_to_polyline_distance
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.report.mission_report import mission_frame_positions
    from mission.flight.stream.setpoints import home_enu_of

    log = FlightLog.load(log_path)
    meta = log.meta
    home = home_enu_of(meta["mission_home"], plan)
    _, track = mission_frame_positions(log, plan, home, meta.get("altitude_anchor_amsl_m"))
    start = plan.start_enu_m
    lines = [home, np.array([home[0], home[1], start[2]]), start]
    lines += [p for leg in plan.corrected_legs for p in leg[1:]]
    airborne = track[track[:, 2] > home[2] + 0.5]
    if not len(airborne):
        return math.nan, math.nan
    d = point_to_polyline_distance(airborne, np.array(lines))
    return float(d.max()), float(np.sqrt(np.mean(d**2)))


def auto_figures(flight: dict, plan) -> dict | None:
    """The AUTO figures of one flight (``fly_auto_*``'s result), None if it did not fly to its end."""
    rep = flight.get("report") or {}
    log = flight.get("log")
    if flight.get("exit") not in (0, 3) or not rep or not log or not Path(log).is_file():
        return None
    dev = rep.get("line_deviation_m") or {}
    off_max, off_rms = off_checked_lines(Path(log), plan)
    vps = rep.get("viewpoints", [])
    return {
        "inspection_duration_s": rep.get("inspection_duration_s"),
        "mission_duration_s": rep.get("mission_duration_s"),
        "line_deviation_max_m": dev.get("max"),
        "line_deviation_rms_m": dev.get("rms"),
        "off_checked_lines_max_m": round(off_max, 3),
        "off_checked_lines_rms_m": round(off_rms, 3),
        "closest_to_crane_m": rep.get("closest_to_crane_m"),
        "viewpoints_reached": sum(bool(v.get("reached")) for v in vps),
        "viewpoints": len(vps),
        "images": rep.get("images_captured"),
        "violations": rep.get("violations"),
        "worst_clock_rate": round(worst_clock_rate(Path(log)), 3),
    }


def steady(figures: dict | None, speed: float) -> bool:
    """Whether a flight kept its speed-up (``STEADY_CLOCK_SHARE`` of it in every second of the mission)."""
    return figures is not None and figures["worst_clock_rate"] >= STEADY_CLOCK_SHARE * speed


def median_figures(flights: list[dict]) -> dict | None:
    """Each compared figure's median over several flights."""
    if not flights:
        return None
    return {
        k: float(np.median([f[k] for f in flights if f.get(k) is not None]))
        for k in AUTO_COMPARED
        if any(f.get(k) is not None for f in flights)
    }


def compare_auto(builtin: dict | None, real: dict | None) -> dict:
    """Built-in / real of each compared figure, and whether those with a target are within it."""
    if not builtin or not real:
        return {"ratio": None, "within": None, "all_within": False}
    ratio = {k: round(builtin[k] / real[k], 3) if real.get(k) else None for k in AUTO_COMPARED if k in builtin}
    within = {
        k: ratio.get(k) is not None and lo <= ratio[k] <= hi  # type: ignore[operator]
        for k, (lo, hi) in AUTO_RATIO_BOUNDS.items()
    }
    return {"ratio": ratio, "within": within, "all_within": all(within.values())}
