"""The same plan flown on the built-in SITL and on a real autopilot, and how far apart their figures are.

The built-in SITL is the default that crews and CI fly first, so its tracking figures must predict the real
autopilot's: ``compare`` gives the built-in / real ratio of each tracking figure (max and RMS position error, max
yaw error), each flight from the same plan, the same home (the plan's take-off point), a fresh vehicle with default
parameters and the same client (``mission fly PLAN --connect URL --json``, the vehicle in a process of its own).

Plans: the crane's own, ``short_crane_config`` (a few of its viewpoints: the CI test's plan), or
``figure_eight_plan`` (a lemniscate about the take-off point at a given peak speed, constant heading) for the
controller's response without the crane's hovers.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from mission.flight.session.sitl_process import REPO, project_env
from mission.planning.minsnap import min_snap, peak_kinematics, stretch
from mission.planning.pipeline import Plan
from mission.planning.trajectory import PiecewisePolynomial

TRACKING_KEYS = ("max_error_m", "rms_error_m", "max_yaw_error_rad")
#: the issue's targets: built-in / real within these
RATIO_BOUNDS = {"max_error_m": (0.67, 1.5), "rms_error_m": (0.67, 1.5), "max_yaw_error_rad": (0.5, 2.0)}
#: the short plan's viewpoints, in flight order: the CI fidelity test's (tests/test_real_tracking.py)
SHORT_PLAN_POINTS = ("L9", "R9")


def short_crane_config(path: Path, names: tuple[str, ...] = SHORT_PLAN_POINTS) -> Path:
    """Write to ``path`` the default crane's config (configs/portal_crane.yaml) with only ``names`` as vulnerable
    points, visited in that order; returns ``path``."""
    import yaml

    data = yaml.safe_load((REPO / "configs" / "portal_crane.yaml").read_text())
    data["vulnerable_points"] = [p for p in data["vulnerable_points"] if p["name"] in names]
    data["route"]["order"] = list(names)
    data["route"]["optimise_order"] = False  # visited in that order, not reordered by the tour
    path.write_text(yaml.safe_dump(data))
    return path


def figure_eight_plan(
    base: Plan, peak_speed_m_s: float, *, amplitude_m: float = 6.0, loops: int = 2, climb_m: float = 0.0
) -> Plan:
    """``base`` with its trajectory replaced by ``loops`` laps of a lemniscate of Gerono (east = A sin u,
    north = A/2 sin 2u, ENU) centred ``climb_m`` above the take-off point, at rest at both ends, its peak speed
    ``peak_speed_m_s``; then the hover of one viewpoint at the centre and a 1 s rest (a plan is legs between
    hovers), so the camera keeps the first viewpoint's heading throughout."""
    if not (peak_speed_m_s > 0 and math.isfinite(peak_speed_m_s)):
        raise ValueError(f"peak_speed_m_s: {peak_speed_m_s} must be a finite number > 0")
    centre = np.asarray(base.start_enu_m, dtype=float) + np.array([0.0, 0.0, climb_m])
    per_loop = 16
    u = np.linspace(0.0, 2.0 * math.pi * loops, per_loop * loops + 1)
    waypoints = centre + np.column_stack([amplitude_m * np.sin(u), 0.5 * amplitude_m * np.sin(2 * u), np.zeros_like(u)])
    if climb_m:
        waypoints = np.vstack([base.start_enu_m, waypoints, base.start_enu_m])
    traj = min_snap(waypoints, np.ones(len(waypoints) - 1))
    traj = stretch(traj, peak_kinematics(traj)["speed_m_s"] / peak_speed_m_s)
    hold = base.config.planning.hold_s
    end = waypoints[-1]
    rest = np.zeros((2,) + traj.coeffs.shape[1:])
    rest[:, 0, :] = end
    whole = PiecewisePolynomial(np.concatenate([traj.coeffs, rest]), np.concatenate([traj.durations_s, [hold, 1.0]]))
    vp = base.viewpoints[0]
    end_vp = dataclasses.replace(
        vp, position_enu_m=end.copy(), target_enu_m=end + (vp.target_enu_m - vp.position_enu_m)
    )
    return dataclasses.replace(base, after=whole, viewpoints=[end_vp], viewpoint_times_s=np.array([traj.duration_s]))


