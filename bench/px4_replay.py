"""Replay a recorded offboard flight's setpoint stream into the px4 flavour's autopilot-true model, in-process.

    python bench/px4_replay.py FLIGHT.jsonl [--seeds 0,1,2] [--no-estimate]
                               [--pos-std N,E,D] [--tau N,E,D] [--smooth N,E,D]
                               [--vel-bias-std N,E,D] [--vel-bias-tau N,E,D] [--gps-tau N,E,D]

FLIGHT.jsonl is `mission fly ... --log` of a flight (real PX4 SIH or the built-in): its ``sp`` records are exactly
what our streamer sent (50 Hz, pos+vel+acc, the yaw it transmitted; late setpoints it skipped stay skipped). Each is
held until the next, as PX4 holds a trajectory_setpoint; the yaw rate is the transmitted yaw's derivative. The model
starts hovering at the first setpoint. Prints, like `mission fly --json`'s ``tracking`` (estimate vs setpoint over
the inspection), max / RMS / per-axis RMS / error rate and yaw, per seed, plus the truth's figures. How the PX4
model's EKF2 estimate was fitted (docs/sitl.md, "PX4 flavour: what it reproduces"); no sockets, ~10 s per flight.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.autopilot.px4 import model as px4_model
from sitl.autopilot.px4.estimate import Ekf2Estimate
from sitl.vehicle.dynamics import VehicleState
from sitl.vehicle.simulator import Setpoint, Simulator


def load_setpoints(path: Path) -> list[dict]:
    out = []
    with open(path) as fh:
        for n, line in enumerate(fh, 1):
            try:
                d = json.loads(line)
            except json.JSONDecodeError:
                raise SystemExit(f"{path}:{n}: not a flight-log JSON line") from None
            if d.get("k") == "sp" and "p" in d:
                out.append(d)
    if not out:
        raise SystemExit(f"{path}: no setpoint records (sp)")
    return out


def replay(sps: list[dict], *, seed: int = 0, estimate: bool = True, est_kw: dict | None = None) -> dict:
    m = px4_model.autopilot_model(seed=seed)
    est = (Ekf2Estimate(seed=seed, **est_kw) if est_kw else m.estimator) if estimate else None
    st = VehicleState(pos_ned_m=np.array(sps[0]["p"], float), motor_thrust_n=np.full(4, m.params.weight_n / 4))
    sim = Simulator(
        m.params,
        rate_hz=m.rate_hz,
        controller_rate_hz=m.controller_rate_hz,
        controller=m.controller,
        estimator=est,
        initial_state=st,
        seed=seed,
    )
    sim.arm()
    sim.step(Setpoint(pos_ned_m=np.array(sps[0]["p"], float), yaw_rad=sps[0].get("yaw")), int(5 * sim.rate_hz))
    t_sp = np.array([d["t"] for d in sps])
    yaw_tx = np.unwrap([d.get("yaw_tx", d.get("yaw", 0.0)) for d in sps])
    yaw_rate = np.gradient(yaw_tx, t_sp)
    t_end, est_p, tru_p, yaw = [], [], [], []  # estimate and truth at the end of each setpoint's hold
    for i, d in enumerate(sps):
        sp = Setpoint(
            pos_ned_m=np.array(d["p"], float),
            vel_ned_m_s=np.array(d["v"], float) if "v" in d else None,
            acc_ned_m_s2=np.array(d["a"], float) if "a" in d else None,
            yaw_rad=float(yaw_tx[i]),
            yaw_rate_rad_s=float(yaw_rate[i]),
        )
        t_next = t_sp[i + 1] if i + 1 < len(sps) else d["t"] + 0.02
        sim.step(sp, max(1, int(round((t_next - d["t"]) * sim.rate_hz))))
        e = sim.estimate()
        t_end.append(t_next)
        est_p.append(e.pos_ned_m)
        tru_p.append(sim.state.pos_ned_m)
        yaw.append(e.yaw_ned_rad)
    t_end = np.array(t_end)
    insp = np.array([d.get("seg") == "inspection" for d in sps]) & (t_end <= t_sp[-1])
    p_sp = np.array([d["p"] for d in sps])
    ref = np.stack([np.interp(t_end[insp], t_sp, p_sp[:, k]) for k in range(3)], 1)
    err = np.array(est_p)[insp] - ref
    err_t = np.array(tru_p)[insp] - ref
    yaw_ref = np.interp(t_end[insp], t_sp, np.unwrap([d.get("yaw", 0.0) for d in sps]))
    yaw_err = np.abs((np.array(yaw)[insp] - yaw_ref + np.pi) % (2 * np.pi) - np.pi)
    n, nt = np.linalg.norm(err, axis=1), np.linalg.norm(err_t, axis=1)
    rate = np.diff(err, axis=0) / np.diff(t_end[insp])[:, None]
    d = err - err_t  # estimate - truth
    corr = [round(float(np.corrcoef(err[:, k], d[:, k])[0, 1]), 2) if d[:, k].std() > 0 else 0.0 for k in range(3)]
    return {
        "max_error_m": round(float(n.max()), 3),
        "rms_error_m": round(float(np.sqrt((n**2).mean())), 3),
        "rms_axes_m": np.sqrt((err**2).mean(0)).round(3).tolist(),
        "error_rate_std_m_s": rate.std(0).round(3).tolist(),
        "max_yaw_error_rad": round(float(yaw_err.max()), 4),
        "truth_max_error_m": round(float(nt.max()), 3),
        "truth_rms_error_m": round(float(np.sqrt((nt**2).mean())), 3),
        "truth_rms_axes_m": np.sqrt((err_t**2).mean(0)).round(3).tolist(),
        "estimate_minus_truth_rms_axes_m": np.sqrt((d**2).mean(0)).round(3).tolist(),
        "corr_error_vs_estimate_error": corr,
    }


def _triple(text: str | None, what: str):
    if text is None:
        return None
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3 or any(x < 0 for x in v):
        raise SystemExit(f"--{what}: want three non-negative numbers N,E,D, got {text!r}")
    return v


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--no-estimate", action="store_true", help="the controller sees the truth")
    ap.add_argument("--pos-std", help="m, N,E,D")
    ap.add_argument("--tau", help="s, N,E,D")
    ap.add_argument("--smooth", help="s, N,E,D")
    ap.add_argument("--vel-bias-std", help="m/s, N,E,D")
    ap.add_argument("--vel-bias-tau", help="s, N,E,D")
    ap.add_argument("--gps-tau", help="s, N,E,D")
    a = ap.parse_args()
    if not a.log.is_file():
        raise SystemExit(f"{a.log}: no such file")
    try:
        seeds = [int(s) for s in a.seeds.split(",")]
    except ValueError:
        raise SystemExit(f"--seeds: want integers like 0,1,2, got {a.seeds!r}") from None
    kw = {
        k: v
        for k, v in (
            ("pos_std_m", _triple(a.pos_std, "pos-std")),
            ("tau_s", _triple(a.tau, "tau")),
            ("smooth_s", _triple(a.smooth, "smooth")),
            ("vel_bias_std_m_s", _triple(a.vel_bias_std, "vel-bias-std")),
            ("vel_bias_tau_s", _triple(a.vel_bias_tau, "vel-bias-tau")),
            ("gps_tau_s", _triple(a.gps_tau, "gps-tau")),
        )
        if v is not None
    }
    sps = load_setpoints(a.log)
    out = {str(s): replay(sps, seed=s, estimate=not a.no_estimate, est_kw=kw or None) for s in seeds}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
