"""Mission transfers and a flight over a bad link: the built-in SITL behind sitl/link/relay.py's LossyRelay (real UDP on
loopback, seeded loss / duplication / reordering / delay, outages by pause/resume).

Outages start and end on the vehicle's state (its transfer progress, its STATUSTEXT, its simulated clock), never on
fixed sleeps; wall time only bounds the waits.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import pytest

from mavshared.errors import MissionError
from mavshared.mission_item import MISSION_TYPE_MISSION
from mission.flight.session.connect import connect
from mission.flight.transfer.download import download_with_report
from mission.flight.transfer.readback import compare
from mission.flight.transfer.upload import upload
from mission.flight.transfer.verified_upload import upload_verified
from sitl.link.relay import LinkImpairment, LossyRelay
from sitl.server import SitlServer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from lossy_link import HOME, waypoints  # the bench's 200-item mission, the same items here


@pytest.fixture
def relayed():
    """(make(flavour, impairment, speedup) -> (srv, relay, link)); everything closed at the end."""
    opened = []

    def make(flavour="px4", impairment=None, speedup=1.0, seed=1):
        relay = LossyRelay("udp:127.0.0.1:0", "udp:127.0.0.1:0", both=impairment, seed=seed).start()
        srv = SitlServer(autopilot=flavour, speedup=speedup, out=relay.listen_url, home=HOME, seed=seed)
        opened.append(relay)
        opened.append(srv.start())
        assert srv.wait_ready(10.0)
        link = connect(relay.client_url, flavour=flavour, timeout_s=15.0)
        opened.append(link)
        return srv, relay, link

    yield make
    for thing in reversed(opened):
        (thing.close if hasattr(thing, "close") else thing.stop)()


def test_60_items_verified_through_loss_duplication_and_reordering(relayed):
    """20 % loss each way, 5 % duplicated, 5 % reordered, 10 ms delay: upload + read-back identical; the client
    measured the link (round trip, loss) and re-sent after it, not after the spec's fixed 1.5 s / 250 ms."""
    imp = LinkImpairment(loss=0.2, dup=0.05, reorder=0.05, delay_ms=10.0, jitter_ms=2.0)
    srv, relay, link = relayed("px4", imp, speedup=2.0)
    items = waypoints(60)
    reports = []
    t = time.monotonic()
    back = upload_verified(link, items, MISSION_TYPE_MISSION, flavour="px4", reports=reports)
    took = time.monotonic() - t
    assert compare(items, back, "px4") == [] and compare(items, srv.autopilot.mission_server.mission, "px4") == []
    st = relay.stats_dict()
    assert st["up"]["dropped"] > 0 and st["down"]["dropped"] > 0 and st["down"]["duplicated"] > 0, st
    down = reports[-1]
    assert down.operation == "download" and down.timeouts > 0, reports
    # measured, and used: the round trip (10 ms each way + the SITL) well under the spec's 250 ms item timeout
    assert 0.01 < down.srtt_s < 0.2 and down.loss > 0.05, reports
    assert took < 60.0, (took, reports)  # measured 10-14 s (load 1-2.5); main's fixed timeouts 15-21 s


def test_vehicle_that_gives_up_mid_upload_gets_the_whole_transfer_again(relayed):
    """The link dies after 15 of 40 items until the PX4-like vehicle gives up (its 5 s protocol timeout,
    "Operation timeout"); back, our re-sent item is answered MAV_MISSION_ERROR ("No transfer"): the upload starts
    again from MISSION_COUNT and completes."""
    srv, relay, link = relayed("px4", None, speedup=5.0)
    server = srv.autopilot.mission_server
    items = waypoints(40)

    def resume_when_it_gave_up():
        deadline = time.monotonic() + 30.0
        while "Operation timeout" not in server.statustexts and time.monotonic() < deadline:
            time.sleep(0.01)
        relay.resume()

    def progress(label, done, total):
        if done == 15 and not relay.paused and "restarted" not in label and not server.statustexts:
            relay.pause()
            threading.Thread(target=resume_when_it_gave_up, daemon=True).start()

    report = upload(link, items, progress=progress)
    assert "Operation timeout" in server.statustexts
    assert report.restarts == 1 and report.count_sends >= 2
    assert compare(items, server.mission, "px4") == []


def test_outage_mid_read_back_is_ridden_out_by_restarting_it(relayed):
    """A 2.5 s outage (simulated time, speed-up 1) after 20 of 50 items of the read-back: longer than the spec's
    6 x 250 ms for an item; the download starts again once the vehicle answers and returns every item."""
    srv, relay, link = relayed("px4", None, speedup=1.0)
    items = waypoints(50)
    upload(link, items)

    def resume_later(t_pause):
        deadline = time.monotonic() + 30.0
        while srv.sim_time_s < t_pause + 2.5 and time.monotonic() < deadline:
            time.sleep(0.01)
        relay.resume()

    def progress(label, done, total):
        if done == 20 and not relay.paused and "restarted" not in label and relay.stats["up"].dropped == 0:
            relay.pause()
            threading.Thread(target=resume_later, args=(srv.sim_time_s,), daemon=True).start()

    back, report = download_with_report(link, progress=progress)
    assert relay.stats["up"].dropped > 0 and report.restarts == 1, report
    assert compare(items, back, "px4") == []


