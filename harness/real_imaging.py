"""A real autopilot flown offboard with images: a fresh PX4 SIH or ArduCopter SITL (harness/real_sitl.py, its own
network namespace), ``sitl camera`` on its camera link (PX4's onboard link, ArduCopter's SERIAL1: as
tests/test_real_camera.py flies it) and ``mission fly --connect``, each a process of its own in that namespace."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

from mission.flight.session.sitl_process import REPO, project_env

#: ArduCopter's RC mode switch can put it back in STABILIZE in its first minute (FLTMODE from copter.parm): fly after
ARDUPILOT_SETTLED_MS = 60_000


def start_camera(ap, timeout_wall_s: float = 90.0) -> subprocess.Popen:
    """``sitl camera --autopilot F`` in the vehicle's network namespace, on its default camera link; returns once it
    says it is on the link (its start-up is wall time, a loaded machine's, not the vehicle's). Its output is kept in
    ``proc.lines`` (``stop_camera`` returns it)."""
    proc = ap.ns.popen(
        [sys.executable, "-m", "sitl.cli", "camera", "--autopilot", ap.flavour],
        env=project_env(),
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if "Ctrl-C to stop" in line:
                ready.set()
        ready.set()

    proc.lines = lines  # type: ignore[attr-defined]
    proc.reader = threading.Thread(target=read, daemon=True)  # type: ignore[attr-defined]
    proc.reader.start()  # type: ignore[attr-defined]
    if not ready.wait(timeout_wall_s) or proc.poll() is not None:
        proc.kill()
        raise RuntimeError(f"sitl camera did not start on the {ap.flavour} vehicle: {''.join(lines)[-1000:]}")
    return proc


def stop_camera(proc: subprocess.Popen) -> str:
    """Stop a ``start_camera`` process; what it printed."""
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    proc.reader.join(5)  # type: ignore[attr-defined]
    return "".join(proc.lines)  # type: ignore[attr-defined]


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


def fly_real_imaging(
    plan_dir: Path, flavour: str, speed: float, log: Path, timeout_s: float = 1800.0, beside=None
) -> dict:
    """``mission fly --connect`` on a freshly booted real autopilot with ``sitl camera`` on its camera link (as
    tests/test_real_camera.py flies it), both in the vehicle's network namespace. ``beside(ap)``: a process started
    before the flight and terminated after it (bench/px4_truth.py's recorder of SIH's ground truth)."""
    from harness.fidelity import _report
    from harness.real_sitl import RealAutopilot, wait_heartbeat
    from mission.flight.stream.setpoints import takeoff_ground_lla
    from mission.planning.plan_io import load_plan

    with RealAutopilot(flavour, speed=speed, home=takeoff_ground_lla(load_plan(plan_dir))) as ap:
        wait_heartbeat(ap)
        cam = start_camera(ap)
        other = beside(ap) if beside is not None else None
        try:
            if flavour == "ardupilot":
                wait_vehicle_time(ap, ARDUPILOT_SETTLED_MS)
            argv = [sys.executable, "-m", "mission", "fly", str(plan_dir), "--connect", ap.url, "--json"]
            argv += ["--speedup", f"{speed:g}", "--log", str(log)]
            r = ap.ns.run(argv, capture_output=True, text=True, env=project_env(), cwd=REPO, timeout=timeout_s)
        finally:
            stop_camera(cam)
            if other is not None:
                other.terminate()
                other.wait(5)
        return _report(r)
