"""The built-in SITL as ``mission fly --sitl`` and ``mission demo`` start it: home at the plan's take-off point,
the vehicle's camera set up, optionally in wind (a process of its own, or in this one for tests)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from mavshared.errors import MissionError

DEFAULT_SITL_SPEEDUP = 5.0
#: telemetry the built-in SITL's PX4 flavour streams by default that no flight here reads (ATTITUDE_QUATERNION,
#: ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED, VFR_HUD, GPS_RAW_INT, BATTERY_STATUS): switched off when the SITL
#: runs in our process, where every message parsed is time the shared interpreter lock does not give the stream
SITL_QUIET_STREAMS = (31, 83, 85, 74, 24, 147)
REPO_ROOT = Path(__file__).resolve().parents[2]


def config_path(name: str) -> Path:
    p = Path(name)
    if p.exists():
        return p
    q = REPO_ROOT / name
    if q.exists():
        return q
    raise MissionError(f"config: {name}: no such file", exit_code=2)


def sitl_process(
    plan,
    flavour: str,
    speedup: float,
    *,
    wind: bool = False,
    fidelity: str = "autopilot",
    truth_log: Path | None = None,
    signing_key: bytes | None = None,
):
    """The built-in SITL as ``sitl serve`` in a process of its own, home at the plan's take-off point (not started:
    ``.start()``, or use it as a context manager). Wind: ``configs/wind_5ms.yaml``. ``signing_key``: it signs."""
    from mission.flight.setpoints import takeoff_ground_lla
    from mission.flight.sitl_process import SITL_CAMERA_PARAMS, SitlProcess

    return SitlProcess(
        flavour,
        speedup,
        takeoff_ground_lla(plan),
        fidelity=fidelity,
        truth_log=truth_log,
        wind_path=config_path("configs/wind_5ms.yaml") if wind else None,
        params=SITL_CAMERA_PARAMS.get(flavour),  # the vehicle's camera, as a crew sets it up
        signing_key=signing_key,
    )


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
    controller and vehicle, sitl/px4_model.py / sitl/ardupilot_model.py) or "ideal" (the paper's controller)."""
    from mission.flight.setpoints import takeoff_ground_lla
    from mission.flight.sitl_process import SITL_CAMERA_PARAMS
    from sitl.server import SitlServer

    if not (speedup > 0) or not math.isfinite(speedup):
        raise MissionError(f"--speedup: {speedup} must be a finite number > 0", exit_code=2)
    from mission.flight.sitl_process import free_udp_port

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