def _report(r: subprocess.CompletedProcess) -> dict:
    try:
        out = json.loads(r.stdout) if r.stdout.strip() else {}
    except json.JSONDecodeError:
        out = {}
    err = r.stderr.strip().splitlines()
    return {"exit": r.returncode, "report": out, "error": err[-1] if err and r.returncode else None}


def fly_builtin(
    plan_dir: Path,
    flavour: str,
    speed: float,
    *,
    fidelity: str = "autopilot",
    log: Path | None = None,
    timeout_s: float = 1800.0,
    seed: int = 0,
    fly_args: tuple[str, ...] = (),
    truth_log: Path | None = None,
) -> dict:
    """``sitl serve`` (home at the plan's take-off point) and ``mission fly --connect``, each in its own process.
    ``seed``: the vehicle's random processes (PX4's estimate error, gusts); ``fly_args``: more for ``mission fly``;
    ``truth_log``: the true state flown written there (.npz) when the SITL stops.
    Both run at the real vehicles' priority (``harness.real_sitl.nice_prefix``, ``$CRANE_REAL_NICE``; none unless set), so a
    comparison with ``fly_real`` on a busy machine gives both sides the same CPU: under two CPU burners the built-in
    ArduCopter's yaw error, flown at the default priority, read 2.4x the real one's (0.039 against 0.016 rad)."""
    from harness.real_sitl import nice_prefix
    from mission.flight.session.sitl_process import SITL_CAMERA_PARAMS, SitlProcess
    from mission.flight.stream.setpoints import takeoff_ground_lla
    from mission.planning.plan_io import load_plan

    prefix = tuple(nice_prefix())
    # the vehicle's camera set up as a crew would (SITL_CAMERA_PARAMS: ArduCopter CAM1_TYPE)
    with SitlProcess(
        flavour,
        speed,
        takeoff_ground_lla(load_plan(plan_dir)),
        fidelity=fidelity,
        seed=seed,
        params=SITL_CAMERA_PARAMS.get(flavour),
        argv_prefix=prefix,
        truth_log=truth_log,
    ) as sitl:
        argv = [
            *prefix,
            sys.executable,
            "-m",
            "mission",
            "fly",
            str(plan_dir),
            "--connect",
            sitl.url,
            "--speedup",
            f"{speed:g}",
            "--json",
            *fly_args,
        ] + (["--log", str(log)] if log else [])
        return _report(
            subprocess.run(argv, capture_output=True, text=True, cwd=REPO, env=project_env(), timeout=timeout_s)
        )


def fly_real(plan_dir: Path, flavour: str, speed: float, *, log: Path | None = None, timeout_s: float = 1800.0) -> dict:
    """A freshly booted real autopilot (harness/real_sitl.py, its own network namespace), home at the plan's take-off
    point, default parameters, flown with ``mission fly --connect``."""
    from harness.real_sitl import RealAutopilot
    from mission.flight.stream.setpoints import takeoff_ground_lla
    from mission.planning.plan_io import load_plan

    home = takeoff_ground_lla(load_plan(plan_dir))
    with RealAutopilot(flavour, speed=speed, home=home) as ap:
        # default parameters: no camera (CAM1_TYPE 0, no MAVLink camera), so no image is asked for or judged
        argv = [sys.executable, "-m", "mission", "fly", str(plan_dir), "--connect", ap.url, "--json", "--no-camera"] + (
            ["--log", str(log)] if log else []
        )
        return _report(ap.ns.run(argv, capture_output=True, text=True, cwd=REPO, env=project_env(), timeout=timeout_s))


def tracking_of(flight: dict) -> dict | None:
    t = flight.get("report", {}).get("tracking")
    return {k: t[k] for k in TRACKING_KEYS} if t else None


def median_tracking(flights: list[dict]) -> dict | None:
    """Each tracking figure's median over several flights (of one plan, different seeds): one flight of a vehicle
    whose estimate wanders (PX4 SIH's max error varied 2x between real flights) is one draw of a random process."""
    figures = [t for t in (tracking_of(f) for f in flights) if t]
    if not figures:
        return None
    return {k: float(np.median([t[k] for t in figures])) for k in TRACKING_KEYS}


