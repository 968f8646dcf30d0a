"""SITL benchmarks. Prints one JSON object.

    python bench/sitl.py [--seconds 60] [--sections physics,tracking]

Sections (one function each, `main()` assembles the dict):
* physics: real-time factor of RK4 physics + SE(3) controller at 500 Hz, no MAVLink:
  5 s hover then the 3.5 m/s figure-eight for the rest, reference setpoints precomputed (so the
  figure is the simulator's cost, not the reference generator's). RTF = sim time / wall time.
  Also with the controller at 250 Hz (zero-order hold), and the figure-eight tracking error.
* tracking: hover error, 2 m / 1 m step overshoot and settling, figure-eight max/rms position and
  max yaw error without wind, with 5 m/s wind + gusts (configs/wind_5ms.yaml), with model error,
  without drag compensation, with estimate noise (with and without the rotor-lag lead), and with
  MAVLink-like setpoints (pos/vel/acc/yaw/yaw rate only, held at 50 or 20 Hz, or propagated as the SITL's
  autopilot does). physics also times the SITL's loop shape fed a 50 Hz stream, held vs propagated.

    python bench/sitl.py --sections tracking
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np

from harness.reference_flights import figure_eight_period_s, figure_eight_reference, state_on_reference
from sitl.vehicle.controller import ControllerGains
from sitl.vehicle.dynamics import QuadrotorParams
from sitl.vehicle.reference import HORIZON_S as REFERENCE_HORIZON_S
from sitl.vehicle.reference import FeedforwardEstimator
from sitl.vehicle.simulator import EstimateNoise, Setpoint, Simulator

HOVER_S = 5.0
PVA_YAW = ("pos_ned_m", "vel_ned_m_s", "acc_ned_m_s2", "yaw_rad", "yaw_rate_rad_s")
NOISE = EstimateNoise(pos_std_m=0.01, vel_std_m_s=0.02, att_std_rad=0.002, gyro_std_rad_s=0.005)


def _run_physics(seconds: float, rate_hz: float, controller_rate_hz: float) -> dict:
    p = QuadrotorParams()
    dt = 1.0 / rate_hz
    n = int(round(seconds * rate_hz))
    n_hover = int(round(HOVER_S * rate_hz))
    ref0 = figure_eight_reference(0.0)
    start = state_on_reference(p, Setpoint(pos_ned_m=ref0.pos_ned_m, yaw_rad=ref0.yaw_rad))
    hover_sp = Setpoint(pos_ned_m=ref0.pos_ned_m.copy(), yaw_rad=ref0.yaw_rad)
    # precomputed setpoints: step k is commanded with the reference at the start of the step
    sps = [hover_sp] * n_hover + [figure_eight_reference((k - n_hover) * dt) for k in range(n_hover, n)]
    sim = Simulator(p, rate_hz=rate_hz, controller_rate_hz=controller_rate_hz, initial_state=start)
    sim.arm()
    step = sim.step
    t0 = time.perf_counter()
    for sp in sps:
        step(sp)
    wall = time.perf_counter() - t0
    # tracking check on the same run is not possible without slowing it; do a short separate lap
    return {"sim_s": n * dt, "wall_s": wall, "rtf": (n * dt) / wall, "us_per_step": wall / n * 1e6}


def _stream_setpoints(n_samples: int, stream_hz: float, propagate: bool) -> list[Setpoint]:
    """The figure-eight as a MAVLink stream carries it (pos, vel, acc, yaw, yaw rate at ``stream_hz``); propagated:
    with the time and the feedforward the SITL's autopilot adds (sitl/vehicle/reference.py), else held as received."""
    est = FeedforwardEstimator()
    out = []
    for k in range(n_samples):
        t_k = k / stream_hz
        r = figure_eight_reference(t_k)
        jerk, snap, yaw_acc = est.push(t_k, r.acc_ned_m_s2, r.yaw_rate_rad_s)
        extra = (
            dict(
                jerk_ned_m_s3=jerk,
                snap_ned_m_s4=snap,
                yaw_acc_rad_s2=yaw_acc,
                t_ref_s=t_k,
                horizon_s=REFERENCE_HORIZON_S,
            )
            if propagate
            else {}
        )
        out.append(Setpoint(**{f: getattr(r, f) for f in PVA_YAW}, **extra))
    return out


