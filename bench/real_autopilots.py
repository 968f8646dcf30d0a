"""The full default crane on the real autopilots (../shared/autopilots): offboard/GUIDED and AUTO, fresh boots.

    python bench/real_autopilots.py [--autopilots px4,ardupilot] [--modes offboard,auto] [--speed 5]
                                    [--config configs/portal_crane.yaml] [--no-camera]
                                    [--feedback default,0,3:0:2,0:0.8:2] [--send-ahead default,0.03] [--repeats 1]
                                    [--truth]

Each (autopilot, mode) pair gets a freshly booted vehicle in its own network namespace (harness/real_sitl.py), home at
the plan's take-off point (so any --config's site), default
parameters, the product as its first client, and the simulated MAVLink camera (`sitl camera`) on the vehicle's camera
link unless --no-camera. Offboard: `mission fly PLAN --connect URL --json`. AUTO: `mission upload` then
`mission fly PLAN --connect URL --mode auto --json`. Prints one JSON object: per run the tracking figures, viewpoints
reached, images, working distances, the inspection's duration and the wall time, and per autopilot flown in both
modes its AUTO inspection's duration over the offboard one's (``auto_over_offboard_inspection``). ``--feedback`` flies each
offboard run once per gain triple listed, K:G:Y (`mission fly --position-feedback K --position-offset G
--yaw-feedback Y`: velocity form K 1/s, position form G, heading Y 1/s; missing ones 0, so `0` is no feedback) or
``default`` (the product's own gains, the default of this option); the gains flown are read back from the flight
log,
``--send-ahead`` flies each of those once per value listed (`mission fly --send-ahead S`, seconds; ``default``: the
product's own, the default of this option), read back from the log too;
``--repeats`` that many fresh boots of each; a run with position feedback also reports how many of its inspection
setpoints went out without any. ``--truth``: beside each PX4 flight, SIH's ground truth is recorded
(bench/px4_truth.py) and an offboard run reports ``truth``: the true vehicle's distance from the setpoint, the
estimate's error and the speeds by the truth and by the estimate.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from px4_truth import analyse as analyse_truth
from px4_truth import start_recorder

from harness.real_sitl import RealAutopilot, unavailable_reason, wait_heartbeat


def _mission(ap: RealAutopilot, *argv: str, timeout_s: float = 1800.0) -> tuple[int, dict | None, str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    r = ap.ns.run(
        [sys.executable, "-m", "mission", *argv, "--connect", ap.url],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=REPO,
        env=env,
    )
    try:
        out = json.loads(r.stdout) if r.stdout.strip() else None
    except json.JSONDecodeError:
        out = None
    return r.returncode, out, r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ""


def _camera(ap: RealAutopilot, log_dir: Path) -> subprocess.Popen | None:
    """`sitl camera` in the vehicle's namespace, if this checkout has it."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    probe = subprocess.run(
        [sys.executable, "-m", "sitl.cli", "camera", "--help"], capture_output=True, env=env, cwd=REPO
    )
    if probe.returncode != 0:
        return None
    err = open(log_dir / f"camera-{ap.flavour}.log", "wb")
    return ap.ns.popen(
        [sys.executable, "-m", "sitl.cli", "camera", "--autopilot", ap.flavour],
        env=env,
        cwd=REPO,
        stdout=err,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def _summary(out: dict | None) -> dict:
    if not out:
        return {}
    vps = out.get("viewpoints", [])
    wd = [v["working_distance_m"] for v in vps if v.get("working_distance_m") is not None]
    d_work = vps[0]["d_work_m"] if vps else None
    s = {
        "viewpoints": len(vps),
        "viewpoints_reached": sum(bool(v["reached"]) for v in vps),
        "images_captured": out.get("images_captured"),
        "working_distance_m": [min(wd), max(wd)] if wd else None,
        "working_distance_within_10pct": (sum(abs(w / d_work - 1) <= 0.10 for w in wd) if wd and d_work else 0),
        "d_work_m": d_work,
        "inspection_duration_s": out.get("inspection_duration_s"),
    }
    if out.get("tracking"):
        s["tracking"] = {
            k: out["tracking"][k]
            for k in ("max_x_m", "max_y_m", "max_z_m", "max_error_m", "rms_error_m", "max_yaw_error_rad")
        }
    for k in ("limits", "flown_length_m", "planned_length_m", "closest_to_crane_m", "judging"):
        if k in out:
            s[k] = out[k]
    return s


#: what a crew sets for images (docs/field_guide.md): ArduCopter's own servo camera driver, confirmed by
#: CAMERA_FEEDBACK, for the captures of an AUTO mission; PX4 sends them to the MAVLink camera (sitl camera)
CAMERA_PARAMS = {"ardupilot": {"SERVO9_FUNCTION": 10}}


def _feedback_gaps(log: Path) -> dict:
    """Inspection setpoints sent with and without position feedback (a zero ``fb`` or ``fbp``: no fresh estimate)."""
    from mission.flight.report.flightlog import FlightLog

    fbs = [
        r.get("fb", r.get("fbp"))
        for r in FlightLog.load(log).of("sp")
        if r.get("seg") == "inspection" and ("fb" in r or "fbp" in r)
    ]
    return {"setpoints": len(fbs), "without_feedback": sum(1 for f in fbs if not any(f))}


def run(
    flavour: str,
    mode: str,
    plan: Path,
    speed: float,
    camera: bool,
    work: Path,
    gains: tuple[float, float, float] | None = None,
    tag: str = "",
    send_ahead_s: float | None = None,
    truth: bool = False,
) -> dict:
    t0 = time.perf_counter()
    res: dict = {"autopilot": flavour, "mode": mode, "speed": speed}
    params = CAMERA_PARAMS.get(flavour, {}) if camera else {}
    truth_path = work / f"truth-{flavour}-{mode}{tag}.jsonl"
    from mission.flight.stream.setpoints import takeoff_ground_lla
    from mission.planning.plan_io import load_plan

    home = takeoff_ground_lla(load_plan(plan))  # the vehicle where the plan takes off (--config's site)
    with RealAutopilot(flavour, speed=speed, params=params, home=home) as ap:
        cam = recorder = None
        try:
            if flavour == "px4" or camera:
                wait_heartbeat(ap)  # ArduCopter boots (and opens SERIAL1 for the camera) once a client is on 5760
            cam = _camera(ap, work) if camera else None
            recorder = start_recorder(ap, truth_path) if truth and flavour == "px4" else None
            res["camera"] = ("sitl camera" if cam is not None else "none") + (f", {params}" if params else "")
            if mode == "auto":
                code, up, err = _mission(ap, "upload", str(plan), "--json")
                res["upload"] = up if code == 0 else {"exit": code, "error": err}
                if code != 0:
                    return res
            log = work / f"{flavour}-{mode}{tag}.jsonl"
            argv = ["fly", str(plan), "--json", "--log", str(log)] + (["--mode", "auto"] if mode == "auto" else [])
            if cam is None and "CAM1_TYPE" not in (params or {}):
                argv.append("--no-camera")
            if mode == "offboard" and gains is not None:
                for flag, g in zip(("--position-feedback", "--position-offset", "--yaw-feedback"), gains):
                    argv += [flag, f"{g:g}"]
            if mode == "offboard" and send_ahead_s is not None:
                argv += ["--send-ahead", f"{send_ahead_s:g}"]
            code, out, err = _mission(ap, *argv)
            res["exit"] = code
            if code != 0:
                res["error"] = err
            res.update(_summary(out))
            if mode == "offboard" and log.exists():
                from mission.flight.report.flightlog import FlightLog

                meta = next((r for r in FlightLog.load(log).of("meta") if "position_feedback_per_s" in r), {})
                for name in ("position_feedback_per_s", "position_offset_gain", "yaw_feedback_per_s", "send_ahead_s"):
                    res[name] = meta.get(name)
                if res["position_feedback_per_s"] or res["position_offset_gain"]:
                    res["feedback"] = _feedback_gaps(log)
        finally:
            for proc in (cam, recorder):
                if proc is not None:
                    proc.terminate()
                    proc.wait(5)
    if recorder is not None and mode == "offboard" and log.exists() and truth_path.exists():
        res["truth"] = analyse_truth(log, truth_path)
    res["wall_s"] = round(time.perf_counter() - t0, 1)
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--autopilots", default="px4,ardupilot")
    ap.add_argument("--modes", default="offboard,auto")
    ap.add_argument("--speed", type=float, default=5.0)
    ap.add_argument("--config", default=str(REPO / "configs" / "portal_crane.yaml"))
    ap.add_argument("--no-camera", action="store_true")
    ap.add_argument(
        "--feedback",
        default="default",
        help="offboard gains to fly, comma-separated K:G:Y (velocity form 1/s, position form, heading 1/s) or default",
    )
    ap.add_argument(
        "--send-ahead", default="default", help="offboard send-ahead values to fly (s), comma-separated, or default"
    )
    ap.add_argument("--repeats", type=int, default=1, help="fresh boots per (autopilot, mode, gain)")
    ap.add_argument(
        "--truth",
        action="store_true",
        help="PX4 offboard: record SIH's ground truth beside each flight and report it (bench/px4_truth.py)",
    )
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-real-"))
    plan = work / "plan"
    r = subprocess.run(
        [sys.executable, "-m", "mission", "plan", args.config, "--out", str(plan)],
        cwd=REPO,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    if r.returncode != 0:
        print(r.stderr, file=sys.stderr)
        return 1
    runs = []
    for flavour in args.autopilots.split(","):
        why = unavailable_reason(flavour)
        for mode in args.modes.split(","):
            if why:
                runs.append({"autopilot": flavour, "mode": mode, "skipped": why})
                continue
            gains = [
                None if g == "default" else tuple(float(x) for x in (g + ":0:0").split(":")[:3])
                for g in args.feedback.split(",")
            ]
            aheads = [None if a == "default" else float(a) for a in args.send_ahead.split(",")]
            for rep in range(args.repeats):
                for gain in gains if mode == "offboard" else [None]:
                    for ahead in aheads if mode == "offboard" else [None]:
                        tag = "-default" if gain is None else "-k{:g}-g{:g}-y{:g}".format(*gain)
                        tag += ("" if ahead is None else f"-a{ahead:g}") + f"-r{rep}"
                        runs.append(
                            run(flavour, mode, plan, args.speed, not args.no_camera, work, gain, tag, ahead, args.truth)
                        )
                        print(json.dumps(runs[-1]), file=sys.stderr, flush=True)
    out = {"config": args.config, "load_average": os.getloadavg(), "work": str(work), "runs": runs}
    out["auto_over_offboard_inspection"] = _auto_over_offboard(runs)
    print(json.dumps(out, indent=1))
    return 0


def _auto_over_offboard(runs: list[dict]) -> dict:
    """Per autopilot flown in both modes: its AUTO inspection's duration over the offboard one's (medians; the
    issue's target: <= 1.1)."""
    import statistics

    out = {}
    for flavour in dict.fromkeys(r["autopilot"] for r in runs):
        d = {
            mode: [r["inspection_duration_s"] for r in runs if r["autopilot"] == flavour and r["mode"] == mode
                   and r.get("inspection_duration_s")]
            for mode in ("offboard", "auto")
        }  # fmt: skip
        if d["offboard"] and d["auto"]:
            out[flavour] = round(statistics.median(d["auto"]) / statistics.median(d["offboard"]), 3)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
