"""The kick of tests/kickflight.py on the real ArduCopter, where the velocity form's limit cycle was found
(1.76 m peak to peak after a 0.3 m kick): the default feedback brings it back and stays (test_feedback_kick.py)."""

from __future__ import annotations

import json

import pytest
from realutil import require
from test_feedback_kick import KICK, check_kicks

from harness.real_sitl import RealAutopilot

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots


@pytest.mark.timeout(400)
def test_the_default_feedback_settles_after_a_kick_on_the_real_arducopter():
    require("ardupilot")
    with RealAutopilot("ardupilot", speed=5.0) as ap:
        r = ap.ns.run([*KICK, ap.url], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    check_kicks(json.loads(r.stdout), "ardupilot")
