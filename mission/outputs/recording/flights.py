"""The flights in a recording: each flight's track, captures, tracking error, thrust and speed plots, and the simulator's
truth beside the estimate, on the autopilot's clock."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from mavshared.errors import MissionError
from mavshared.frames import geodetic_to_enu, ned_to_enu
from mavshared.geometry import point_to_polyline_distance
from mission.flight.report.flight_report import offboard_report, plan_as_flown
from mission.flight.report.tracking import ned_local_to_enu, setpoint_error_series
from mission.outputs.flight_series import (
    auto_time_map,
    flight_track_enu,
    home_of,
    trajectory_time,
)
from mission.outputs.recording.columns import extend_time, log_scalars, log_vehicle
from mission.outputs.recording.layout import (
    COLORS_RGB,
    MOTOR_COLORS,
)
from mission.outputs.units import length_unit
from mission.planning.pipeline import Plan

if TYPE_CHECKING:
    import rerun as rr


def _tracking_error_scale(seen: dict[str, Any], err_m: np.ndarray) -> float:
    """The factor from metres to the tracking-error plot's unit, chosen by the first flight plotted (mm for the ideal
    flavour's millimetres, m for an autopilot's decimetres: no "1000 mm" axis) and kept in ``seen`` for its title."""
    if "tracking_error_unit" not in seen:
        seen["tracking_error_unit"] = length_unit(float(np.max(err_m)) if err_m.size else 0.0)
    seen["tracking_error"] = True
    return float(seen["tracking_error_unit"][1])


def _flight_color(name: str, kind: str) -> tuple[int, int, int]:
    return COLORS_RGB["offboard" if kind == "offboard" else "auto"]


def log_flight(
    rec: rr.RecordingStream, plan: Plan, name: str, log: Any, samples: np.ndarray, seen: dict[str, Any]
) -> tuple[np.ndarray, np.ndarray] | None:
    """Flown track, moving vehicle, deviation, tracking error (offboard) or distance to the mission's lines (AUTO),
    working distance at capture and captures of one flight log."""
    import rerun as rr

    plan = plan_as_flown(plan, log)  # an offboard flight's re-timed legs (its log says which)
    track = flight_track_enu(plan, log)
    if track is None:
        rec.log(f"world/flights/{name}", rr.TextDocument("no position track or home in this flight log"), static=True)
        return None
    t, pos = track
    extend_time(seen, t[0], t[-1])
    tau, on, kind = trajectory_time(plan, log, t, pos)
    color = _flight_color(name, kind)
    label = {"offboard": "offboard", "mission": "AUTO mission"}.get(name, f"{name} ({kind})")
    rec.log(f"world/flights/{name}/track", rr.LineStrips3D([pos], colors=color, radii=0.035), static=True)
    log_vehicle(rec, plan, f"world/flights/{name}/vehicle", t, pos, tau, color)
    # the deviation over the inspection proper only: take-off, landing and the ground are not the plan's
    log_scalars(
        rec,
        f"plots/deviation/{name}",
        t[on],
        point_to_polyline_distance(pos[on], plan.astar_path_enu_m),
        label,
        color=color,
    )
    sp = log.setpoints("inspection") if hasattr(log, "setpoints") else {"t_s": np.zeros(0)}
    if (
        len(sp["t_s"]) >= 2
    ):  # offboard, as mission.flight.report.tracking defines it: flown - setpoint sent for that time
        homes = home_of(plan, log.meta)
        assert homes is not None  # flight_track_enu placed the track with it
        sp_enu = ned_local_to_enu(sp["pos_ned_m"], *homes)
        t_err, err = setpoint_error_series(t, pos, sp["t_s"], sp_enu)
        err_m = np.linalg.norm(err, axis=1)
        log_scalars(
            rec,
            f"plots/tracking_error/{name}",
            t_err,
            _tracking_error_scale(seen, err_m) * err_m,
            f"{label} |flown - setpoint|",
            color=color,
        )
    elif kind == "offboard":  # offboard without setpoint records: the planned trajectory at the same time
        err_m = np.linalg.norm(pos[on] - plan.after.evaluate(tau[on]), axis=1)
        log_scalars(
            rec,
            f"plots/tracking_error/{name}",
            t[on],
            _tracking_error_scale(seen, err_m) * err_m,
            f"{name} |flown - planned|",
            color=color,
        )
    else:  # AUTO: against its own reference, the planned trajectory re-timed to this flight (auto_time_map)
        ref = plan.after.evaluate(np.clip(tau[on], 0.0, plan.after.duration_s))
        log_vehicle(rec, plan, f"world/flights/{name}/reference", t[on], ref, tau[on], COLORS_RGB["planned"])
        hover = np.asarray(plan.viewpoint_times_s, dtype=float) + plan.hold_s / 2
        kt, ktau = auto_time_map(plan, t, pos, on)
        log_scalars(
            rec,
            f"plots/working_distance/planned_{name}",
            np.interp(hover, ktau, kt),
            [v.working_distance_m for v in plan.viewpoints],
            f"planned, re-timed to {label}",
            color=COLORS_RGB["planned"],
        )
        # the straight lines its items fly (the log's checked_lines_enu_m), else the planned trajectory
        checked = log.meta.get("checked_lines_enu_m") if hasattr(log, "meta") else None
        lines = np.asarray(checked, dtype=float) if checked else samples
        what = "the mission's lines" if checked else "the planned path"
        log_scalars(
            rec,
            f"plots/auto_path/{name}",
            t[on],
            point_to_polyline_distance(pos[on], lines),
            f"{label}: distance to {what}",
            color=color,
        )
        seen["auto_path"] = True
    caps = [c for c in (log.captures() if hasattr(log, "captures") else []) if c.get("lla") and c.get("t") is not None]
    by_name = {v.name: k for k, v in enumerate(plan.viewpoints)}
    if caps:  # CAMERA_IMAGE_CAPTURED: the image's viewpoint is the nearest one
        # the camera is on the vehicle: its track at the capture time, in the same frame as the rest of the flight
        # (CAMERA_IMAGE_CAPTURED's lat/lon/alt only for a capture outside the track)
        t_cap = np.array([c["t"] for c in caps], dtype=float)
        s = plan.config.site
        cap_enu = geodetic_to_enu(
            np.array([c["lla"] for c in caps], dtype=float), s.latitude_deg, s.longitude_deg, s.ground_altitude_amsl_m
        )
        inside = (t_cap >= t[0]) & (t_cap <= t[-1])
        cap_enu[inside] = np.column_stack([np.interp(t_cap[inside], t, pos[:, i]) for i in range(3)])
        vps = np.array([v.position_enu_m for v in plan.viewpoints])
        index = np.argmin(np.linalg.norm(cap_enu[:, None] - vps[None], axis=2), axis=1)
        source = "image"
    else:  # no camera answered (offboard without a camera): where the vehicle was when we asked for the image
        reqs = [
            r
            for r in log.of("event")
            if r.get("text") == "capture request"
            and r.get("viewpoint") in by_name
            and r.get("t") is not None
            and t[0] <= r["t"] <= t[-1]
        ]
        t_cap = np.array([r["t"] for r in reqs], dtype=float)
        cap_enu = np.column_stack([np.interp(t_cap, t, pos[:, i]) for i in range(3)]) if reqs else np.zeros((0, 3))
        index = np.array([by_name[r["viewpoint"]] for r in reqs], dtype=int)
        source = "request"
    if len(t_cap):
        targets = np.array([v.target_enu_m for v in plan.viewpoints])
        d = np.linalg.norm(cap_enu - targets[index], axis=1)
        rec.log(
            f"world/flights/{name}/captures",
            rr.Points3D(
                cap_enu,
                labels=[f"{label} {plan.viewpoints[k].name} {dk:.3f} m" for k, dk in zip(index, d)],
                show_labels=False,
                colors=color,
                radii=0.3,
            ),
            static=True,
        )
        log_scalars(
            rec,
            f"plots/working_distance/{name}_at_capture",
            t_cap,
            d,
            f"{label} at {'image' if source == 'image' else 'capture request'}",
            points=True,
            color=color,
            marker="diamond" if kind == "offboard" else "square",
        )
        seen.setdefault("working_distance", []).extend(d.tolist())
    if kind == "offboard":
        _log_exposures(rec, plan, name, log, label, color, seen)
    return t, pos


def _log_exposures(
    rec: rr.RecordingStream, plan: Plan, name: str, log: Any, label: str, color: Any, seen: dict[str, Any]
) -> None:
    """Each image of an offboard flight as a capture on the move (mission/flight/report/exposures.py): its geotag's
    distance from its viewpoint and the blur its speed and heading rate imply, at the image's time."""
    try:
        shots = offboard_report(log, plan).exposures
    except (MissionError, KeyError, ValueError):  # a log the report cannot read has no exposures to show
        return
    if not shots:
        return
    t_shot = np.array([e.t_s for e in shots])
    log_scalars(
        rec,
        f"plots/exposure/{name}_off_viewpoint_m",
        t_shot,
        np.array([e.position_error_m for e in shots]),
        f"{label}: off its viewpoint (m)",
        points=True,
        color=color,
        marker="diamond",
    )
    blur = [(e.t_s, e.blur_px) for e in shots if e.blur_px is not None]
    if blur:
        tb, vb = np.array(blur).T
        log_scalars(
            rec,
            f"plots/exposure/{name}_blur_px",
            tb,
            vb,
            f"{label}: blur (px)",
            points=True,
            color=color,
            marker="cross",
        )
    seen["exposure"] = True


def log_truth(
    rec: rr.RecordingStream,
    plan: Plan,
    truth: dict[str, np.ndarray],
    homes: tuple[np.ndarray, np.ndarray] | None,
    seen: dict[str, Any],
) -> None:
    import rerun as rr

    t = np.asarray(truth["t_s"], dtype=float)
    thrust = np.asarray(truth["motor_thrust_n"], dtype=float)
    for k in range(thrust.shape[1]):
        log_scalars(
            rec, f"plots/thrust/m{k + 1}", t, thrust[:, k], f"motor {k + 1}", color=MOTOR_COLORS[k % len(MOTOR_COLORS)]
        )
    seen["thrust"] = True
    if len(t):
        extend_time(seen, t[0], t[-1])
    if homes is not None and "pos_ned_m" in truth:
        home_enu, home_local = homes
        pos = home_enu + ned_to_enu(np.asarray(truth["pos_ned_m"], dtype=float) - home_local)
        rec.log(
            "world/flights/truth/track",
            rr.LineStrips3D([pos[::5]], colors=COLORS_RGB["truth"], radii=0.015),
            static=True,
        )
