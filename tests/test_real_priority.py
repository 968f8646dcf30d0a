"""What runs in a real vehicle's network namespace runs at the suite's priority (the vehicle and its clients)."""

from __future__ import annotations

import os
import threading

import pytest
from realutil import require

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots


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
