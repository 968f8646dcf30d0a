"""The product as the first client of a freshly booted real autopilot: readiness, mode before and after arming."""

from __future__ import annotations

import os
import threading

import pytest
from realutil import REAL_SPEED, json_out, mission_cli, plan_short, require

from harness.real_sitl import RealAutopilot, wait_heartbeat
from mission.flight.report.flightlog import FlightLog

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots

FLYING_MODE = {"px4": "OFFBOARD", "ardupilot": "GUIDED"}


@pytest.mark.timeout(600)
@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_offboard_flight_as_the_first_client_after_boot(flavour, tmp_path):
    """ArduCopter reads its RC mode switch once after boot: it put the vehicle back in STABILIZE right after our
    GUIDED, and it then armed there and refused NAV_TAKEOFF, left armed on the ground. Now the mode is set before
    each arming attempt and checked once armed: the vehicle is never armed in another mode than the flying one."""
    require(flavour)
    plan = plan_short(tmp_path)
    log_path = tmp_path / "flight.jsonl"
    with RealAutopilot(flavour, speed=REAL_SPEED) as ap:
        if flavour == "px4":  # PX4 boots on its own; ArduCopter waits for its first TCP client: us
            wait_heartbeat(ap)
        out = json_out(mission_cli(ap, "fly", str(plan), "--json", "--log", str(log_path), timeout_s=400))
    assert len(out["viewpoints"]) == 2  # how well they were reached: tests/test_real_tracking.py
    log = FlightLog.load(log_path)
    t_airborne = log.event_time("inspection flown")
    armed_modes = {r["name"] for r in log.of("mode") if r["armed"] and r["t"] is not None and r["t"] < t_airborne}
    assert armed_modes == {FLYING_MODE[flavour]}, armed_modes
    assert log.event_time("landed and disarmed") is not None


def test_what_runs_in_a_vehicles_network_runs_at_the_suites_priority(monkeypatch):
    """tests/conftest.py sets CRANE_REAL_NICE: the vehicle and its clients (``Namespace.run``/``popen``) run at that
    priority, a loaded machine's other work behind them; a bad value is one line."""
    require("px4")
    from harness.real_sitl import Namespace

    assert os.environ["CRANE_REAL_NICE"] == "-10"
    with Namespace() as ns:
        assert ns.run(["nice"], capture_output=True, text=True).stdout.strip() == "-10"
        from harness.real_sitl import client_priority

        tid = threading.get_native_id()
        before = os.getpriority(os.PRIO_PROCESS, tid)
        with client_priority():  # an in-process client: this thread, and the threads it starts
            seen = []
            t = threading.Thread(target=lambda: seen.append(os.getpriority(os.PRIO_PROCESS, threading.get_native_id())))
            t.start()
            t.join()
            assert os.getpriority(os.PRIO_PROCESS, tid) == -10 and seen == [-10]
        assert os.getpriority(os.PRIO_PROCESS, tid) == before
        monkeypatch.setenv("CRANE_REAL_NICE", "high")
        with pytest.raises(ValueError, match="CRANE_REAL_NICE: 'high' is not an integer"):
            ns.run(["nice"])
