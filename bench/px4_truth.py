"""Real PX4 SIH: where the vehicle really was (SIH's ground truth) against its own estimate and our setpoints.

    python bench/px4_truth.py PLAN_DIR [--out DIR] [--speed 5]     # one fresh offboard flight, figures as JSON
    python bench/px4_truth.py --record OUT.jsonl                   # the recorder (in the vehicle's namespace)
    python bench/px4_truth.py --analyse FLIGHT.jsonl TRUTH.jsonl   # figures of a flight recorded beside its truth

PX4 with SIH streams the simulator's state (HIL_STATE_QUATERNION, 25 Hz) to udp 127.0.0.1:19410 in its network
namespace (../shared/autopilots/README.md). Its ``time_usec`` is 0, so the recorder (a process of its own, so its
parsing never competes with our streamer) stamps each message on receipt with the monotonic clock, the one the flight
log's setpoint records carry (``w``, time.perf_counter at send): a straight-line fit of vehicle time on that clock
over the setpoints (each sent ``send_ahead_s`` before its stamp) puts the truth on the vehicle's clock (a time shift
search on real flights found the best alignment at 0 ms). Positions are in the estimate's local NED: the truth's
geodetic position relative to the estimate's own (GLOBAL_POSITION_INT), less the estimate's offset from the truth while
it rested before take-off (the EKF origin and baro against AMSL; the median over the inspection without a rest).

Figures over the inspection: RMS per axis (N, E, D) of estimate - setpoint, truth - setpoint and estimate - truth and
their correlation (how sitl/autopilot/px4/model.py's EKF2 estimate was measured), the true vehicle's distance from the setpoint,
the estimate's horizontal error, its velocity error along the fast legs, and the speeds by the truth and by the
estimate (docs/flight.md, "The speed bound, against the simulator's truth"). ``bench/real_autopilots.py --truth``
records and reports the same beside each PX4 offboard flight.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from harness.real_sitl import RealAutopilot, unavailable_reason, wait_heartbeat

#: where PX4 SIH sends its ground truth (px4-rc.mavlink in the SIH build)
TRUTH_URL = "udpin:127.0.0.1:19410"
#: planned speeds above this (m/s) are the fast legs of the velocity-error figure
FAST_M_S = 2.0


def record(out_path: Path, idle_timeout_s: float = 30.0) -> int:
    """Write every HIL_STATE_QUATERNION as one JSON line: w (monotonic s), lat, lon (deg), alt (m AMSL), v (NED m/s);
    returns after ``idle_timeout_s`` without one. Returns how many."""
    from mavshared.mavlink import mavutil

    conn = mavutil.mavlink_connection(TRUTH_URL, dialect="common")
    n = 0
    with open(out_path, "w") as out:
        while True:
            msg = conn.recv_match(type="HIL_STATE_QUATERNION", blocking=True, timeout=idle_timeout_s)
            if msg is None:
                return n
            out.write(
                json.dumps(
                    {
                        "w": time.perf_counter(),
                        "lat": msg.lat * 1e-7,
                        "lon": msg.lon * 1e-7,
                        "alt": msg.alt * 1e-3,
                        "v": [msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01],
                    }
                )
                + "\n"
            )
            out.flush()
            n += 1


def start_recorder(ap: RealAutopilot, out_path: Path) -> subprocess.Popen:
    """``record`` as a process in the vehicle's namespace (terminate it after the flight)."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return ap.ns.popen(
        [sys.executable, str(Path(__file__).resolve()), "--record", str(out_path)],
        env=env,
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def _rms(a: np.ndarray):
    r = np.sqrt(np.mean(np.square(a), axis=0))
    return r.round(3).tolist() if np.ndim(r) else round(float(r), 3)


