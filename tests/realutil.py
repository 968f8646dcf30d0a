"""Shared helpers for the tests against the real autopilots (PX4 SIH, ArduCopter SITL) of ../shared/autopilots."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from harness.fidelity import short_crane_config
from harness.real_sitl import RealAutopilot, unavailable_reason

REPO = Path(__file__).resolve().parents[1]
#: the issue's speed-up for the real vehicles
REAL_SPEED = 5.0
FLAVOURS = ("px4", "ardupilot")
#: tracking max error (m) of the real autopilots on a short plan (two viewpoints of the default crane), with margin
#: (docs/flight.md): the bound for them and for the built-in SITL's autopilot-true flavours, which predict them.
#: With the default position feedback (PX4; 2026-12-22, L9 -> R9, 3 fresh boots each): real 0.345-0.355 m (0.66-1.08
#: without), built-in 0.27-0.33 m. ArduCopter flies without it by default: real 0.163 m on this plan (2026-12-18)
REAL_SHORT_PLAN_MAX_ERROR_M = {"px4": 0.7, "ardupilot": 0.3}


def require(flavour: str) -> None:
    """Skip (with the reason) when ``flavour``'s real SITL cannot run on this machine."""
    why = unavailable_reason(flavour)
    if why:
        pytest.skip(why)


def short_config(tmp_path: Path, names: tuple[str, ...]) -> Path:
    """The default crane with only ``names`` as vulnerable points, visited in that order."""
    return short_crane_config(tmp_path / "short.yaml", names)


def plan_short(tmp_path: Path, names: tuple[str, ...] = ("L9", "L8")) -> Path:
    """``mission plan`` of a short config; returns the plan directory."""
    out = tmp_path / "plan"
    r = subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(short_config(tmp_path, names)), "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert r.returncode == 0, r.stderr
    return out


def mission_cli(
    ap: RealAutopilot, *argv: str, timeout_s: float = 300.0, url: str | None = None
) -> subprocess.CompletedProcess:
    """``mission ARGV --connect URL`` run inside the vehicle's network namespace (URL: the vehicle's, or ``url``)."""
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return ap.ns.run(
        [sys.executable, "-m", "mission", *argv, "--connect", url or ap.url],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=REPO,
        env=env,
    )


def json_out(r: subprocess.CompletedProcess) -> dict:
    """The JSON of a command that ran to its end: exit 0, or 3 (EXIT_VIOLATIONS: flown, with ``violations`` listed,
    which the caller checks as it needs)."""
    assert r.returncode in (0, 3), f"exit {r.returncode}: {r.stderr[-3000:]}"
    out = json.loads(r.stdout)
    assert (r.returncode == 3) == bool(out.get("violations")), (r.returncode, out.get("violations"))
    return out


#: parameters a crew sets for images, per autopilot (docs/field_guide.md): ArduCopter's own servo camera driver
#: (confirmed by CAMERA_FEEDBACK) for AUTO; PX4 needs none (its navigator sends captures to the MAVLink camera)
CAMERA_PARAMS: dict[str, dict] = {"ardupilot": {"SERVO9_FUNCTION": 10}}


@contextlib.contextmanager
def start_camera(ap: RealAutopilot):
    """``sitl camera`` on the vehicle's camera link for the body of the ``with``."""
    proc = start_camera_process(ap)
    try:
        yield proc
    finally:
        stop_camera_process(proc)


def start_camera_process(ap: RealAutopilot) -> subprocess.Popen:
    """``sitl camera --autopilot F`` in the vehicle's namespace, on its default link; returns once it is on the link
    (its start-up is wall time, a loaded machine's, not the vehicle's)."""
    proc = ap.ns.popen(
        [sys.executable, "-m", "sitl.cli", "camera", "--autopilot", ap.flavour],
        env={**os.environ, "PYTHONPATH": str(REPO)},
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

    proc.lines = lines
    proc.reader = threading.Thread(target=read, daemon=True)
    proc.reader.start()
    ok = ready.wait(90.0) and proc.poll() is None
    assert ok, f"sitl camera did not start: {''.join(lines)[-1000:]}\n{ap.flavour} console:\n{ap.console()[-1500:]}"
    return proc


def stop_camera_process(proc: subprocess.Popen) -> str:
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    proc.reader.join(5)
    return "".join(proc.lines)