def _run_stream(seconds: float, propagate: bool, stream_hz: float = 50.0, chunk_steps: int = 5) -> dict:
    """Real-time factor of the SITL's own loop shape: 500 Hz physics, controller at 250 Hz, one setpoint per 10 ms
    chunk (SitlServer's defaults), fed a precomputed 50 Hz figure-eight stream, held or propagated."""
    p = QuadrotorParams()
    sim = Simulator(p, controller_rate_hz=250.0, initial_state=state_on_reference(p, figure_eight_reference(0.0)))
    sim.arm()
    chunk_s = chunk_steps * sim.dt_s
    n_chunks = int(round(seconds / chunk_s))
    stream = _stream_setpoints(int(seconds * stream_hz) + 2, stream_hz, propagate)
    sps = [stream[int(k * chunk_s * stream_hz + 1e-9)] for k in range(n_chunks)]
    step = sim.step
    t0 = time.perf_counter()
    for sp in sps:
        step(sp, chunk_steps)
    wall = time.perf_counter() - t0
    return {"rtf": n_chunks * chunk_s / wall}


def _fig8_error(rate_hz: float, controller_rate_hz: float, seconds: float = 15.0) -> dict:
    p = QuadrotorParams()
    sim = Simulator(
        p,
        rate_hz=rate_hz,
        controller_rate_hz=controller_rate_hz,
        initial_state=state_on_reference(p, figure_eight_reference(0.0)),
    )
    sim.arm()
    e_pos = e_yaw = 0.0
    for _ in range(int(seconds * rate_hz)):
        sim.step(figure_eight_reference(sim.t_s))
        r = figure_eight_reference(sim.t_s)
        st = sim.state
        e_pos = max(e_pos, float(np.linalg.norm(st.pos_ned_m - r.pos_ned_m)))
        e_yaw = max(e_yaw, abs((st.yaw_ned_rad - r.yaw_rad + math.pi) % (2 * math.pi) - math.pi))
    return {"fig8_max_pos_err_m": e_pos, "fig8_max_yaw_err_rad": e_yaw}


def physics(seconds: float = 60.0) -> dict:
    """Physics + controller real-time factor at 500 Hz (controller at 500 Hz and at 250 Hz)."""
    full = _run_physics(seconds, 500.0, 500.0)
    half = _run_physics(seconds, 500.0, 250.0)
    held = _run_stream(seconds, propagate=False)
    prop = _run_stream(seconds, propagate=True)
    return {
        "physics_rtf": round(full["rtf"], 2),
        "rate_hz": 500,
        "controller_rate_hz": 500,
        "physics_us_per_step": round(full["us_per_step"], 1),
        "physics_rtf_controller_250hz": round(half["rtf"], 2),
        "physics_rtf_stream50_held": round(held["rtf"], 2),
        "physics_rtf_stream50_propagated": round(prop["rtf"], 2),
        "physics_stream50_propagated_over_held": round(prop["rtf"] / held["rtf"], 3),
        "physics_sim_s": full["sim_s"],
        "physics_scenario": f"{HOVER_S:.0f} s hover + figure-eight 3.5 m/s peak, no wind, setpoints precomputed",
        **{k: float(f"{v:.3g}") for k, v in _fig8_error(500.0, 500.0).items()},
    }