def truth_on_vehicle_clock(log_path: Path, truth_path: Path) -> dict | None:
    """SIH's truth recorded beside a flight (``record``) on the vehicle's clock, in the estimate's local NED (module
    docstring): t_s, pos_ned_m, vel_ned_m_s over the whole recording, and the flight log; None without enough of
    either."""
    from mavshared.frames import enu_to_ned, geodetic_to_enu
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.report.tracking import interp_rows

    log = FlightLog.load(log_path)
    rows = [json.loads(line) for line in open(truth_path) if line.strip()]
    sps = [r for r in log.of("sp") if "w" in r]
    sp = log.setpoints("inspection")
    gpos = list(log.of("gpos"))
    if len(rows) < 100 or len(sps) < 100 or len(sp["t_s"]) < 100 or len(gpos) < 10:
        return None
    ahead = next((r.get("send_ahead_s") for r in log.of("meta") if "send_ahead_s" in r), 0.0) or 0.0
    w, t_sent = np.array([r["w"] for r in sps]), np.array([r["t"] for r in sps]) - ahead
    fit = np.polyfit(w, t_sent, 1)
    t_truth = np.polyval(fit, np.array([r["w"] for r in rows]))
    t_g, lla_g = np.array([r["t"] for r in gpos]), np.array([r["lla"] for r in gpos], dtype=float)
    lat0, lon0, alt0 = lla_g[0]
    truth_ned = enu_to_ned(geodetic_to_enu(np.array([[r["lat"], r["lon"], r["alt"]] for r in rows]), lat0, lon0, alt0))
    t, pos, vel = log.positions_ned()
    est_global_ned = enu_to_ned(geodetic_to_enu(lla_g, lat0, lon0, alt0))
    local_from_global = np.median(interp_rows(t, t_g, est_global_ned) - pos, axis=0)
    seen = (t >= t_truth[0]) & (t <= t_truth[-1])
    if not seen.any():
        return None
    p_true_all = interp_rows(t, t_truth, truth_ned) - local_from_global
    at_rest = seen & (t < sp["t_s"][0]) & (np.abs(p_true_all[:, 2] - p_true_all[seen][0, 2]) < 0.05)
    m = seen & (t >= sp["t_s"][0]) & (t <= sp["t_s"][-1])
    if m.sum() < 100:
        return None
    offset = np.median((pos - p_true_all)[at_rest if at_rest.sum() > 20 else m], axis=0)
    return {
        "t_s": t_truth,
        "pos_ned_m": truth_ned - local_from_global + offset,
        "vel_ned_m_s": np.array([r["v"] for r in rows], dtype=float),
        "offset_at_rest_m": offset if at_rest.sum() > 20 else None,
        "clock_fit": fit,
        "clock_fit_residual_s": float(np.std(t_sent - np.polyval(fit, w))),
        "log": log,
        "sp": sp,
        "mask": m,
    }


def analyse(log_path: Path, truth_path: Path) -> dict:
    """The figures of a flight log and the truth recorded beside it (module docstring); empty without enough of
    either."""
    from mission.flight.report.tracking import interp_rows
    from mission.flight.report.violations import flown_speeds_m_s

    tr = truth_on_vehicle_clock(log_path, truth_path)
    if tr is None:
        return {}
    sp, m, fit = tr["sp"], tr["mask"], tr["clock_fit"]
    t, pos, vel = tr["log"].positions_ned()
    t_truth = tr["t_s"]
    t, pos, vel = t[m], pos[m], vel[m]
    p_true = interp_rows(t, t_truth, tr["pos_ned_m"])
    offset = tr["offset_at_rest_m"]
    v_true = interp_rows(t, t_truth, tr["vel_ned_m_s"])
    p_sp, v_sp = interp_rows(t, sp["t_s"], sp["pos_ned_m"]), interp_rows(t, sp["t_s"], sp["vel_ned_m_s"])
    e_sp, tr_sp, e_tr = pos - p_sp, p_true - p_sp, pos - p_true
    horiz = np.linalg.norm(e_tr[:, :2], axis=1)
    speed_sp = np.linalg.norm(v_sp, axis=1)
    fast = speed_sp > FAST_M_S
    vel_err_along = np.sum((vel[fast] - v_true[fast]) * (v_sp[fast] / speed_sp[fast, None]), axis=1)
    truth_from_sp = np.linalg.norm(tr_sp, axis=1)
    return {
        "samples": int(m.sum()),
        "clock_fit_residual_ms": round(tr["clock_fit_residual_s"] * 1000.0, 1),
        "vehicle_speedup": round(float(fit[0]), 2),  # vehicle seconds per wall second
        "estimate_minus_setpoint_rms_axes_m": _rms(e_sp),
        "truth_minus_setpoint_rms_axes_m": _rms(tr_sp),
        "estimate_minus_truth_rms_axes_m": _rms(e_tr),
        "corr_setpoint_error_vs_estimate_error": [
            round(float(np.corrcoef(e_sp[:, i], e_tr[:, i])[0, 1]), 2) for i in range(3)
        ],
        "ekf_offset_at_rest_m": None if offset is None else offset.round(3).tolist(),
        "truth_from_setpoint_max_m": round(float(truth_from_sp.max()), 3),
        "truth_from_setpoint_rms_m": _rms(truth_from_sp),
        "estimate_error_horizontal_rms_m": _rms(horiz),
        "estimate_error_horizontal_max_m": round(float(horiz.max()), 3),
        "velocity_error_along_fast_rms_m_s": _rms(vel_err_along) if len(vel_err_along) else None,
        "speed_truth_max_m_s": round(float(flown_speeds_m_s(t, p_true).max()), 3),
        "speed_estimate_max_m_s": round(float(flown_speeds_m_s(t, pos).max()), 3),
    }


