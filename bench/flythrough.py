"""Capture on the move against the hover (issue #26): the default crane planned with ``planning.capture: hover`` and
``fly_through``, both flown offboard on the built-in SITL (``sitl serve`` and ``mission fly --connect``, each its own
process, the SITL's truth written), or on a real autopilot with ``--real`` (harness/real_sitl.py, the MAVLink camera
beside it). Prints one JSON object: each capture mode's inspection time (flown, the autopilot's clock) and their
ratio, and the exposures as the flight report judges them (mission/flight/report/exposures.py: off the viewpoint,
working distance, blur from the vehicle's estimated speed, the camera's latency); on the built-in SITL and on the real
PX4 SIH (its ground truth recorded beside the flight, bench/px4_truth.py) also each image judged by the TRUE state:
its speed and blur and its distance from the viewpoint (the estimate's velocity error is up to a few dm/s).

    python bench/flythrough.py [--autopilot px4|ardupilot] [--speed 5] [--only fly_through] [--real] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's `mission`, whichever one is installed


def _plan(capture: str, out: Path):
    from mission.config import parse_config
    from mission.planning.pipeline import plan_mission
    from mission.planning.plan_io import save_plan

    data = yaml.safe_load((ROOT / "configs" / "portal_crane.yaml").read_text())
    data["planning"]["capture"] = capture
    plan = plan_mission(parse_config(data, capture))
    save_plan(plan, out)
    return plan


def _truth(truth_path: Path, log_path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(t_s, pos_ned_m, vel_ned_m_s) of the true vehicle on the autopilot's clock, in its local NED: the built-in
    SITL's own log (.npz), or SIH's ground truth recorded beside a real PX4 flight (.jsonl, bench/px4_truth.py)."""
    if not truth_path.exists():
        return None
    if truth_path.suffix == ".npz":
        truth = np.load(truth_path)
        return truth["t_s"], truth["pos_ned_m"], truth["vel_ned_m_s"]
    from px4_truth import truth_on_vehicle_clock

    tr = truth_on_vehicle_clock(log_path, truth_path)
    return None if tr is None else (tr["t_s"], tr["pos_ned_m"], tr["vel_ned_m_s"])


def _true_blur(plan, report: dict, truth_path: Path, log_path: Path) -> dict | None:
    """Each image judged by the TRUE state at its time (the SITL's, or SIH's on a real PX4): its speed and blur, and
    its distance from the viewpoint (the report's is the geotag, i.e. the estimate)."""
    from mavshared.frames import enu_to_ned
    from mission.flight.report.flightlog import FlightLog
    from mission.planning.camera import capture_bounds

    got = _truth(truth_path, log_path)
    if got is None:
        return None
    t, p, v = got
    meta = FlightLog.load(log_path).meta
    home_enu, home_local = np.asarray(meta["home_enu_m"]), np.asarray(meta["home_local_ned_m"])
    viewpoints = {vp.name: enu_to_ned(vp.position_enu_m - home_enu) + home_local for vp in plan.viewpoints}
    b = capture_bounds(plan.config.camera)
    out = {}
    for e in report.get("exposures", []):
        at = np.array([[np.interp(e["t_s"], t, x[:, i]) for i in range(3)] for x in (p, v)])
        speed = float(np.linalg.norm(at[1]))
        out[e["name"]] = {
            "true_speed_m_s": round(speed, 4),
            "true_blur_px": round(b.blur_px(speed, e["yaw_rate_rad_s"] or 0.0), 3),
            "true_position_error_m": round(float(np.linalg.norm(at[0] - viewpoints[e["name"]])), 4),
        }
    worst = max((x["true_blur_px"] for x in out.values()), default=None)
    worst_p = max((x["true_position_error_m"] for x in out.values()), default=None)
    return {
        "max_true_blur_px": worst,
        "max_true_position_error_m": worst_p,
        "clock_check": _clock_check(t, v, log_path),
        "per_image": out,
    }


def _clock_check(t_true: np.ndarray, v_true: np.ndarray, log_path: Path) -> dict:
    """The truth's clock against the log's (the autopilot's): the median |estimated - true velocity| with the truth
    shifted by each of -0.5..0.5 s; its least at 0 says both are one clock."""
    from mission.flight.report.flightlog import FlightLog

    t, _, v = FlightLog.load(log_path).positions_ned()
    out = {}
    for shift in (-0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5):
        vt = np.column_stack([np.interp(t + shift, t_true, v_true[:, i]) for i in range(3)])
        out[f"{shift:+.1f}"] = round(float(np.median(np.linalg.norm(v - vt, axis=1))), 4)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    ap.add_argument("--speed", type=float, default=5.0)
    ap.add_argument("--only", choices=("hover", "fly_through"))
    ap.add_argument("--real", action="store_true", help="the real autopilot (harness/real_sitl.py) instead")
    ap.add_argument("--keep", type=Path, metavar="DIR", help="keep the plans and flight logs in DIR")
    args = ap.parse_args()
    from px4_truth import start_recorder

    from harness.fidelity import fly_builtin
    from harness.real_imaging import fly_real_imaging

    out: dict = {"autopilot": args.autopilot, "vehicle": "real" if args.real else "built-in", "speed": args.speed}
    with tempfile.TemporaryDirectory() as scratch:
        tmp = str(args.keep or scratch)
        Path(tmp).mkdir(parents=True, exist_ok=True)
        for capture in ("hover", "fly_through"):
            if args.only and capture != args.only:
                continue
            plan = _plan(capture, Path(tmp) / capture)
            truth, log = Path(tmp) / f"{capture}_truth.npz", Path(tmp) / f"{capture}.jsonl"
            if args.real:
                beside = None
                if args.autopilot == "px4":  # SIH's ground truth beside the flight (bench/px4_truth.py)
                    truth = Path(tmp) / f"{capture}_truth.jsonl"
                    beside = lambda ap, path=truth: start_recorder(ap, path)  # noqa: E731
                flight = fly_real_imaging(Path(tmp) / capture, args.autopilot, args.speed, log, beside=beside)
            else:
                flight = fly_builtin(
                    Path(tmp) / capture, args.autopilot, args.speed, truth_log=truth, log=log, timeout_s=1800
                )
            rep = flight.get("report") or {}
            out[capture] = {
                "exit": flight.get("exit"),
                "error": flight.get("error"),
                "planned_s": round(plan.after.duration_s, 2),
                "inspection_s": rep.get("inspection_duration_s"),
                "images": rep.get("images_captured"),
                "tracking_max_m": (rep.get("tracking") or {}).get("max_error_m"),
                "violations": rep.get("violations"),
                "exposures": rep.get("exposure_summary"),
                "per_image": {
                    e["name"]: {
                        k: e[k] for k in ("position_error_m", "working_distance_m", "speed_m_s", "blur_px", "latency_s")
                    }
                    for e in rep.get("exposures", [])
                },
                "true": _true_blur(plan, rep, truth, log),
            }
    if "hover" in out and "fly_through" in out and out["hover"]["inspection_s"] and out["fly_through"]["inspection_s"]:
        out["fly_through_over_hover"] = round(out["fly_through"]["inspection_s"] / out["hover"]["inspection_s"], 4)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
