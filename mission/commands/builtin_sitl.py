"""The built-in SITL as ``mission fly --sitl`` and ``mission demo`` start it: a process of its own, home at the plan's
take-off point, the vehicle's camera set up, optionally in wind."""

from __future__ import annotations

from pathlib import Path

from mavshared.errors import MissionError

DEFAULT_SITL_SPEEDUP = 5.0
#: telemetry the built-in SITL's PX4 flavour streams by default that no flight here reads (ATTITUDE_QUATERNION,
#: ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED, VFR_HUD, BATTERY_STATUS): switched off when the SITL
#: runs in our process, where every message parsed is time the shared interpreter lock does not give the stream
SITL_QUIET_STREAMS = (31, 83, 85, 74, 147)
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
    seed: int = 0,
):
    """The built-in SITL as ``sitl serve`` in a process of its own, home at the plan's take-off point (not started:
    ``.start()``, or use it as a context manager). Wind: ``configs/wind_5ms.yaml``. ``signing_key``: it signs.
    ``seed``: its random processes (the PX4 flavour's estimate error, the gusts)."""
    from mission.flight.session.sitl_process import SITL_CAMERA_PARAMS, SitlProcess
    from mission.flight.stream.setpoints import takeoff_ground_lla

    return SitlProcess(
        flavour,
        speedup,
        takeoff_ground_lla(plan),
        fidelity=fidelity,
        truth_log=truth_log,
        wind_path=config_path("configs/wind_5ms.yaml") if wind else None,
        params=SITL_CAMERA_PARAMS.get(flavour),  # the vehicle's camera, as a crew sets it up
        signing_key=signing_key,
        seed=seed,
    )
