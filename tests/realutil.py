"""Shared helpers for the tests against the real autopilots (PX4 SIH, ArduCopter SITL) of ../shared/autopilots."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from harness import real_imaging
from harness.fidelity import short_crane_config
from harness.real_sitl import RealAutopilot, client_priority, unavailable_reason
from mavshared.frames import geodetic_to_enu, wrap_pi, yaw_enu_to_ned
from mission.flight.stream.setpoints import home_enu_of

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
    """``harness.real_imaging.start_camera``, a failure to start an assertion with the vehicle's console."""
    try:
        return real_imaging.start_camera(ap)
    except RuntimeError as exc:
        raise AssertionError(f"{exc}\n{ap.flavour} console:\n{ap.console()[-1500:]}") from None


def stop_camera_process(proc: subprocess.Popen) -> str:
    return real_imaging.stop_camera(proc)


# ---------------------------------------------------------------------------------------------- a ground station
#: MAV_MISSION_ACCEPTED
MISSION_ACCEPTED = 0


def gcs_connect(ap: RealAutopilot):
    """A plain pymavlink link to the vehicle where a ground station sits: PX4's GCS port (it sends to udp 14550,
    px4-rc.mavlink), ArduCopter's SERIAL2 (tcp 5763); as QGroundControl, system 255 component 190. Opened inside
    the vehicle's namespace; the product's own links (14540, 5760) stay free for ``mission fly``."""
    from pymavlink import mavutil

    url = "udpin:127.0.0.1:14550" if ap.flavour == "px4" else "tcp:127.0.0.1:5763"
    with ap.ns.entered():
        conn = mavutil.mavlink_connection(url, source_system=255, source_component=190, autoreconnect=False, retries=3)
    if ap.flavour == "px4":  # PX4 streams to it all the time: room for what comes while the test does something else
        conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    return conn


def gcs_wait_standby(conn, timeout_wall_s: float = 120.0) -> None:
    """Until the autopilot's HEARTBEAT says MAV_STATE_STANDBY (booted, ready to take a mission and arm), then
    address it: a crew uploads to a vehicle that is up (ArduCopter ignores a MISSION_COUNT while it still boots),
    and the first HEARTBEAT on the link may be another component's (the camera's, which PX4 forwards)."""
    deadline = time.monotonic() + timeout_wall_s
    while time.monotonic() < deadline:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if hb is not None and hb.autopilot != 8 and hb.system_status == 3:  # not a GCS; MAV_STATE_STANDBY
            conn.target_system, conn.target_component = hb.get_srcSystem(), hb.get_srcComponent()
            return
    raise AssertionError("the autopilot never reported MAV_STATE_STANDBY")


def gcs_upload(conn, items: list, mission_type: int, timeout_s: float = 1.5, retries: int = 5) -> None:
    """Upload ``items`` (MISSION_ITEM_INT messages, seq 0..N-1) with the mission protocol as a ground station
    writes it (mavlink.io mission protocol, QGC PlanManager: MISSION_COUNT, then each MISSION_REQUEST_INT or
    MISSION_REQUEST answered with its MISSION_ITEM_INT, done at MISSION_ACK); when the vehicle is silent for
    ``timeout_s`` of its own clock (QGC's 1.5 s ack timeout; time_boot_ms of what it streams: a ground station's
    wall-clock retries against a vehicle at a speed-up come after PX4's own protocol timeout) it sends the last
    message again, up to ``retries`` times (QGC's 5). Raises on a MISSION_ACK that is not ACCEPTED. Run at the
    client's priority (``client_priority``): a starved reader loses the vehicle's requests in a full socket buffer,
    which a ground station on its own computer does not."""
    target = (conn.target_system, conn.target_component)
    last = conn.mav.mission_count_encode(*target, len(items), mission_type)
    replies = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
    with client_priority(realtime=True):
        conn.mav.send(last)
        silent, sent_ms, now_ms = 0, None, None
        while True:
            msg = conn.recv_match(blocking=True, timeout=30.0)
            assert msg is not None, f"mission type {mission_type}: nothing from the vehicle for 30 s"
            if msg.get_srcSystem() == target[0] and hasattr(msg, "time_boot_ms"):
                now_ms = msg.time_boot_ms
                sent_ms = now_ms if sent_ms is None else sent_ms
            if msg.get_type() not in replies:
                if now_ms is not None and now_ms - sent_ms > 1000.0 * timeout_s:
                    silent += 1
                    assert silent <= retries, f"mission type {mission_type}: the vehicle went silent in the upload"
                    conn.mav.send(last)
                    sent_ms = now_ms
                continue
            if getattr(msg, "mission_type", 0) != mission_type or msg.target_system != 255:
                continue
            silent, sent_ms = 0, now_ms
            if msg.get_type() == "MISSION_ACK":
                assert msg.type == MISSION_ACCEPTED, f"mission type {mission_type}: MISSION_ACK {msg.type}"
                return
            assert 0 <= msg.seq < len(items), f"request for seq {msg.seq} of {len(items)}"
            last = items[msg.seq]
            conn.mav.send(last)


