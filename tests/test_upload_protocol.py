"""Our mission client against small vehicle-side peers written here with pymavlink, over real UDP.

`Vehicle` below is not a mock of our code: it is a second implementation of the *vehicle* side of
https://mavlink.io/en/services/mission.html (MISSION_COUNT -> requests -> MISSION_ACK, MISSION_REQUEST_LIST,
MISSION_CLEAR_ALL, its own 250 ms re-request timeout) running in a thread on its own UDP socket, with
knobs for the behaviours real autopilots show: the deprecated MISSION_REQUEST (PX4 after boot, ArduPilot
always), lost messages, NACKs with every MAV_MISSION_RESULT, a different mission on board, and an
ArduPilot-like store (what the real ArduCopter SITL returned, docs/mission_protocol.md: seq 0 = home, frame 3
read back for frame 6 and 0 for MAV_FRAME_MISSION, altitude in cm, NaN stored as 0, NAV_WAYPOINT hold in whole
seconds and its radius / yaw dropped, NAV_TAKEOFF yaw dropped, NAV_LAND yaw 0 -> 1, fence and rally autocontinue 0,
non-atomic writes).
"""

from __future__ import annotations

import math
import random
import threading
import time
from dataclasses import replace

import pytest
from netutil import free_udp_port

from mavshared.errors import MissionError
from mavshared.mission_item import (
    CMD_DO_SET_ROI_LOCATION,
    CMD_IMAGE_START_CAPTURE,
    CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    CMD_NAV_LAND,
    CMD_NAV_RALLY_POINT,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    INT_FRAME_OF,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission.flight.session.connect import connect, open_connection, pymavlink_device
from mission.flight.session.link import mavlink, mavutil
from mission.flight.transfer.download import download, download_with_report
from mission.flight.transfer.link_quality import quality_of
from mission.flight.transfer.mission_transfer import RESULT_MEANING, MissionTransferError
from mission.flight.transfer.readback import compare
from mission.flight.transfer.upload import clear, upload
from mission.flight.transfer.verified_upload import upload_verified

pytestmark = pytest.mark.timeout(60)

NAN = float("nan")
LAT0_E7, LON0_E7 = 535_400_000, 99_800_000
HOME_E7 = (535_399_000, 99_799_000, 3.2)  # the ArduPilot-like vehicle's home: lat, lon (deg*1e7), alt AMSL m
ERROR_RESULTS = sorted(RESULT_MEANING)  # every MAV_MISSION_RESULT but ACCEPTED


def wait_until(predicate, timeout_s: float = 5.0) -> bool:
    """Poll a condition set by the vehicle thread (an Event would do too; this keeps tests short)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def mission(n_waypoints: int = 15, mission_type: int = MISSION_TYPE_MISSION, land: bool = False) -> list[MissionItem]:
    rows = [
        (FRAME_GLOBAL_RELATIVE_ALT_INT, CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, NAN), LAT0_E7, LON0_E7, 12.5),
        (
            FRAME_GLOBAL_RELATIVE_ALT_INT,
            CMD_DO_SET_ROI_LOCATION,
            (0.0, 0.0, 0.0, 0.0),
            LAT0_E7 + 1234,
            LON0_E7 + 4321,
            35.0,
        ),
        (FRAME_MISSION, CMD_IMAGE_START_CAPTURE, (0.0, 2.0, 0.0, 0.0), 0, 0, 0.0),
    ]
    rows += [
        (
            FRAME_GLOBAL_RELATIVE_ALT_INT,
            CMD_NAV_WAYPOINT,
            (0.5, 0.3, 0.0, NAN),
            LAT0_E7 + 97 * i,
            LON0_E7 - 61 * i,
            20.0 + 0.25 * i,
        )
        for i in range(n_waypoints)
    ]
    if land:
        rows.append((FRAME_GLOBAL_RELATIVE_ALT_INT, CMD_NAV_LAND, (0.0, 0.0, 0.0, 0.0), LAT0_E7, LON0_E7, 0.0))
    rows.append((FRAME_MISSION, CMD_NAV_RETURN_TO_LAUNCH, (0.0, 0.0, 0.0, 0.0), 0, 0, 0.0))
    return [
        MissionItem(
            seq=i,
            frame=f,
            command=c,
            current=int(i == 0),
            autocontinue=1,
            param1=p[0],
            param2=p[1],
            param3=p[2],
            param4=p[3],
            x=x,
            y=y,
            z=z,
            mission_type=mission_type,
        )
        for i, (f, c, p, x, y, z) in enumerate(rows)
    ]


def waypoints(n: int, mission_type: int = MISSION_TYPE_MISSION) -> list[MissionItem]:
    return [
        MissionItem(
            seq=i,
            frame=FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=CMD_NAV_WAYPOINT,
            current=0,
            autocontinue=1,
            param1=0.0,
            param2=1.0,
            param3=0.0,
            param4=NAN,
            x=LAT0_E7 + 10 * i,
            y=LON0_E7 + 7 * i,
            z=10.0 + 0.5 * i,
            mission_type=mission_type,
        )
        for i in range(n)
    ]


# ---------------------------------------------------------------------------------------------------------
# The vehicle side
# ---------------------------------------------------------------------------------------------------------


def ardupilot_store(items: list[MissionItem], mission_type: int) -> list[MissionItem]:
    """What ArduPilot gives back for what it was sent (AP_Mission packs items into 15 bytes)."""
    out = []
    for it in items:
        if mission_type == MISSION_TYPE_MISSION and it.seq == 0:
            lat, lon, alt = HOME_E7
            out.append(
                replace(
                    it,
                    frame=FRAME_GLOBAL,
                    command=CMD_NAV_WAYPOINT,
                    x=lat,
                    y=lon,
                    z=alt,
                    param1=0.0,
                    param2=0.0,
                    param3=0.0,
                    param4=0.0,
                    current=0,
                )
            )
            continue
        params = [0.0 if math.isnan(p) else round(p, 2) for p in it.params]
        if it.command == CMD_NAV_LAND and params[3] == 0.0:
            params[3] = 1.0
        if it.command == CMD_NAV_WAYPOINT:  # Copter: cmd.p1 = hold (uint16 seconds), nothing else
            params = [float(int(max(params[0], 0.0))), 0.0, 0.0, 0.0]
        if it.command == CMD_NAV_TAKEOFF:  # cmd.p1 = pitch only
            params = [params[0], 0.0, 0.0, 0.0]
        frame = {v: k for k, v in INT_FRAME_OF.items()}.get(it.frame, it.frame)
        if it.frame == FRAME_MISSION:
            frame = FRAME_GLOBAL  # no location: relative_alt 0, read back as MAV_FRAME_GLOBAL
        x, y, z = it.x, it.y, (0.0 if math.isnan(it.z) else round(it.z * 100) / 100)
        if it.command == CMD_NAV_RETURN_TO_LAUNCH:
            x, y, z = 0, 0, 0.0
        autocontinue = 0 if mission_type != MISSION_TYPE_MISSION else it.autocontinue
        out.append(
            replace(
                it,
                frame=frame,
                param1=params[0],
                param2=params[1],
                param3=params[2],
                param4=params[3],
                x=x,
                y=y,
                z=z,
                current=0,
                autocontinue=autocontinue,
            )
        )
    return out


class Vehicle:
    """Vehicle side of the mission protocol on a real UDP socket (thread), with fault knobs.

    listen=True: binds udpin:127.0.0.1:port (our Link uses udpout:); False: sends to a Link listening
    on `udp:` (as PX4 SITL does towards QGC/MAVSDK).
    """

    def __init__(
        self,
        *,
        autopilot: int = mavlink.MAV_AUTOPILOT_PX4,
        sysid: int = 1,
        compid: int = 1,
        listen: bool = True,
        legacy_requests: bool = False,
        drop_first_count: bool = False,
        drop_item_once: int | None = None,
        drop_first_request_for: int | None = None,
        silent: bool = False,
        nack: tuple[int, int | str] | None = None,
        nack_download: int | None = None,
        nack_once: bool = False,
        booting_counts: int = 0,
        store=None,
        corrupt_commits: int = 0,
        decoy_heartbeats: bool = False,
        stored=None,
        port: int | None = None,
        reack_last: bool = True,
        drop_ack_once: bool = False,
        loss: float = 0.0,
        seed: int = 0,
        seq_nack: bool = False,
        rerequest_s: float = 0.25,
        max_rerequests: int = 5,
        stall_request: tuple[int, float] | None = None,
        late_seq_nack_on_request: bool = False,
    ):
        self.port = port or free_udp_port()
        self.autopilot, self.sysid, self.compid = autopilot, sysid, compid
        self.legacy_requests, self.drop_first_count, self.drop_item_once = (
            legacy_requests,
            drop_first_count,
            drop_item_once,
        )
        self.drop_first_request_for, self.silent, self.nack, self.nack_download = (
            drop_first_request_for,
            silent,
            nack,
            nack_download,
        )
        self.nack_once = nack_once
        # ArduCopter while Copter::init_ardupilot() runs: HEARTBEAT MAV_STATE_BOOT, MISSION_COUNT -> NO_SPACE
        self.booting_counts = booting_counts
        self.store = store or (lambda items, mission_type: items)
        self.corrupt_commits = corrupt_commits
        # PX4-like: an idle vehicle that gets the last item of the transfer it just finished again
        # (our re-send after a lost ACK) answers ACCEPTED once more. False: ignore it (worst case).
        self.reack_last, self.drop_ack_once = reack_last, drop_ack_once
        self.loss, self._rng = loss, random.Random(seed)  # drop mission messages both ways (not heartbeats)
        self._last_done: dict[int, int] = {}  # mission_type -> count of the last completed upload
        # ArduPilot-like: NACK an out-of-sequence item with INVALID_SEQUENCE and carry on; re-request every 1 s.
        self.seq_nack, self.rerequest_s, self.max_rerequests = seq_nack, rerequest_s, max_rerequests
        self.stall_request = stall_request  # (seq, s): requests for seq are lost for s after the first one
        # ArduCopter answering a late duplicate of the upload's last item (INVALID_SEQUENCE) just as the read-back's
        # first MISSION_REQUEST_INT arrives: that NACK comes before the item (the real one, in a suite run)
        self.late_seq_nack_on_request = late_seq_nack_on_request
        self._stall_until: float | None = None
        self.acks_sent: list[int] = []
        self.decoy_heartbeats = decoy_heartbeats
        self.storage: dict[int, list[MissionItem]] = {0: [], 1: [], 2: []}
        self.storage.update(stored or {})
        self.received: list[str] = []  # message types from the GCS, in order
        self.requests_sent: list[tuple[str, int]] = []
        self.gcs_heartbeats: list[float] = []
        self.counts: list[int] = []
        self.gcs_acks: list[int] = []
        self.commits = 0
        device = f"udpin:127.0.0.1:{self.port}" if listen else f"udpout:127.0.0.1:{self.port}"
        self.conn = mavutil.mavlink_connection(device, source_system=sysid, source_component=compid)
        self._stop = threading.Event()
        self._upload: dict | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    # -- helpers
    def _heartbeat(self) -> None:
        mav = self.conn.mav
        if self.decoy_heartbeats:  # a second GCS and a camera on the same link: the Link must skip both
            mav.srcSystem, mav.srcComponent = 200, 190
            mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            mav.srcSystem, mav.srcComponent = self.sysid, 100
            mav.heartbeat_send(mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            mav.srcSystem, mav.srcComponent = self.sysid, self.compid
        mav.heartbeat_send(
            mavlink.MAV_TYPE_QUADROTOR,
            self.autopilot,
            0,
            0,
            mavlink.MAV_STATE_BOOT if self.booting_counts > 0 else mavlink.MAV_STATE_STANDBY,
        )

    def _send(self, msg) -> None:
        if self.loss and self._rng.random() < self.loss:
            return  # lost on the radio
        self.conn.mav.send(msg)

    def _request(self, seq: int, mission_type: int) -> None:
        mav = self.conn.mav
        if self._upload is not None:
            self._upload["asked_at"] = time.monotonic()
        if self.stall_request and self.stall_request[0] == seq:
            if self._stall_until is None:
                self._stall_until = time.monotonic() + self.stall_request[1]
            if time.monotonic() < self._stall_until:
                return  # lost on the radio
        if self.legacy_requests:
            self._send(mav.mission_request_encode(255, 190, seq, mission_type))
            self.requests_sent.append(("MISSION_REQUEST", seq))
        else:
            self._send(mav.mission_request_int_encode(255, 190, seq, mission_type))
            self.requests_sent.append(("MISSION_REQUEST_INT", seq))

    def _ack(self, result: int, mission_type: int) -> None:
        self.acks_sent.append(result)
        self._send(self.conn.mav.mission_ack_encode(255, 190, result, mission_type))

    def _commit(self, items: list[MissionItem], mission_type: int) -> None:
        stored = self.store(items, mission_type)
        if self.commits < self.corrupt_commits and len(stored) > 3:
            # Non-atomic store raced by someone else: one item ends up with another altitude.
            stored = list(stored)
            stored[3] = replace(stored[3], z=stored[3].z + 7.0)
        self.storage[mission_type] = list(stored)
        self.commits += 1

    # -- the loop
    def _run(self) -> None:
        self._heartbeat()
        next_hb = time.monotonic() + 1.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                self._heartbeat()
                next_hb = now + 1.0
            up = self._upload
            if up is not None and now - up["asked_at"] > self.rerequest_s:  # vehicle-side item timeout: re-request
                up["tries"] += 1
                if up["tries"] > self.max_rerequests:
                    self._upload = None
                else:
                    self._request(up["expected"], up["type"])
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except OSError:
                return
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            self._handle(msg)

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if msg.get_srcSystem() != 255:
            return
        self.received.append(kind)
        if kind == "MISSION_COUNT":
            self.counts.append(msg.count)
        if kind == "MISSION_ACK":
            self.gcs_acks.append(msg.type)
            return
        if kind == "HEARTBEAT":
            self.gcs_heartbeats.append(time.monotonic())
            if len(self.gcs_heartbeats) == 1:
                self._heartbeat()  # answer the first one at once: connect() need not wait a second
            return
        if self.silent:
            return
        if self.loss and self._rng.random() < self.loss:
            return  # lost on the radio
        mission_type = getattr(msg, "mission_type", 0)
        if kind == "MISSION_COUNT":
            if self.drop_first_count and len(self.counts) == 1:
                return
            if self.nack and self.nack[1] == "count":
                self._ack(self.nack[0], mission_type)
                return
            if self.booting_counts > 0:
                self.booting_counts -= 1
                self._ack(mavlink.MAV_MISSION_NO_SPACE, mission_type)  # "Only 0 items are supported"
                return
            if msg.count == 0:
                self._commit([], mission_type)
                self._ack(mavlink.MAV_MISSION_ACCEPTED, mission_type)
                return
            self._upload = dict(
                type=mission_type,
                count=msg.count,
                expected=0,
                items=[],
                tries=0,
                dropped=False,
                asked_at=time.monotonic(),
            )
            self._request(0, mission_type)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            up = self._upload
            if up is None and self.reack_last and msg.seq + 1 == self._last_done.get(mission_type):
                self._ack(mavlink.MAV_MISSION_ACCEPTED, mission_type)  # our ACK was lost: say it again
                return
            if up is None or mission_type != up["type"]:
                return
            if self.drop_item_once == msg.seq and not up["dropped"]:
                up["dropped"] = True  # "lost on the radio": our 250 ms timer re-requests it
                return
            if self.seq_nack and msg.seq != up["expected"]:
                self._ack(mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)  # ArduPilot: NACK, keep receiving
                return
            if msg.seq < up["expected"]:
                return  # a duplicate of an item we have (answer to a re-request that crossed it)
            if msg.seq != up["expected"]:
                self._request(up["expected"], mission_type)  # out of sequence: re-request the expected one [spec]
                return
            if self.nack and self.nack[1] == msg.seq:
                self._upload = None
                self._ack(self.nack[0], mission_type)
                if self.nack_once:
                    self.nack = None
                return
            up["items"].append(MissionItem.from_msg(msg))
            up["expected"] += 1
            up["tries"] = 0
            if up["expected"] == up["count"]:
                self._upload = None
                self._commit(up["items"], mission_type)
                self._last_done[mission_type] = up["count"]
                if self.drop_ack_once:
                    self.drop_ack_once = False
                    return
                self._ack(mavlink.MAV_MISSION_ACCEPTED, mission_type)
            else:
                self._request(up["expected"], mission_type)
        elif kind == "MISSION_REQUEST_LIST":
            if self.nack_download is not None:
                self._ack(self.nack_download, mission_type)
                return
            self._send(self.conn.mav.mission_count_encode(255, 190, len(self.storage[mission_type]), mission_type))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if self.late_seq_nack_on_request:
                self.late_seq_nack_on_request = False
                self._ack(mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            if self.drop_first_request_for == msg.seq:
                self.drop_first_request_for = None
                return
            items = self.storage[mission_type]
            if 0 <= msg.seq < len(items):
                item = items[msg.seq]
                self._send(item.to_msg(self.conn.mav, 255, 190))
        elif kind == "MISSION_CLEAR_ALL":
            for t in (0, 1, 2) if mission_type == mavlink.MAV_MISSION_TYPE_ALL else (mission_type,):
                self.storage[t] = []
            self._ack(mavlink.MAV_MISSION_ACCEPTED, mission_type)

    def link(self, **kwargs):
        return connect(f"udpout:127.0.0.1:{self.port}", timeout_s=5.0, **kwargs)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.conn.close()


@pytest.fixture
def make_vehicle():
    made = []

    def make(**kwargs):
        vehicle = Vehicle(**kwargs)
        link = vehicle.link()
        made.append((vehicle, link))
        return vehicle, link

    yield make
    for vehicle, link in made:
        link.close()
        vehicle.close()


# ---------------------------------------------------------------------------------------------------------
# Link
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "autopilot, flavour",
    [
        (mavlink.MAV_AUTOPILOT_PX4, "px4"),
        (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, "ardupilot"),
        (mavlink.MAV_AUTOPILOT_GENERIC, "generic"),
    ],
)
def test_link_detects_flavour_and_targets(make_vehicle, autopilot, flavour):
    _v, link = make_vehicle(autopilot=autopilot, sysid=42, compid=1)
    assert (link.target_system, link.target_component, link.flavour) == (42, 1, flavour)


def test_link_skips_gcs_and_camera_heartbeats(make_vehicle):
    _v, link = make_vehicle(decoy_heartbeats=True, sysid=7, compid=1)
    assert (link.target_system, link.target_component, link.flavour) == (7, 1, "px4")


def test_link_dialect_follows_flavour():
    v = Vehicle(autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    try:
        with v.link(flavour="ardupilot") as link:
            assert type(link.mav).__module__ == "pymavlink.dialects.v20.ardupilotmega"  # MAVLink 2
        with pytest.raises(MissionError, match="expected a px4 autopilot .* reports ardupilot"):
            v.link(flavour="px4")
    finally:
        v.close()
    v = Vehicle(autopilot=mavlink.MAV_AUTOPILOT_PX4)
    try:
        with v.link(flavour="px4") as link:
            assert type(link.mav).__module__ == "pymavlink.dialects.v20.common"
    finally:
        v.close()


def test_link_listens_like_qgc_for_px4_sitl():
    """`udp:HOST:PORT` listens; the vehicle sends to it (as PX4 SITL sends to 14540/14550)."""
    port = free_udp_port()
    link = open_connection(f"udp:127.0.0.1:{port}")
    vehicle = Vehicle(listen=False, port=port)
    try:
        link.start_heartbeat()
        link.wait_heartbeat(5.0)
        assert (link.target_system, link.flavour) == (1, "px4")
        items = waypoints(5)
        upload(link, items)
        assert compare(items, download(link), "px4") == []
    finally:
        link.close()
        vehicle.close()


def test_wait_heartbeat_timeout_names_the_connection_string():
    port = free_udp_port()
    t0 = time.monotonic()
    with pytest.raises(MissionError) as err:
        connect(f"udpout:127.0.0.1:{port}", timeout_s=0.3)
    assert f"udpout:127.0.0.1:{port}" in str(err.value) and "heartbeat" in str(err.value)
    assert "\n" not in str(err.value)
    assert time.monotonic() - t0 < 2.0


def test_gcs_heartbeat_is_sent_at_1_hz(make_vehicle):
    v, _link = make_vehicle()
    assert wait_until(lambda: len(v.gcs_heartbeats) >= 3, timeout_s=4.0)
    gaps = [b - a for a, b in zip(v.gcs_heartbeats, v.gcs_heartbeats[1:])]
    assert all(0.6 < g < 1.6 for g in gaps) and 0.85 < sum(gaps) / len(gaps) < 1.25, gaps  # 1 Hz, scheduling slack


@pytest.mark.parametrize(
    "text, device, baud",
    [
        ("udp:127.0.0.1:14540", "udpin:127.0.0.1:14540", None),
        ("udpin://0.0.0.0:14550", "udpin:0.0.0.0:14550", None),
        ("udpout:10.0.0.2:14555", "udpout:10.0.0.2:14555", None),
        ("tcp:127.0.0.1:5760", "tcp:127.0.0.1:5760", None),
        ("/dev/ttyACM0", "/dev/ttyACM0", 57600),
        ("/dev/ttyUSB0:921600", "/dev/ttyUSB0", 921600),
        ("serial:///dev/ttyUSB1,115200", "/dev/ttyUSB1", 115200),
    ],
)
def test_connection_strings(text, device, baud):
    assert pymavlink_device(text) == (device, baud)


@pytest.mark.parametrize("text", ["", "udp:14540", "udpout:host:port", "http://x", "tcp:127.0.0.1:99999"])
def test_bad_connection_strings_are_one_line_errors(text):
    with pytest.raises(MissionError) as err:
        pymavlink_device(text)
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------------------------------------------------
# MissionItem
# ---------------------------------------------------------------------------------------------------------


def test_item_round_trips_through_mission_item_int():
    item = mission()[3]
    mav = mavlink.MAVLink(None, 255, 190)
    msg = item.to_msg(mav, 1, 1)
    assert msg.get_type() == "MISSION_ITEM_INT" and (msg.target_system, msg.target_component) == (1, 1)
    back = MissionItem.from_msg(mav.decode(bytearray(msg.pack(mav))))
    assert compare([item], [back], "px4") == [] and (back.x, back.y) == (item.x, item.y)


def test_legacy_mission_item_is_converted_to_int_encoding():
    mav = mavlink.MAVLink(None, 1, 1)
    msg = mav.mission_item_encode(
        255, 190, 4, FRAME_GLOBAL_RELATIVE_ALT, CMD_NAV_WAYPOINT, 0, 1, 0, 1, 0, NAN, 53.54, 9.98, 20.0, 0
    )
    item = MissionItem.from_msg(mav.decode(bytearray(msg.pack(mav))))
    # float32 carries ~7 digits: 53.54 deg comes back within 1e-5 deg (about 1 m) - why MISSION_ITEM is deprecated
    assert abs(item.x - 535_400_000) <= 100 and abs(item.y - 99_800_000) <= 100
    assert (item.seq, item.frame, item.z) == (4, FRAME_GLOBAL_RELATIVE_ALT, 20.0) and math.isnan(item.param4)
    local = mav.mission_item_encode(
        255, 190, 0, mavlink.MAV_FRAME_LOCAL_NED, CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 5.0, -2.5, -10.0, 0
    )
    local_item = MissionItem.from_msg(mav.decode(bytearray(local.pack(mav))))
    assert (local_item.x, local_item.y, local_item.z) == (50000, -25000, -10.0)  # local frames: metres * 1e4


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("x", 2**31, "x=2147483648 is outside"),
        ("seq", -1, "seq=-1"),
        ("param1", "1", "param1 must be a number"),
        ("mission_type", 3, "mission_type=3"),
        ("z", float("inf"), "z is infinite"),
        ("frame", 1.0, "frame must be an integer"),
    ],
)
def test_bad_items_are_one_line_errors(field, value, needle):
    with pytest.raises(MissionError, match=needle):
        replace(waypoints(1)[0], **{field: value}).require_finite()  # infinite: fits the message, not our items


# ---------------------------------------------------------------------------------------------------------
# Upload / download / clear
# ---------------------------------------------------------------------------------------------------------


def test_upload_and_download_200_items_fast(make_vehicle):
    v, link = make_vehicle()
    items = waypoints(200)
    up = upload(link, items)
    back, down = download_with_report(link)
    assert compare(items, back, "px4") == []
    assert up.duration_s + down.duration_s < 5.0, (up, down)
    assert up.timeouts <= 2 and down.timeouts <= 2  # a loaded machine may stall a reply past the 50 ms RTO floor
    assert wait_until(lambda: v.gcs_acks == [mavlink.MAV_MISSION_ACCEPTED], 2.0), v.gcs_acks  # our final download ACK


def test_old_mission_request_is_answered_with_mission_item_int(make_vehicle):
    v, link = make_vehicle(legacy_requests=True)
    items = mission()
    report = upload(link, items)
    assert report.legacy_requests == len(items)
    assert "MISSION_ITEM" not in v.received and v.received.count("MISSION_ITEM_INT") == len(items)
    assert compare(items, v.storage[0], "px4") == []


def test_mission_count_is_resent_after_the_spec_timeout(make_vehicle):
    v, link = make_vehicle(drop_first_count=True)
    items = waypoints(4)
    t0 = time.monotonic()
    report = upload(link, items)  # default timeout: 1.5 s per mavlink.io
    assert v.counts == [4, 4] and report.count_sends == 2 and report.timeouts == 1
    assert 1.4 < time.monotonic() - t0 < 3.0
    assert compare(items, v.storage[0], "px4") == []


def test_repeated_request_for_a_lost_item_is_answered_again(make_vehicle):
    v, link = make_vehicle(drop_item_once=3)
    items = waypoints(6)
    quality_of(link).rtt_sample(0.5)  # a slow link: the vehicle's 250 ms re-request comes before our re-send
    report = upload(link, items)
    assert [s for k, s in v.requests_sent].count(3) == 2  # the vehicle asked twice for seq 3
    assert report.item_sends == 7 and compare(items, v.storage[0], "px4") == []


def test_download_re_requests_a_lost_item(make_vehicle):
    v, link = make_vehicle(drop_first_request_for=2, stored={0: waypoints(5)})
    back, report = download_with_report(link)
    assert compare(waypoints(5), back, "px4") == [] and report.timeouts == 1 and report.item_sends == 6


def test_silent_vehicle_times_out_with_a_clear_error(make_vehicle):
    v, link = make_vehicle(silent=True)
    with pytest.raises(MissionTransferError) as err:
        upload(link, waypoints(3), timeout_s=0.1, retries=2)
    text = str(err.value)
    assert "timeout" in text and "MISSION_COUNT=3" in text and link.connection_string in text and "\n" not in text
    assert wait_until(lambda: v.counts == [3, 3, 3], 1.0), v.counts
    assert wait_until(lambda: v.gcs_acks == [mavlink.MAV_MISSION_OPERATION_CANCELLED], 1.0), v.gcs_acks  # back to idle
    with pytest.raises(MissionTransferError, match="no MISSION_COUNT for MISSION_REQUEST_LIST"):
        download(link, timeout_s=0.1, retries=1)


@pytest.mark.parametrize("result", ERROR_RESULTS, ids=lambda r: mavlink.enums["MAV_MISSION_RESULT"][r].name)
def test_every_mission_ack_error_is_named(make_vehicle, result):
    v, link = make_vehicle(nack=(result, 2))
    items = mission()
    with pytest.raises(MissionTransferError) as err:
        upload(link, items)
    name = mavlink.enums["MAV_MISSION_RESULT"][result].name
    text = str(err.value)
    assert name in text and RESULT_MEANING[result] in text and "seq 2" in text and "\n" not in text
    assert err.value.result == result and err.value.seq == 2
    assert v.storage[0] == []  # the vehicle kept its old (empty) mission


def test_no_space_in_reply_to_mission_count(make_vehicle):
    _v, link = make_vehicle(nack=(mavlink.MAV_MISSION_NO_SPACE, "count"))
    with pytest.raises(MissionTransferError, match=r"MAV_MISSION_NO_SPACE .* in reply to MISSION_COUNT=200"):
        upload(link, waypoints(200))


def test_invalid_param_error_shows_the_offending_value(make_vehicle):
    _v, link = make_vehicle(nack=(mavlink.MAV_MISSION_INVALID_PARAM1, 3))
    with pytest.raises(MissionTransferError, match=r"seq 3 MAV_CMD_NAV_WAYPOINT .*param1=0.5"):
        upload(link, mission())


def test_download_starts_again_after_an_invalid_sequence(make_vehicle):
    """ArduPilot answers MAV_MISSION_INVALID_SEQUENCE to a request beyond the list it holds (with a MISSION_COUNT of
    its real size: MissionItemProtocol get_item) and to an item received out of sequence (a late duplicate of the
    upload's): the list is not the one counted, so the download starts again from MISSION_REQUEST_LIST instead of
    failing (real ArduCopter, a rally read-back right after its upload, in a suite run)."""
    v, link = make_vehicle(
        autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        late_seq_nack_on_request=True,
        stored={MISSION_TYPE_MISSION: waypoints(3)},
    )
    assert len(download(link)) == 3 and mavlink.MAV_MISSION_INVALID_SEQUENCE in v.acks_sent


def test_download_refused(make_vehicle):
    _v, link = make_vehicle(nack_download=mavlink.MAV_MISSION_DENIED)
    with pytest.raises(MissionTransferError, match="MAV_MISSION_DENIED .* in reply to MISSION_REQUEST_LIST"):
        download(link)


@pytest.mark.parametrize(
    "mission_type, command",
    [(MISSION_TYPE_FENCE, CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION), (MISSION_TYPE_RALLY, CMD_NAV_RALLY_POINT)],
)
def test_fence_and_rally_use_their_own_storage(make_vehicle, mission_type, command):
    v, link = make_vehicle()
    upload(link, mission())
    other = [
        replace(
            it, command=command, frame=FRAME_GLOBAL_INT, param1=4.0 if mission_type == 1 else 0.0, param4=0.0, current=0
        )
        for it in waypoints(4, mission_type)
    ]
    upload(link, other, mission_type)
    assert compare(other, download(link, mission_type), "px4") == []
    assert compare(mission(), download(link, MISSION_TYPE_MISSION), "px4") == []
    clear(link, mission_type)
    assert v.storage[mission_type] == [] and len(v.storage[MISSION_TYPE_MISSION]) == len(mission())
    assert download(link, mission_type) == []


def test_bad_upload_input_is_refused_before_sending(make_vehicle):
    v, link = make_vehicle()
    items = waypoints(3)
    with pytest.raises(MissionError, match="position 1 has seq 2"):
        upload(link, [items[0], items[2]])
    with pytest.raises(MissionError, match="mission_type 0 but the upload is MAV_MISSION_TYPE_FENCE"):
        upload(link, items, MISSION_TYPE_FENCE)
    with pytest.raises(MissionError, match="mission_type=7"):
        download(link, 7)
    assert v.counts == []


# ---------------------------------------------------------------------------------------------------------
# Compare and verified upload
# ---------------------------------------------------------------------------------------------------------


def test_compare_reports_a_different_mission_on_board(make_vehicle):
    ours = mission()
    theirs = list(ours)
    theirs[4] = replace(theirs[4], z=theirs[4].z + 3.0)
    theirs[5] = replace(theirs[5], command=CMD_NAV_LAND)
    theirs[6] = replace(theirs[6], x=theirs[6].x + 50, param4=0.0)
    _v, link = make_vehicle(stored={0: theirs[:-1]})
    diffs = compare(ours, download(link), "px4")
    text = "\n".join(diffs)
    assert f"item count: sent {len(ours)}, vehicle has {len(ours) - 1}" in text
    assert "seq 4 MAV_CMD_NAV_WAYPOINT: z sent 20.25, vehicle has 23.25" in text
    assert "seq 5 MAV_CMD_NAV_WAYPOINT: command sent MAV_CMD_NAV_WAYPOINT, vehicle has MAV_CMD_NAV_LAND" in text
    assert "seq 6 MAV_CMD_NAV_WAYPOINT: x sent" in text
    assert f"missing on vehicle: seq {len(ours) - 1} MAV_CMD_NAV_RETURN_TO_LAUNCH" in text
    assert not any("seq 6" in d and "param4" in d for d in diffs)  # NaN sent, 0 back: same by rule
    assert len(diffs) == 5, diffs


def test_compare_rules_per_flavour():
    wp = mission()[3]
    assert compare([wp], [replace(wp, param4=0.0)], "px4") == []  # NaN -> 0
    assert compare([wp], [replace(wp, current=1)], "px4") == []  # current is vehicle state
    assert compare([wp], [replace(wp, x=wp.x + 1)], "px4") == []  # 1e-7 deg
    assert compare([wp], [replace(wp, x=wp.x + 2)], "px4") != []
    held = replace(wp, param1=3.0)  # ArduCopter keeps whole seconds of hold
    assert compare([held], [replace(held, z=wp.z + 0.004)], "ardupilot") == []  # cm storage
    assert compare([wp], [replace(wp, z=wp.z + 0.004)], "px4") != []
    assert compare([held], [replace(held, frame=FRAME_GLOBAL_RELATIVE_ALT)], "ardupilot") == []
    assert compare([wp], [replace(wp, frame=FRAME_GLOBAL_RELATIVE_ALT)], "px4") != []  # PX4 answers 6 for 6
    assert compare([held], [replace(held, frame=FRAME_GLOBAL)], "ardupilot") != []  # AMSL is not relative
    assert compare([wp], [replace(wp, param1=NAN)], "px4") != []  # sent 0.5, NaN back
    # ArduCopter: NAV_WAYPOINT hold truncated to whole seconds, acceptance radius and yaw not stored
    assert compare([replace(wp, param1=2.5)], [replace(wp, param1=2.0, param2=0.0)], "ardupilot") == []
    assert compare([replace(wp, param1=3.0)], [replace(wp, param1=2.0, param2=0.0)], "ardupilot") != []  # hold lost
    assert compare([replace(wp, param1=0.5)], [replace(wp, param1=0.0)], "ardupilot") == []
    assert compare([replace(held, param4=123.0)], [replace(held, param4=0.0)], "ardupilot") == []
    assert compare([replace(held, param4=123.0)], [replace(held, param4=0.0)], "px4") != []  # PX4 keeps yaw
    speed = MissionItem(
        seq=0,
        frame=FRAME_MISSION,
        command=mavlink.MAV_CMD_DO_CHANGE_SPEED,
        current=0,
        autocontinue=1,
        param1=1.0,
        param2=3.5,
        param3=-1.0,
        param4=0.0,
        x=0,
        y=0,
        z=0.0,
    )
    assert compare([speed], [replace(speed, param2=3.509, frame=FRAME_GLOBAL)], "ardupilot") == []  # float param
    assert compare([speed], [replace(speed, param2=3.52, frame=FRAME_GLOBAL)], "ardupilot") != []
    # PX4 answers a frame-3 / frame-0 item (rally points: RTL needs 0 or 3) with its INT twin, 6 / 5
    rally = MissionItem(
        seq=0,
        frame=FRAME_GLOBAL_RELATIVE_ALT,
        command=mavlink.MAV_CMD_NAV_RALLY_POINT,
        current=0,
        autocontinue=0,
        param1=0.0,
        param2=0.0,
        param3=0.0,
        param4=0.0,
        x=wp.x,
        y=wp.y,
        z=20.0,
        mission_type=MISSION_TYPE_RALLY,
    )
    assert compare([rally], [replace(rally, frame=FRAME_GLOBAL_RELATIVE_ALT_INT)], "px4") == []
    assert compare([rally], [replace(rally, frame=FRAME_GLOBAL_INT)], "px4") != []  # AMSL is not relative
    assert compare([rally], [replace(rally, frame=FRAME_GLOBAL_RELATIVE_ALT_INT, z=21.0)], "px4") != []
    # autocontinue: not stored for fence points (PX4, ArduPilot) and rally points (ArduPilot), kept elsewhere
    fence = replace(
        rally,
        command=CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        frame=FRAME_GLOBAL_INT,
        param1=4.0,
        autocontinue=1,
        mission_type=MISSION_TYPE_FENCE,
    )
    assert compare([fence], [replace(fence, autocontinue=0)], "px4") == []
    assert compare([fence], [replace(fence, autocontinue=0, frame=FRAME_GLOBAL)], "ardupilot") == []
    assert compare([fence], [replace(fence, autocontinue=0, x=fence.x + 5)], "px4") != []  # position still counts
    assert compare([replace(rally, autocontinue=1)], [rally], "ardupilot") == []
    assert compare([replace(rally, autocontinue=1)], [rally], "px4") != []  # PX4 keeps it on rally points
    assert compare([wp], [replace(wp, autocontinue=0)], "ardupilot") != []  # and both keep it on mission items
    land = mission(land=True)[-2]
    assert compare([land], [replace(land, param4=1.0)], "ardupilot") == []
    assert compare([land], [replace(land, param4=1.0)], "px4") != []
    # yaw is an angle: -90 and 270 are the same heading (PX4 returns wrap_2pi)
    yawed = replace(wp, param4=-90.0)
    assert compare([yawed], [replace(yawed, param4=270.0)], "px4") == []
    assert compare([yawed], [replace(yawed, param4=269.0)], "px4") != []
    assert compare([replace(wp, param1=-90.0)], [replace(wp, param1=270.0)], "px4") != []  # hold time is no angle
    # PX4 does not store a waypoint's pass radius (param3) nor a takeoff's pitch (param1) in global frames
    assert compare([replace(wp, param3=0.3)], [replace(wp, param3=0.0)], "px4") == []
    assert compare([replace(wp, param3=0.3)], [replace(wp, param3=0.0)], "generic") != []
    takeoff = mission()[0]
    assert compare([replace(takeoff, param1=15.0)], [takeoff], "px4") == []
    capture = mission()[2]  # MAV_FRAME_MISSION: PX4 returns it as stored, so all params count
    assert compare([capture], [replace(capture, param2=3.0)], "px4") != []
    with pytest.raises(MissionError, match="unknown autopilot flavour"):
        compare([wp], [wp], "inav")


def test_upload_verified_ardupilot_like(make_vehicle):
    v, link = make_vehicle(autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, legacy_requests=True, store=ardupilot_store)
    assert link.flavour == "ardupilot"
    items = mission(land=True)
    back = upload_verified(link, items, MISSION_TYPE_MISSION, "ardupilot")
    assert v.counts == [len(items) + 1]  # home placeholder + N
    assert v.storage[0][0].x == HOME_E7[0]  # the vehicle kept its own home at seq 0
    assert [it.seq for it in back] == list(range(len(items)))
    assert back[0].frame == FRAME_GLOBAL_RELATIVE_ALT and back[0].command == CMD_NAV_TAKEOFF
    assert "MISSION_ITEM" not in v.received  # old MISSION_REQUEST answered with MISSION_ITEM_INT
    # the same read-back judged by PX4 rules is not the same mission: the tolerances are what lets it pass
    raw = [replace(it, seq=it.seq - 1) for it in download(link)[1:]]
    assert any("frame sent MAV_FRAME_GLOBAL_RELATIVE_ALT_INT" in d for d in compare(items, raw, "px4"))


def test_upload_verified_ardupilot_fence_has_no_home_slot(make_vehicle):
    v, link = make_vehicle(autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, legacy_requests=True, store=ardupilot_store)
    fence = [
        replace(
            it,
            command=CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            frame=FRAME_GLOBAL_INT,
            param1=4.0,
            param4=0.0,
            current=0,
        )
        for it in waypoints(4, MISSION_TYPE_FENCE)
    ]
    back = upload_verified(link, fence, MISSION_TYPE_FENCE)
    assert v.counts == [4] and len(back) == 4


def test_upload_verified_re_uploads_after_a_non_atomic_store(make_vehicle):
    v, link = make_vehicle(
        autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, legacy_requests=True, store=ardupilot_store, corrupt_commits=1
    )
    items = mission()
    upload_verified(link, items, MISSION_TYPE_MISSION, "ardupilot", attempts=3)
    assert v.commits == 2 and v.counts == [len(items) + 1] * 2


def test_upload_verified_raises_naming_the_differences(make_vehicle):
    v, link = make_vehicle(corrupt_commits=99)
    items = mission()
    with pytest.raises(MissionError) as err:
        upload_verified(link, items, MISSION_TYPE_MISSION, attempts=2)
    text = str(err.value)
    assert "after 2 attempt(s)" in text and "seq 3 MAV_CMD_NAV_WAYPOINT: z sent 20, vehicle has 27" in text
    assert "\n" not in text and v.commits == 2


# ---------------------------------------------------------------------------------------------------------
# Lost final ACK and lossy links
# ---------------------------------------------------------------------------------------------------------


def test_lost_final_ack_is_recovered_by_re_sending_the_last_item(make_vehicle):
    v, link = make_vehicle(drop_ack_once=True)  # PX4-like: re-ACKs a repeated last item
    items = waypoints(5)
    report = upload(link, items)
    assert report.timeouts == 1 and v.commits == 1 and compare(items, v.storage[0], "px4") == []


def test_lost_final_ack_on_a_silent_vehicle_is_uncertain_and_verified_by_download(make_vehicle):
    v, link = make_vehicle(drop_ack_once=True, reack_last=False)
    items = waypoints(5)
    with pytest.raises(MissionTransferError) as err:
        upload(link, items, timeout_s=0.2, retries=1)
    assert err.value.uncertain and err.value.result is None
    v.drop_ack_once = True
    back = upload_verified(link, items, MISSION_TYPE_MISSION, "px4", timeout_s=0.2, retries=1)
    assert compare(items, back, "px4") == [] and v.commits == 2


def test_a_refusal_before_the_end_is_not_uncertain(make_vehicle):
    _v, link = make_vehicle(nack=(mavlink.MAV_MISSION_ERROR, 1))
    with pytest.raises(MissionTransferError) as err:
        upload_verified(link, waypoints(5), MISSION_TYPE_MISSION, "px4")
    assert not err.value.uncertain and "MAV_MISSION_ERROR" in str(err.value)


def test_a_transient_mission_error_is_retried_by_upload_verified(make_vehicle):
    """MAV_MISSION_ERROR ("not accepting mission commands right now"): real PX4 SIH answered an item with it on a
    loaded machine (dataman write or its own transfer timeout); upload_verified tries again and verifies."""
    v, link = make_vehicle(nack=(mavlink.MAV_MISSION_ERROR, 1), nack_once=True)
    items = waypoints(5)
    back = upload_verified(link, items, MISSION_TYPE_MISSION, "px4")
    assert compare(items, back, "px4") == [] and v.commits == 1


def test_a_vehicle_still_booting_is_waited_for(make_vehicle):
    """ArduCopter as the first client after boot (measured on the real SITL): MISSION_COUNT answered NO_SPACE while
    its HEARTBEAT says MAV_STATE_BOOT; upload_verified waits for a HEARTBEAT that does not, and uploads."""
    v, link = make_vehicle(
        autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, legacy_requests=True, store=ardupilot_store, booting_counts=1
    )
    items = mission()
    back = upload_verified(link, items, MISSION_TYPE_MISSION, "ardupilot")
    assert compare(items, back, "ardupilot") == [] and v.commits == 1 and len(v.counts) == 2


def test_no_space_from_a_booted_vehicle_is_raised(make_vehicle):
    """A booted vehicle that has no room refuses the second MISSION_COUNT too: that refusal is raised."""
    v, link = make_vehicle(nack=(mavlink.MAV_MISSION_NO_SPACE, "count"))
    with pytest.raises(MissionTransferError, match="MAV_MISSION_NO_SPACE .* in reply to MISSION_COUNT=5"):
        upload_verified(link, waypoints(5), MISSION_TYPE_MISSION, "px4")
    assert len(v.counts) == 2


def test_a_deterministic_refusal_is_not_retried(make_vehicle):
    v, link = make_vehicle(nack=(mavlink.MAV_MISSION_UNSUPPORTED, 1), nack_once=True)
    with pytest.raises(MissionTransferError, match="MAV_MISSION_UNSUPPORTED"):
        upload_verified(link, waypoints(5), MISSION_TYPE_MISSION, "px4")
    assert v.commits == 0


def test_upload_and_download_over_a_lossy_link(make_vehicle):
    v, link = make_vehicle(loss=0.1, seed=7)
    items = mission()
    t0 = time.monotonic()
    back = upload_verified(link, items, MISSION_TYPE_MISSION, "px4")
    assert compare(items, back, "px4") == []
    assert time.monotonic() - t0 < 20.0


def test_a_lost_request_is_answered_ahead_without_waiting_for_the_vehicle(make_vehicle):
    """Every request for seq 3 is lost (for 30 s, past the whole upload): on our timeout we re-send item 2 *and*
    send item 3, which an ArduPilot-like vehicle stores as the one it expects (MissionItemProtocol::handle_mission_item
    takes any item of seq request_i); the upload ends long before the stall does. Before, it waited for a request
    that never came, and ArduPilot's re-request only comes on its 1 s timer (docs/flight.md "Lossy links")."""
    v, link = make_vehicle(
        autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        legacy_requests=True,
        seq_nack=True,
        rerequest_s=1.0,
        max_rerequests=40,
        stall_request=(3, 30.0),
    )
    items = waypoints(6)
    t0 = time.monotonic()
    report = upload(link, items)
    assert time.monotonic() - t0 < 15.0 and v.acks_sent[-1] == mavlink.MAV_MISSION_ACCEPTED
    assert ("MISSION_REQUEST", 3) not in v.requests_sent and report.timeouts >= 1, v.requests_sent
    assert compare(items, v.storage[0], "ardupilot") == []


def test_ardupilot_invalid_sequence_after_our_re_send_is_recovered(make_vehicle):
    """Requests for seq 3 are lost for 1.7 s: at 1.5 s we re-send item 2, the ArduPilot-like vehicle NACKs it with
    INVALID_SEQUENCE (spec: recoverable) and re-requests 3 on its 1 s timer; the upload must go on."""
    v, link = make_vehicle(
        autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        legacy_requests=True,
        seq_nack=True,
        rerequest_s=1.0,
        max_rerequests=8,
        stall_request=(3, 1.7),
    )
    items = waypoints(6)
    report = upload(link, items)
    assert mavlink.MAV_MISSION_INVALID_SEQUENCE in v.acks_sent and v.acks_sent[-1] == mavlink.MAV_MISSION_ACCEPTED
    # we re-send item 2 after the measured round trip, backing off, until the vehicle's own re-request comes
    assert report.timeouts >= 1 and report.restarts == 0 and compare(items, v.storage[0], "ardupilot") == []