def fly(plan: Path, out: Path, speed: float) -> dict:
    """One fresh real PX4, `mission fly PLAN --connect ... --json --log OUT/real.jsonl` beside the recorder."""
    out.mkdir(parents=True, exist_ok=True)
    with RealAutopilot("px4", speed=speed) as ap:
        wait_heartbeat(ap, 120)
        recorder = start_recorder(ap, out / "truth.jsonl")
        try:
            env = {**os.environ, "PYTHONPATH": str(REPO)}
            r = ap.ns.run(
                [
                    sys.executable,
                    "-m",
                    "mission",
                    "fly",
                    str(plan),
                    "--connect",
                    ap.url,
                    "--json",
                    "--log",
                    str(out / "real.jsonl"),
                    "--no-camera",
                ],
                capture_output=True,
                text=True,
                timeout=1800,
                cwd=REPO,
                env=env,
            )
        finally:
            recorder.terminate()
            recorder.wait(5)
    (out / "real.json").write_text(r.stdout)
    if r.returncode not in (0, 3):
        raise SystemExit(f"mission fly failed ({r.returncode}): {r.stderr.strip().splitlines()[-1:]}")
    flight = json.loads(r.stdout)
    return {
        "tracking": {k: flight["tracking"][k] for k in ("max_error_m", "rms_error_m", "max_yaw_error_rad")},
        "exit": r.returncode,
        **analyse(out / "real.jsonl", out / "truth.jsonl"),
    }


def main() -> int:
    ap_ = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap_.add_argument("plan", type=Path, nargs="?")
    ap_.add_argument("--out", type=Path, default=Path("/tmp/px4-truth"))
    ap_.add_argument("--speed", type=float, default=5.0)
    ap_.add_argument("--record", type=Path, metavar="OUT.jsonl", help="only record the truth (in the namespace)")
    ap_.add_argument("--analyse", type=Path, nargs=2, metavar=("FLIGHT.jsonl", "TRUTH.jsonl"))
    a = ap_.parse_args()
    if a.record:
        record(a.record)
        return 0
    if a.analyse:
        print(json.dumps(analyse(*a.analyse), indent=1))
        return 0
    if a.plan is None or not (a.plan / "plan.json").is_file():
        raise SystemExit(f"{a.plan}: no plan.json (make one with `mission plan CONFIG --out DIR`)")
    if not a.speed > 0:
        raise SystemExit(f"--speed: {a.speed} must be > 0")
    why = unavailable_reason("px4")
    if why:
        raise SystemExit(f"real PX4 unavailable: {why}")
    print(json.dumps(fly(a.plan, a.out, a.speed), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
