"""A real autopilot flown offboard with images: a fresh PX4 SIH or ArduCopter SITL (harness/real_sitl.py, its own
network namespace), ``sitl camera`` on its camera link (PX4's onboard link, ArduCopter's SERIAL1: as
tests/test_real_camera.py flies it) and ``mission fly --connect``, each a process of its own in that namespace."""

from __future__ import annotations

import sys
from pathlib import Path

from mission.flight.session.sitl_process import REPO

#: ArduCopter's RC mode switch can put it back in STABILIZE in its first minute (FLTMODE from copter.parm): fly after
ARDUPILOT_SETTLED_MS = 60_000


def wait_vehicle_time(ap, ms: int) -> None:
    """Until the vehicle's clock (time_boot_ms of its telemetry) reaches ``ms``: ArduCopter's RC mode switch can put
    it back in STABILIZE in its first minute (tests/test_real_camera.py ARDUPILOT_SETTLED_MS)."""
    import time

    from mavshared.mavlink import mavutil

    with ap.ns.entered():
        conn = mavutil.mavlink_connection(ap.url, source_system=255, source_component=190)
    try:
        conn.mav.request_data_stream_send(1, 1, 0, 10, 1)
        deadline = time.monotonic() + 300.0
        while time.monotonic() < deadline:
            m = conn.recv_match(type=["SYSTEM_TIME", "GLOBAL_POSITION_INT", "ATTITUDE"], blocking=True, timeout=1.0)
            if m is not None and m.time_boot_ms >= ms:
                return
        raise RuntimeError(f"the vehicle's clock did not reach {ms} ms")
    finally:
        conn.close()


def fly_real_imaging(plan_dir: Path, flavour: str, speed: float, log: Path, timeout_s: float = 1800.0) -> dict:
    """``mission fly --connect`` on a freshly booted real autopilot with ``sitl camera`` on its camera link (as
    tests/test_real_camera.py flies it), both in the vehicle's network namespace."""
    import os
    import subprocess
    import threading

    from harness.fidelity import _report
    from harness.real_sitl import RealAutopilot, wait_heartbeat
    from mission.flight.stream.setpoints import takeoff_ground_lla
    from mission.planning.plan_io import load_plan

    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with RealAutopilot(flavour, speed=speed, home=takeoff_ground_lla(load_plan(plan_dir))) as ap:
        wait_heartbeat(ap)
        cam = ap.ns.popen(
            [sys.executable, "-m", "sitl.cli", "camera", "--autopilot", flavour],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        ready = threading.Event()
        lines: list[str] = []

        def read() -> None:
            for line in cam.stdout:
                lines.append(line)
                if "Ctrl-C to stop" in line:
                    ready.set()
            ready.set()

        threading.Thread(target=read, daemon=True).start()
        try:
            if not ready.wait(90.0) or cam.poll() is not None:
                raise RuntimeError(f"sitl camera did not start: {''.join(lines)[-500:]}")
            if flavour == "ardupilot":
                wait_vehicle_time(ap, ARDUPILOT_SETTLED_MS)
            argv = [sys.executable, "-m", "mission", "fly", str(plan_dir), "--connect", ap.url, "--json"]
            argv += ["--speedup", f"{speed:g}", "--log", str(log)]
            r = ap.ns.run(argv, capture_output=True, text=True, env=env, cwd=REPO, timeout=timeout_s)
        finally:
            cam.terminate()
            try:
                cam.wait(10)
            except subprocess.TimeoutExpired:
                cam.kill()
        return _report(r)
