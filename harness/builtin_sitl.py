"""The built-in SITL in the test's own process, for tests that look inside the vehicle (its mission store, its true
state); flights in the product start it as a process of its own (``mission/commands/builtin_sitl.py``)."""

from __future__ import annotations

import math
import sys

from mavshared.errors import MissionError
from mission.commands.builtin_sitl import config_path
from mission.flight.session.sitl_process import SITL_CAMERA_PARAMS, free_udp_port
from mission.flight.stream.setpoints import takeoff_ground_lla
from sitl.server import SitlServer


def start_sitl(
    plan,
    flavour: str,
    speedup: float,
    *,
    wind: bool = False,
    seed: int = 0,
    ekf_ready_delay_s: float = 2.0,
    truth_log: bool = False,
    fidelity: str = "autopilot",
):
    """The built-in SITL in this process, home at the plan's take-off point; returns (server, connection string).
    For tests that look inside the vehicle (its mission store, its true state); flights use ``sitl_process``.

    Wind: ``configs/wind_5ms.yaml`` (5 m/s steady + gusts). The vehicle's camera: SITL_CAMERA_PARAMS. ``fidelity``: "autopilot" (the flavour's real
    controller and vehicle, sitl/autopilot/px4/model.py / sitl/autopilot/ardupilot/model.py) or "ideal" (the paper's controller)."""
    if not (speedup > 0) or not math.isfinite(speedup):
        raise MissionError(f"--speedup: {speedup} must be a finite number > 0", exit_code=2)
    port = free_udp_port()
    url = f"udp:127.0.0.1:{port}"
    srv = SitlServer(
        autopilot=flavour,
        speedup=speedup,
        out=url,
        home=takeoff_ground_lla(plan),
        seed=seed,
        ekf_ready_delay_s=ekf_ready_delay_s,
        truth_log=truth_log,
        params=SITL_CAMERA_PARAMS.get(flavour),
        wind_path=config_path("configs/wind_5ms.yaml") if wind else None,
        fidelity=fidelity,
    )
    # the SITL thread and ours share the interpreter lock: hand it over every 1 ms (default 5 ms), or a setpoint
    # due while the physics runs waits up to 5 ms of wall time, i.e. 5 * speedup ms of simulated time
    sys.setswitchinterval(0.001)
    srv.start()
    if not srv.wait_ready(10.0):
        srv.stop()
        raise MissionError("the built-in SITL did not start within 10 s")
    return srv, url
