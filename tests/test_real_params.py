"""The built-in SITL's parameter tables (sitl/autopilot/param_table.py) against the real binaries of ../shared/autopilots:
every parameter either flavour serves must have the real vehicle's default, as the real one answers PARAM_REQUEST_READ
through our client's own reading path (VehicleSession.read_params, PX4's bytewise integers decoded).

A table entry copied from a parameter reference rather than the vehicle was wrong before this test (2026-12-24):
PX4's multicopter defaults (rc.mc_defaults) set NAV_ACC_RAD 2 and RTL_RETURN_ALT 30 over the parameters' own 10 and 60,
and v1.16 has MPC_YAWRAUTO_MAX 60 and MPC_YAW_MODE where MIS_YAWMODE was. Exceptions, each for a stated reason:
SIM_SP_PROPAGATE is the built-in SITL's own; PX4's posix start script sets COM_OF_LOSS_T to the speed-up x 1 s.

Skipped (with the reason) only where `harness.real_sitl.unavailable_reason` says the real SITL cannot run here.
"""

from __future__ import annotations

import math

import pytest
from realutil import REAL_SPEED, require

from harness.real_sitl import RealAutopilot, wait_heartbeat
from mission.flight.report.flightlog import FlightLog
from mission.flight.session.connect import connect
from mission.flight.session.flight_options import FlightOptions
from mission.flight.session.session import start_session
from sitl.autopilot.param_table import AP_PARAMS, PX4_PARAMS

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots

TABLES = {"px4": PX4_PARAMS, "ardupilot": AP_PARAMS}
BUILT_IN_ONLY = {"SIM_SP_PROPAGATE"}  # the built-in SITL's setpoint propagation switch (docs/sitl.md)
#: what the real SITL's start script sets instead of the default: ../shared/autopilots/px4-sih/etc/init.d-posix/rcS
#: "COM_OF_LOSS_T set to $PX4_SIM_SPEED_FACTOR * 1.0" (a real vehicle, at speed 1, keeps the table's 1 s)
SITL_SCRIPT = {"px4": {"COM_OF_LOSS_T": lambda default: default * REAL_SPEED}, "ardupilot": {}}


@pytest.mark.timeout(240)
@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_the_built_in_flavour_serves_the_real_defaults(flavour):
    require(flavour)
    table = TABLES[flavour]
    names = sorted(set(table) - BUILT_IN_ONLY)
    with RealAutopilot(flavour, speed=REAL_SPEED) as ap:
        if flavour == "px4":  # PX4 boots on its own; ArduCopter waits for its first TCP client
            wait_heartbeat(ap)
        with ap.ns.entered():
            link = connect(ap.url, flavour=flavour, timeout_s=60.0)
        try:
            session = start_session(
                link, FlightLog.create(None), FlightOptions(speedup_hint=REAL_SPEED), lambda text: None, "parameters"
            )
            real = session.read_params(names, timeout_s=60.0)  # of the vehicle's clock
        finally:
            link.close()
    missing = [n for n in names if n not in real]
    assert not missing, f"the real {flavour} has no parameter {', '.join(missing)}"
    want = {n: SITL_SCRIPT[flavour].get(n, lambda d: d)(float(table[n][0])) for n in names}
    differ = {n: (real[n], want[n]) for n in names if not math.isclose(real[n], want[n], rel_tol=1e-5, abs_tol=1e-6)}
    assert not differ, f"real vs built-in default: {differ}"
