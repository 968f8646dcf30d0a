"""The real PX4 runs wherever the checkout and the autopilots are: PX4 gets a private /tmp (harness/real_sitl.py), so what
it runs must not be reached through /tmp; where it cannot run, one line says why."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from realutil import require

from harness.real_sitl import RealAutopilot, autopilots_dir, stage_px4, unavailable_reason, wait_heartbeat


def test_px4_kept_under_tmp_boots(tmp_path, monkeypatch):
    """The PX4 folder copied under /tmp (as a checkout under /tmp with its ../shared there has it): the staged tree
    holds copies, not links into /tmp, and the vehicle boots and answers."""
    require("px4")
    root = tmp_path / "autopilots"
    shutil.copytree(autopilots_dir() / "px4-sih", root / "px4-sih", symlinks=True)
    state = Path(tempfile.mkdtemp(prefix="crane-real-test-", dir="/var/tmp"))  # a stage of its own, outside /tmp
    try:
        monkeypatch.setenv("CRANE_AUTOPILOTS", str(root))
        monkeypatch.setenv("CRANE_REAL_STATE", str(state))
        stage = stage_px4(root)
        for name in ("run", "etc", "bin/px4"):
            assert not (stage / name).is_symlink() and not str((stage / name).resolve()).startswith("/tmp/"), name
        with RealAutopilot("px4", speed=5.0) as ap:
            wait_heartbeat(ap)
    finally:
        shutil.rmtree(state, ignore_errors=True)


def test_px4_state_under_tmp_is_refused_in_one_line(monkeypatch):
    """Vehicle state under /tmp cannot work (PX4 would not see it): the reason is one line naming the setting."""
    require("px4")
    monkeypatch.setenv("CRANE_REAL_STATE", "/tmp/crane-state")
    why = unavailable_reason("px4")
    assert why is not None and "CRANE_REAL_STATE=/tmp/crane-state" in why and "\n" not in why
    assert unavailable_reason("ardupilot") != why  # ArduCopter keeps the real /tmp