def test_dead_link_fails_with_one_line_in_bounded_time(relayed):
    """Nothing gets through: one line naming what was not answered, after timeout x (retries + 1), not more (the
    adaptive retries grow only with a loss measured on answered requests)."""
    srv, relay, link = relayed("px4", None, speedup=5.0)
    relay.pause()
    t = time.monotonic()
    with pytest.raises(MissionError) as err:
        upload_verified(link, waypoints(10), MISSION_TYPE_MISSION, flavour="px4", timeout_s=0.5)
    took = time.monotonic() - t
    text = str(err.value)
    assert "timeout" in text and "MISSION_COUNT=10" in text and "\n" not in text, text
    assert 2.9 < took < 6.0, took


# ---------------------------------------------------------------------------------------------- link loss in flight
@pytest.fixture(scope="module")
def short_plan():
    from test_flight_offboard import short_config

    from mission.planning.pipeline import plan_mission

    return plan_mission(short_config())


def test_link_back_after_loss_leaves_the_vehicle_in_its_failsafe(short_plan, tmp_path):
    """The link dies 40 s into the flight (simulated time, x5); the product declares it lost after 3 s (wall) and
    stops; PX4 (COM_OBL_RC_ACT 0, no RC) leaves OFFBOARD 5 s after the last setpoint and descends in POSCTL. The
    link comes back while it descends: the product says what it sees in one line and logs it, and sends nothing
    that would take the vehicle out of its failsafe (no AUTO.LOITER)."""
    from harness.builtin_sitl import start_sitl
    from mission.commands.builtin_sitl import SITL_QUIET_STREAMS
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.session.flight_options import FlightOptions
    from mission.flight.session.offboard import fly_offboard

    srv, url = start_sitl(short_plan, "px4", 5.0)
    relay = LossyRelay(url, "udp:127.0.0.1:0").start()
    link = connect(relay.client_url, flavour="px4", timeout_s=15.0)
    log = FlightLog.create(tmp_path / "px4.jsonl")
    modes_after_resume: list[str] = []
    try:

        def lost_declared() -> bool:  # the product's own "link lost" event, flushed to the log at once
            return any(r.get("text") == "link lost" for r in FlightLog.load(log.path).of("event"))

        def outage():  # down at 40 s of the vehicle's clock (in the inspection), back once the product said so
            # and the vehicle is in its failsafe (the SITL first holds its clock for a silent client, up to
            # sitl.server.CLIENT_WAIT_WALL_S: it cannot tell a dead link from a starved client)
            deadline = time.monotonic() + 120.0
            while srv.sim_time_s < 40.0 and time.monotonic() < deadline:
                time.sleep(0.01)
            relay.pause()
            while not (lost_declared() and srv.autopilot.mode == "POSCTL") and time.monotonic() < deadline:
                time.sleep(0.05)
            relay.resume()
            while time.monotonic() < deadline and not done.is_set():
                modes_after_resume.append(srv.autopilot.mode)
                time.sleep(0.05)

        done = threading.Event()
        threading.Thread(target=outage, daemon=True).start()
        opts = FlightOptions(speedup_hint=5.0, quiet_streams=SITL_QUIET_STREAMS)
        with pytest.raises(MissionError) as err:
            fly_offboard(link, short_plan, log, opts)
        done.set()
        text = str(err.value)
        assert "link lost" in text and "\n" not in text, text
        assert "back after" in text and "POSCTL" in text and "armed" in text and "its failsafe" in text, text
        log.close()
        back = FlightLog.load(log.path)
        events = back.of("event")
        assert any(r.get("text") == "link lost" for r in events)
        ret = [r for r in events if r.get("text") == "link back"]
        assert ret and ret[0]["mode"] == "POSCTL" and ret[0]["armed"] is True and len(ret[0]["pos_ned_m"]) == 3
        assert back.setpoints("inspection")["t_s"].size > 0  # the log is intact
        assert modes_after_resume and "AUTO.LOITER" not in modes_after_resume, set(modes_after_resume)
        assert srv.autopilot.mode == "POSCTL"
    finally:
        link.close()
        relay.stop()
        srv.stop()


def test_tcp_stream_is_cut_into_whole_frames():
    """ArduCopter's TCP byte stream (what the relay reads from 5760) -> MAVLink frames, v1 and v2, signed or not,
    split anywhere; leading noise skipped."""
    from mavshared.mavlink import common as v20
    from sitl.link.relay import mavlink_frames

    mav = v20.MAVLink(None, 1, 1)
    frames = [mav.heartbeat_encode(2, 12, 0, 0, 4).pack(mav), mav.mission_count_encode(1, 1, 200, 0).pack(mav)]
    signed = bytearray(frames[1])
    signed[2] |= 1  # incompat flag "signed": 13 bytes of signature follow the CRC
    frames.append(bytes(signed) + bytes(13))
    frames.append(bytes([0xFE, 2, 0, 1, 1, 0, 7, 7, 0, 0]))  # a MAVLink 1 frame, payload 2
    stream = b"\x00\x13" + b"".join(frames)
    got, rest = [], b""
    for k in range(0, len(stream), 7):  # arriving 7 bytes at a time
        out, rest = mavlink_frames(rest + stream[k : k + 7])
        got += out
    assert got == frames and rest == b""
