"""The pre-flight camera check (mission/flight/session/camera_check.py): a vehicle that will not take the images is
refused in one line before it arms, naming what to set; `--no-camera` flies without asking for images or judging
them. The built-in SITL in its own process, as a crew's vehicle (`sitl serve`, `mission fly --connect`); the real
autopilots: tests/test_real_camera.py."""

from __future__ import annotations

import subprocess
import sys

import pytest
from realutil import plan_short

from mission.flight.report.flightlog import FlightLog
from mission.flight.session.sitl_process import SITL_CAMERA_PARAMS, SitlProcess, project_env
from mission.flight.stream.setpoints import takeoff_ground_lla
from mission.planning.plan_io import load_plan

REPO = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    return plan_short(tmp_path_factory.mktemp("camera_check"), ("L9", "L8"))


def _fly(plan_dir, flavour: str, log, *args: str, camera: bool = True, params=None, upload: bool = False):
    with SitlProcess(flavour, 5.0, takeoff_ground_lla(load_plan(plan_dir)), params=params, camera=camera) as sitl:
        if upload:
            up = subprocess.run(
                [sys.executable, "-m", "mission", "upload", str(plan_dir), "--connect", sitl.url, "--end", "land"],
                capture_output=True,
                text=True,
                cwd=REPO,
                env=project_env(),
                timeout=120,
            )
            assert up.returncode == 0, up.stderr
        return subprocess.run(
            [
                sys.executable,
                "-m",
                "mission",
                "fly",
                str(plan_dir),
                "--connect",
                sitl.url,
                "--speedup",
                "5",
                "--log",
                str(log),
                *args,
            ],
            capture_output=True,
            text=True,
            cwd=REPO,
            env=project_env(),
            timeout=300,
        )


def _never_armed(log_path) -> bool:
    return not any(r["armed"] for r in FlightLog.load(log_path).of("mode"))


@pytest.mark.parametrize(
    "flavour,mode,camera,params,names",
    [
        ("px4", "offboard", False, None, "MAVLink camera"),
        ("ardupilot", "offboard", True, None, "CAM1_TYPE"),
        ("ardupilot", "auto", True, None, "CAM1_TYPE"),
    ],
)
def test_a_vehicle_without_a_camera_is_refused_before_it_arms(plan_dir, tmp_path, flavour, mode, camera, params, names):
    log = tmp_path / "f.jsonl"
    r = _fly(plan_dir, flavour, log, "--mode", mode, camera=camera, params=params, upload=mode == "auto")
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("mission: error")]
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1 and "no camera" in lines[0] and names in lines[0] and "--no-camera" in lines[0], r.stderr
    assert _never_armed(log)


def test_no_camera_flies_without_asking_for_images_or_judging_them(plan_dir, tmp_path):
    log = tmp_path / "f.jsonl"
    r = _fly(plan_dir, "ardupilot", log, "--no-camera", "--json")
    assert r.returncode in (0, 3), r.stderr
    import json

    rep = json.loads(r.stdout)
    assert rep["images_captured"] == 0 and all(v["reached"] for v in rep["viewpoints"]), rep["viewpoints"]
    assert not [v for v in rep["violations"] if "image" in v], rep["violations"]
    flight = FlightLog.load(log)
    assert flight.meta["camera"] == "none (--no-camera)"
    assert not [e for e in flight.of("event") if e.get("text") == "capture request"]


def test_a_vehicle_with_its_camera_driver_says_how_it_takes_the_images(plan_dir, tmp_path):
    """ArduPilot with CAM1_TYPE 1 (as a crew sets it): the check passes, says so and logs it; one image per viewpoint."""
    log = tmp_path / "f.jsonl"
    r = _fly(plan_dir, "ardupilot", log, "--json", params=SITL_CAMERA_PARAMS["ardupilot"])
    assert r.returncode in (0, 3), r.stderr
    assert "camera: ArduPilot camera driver (CAM1_TYPE 1)" in r.stderr
    assert FlightLog.load(log).meta["camera"].startswith("ArduPilot camera driver (CAM1_TYPE 1)")