def _fig8_lap(
    wind=None,
    laps: float = 1.0,
    params: QuadrotorParams | None = None,
    zoh_hz: float | None = None,
    fields: tuple[str, ...] | None = None,
    stream_hz: float | None = None,
    **kw,
) -> tuple[float, float, float]:
    """(max position error m, rms m, max yaw error rad) over `laps` of the figure-eight.

    Default: the full reference every step. `zoh_hz` / `fields`: like MAVLink setpoints, only
    `fields` of the reference, sampled at `zoh_hz` and held in between. `stream_hz`: the MAVLink fields at that
    rate, propagated as the SITL's autopilot does (`_stream_setpoints`)."""
    p = QuadrotorParams()
    sim = Simulator(params or p, wind, initial_state=state_on_reference(p, figure_eight_reference(0.0)), **kw)
    sim.arm()
    n = int(laps * figure_eight_period_s() / sim.dt_s)
    div = 1 if zoh_hz is None else int(round(sim.rate_hz / zoh_hz))
    stream = None
    if stream_hz is not None:
        div = int(round(sim.rate_hz / stream_hz))
        stream = _stream_setpoints(n // div + 2, stream_hz, propagate=True)
    e_max = e_sq = y_max = 0.0
    sp = None
    for k in range(n):
        if k % div == 0:
            sp = figure_eight_reference(sim.t_s) if stream is None else stream[k // div]
            if fields is not None:
                sp = Setpoint(**{f: getattr(sp, f) for f in fields})
        sim.step(sp)
        r = figure_eight_reference(sim.t_s)
        st = sim.state
        e = float(np.linalg.norm(st.pos_ned_m - r.pos_ned_m))
        e_max, e_sq = max(e_max, e), e_sq + e * e
        y_max = max(y_max, abs((st.yaw_ned_rad - r.yaw_rad + math.pi) % (2 * math.pi) - math.pi))
    return e_max, math.sqrt(e_sq / n), y_max


def _wind5():
    from sitl.vehicle.config import load_wind

    return load_wind(
        os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs", "wind_5ms.yaml")
    )


def tracking() -> dict:
    """Hover, step and figure-eight tracking figures (the ones quoted in docs/sitl_vehicle.md)."""
    p = QuadrotorParams()
    out: dict = {}
    # hover: take off from the ground to (1, -2, -5), settle 8 s, max error over the next 2 s
    sim = Simulator(p)
    sim.arm()
    target = np.array([1.0, -2.0, -5.0])
    sim.step(Setpoint(pos_ned_m=target, yaw_rad=0.3), 4000)
    err = []
    for _ in range(1000):
        sim.step(Setpoint(pos_ned_m=target, yaw_rad=0.3))
        err.append(float(np.linalg.norm(sim.state.pos_ned_m - target)))
    out["hover_max_err_m"] = max(err)
    # the same hover in 5 m/s wind + gusts (no integrator: the steady wind drag is a steady error)
    sim = Simulator(p, _wind5(), initial_state=state_on_reference(p, Setpoint(pos_ned_m=target, yaw_rad=0.3)))
    sim.arm()
    sim.step(Setpoint(pos_ned_m=target, yaw_rad=0.3), 2500)
    err = []
    for _ in range(5000):
        sim.step(Setpoint(pos_ned_m=target, yaw_rad=0.3))
        err.append(float(np.linalg.norm(sim.state.pos_ned_m - target)))
    out["hover_wind5_gusts_max_err_m"] = max(err)
    out["hover_wind5_gusts_mean_err_m"] = sum(err) / len(err)
    # step 2 m north, 1 m up from hover
    start = state_on_reference(p, Setpoint(pos_ned_m=np.array([0.0, 0.0, -5.0]), yaw_rad=0.0))
    sim = Simulator(p, initial_state=start, truth_log=True)
    sim.arm()
    sim.step(Setpoint(pos_ned_m=np.array([2.0, 0.0, -6.0]), yaw_rad=0.0), 3000)
    log = sim.truth_log.as_arrays()
    pos, t = log["pos_ned_m"], log["t_s"]
    out["step_overshoot_north_m"] = float(pos[:, 0].max() - 2.0)
    out["step_overshoot_up_m"] = float(-6.0 - pos[:, 2].min())
    far = np.linalg.norm(pos - [2.0, 0.0, -6.0], axis=1) > 0.05
    out["step_settle_5cm_s"] = float(t[np.nonzero(far)[0][-1] + 1]) if far.any() else 0.0
    # figure-eight, 3.5 m/s peak, yaw = 0.5 sin(w t)
    wind5 = _wind5()
    cases = {
        "fig8_no_wind": {},
        "fig8_no_wind_ctrl250": {"controller_rate_hz": 250.0},
        "fig8_wind5_gusts": {"wind": wind5},
        "fig8_wind5_gusts_2laps": {"wind": wind5, "laps": 2.0},
        "fig8_no_wind_model_mismatch": {
            "params": QuadrotorParams(
                mass_kg=2.6,
                inertia_kg_m2=(0.033, 0.033, 0.06),
                drag_coeff_frd_n_per_m_s=(0.325, 0.325, 0.39),
                motor_time_constant_s=0.04,
            ),
            "controller_params": p,
        },
        "fig8_no_wind_zoh50_pos_vel_acc_yaw_rate": {"zoh_hz": 50.0, "fields": PVA_YAW},
        "fig8_no_wind_zoh20_pos_vel_acc_yaw_rate": {"zoh_hz": 20.0, "fields": PVA_YAW},
        "fig8_no_wind_zoh50_pos_vel_yaw": {"zoh_hz": 50.0, "fields": ("pos_ned_m", "vel_ned_m_s", "yaw_rad")},
        "fig8_no_wind_stream50_propagated": {"stream_hz": 50.0, "controller_rate_hz": 250.0},
        "fig8_no_wind_stream20_propagated": {"stream_hz": 20.0, "controller_rate_hz": 250.0},
        "fig8_no_wind_no_drag_comp": {"gains": ControllerGains(drag_compensation=False)},
        "fig8_no_wind_estimate_noise": {"estimate_noise": NOISE},
        "fig8_no_wind_estimate_noise_lag_lead": {
            "estimate_noise": NOISE,
            "gains": ControllerGains(motor_lag_compensation=True),
        },
    }
    for name, kw in cases.items():
        e_max, e_rms, y_max = _fig8_lap(**kw)
        out[f"{name}_max_err_m"] = e_max
        out[f"{name}_rms_err_m"] = e_rms
        out[f"{name}_max_yaw_err_rad"] = y_max
    return {k: float(f"{v:.3g}") for k, v in out.items()}


def sitl_rtf(seconds: float = 60.0) -> dict:
    """Whole SITL (physics + PX4-flavour autopilot + MAVLink telemetry at the default rates over real UDP to a
    draining pymavlink-free reader), speed-up unlimited: armed, taken off (over MAVLink) and hovering.
    RTF = sim time / wall time of the loop (owner: sitl/server.py)."""
    import socket
    import threading

    from mavshared.mavlink import common as mavlink2
    from sitl.server import SitlServer

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.2)
    counts = {"datagrams": 0}
    done = threading.Event()

    def drain():
        while not done.is_set():
            try:
                rx.recvfrom(65535)
                counts["datagrams"] += 1
            except OSError:
                pass

    th = threading.Thread(target=drain, daemon=True)
    th.start()
    srv = SitlServer(autopilot="px4", speedup=math.inf, out=f"udp:127.0.0.1:{rx.getsockname()[1]}")
    srv.start()
    srv.wait_ready()
    gcs = mavlink2.MAVLink(None, srcSystem=245, srcComponent=190)
    addr = srv.local_address
    while not srv.autopilot.px4_armable:  # PX4 refuses arming before its estimate is ready (3.8 s of its clock)
        time.sleep(0.01)
    rx.sendto(gcs.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs), ("127.0.0.1", addr[1]))
    rx.sendto(gcs.command_long_encode(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 20.0).pack(gcs), ("127.0.0.1", addr[1]))
    t_wall0, t_sim0, n0, sent0 = time.perf_counter(), srv.sim_time_s, counts["datagrams"], srv.endpoint.packets_out
    while srv.sim_time_s - t_sim0 < seconds:
        time.sleep(0.05)
    wall = time.perf_counter() - t_wall0
    sim = srv.sim_time_s - t_sim0
    n = counts["datagrams"] - n0
    sent = srv.endpoint.packets_out - sent0
    airborne = not srv.autopilot.landed
    srv.stop()
    done.set()
    th.join(1.0)
    rx.close()
    return {
        "sitl_rtf": round(sim / wall, 2),
        "sitl_rtf_sim_s": round(sim, 1),
        "sitl_rtf_msgs_sent_per_sim_s": round(sent / sim, 1),
        "sitl_rtf_msgs_received_per_sim_s": round(n / sim, 1),
        "sitl_rtf_airborne": airborne,
        "sitl_rtf_scenario": "px4 flavour, default telemetry rates, arm + takeoff to 10 m then hover, speedup max",
    }


SECTIONS = {"physics": physics, "tracking": tracking, "sitl_rtf": sitl_rtf}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds for the physics RTF")
    ap.add_argument("--sections", default=",".join(SECTIONS), help=f"comma-separated subset of {list(SECTIONS)}")
    args = ap.parse_args(argv)
    out: dict = {"python": platform.python_version(), "cpu_count": os.cpu_count()}
    for name in args.sections.split(","):
        fn = SECTIONS[name.strip()]
        out.update(fn(args.seconds) if name.strip() in ("physics", "sitl_rtf") else fn())
    # further sections (e.g. "sitl_rtf": the whole SITL with MAVLink) are added to SECTIONS
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
