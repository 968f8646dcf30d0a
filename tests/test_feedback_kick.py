"""The client-side feedback, on by default, brings the vehicle back after a kick and stays there (tests/kickflight.py:
the held position stepped 0.3 m down, then 1.0 m north). With the velocity form on ArduCopter, a 0.3 m kick became a
vertical limit cycle: 1.76 m peak to peak on the real ArduCopter, 1.93 m on the built-in flavour, undamped
(position_feedback.py). Built-in SITLs for both autopilots here; the real ArduCopter, where it was found: test_real_kick.py."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from realutil import REPO

from mission.flight.session.sitl_process import SitlProcess
from sitl.vehicle_setup import DEFAULT_HOME

KICK = [sys.executable, str(REPO / "tests" / "kickflight.py")]
#: what a settled hold may still move over its last 10 s (m, peak to peak, estimate): ArduCopter's estimate is steady
#: (0.00 m built-in); PX4's wanders as real PX4 SIH's does (built-in flavour 0.1-0.2 m, real 0.2-0.25 m)
SETTLED_PEAK_TO_PEAK_M = {"ardupilot": 0.1, "px4": 0.4}


def check_kicks(out: dict, flavour: str) -> None:
    assert out["flavour"] == flavour
    for kick in out["kicks"]:
        assert kick["settled_peak_to_peak_m"] <= SETTLED_PEAK_TO_PEAK_M[flavour], out
        assert kick["overshoot_m"] <= kick["step_m"], out  # a damped return, not a swing as large as the kick


@pytest.mark.timeout(300)
@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_the_default_feedback_settles_after_a_kick_on_the_built_in_sitl(flavour):
    with SitlProcess(flavour, 5.0, DEFAULT_HOME) as sitl:
        r = subprocess.run([*KICK, sitl.url], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    check_kicks(json.loads(r.stdout), flavour)