def compare(builtin: dict | None, real: dict | None) -> dict:
    """Built-in / real ratio of each tracking figure and whether it is within the issue's bounds."""
    if not builtin or not real:
        return {"ratio": None, "within": False}
    ratio = {k: (builtin[k] / real[k] if real[k] > 0 else math.inf) for k in TRACKING_KEYS}
    within = {k: RATIO_BOUNDS[k][0] <= ratio[k] <= RATIO_BOUNDS[k][1] for k in TRACKING_KEYS}
    return {"ratio": {k: round(v, 3) for k, v in ratio.items()}, "within": within, "all_within": all(within.values())}


# ---------------------------------------------------------------------------------------------- geofence
#: the fence parameters each autopilot reports (PARAM_REQUEST_READ)
FENCE_PARAMS = {
    "px4": ("GF_ACTION", "GF_PREDICT", "GF_SOURCE", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST", "GF_ALTMODE"),
    "ardupilot": (
        "FENCE_ENABLE",
        "FENCE_TYPE",
        "FENCE_ACTION",
        "FENCE_MARGIN",
        "FENCE_RADIUS",
        "FENCE_ALT_MAX",
        "FENCE_AUTOENABLE",
        "FENCE_OPTIONS",
    ),
}


@contextlib.contextmanager
def _vehicle(flavour: str, target: str, speed: float, home, params: dict[str, float]):
    """(url, context to open the link in) of a fresh ``target`` vehicle: real (harness/real_sitl.py) or built-in."""
    if target == "real":
        from harness.real_sitl import RealAutopilot, wait_heartbeat

        with RealAutopilot(flavour, speed=speed, home=home, params=params) as ap:
            if flavour == "px4":
                wait_heartbeat(ap)
            yield ap.url, ap.ns.entered
    else:
        from mission.flight.session.sitl_process import SitlProcess

        with SitlProcess(flavour, speed, home, params=params) as sitl:
            yield sitl.url, contextlib.nullcontext


def fly_across_fence(
    flavour: str,
    target: str,
    work: Path,
    *,
    speed: float = 5.0,
    params: dict[str, float] | None = None,
    past_m: float = 25.0,
    speed_m_s: float = 3.0,
    watch_s: float = 15.0,
) -> dict:
    """A fresh ``target`` ("real" or "builtin") vehicle, the short plan's mission, fence and rally uploaded and
    verified, flown by a raw setpoint stream (no fence guard) from 10 m above home due east at ``speed_m_s`` to
    ``past_m`` beyond the fence, and followed for ``watch_s`` (vehicle time) after it left OFFBOARD/GUIDED: the
    fence parameters it reports, each mode change and STATUSTEXT with the vehicle's signed distance inside the fence
    then (``margin_m``, negative outside), the deepest excursion and where it ended (bench/fence_breach.py). Raw:
    none of our client-side feedback; our client at the real vehicles' priority (``harness.real_sitl.client_priority``: under
    two CPU burners the real ArduCopter, starved of setpoints, stopped 2.5 m inside the fence)."""
    from harness.real_sitl import client_priority
    from mission.config import load_config
    from mission.flight.items.build import build_mission
    from mission.flight.items.fence import guard_from_items
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.session.connect import connect
    from mission.flight.session.flight_options import FlightOptions
    from mission.flight.session.link import mavlink
    from mission.flight.session.session import start_session
    from mission.flight.stream.setpoint_sources import ChainSource, HoldSource, quintic_transfer
    from mission.flight.stream.setpoints import home_enu_of, takeoff_ground_lla
    from mission.flight.transfer.upload_set import upload_mission_set
    from mission.planning.pipeline import plan_mission

    plan = plan_mission(load_config(short_crane_config(work / "short.yaml")))
    home_lla = takeoff_ground_lla(plan)
    params = dict(params or {})
    out: dict = {"autopilot": flavour, "target": target, "params_set": params}
    with _vehicle(flavour, target, speed, home_lla, params) as (url, entered), client_priority():
        with entered():
            link = connect(url, flavour=flavour, timeout_s=60.0)
        try:
            log = FlightLog.create(work / f"{flavour}-{target}.jsonl", keep=True)
            opts = FlightOptions(
                speedup_hint=speed,
                position_feedback_gain_per_s=0.0,
                position_offset_gain=0.0,
                yaw_feedback_gain_per_s=0.0,
            )
            s = start_session(link, log, opts, lambda t: None, "fence breach")
            out["params"] = s.read_params(FENCE_PARAMS[flavour])
            home = s.read_home()
            home_enu = home_enu_of(home, plan)
            ms = build_mission(plan, home_enu_m=home_enu, flavour=flavour)
            upload_mission_set(link, ms, flavour)
            s.link_heard_now()  # the upload owned the link
            home = s.read_home()
            guard = guard_from_items(ms.fence, home)
            home_local = np.asarray(home["local_ned_m"], dtype=float)
            start_ned = home_local + np.array([0.0, 0.0, -10.0])
            # due east from the start, out to past_m beyond the fence's edge on that line
            ray = start_ned + np.array([0.0, 1.0, 0.0]) * np.arange(0.0, 2000.0, 0.5)[:, None]
            edge = int(np.flatnonzero(guard.margins_m(ray) < 0)[0])
            target_ned = ray[edge] + np.array([0.0, past_m, 0.0])
            out["start_margin_m"] = round(float(guard.margins_m(start_ned)[0]), 2)
            yaw0 = float(s.state.yaw_ned_rad or 0.0)
            if flavour == "px4":
                p0 = s.state.pos_ned_m.copy()
                s.start_stream(HoldSource("ground", p0, yaw0))
                s.wait(lambda: s.stream_age_s() >= 1.2, 10.0, "the pre-stream")
                s.arm_in("OFFBOARD", 120.0)
            else:
                s.arm_in("GUIDED", 120.0)
                s.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 10.0)
                s.wait(
                    lambda: s.state.pos_ned_m is not None and s.state.pos_ned_m[2] < home_local[2] - 9.5,
                    60.0,
                    "the take-off",
                )
                p0 = s.state.pos_ned_m.copy()
            climb = quintic_transfer("climb", p0, yaw0, start_ned, yaw0, v_max_m_s=1.5, a_max_m_s2=1.0)
            settle = HoldSource("settle", start_ned, yaw0, 2.0)
            outward = quintic_transfer("out", start_ned, yaw0, target_ned, yaw0, v_max_m_s=speed_m_s, a_max_m_s2=1.5)
            chain = ChainSource([climb, settle, outward, HoldSource("beyond", target_ned, yaw0)])
            flying = "OFFBOARD" if flavour == "px4" else "GUIDED"
            t0 = s.switch_stream(chain) if s.streaming else s.start_stream(chain)
            t_out = t0 + chain.start_of("out")
            events, deepest = [], [math.inf]
            last = {"mode": s.state.mode, "texts": 0}
            texts: list[str] = []
            # every STATUSTEXT, in order (the session keeps the last one)
            s.add_listener(lambda msg: texts.append(msg.text) if msg.get_type() == "STATUSTEXT" else None)

            def note() -> None:
                p = s.state.pos_ned_m
                m = float(guard.margins_m(p)[0]) if p is not None else math.nan
                deepest[0] = min(deepest[0], m)
                t = round((s.now() or 0.0) - t_out, 2)
                if s.state.mode != last["mode"]:
                    events.append({"t_s": t, "mode": s.state.mode, "margin_m": round(m, 2)})
                    last["mode"] = s.state.mode
                while last["texts"] < len(texts):
                    events.append({"t_s": t, "text": texts[last["texts"]], "margin_m": round(m, 2)})
                    last["texts"] += 1

            def left_or_done() -> bool:
                note()
                now = s.now() or 0.0
                left_at = out.setdefault("left_at", None)
                if s.state.mode != flying and left_at is None and now > t_out:
                    out["left_at"] = now
                watched = out["left_at"] is not None and now > out["left_at"] + watch_s
                return watched or now > t_out + outward.duration_s + 20.0

            s.wait(left_or_done, outward.duration_s + 120.0, "the fence's failsafe", raise_on_stall=False)
            s.stop_stream("bench end")
            out["events"] = events
            out["deepest_margin_m"] = round(deepest[0], 2)
            out["final_mode"] = s.state.mode
            p = s.state.pos_ned_m
            out["final_margin_m"] = round(float(guard.margins_m(p)[0]), 2)
            out["target_margin_m"] = round(float(guard.margins_m(target_ned)[0]), 2)
            out["left_offboard"] = out.pop("left_at") is not None
        finally:
            link.close()
    return out
