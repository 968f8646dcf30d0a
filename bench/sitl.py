"""SITL benchmarks. Prints one JSON object.

    python bench/sitl.py [--seconds 60]

Sections (one function each, `main()` assembles the dict):
* physics: real-time factor of RK4 physics + SE(3) controller at 500 Hz, no MAVLink:
  5 s hover then the 3.5 m/s figure-eight for the rest, reference setpoints precomputed (so the
  figure is the simulator's cost, not the reference generator's). RTF = sim time / wall time.
  Also with the controller at 250 Hz (zero-order hold), and the figure-eight tracking error.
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

import numpy as np  # noqa: E402

from sitl.dynamics import QuadrotorParams, VehicleState  # noqa: E402
from sitl.simulator import Setpoint, Simulator, figure_eight_reference, state_on_reference  # noqa: E402

HOVER_S = 5.0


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


def _fig8_error(rate_hz: float, controller_rate_hz: float, seconds: float = 15.0) -> dict:
    p = QuadrotorParams()
    sim = Simulator(p, rate_hz=rate_hz, controller_rate_hz=controller_rate_hz,
                    initial_state=state_on_reference(p, figure_eight_reference(0.0)))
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
    return {
        "physics_rtf": round(full["rtf"], 2),
        "rate_hz": 500,
        "controller_rate_hz": 500,
        "physics_us_per_step": round(full["us_per_step"], 1),
        "physics_rtf_controller_250hz": round(half["rtf"], 2),
        "physics_sim_s": full["sim_s"],
        "physics_scenario": f"{HOVER_S:.0f} s hover + figure-eight 3.5 m/s peak, no wind, setpoints precomputed",
        **{k: float(f"{v:.3g}") for k, v in _fig8_error(500.0, 500.0).items()},
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds for the physics RTF")
    args = ap.parse_args(argv)
    out: dict = {"python": platform.python_version(), "cpu_count": os.cpu_count()}
    out.update(physics(args.seconds))
    # further sections (e.g. "sitl_rtf": the whole SITL with MAVLink) are added here
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
