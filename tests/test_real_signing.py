"""MAVLink 2 signing against the real autopilots of ../shared/autopilots (#12).

- ArduCopter 90700977c5: ``mission signing-setup`` gives it a key over SERIAL0 (tcp 5760, its channel 0, which
  GCS_Signing.cpp ``accept_unsigned_callback`` always trusts, as USB on a board); on SERIAL1 (tcp 5762) it then
  takes only signed senders: ``mission upload`` / ``mission fly`` signed work, an unsigned upload fails in one line,
  an unsigned PARAM_SET changes nothing, another key is named; on SERIAL0 it still answers unsigned (as documented).
- PX4 SIH 752ecd3d1b: no MAVLink signing in this build (no MAV_SIGN_CFG; SETUP_SIGNING ignored): ``mission
  signing-setup`` says so in one line.

Skipped (with the reason) only where ``harness.real_sitl.unavailable_reason`` says the real SITL cannot run here.
"""

from __future__ import annotations

import os
import secrets
import subprocess
import sys

import pytest
from realutil import REAL_SPEED, REPO, json_out, plan_short, require

from harness.real_sitl import RealAutopilot, wait_heartbeat
from mission.flight.session.connect import connect

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots

SERIAL1 = "tcp:127.0.0.1:5762"
PARAM = "WPNAV_SPEED"


def _cli(ap: RealAutopilot, url: str, *argv: str, timeout_s: float = 240.0) -> subprocess.CompletedProcess:
    """``mission ARGV --connect URL`` inside the vehicle's network namespace."""
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    env.pop("MISSION_SIGNING_KEY", None)
    return ap.ns.run(
        [sys.executable, "-m", "mission", *argv, "--connect", url],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=REPO,
        env=env,
    )


def _one_line(r: subprocess.CompletedProcess, *words: str) -> str:
    assert r.returncode == 1, (r.returncode, r.stdout, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def _param(link, name: str) -> float:
    for _ in range(10):
        link.send(link.mav.param_request_read_encode(link.target_system, link.target_component, name.encode(), -1))
        msg = link.recv_match("PARAM_VALUE", 1.0, lambda m: m.param_id == name)
        if msg is not None:
            return msg.param_value
    raise AssertionError(f"no PARAM_VALUE {name}")


def test_arducopter_signed_on_serial1_refuses_unsigned_senders(tmp_path):
    require("ardupilot")
    plan = plan_short(tmp_path)
    key = secrets.token_bytes(32)
    key_file = tmp_path / "vehicle.key"
    key_file.write_text(key.hex())
    with RealAutopilot("ardupilot", speed=REAL_SPEED) as ap:
        wait_heartbeat(ap)  # its first client on 5760 boots it
        r = _cli(ap, ap.url, "signing-setup", "--signing-key-file", str(key_file), timeout_s=120)
        assert r.returncode == 0, (r.stderr[-2000:], ap.console()[-2000:])
        assert "signing key set on ardupilot" in r.stdout
        # SERIAL1: unsigned is refused, in one line, and an unsigned PARAM_SET changes nothing
        _one_line(_cli(ap, SERIAL1, "upload", str(plan), "--timeout", "30"), "vehicle did not answer", "signing")
        with ap.ns.entered():
            signed = connect(SERIAL1, flavour="ardupilot", timeout_s=60.0, signing_key=key)
            unsigned = connect(ap.url, flavour="ardupilot", timeout_s=60.0)  # (its heartbeat thread: SERIAL0)
        try:
            before = _param(signed, PARAM)
            with ap.ns.entered():
                from mission.flight.session.connect import open_connection

                intruder = open_connection(SERIAL1, flavour="ardupilot", source_system=200)
            try:
                for _ in range(3):
                    intruder.send(intruder.mav.param_set_encode(1, 1, PARAM.encode(), before + 123.0, 9))
                    intruder.send(intruder.mav.command_long_encode(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0))  # arm
                assert _param(signed, PARAM) == pytest.approx(before)  # the intruder's frames came before this
                hb = signed.recv_match("HEARTBEAT", 5.0)
                assert hb is not None and hb.get_signed() and not (hb.base_mode & 128)  # signed, still disarmed
            finally:
                intruder.close()
            # channel 0 (SERIAL0) still takes unsigned frames (GCS_Signing.cpp: "assumed to be secure channel")
            assert _param(unsigned, PARAM) == pytest.approx(before)
        finally:
            signed.close()
            unsigned.close()
        other = tmp_path / "other.key"
        other.write_bytes(secrets.token_bytes(32))
        _one_line(
            _cli(ap, SERIAL1, "upload", str(plan), "--signing-key-file", str(other), "--timeout", "30"), "another key"
        )
        # signed: upload verified and a short flight, over SERIAL1
        r = _cli(ap, SERIAL1, "upload", str(plan), "--signing-key-file", str(key_file), "--json")
        assert r.returncode == 0, (r.stderr[-2000:], ap.console()[-2000:])
        r = _cli(
            ap,
            SERIAL1,
            "fly",
            str(plan),
            "--signing-key-file",
            str(key_file),
            "--json",
            "--speedup",
            f"{REAL_SPEED:g}",
            "--log",
            str(tmp_path / "flight.jsonl"),
            "--no-camera",
        )
        rep = json_out(r)
        assert rep["autopilot"] == "ardupilot" and rep["tracking"]["samples"] > 100
        for text in (r.stdout, r.stderr, (tmp_path / "flight.jsonl").read_text()):
            assert key.hex() not in text and key.hex().upper() not in text


def test_px4_sih_build_has_no_signing_and_says_so(tmp_path):
    require("px4")
    key_file = tmp_path / "vehicle.key"
    key_file.write_text(secrets.token_bytes(32).hex())
    with RealAutopilot("px4", speed=REAL_SPEED) as ap:
        wait_heartbeat(ap)
        r = _cli(ap, ap.url, "signing-setup", "--signing-key-file", str(key_file), "--timeout", "5", timeout_s=60)
        _one_line(r, "still unsigned", "no MAVLink signing")