def viewpoint_holds(log, plan, arrive_m: float = 0.5) -> list[dict]:
    """Per viewpoint, from a `mission fly --mode auto` log: its NAV_WAYPOINT's window (MISSION_CURRENT), the arrival
    (the vehicle's own global estimate within ``arrive_m`` horizontally: lat/lon of GLOBAL_POSITION_INT, what the
    autopilot compares a mission item with), the hold (arrival to MISSION_ITEM_REACHED, or to the next item), and
    over the last second before it moves on (the image is taken as the next item starts): the heading error (ATTITUDE yaw vs the viewpoint's
    planned heading) and the aim error (yaw vs the bearing from where the vehicle is to the target)."""
    meta = log.meta
    off, vseqs = int(meta.get("seq_offset", 0)), meta["viewpoint_seqs"]
    site = plan.config.site
    home_enu_of(meta["mission_home"], plan)
    att = [(r["t"], r["rpy"][2]) for r in log.of("att") if r["t"] is not None]
    ta, yaw = np.array([a[0] for a in att]), np.unwrap([a[1] for a in att])
    g = [r for r in log.of("gpos") if r["t"] is not None]
    tg = np.array([r["t"] for r in g])
    lla = np.array([[r["lla"][0], r["lla"][1], site.ground_altitude_amsl_m] for r in g])
    en = geodetic_to_enu(lla, site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m)[:, :2]
    cur = [(r["t"], r["seq"]) for r in log.of("cur") if r["t"] is not None]
    reached = [(r["t"], r["seq"]) for r in log.of("reached") if r["t"] is not None]
    out = []
    for vp in plan.viewpoints:
        seq = int(vseqs[vp.name]) + off
        wins = [(t, cur[i + 1][0] if i + 1 < len(cur) else tg[-1]) for i, (t, s) in enumerate(cur) if s == seq]
        row = {"name": vp.name, "reached": False}
        out.append(row)
        if not wins:
            continue
        a, b = wins[0][0], wins[-1][1]
        # PX4 reports the item before reached as it switches and MISSION_CURRENT up to 0.7 s later (the flight
        # report's windows()); a vehicle already on the point (PX4's arrival waypoint, seq - 1) holds from the switch
        before = [t for t, s in reached if s == seq - 1 and a - 1.0 <= t < a]
        a = min([a] + before)
        # the hold ends when the autopilot reports the item reached (both send MISSION_ITEM_REACHED after the
        # hold: Copter ModeAuto::verify_nav_wp, PX4 with the DO items that follow it) -- MISSION_CURRENT of the
        # next NAV item may come a few hundred ms later, when the vehicle already turns to the next ROI
        b = min([t for t, s in reached if a < t <= b and s >= seq] + [b])
        w = (tg >= a) & (tg <= b)
        d = np.linalg.norm(en[w] - vp.position_enu_m[:2], axis=1)
        inside = np.nonzero(d <= arrive_m)[0]
        row.update(reached=bool(len(inside)), min_horizontal_m=round(float(d.min()), 3))
        if not len(inside):
            continue
        last = (tg >= b - 1.0) & (tg <= b)
        yaw_at = np.interp(tg[last], ta, yaw)
        to_target = vp.target_enu_m[:2] - en[last]
        bearing = yaw_enu_to_ned(np.arctan2(to_target[:, 1], to_target[:, 0]))
        heading = float(yaw_enu_to_ned(vp.yaw_enu_rad))
        row.update(
            hold_s=round(float(b - tg[w][inside[0]]), 2),
            heading_error_rad=round(float(np.max(np.abs(wrap_pi(yaw_at - heading)))), 4),
            aim_error_rad=round(float(np.max(np.abs(wrap_pi(yaw_at - bearing)))), 4),
        )
    return out
