"""Our mission client against MAVSDK's vehicle side: a real, independent implementation of the protocol.

The peer is MAVSDK 4 (native C++ MAVSDK through its ctypes binding, `pip install mavsdk>=4`) configured
as an autopilot (`Configuration.create_manual(sysid=1, compid=1, always_send_heartbeats=True)`) with
its `MissionRawServer` plugin, listening on `udpin://127.0.0.1:<free port>`; our Link talks to it over
real UDP with `udpout:`. MAVSDK 4 has no `mavsdk_server` process and no `System(...)` constructor any
more: the vehicle side is a `Mavsdk` instance plus `mavsdk.server_component()`.

For a round trip with an independent *client* too, a second `Mavsdk` configured as a ground station
(sysid 245) connects to the same MAVSDK autopilot and uses the `MissionRaw` plugin.
"""

from __future__ import annotations

import math
import queue
import time

import pytest
from mavsdk import ComponentType, Configuration, Mavsdk  # MAVSDK 4 native binding
from mavsdk.plugins.mission_raw.mission_raw import MissionItem as MavsdkClientItem
from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
from mavsdk.plugins.mission_raw_server.mission_raw_server import (
    MissionRawServer,
    MissionRawServerResult,
)
from netutil import free_udp_port

from mavshared.mission_item import (
    CMD_DO_SET_ROI_LOCATION,
    CMD_IMAGE_START_CAPTURE,
    CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    CMD_NAV_RALLY_POINT,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission.flight.session.connect import connect
from mission.flight.session.link import mavlink
from mission.flight.transfer.download import download, download_with_report
from mission.flight.transfer.readback import compare
from mission.flight.transfer.upload import clear, upload

pytestmark = pytest.mark.timeout(60)

NAN = float("nan")
LAT0_E7, LON0_E7 = 535_400_000, 99_800_000  # Hamburg container terminal, deg * 1e7
# Re-sends a clean loopback may still see: the RTO floor is 50 ms (LinkQuality.RTO_MIN_S) and a loaded 2-core CI
# machine (real PX4 SIH's SCHED_FIFO threads in a neighbouring worker) can stall MAVSDK's thread past it; once
# seen (stop 20: one re-send in 400 exchanges). A too-short RTO re-sends nearly every item and still fails this.
STALL_RESENDS = 2


def crane_mission(n_waypoints: int = 15, mission_type: int = MISSION_TYPE_MISSION) -> list[MissionItem]:
    """~20 items as the generator will emit them: takeoff, ROI, photo capture, waypoints around a crane, RTL."""
    items: list[dict] = [
        dict(
            frame=FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=CMD_NAV_TAKEOFF,
            current=1,
            p=(0.0, 0.0, 0.0, NAN),
            x=LAT0_E7,
            y=LON0_E7,
            z=12.5,
        ),
        dict(
            frame=FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=CMD_DO_SET_ROI_LOCATION,
            p=(0.0, 0.0, 0.0, 0.0),
            x=LAT0_E7 + 1234,
            y=LON0_E7 + 4321,
            z=35.0,
        ),
        dict(frame=FRAME_MISSION, command=CMD_IMAGE_START_CAPTURE, p=(0.0, 2.0, 0.0, 0.0), x=0, y=0, z=NAN),
    ]
    for i in range(n_waypoints):
        items.append(
            dict(
                frame=FRAME_GLOBAL_RELATIVE_ALT_INT,
                command=CMD_NAV_WAYPOINT,
                p=(0.5, 0.3, 0.0, NAN),
                x=LAT0_E7 + 97 * i,
                y=LON0_E7 - 61 * i,
                z=20.0 + 0.25 * i,
            )
        )
    items.append(
        dict(frame=FRAME_MISSION, command=mavlink.MAV_CMD_IMAGE_STOP_CAPTURE, p=(0.0, 0.0, 0.0, 0.0), x=0, y=0, z=NAN)
    )
    items.append(dict(frame=FRAME_MISSION, command=CMD_NAV_RETURN_TO_LAUNCH, p=(0.0, 0.0, 0.0, 0.0), x=0, y=0, z=0.0))
    return [
        MissionItem(
            seq=i,
            frame=d["frame"],
            command=d["command"],
            current=d.get("current", 0),
            autocontinue=1,
            param1=d["p"][0],
            param2=d["p"][1],
            param3=d["p"][2],
            param4=d["p"][3],
            x=d["x"],
            y=d["y"],
            z=d["z"],
            mission_type=mission_type,
        )
        for i, d in enumerate(items)
    ]


def from_mavsdk(item) -> MissionItem:
    return MissionItem(
        seq=item.seq,
        frame=item.frame,
        command=item.command,
        current=item.current,
        autocontinue=item.autocontinue,
        param1=item.param1,
        param2=item.param2,
        param3=item.param3,
        param4=item.param4,
        x=item.x,
        y=item.y,
        z=item.z,
        mission_type=item.mission_type,
    )


def to_mavsdk_client(item: MissionItem) -> MavsdkClientItem:
    return MavsdkClientItem(
        seq=item.seq,
        frame=item.frame,
        command=item.command,
        current=item.current,
        autocontinue=item.autocontinue,
        param1=item.param1,
        param2=item.param2,
        param3=item.param3,
        param4=item.param4,
        x=item.x,
        y=item.y,
        z=item.z,
        mission_type=item.mission_type,
    )


def same_bits(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def assert_identical(sent: list[MissionItem], got: list[MissionItem]) -> None:
    """Field for field, floats after float32 rounding (the wire type), NaN == NaN. Stricter than compare()."""
    import struct

    def f32(v: float) -> float:
        return struct.unpack("<f", struct.pack("<f", v))[0]

    assert len(got) == len(sent)
    for a, b in zip(sent, got):
        for name in ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type"):
            assert getattr(a, name) == getattr(b, name), (
                f"seq {a.seq} {name}: sent {getattr(a, name)}, got {getattr(b, name)}"
            )
        for name in ("param1", "param2", "param3", "param4", "z"):
            assert same_bits(f32(getattr(a, name)), getattr(b, name)), f"seq {a.seq} {name}"
    assert compare(sent, got, "generic") == []


class MavsdkAutopilot:
    """MAVSDK as a vehicle: sysid 1 / compid 1, MissionRawServer, listening on udpin://127.0.0.1:port."""

    def __init__(self, port: int):
        self.port = port
        self.mavsdk = Mavsdk(Configuration.create_manual(1, 1, True))
        result = self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        assert int(result) == 0, f"MAVSDK udpin on {port}: {result!r}"
        self.server = MissionRawServer(self.mavsdk.server_component())
        self.incoming: queue.Queue = queue.Queue()
        self.cleared: queue.Queue = queue.Queue()
        self.server.subscribe_incoming_mission(lambda result, plan, _ud: self.incoming.put((result, plan)))
        self.server.subscribe_clear_all(lambda mission_type, _ud: self.cleared.put(mission_type))

    def next_incoming(self, timeout_s: float = 5.0) -> list[MissionItem]:
        deadline = time.monotonic() + timeout_s
        while True:
            result, plan = self.incoming.get(timeout=max(0.01, deadline - time.monotonic()))
            if result == MissionRawServerResult.SUCCESS:
                return [from_mavsdk(it) for it in plan.mission_items]

    def close(self) -> None:
        self.mavsdk.destroy()


@pytest.fixture
def vehicle():
    ap = MavsdkAutopilot(free_udp_port())
    link = connect(f"udpout:127.0.0.1:{ap.port}", timeout_s=5.0)
    try:
        yield ap, link
    finally:
        link.close()
        ap.close()


def test_link_sees_mavsdk_autopilot(vehicle):
    _ap, link = vehicle
    assert (link.target_system, link.target_component) == (1, 1)
    assert link.flavour == "generic"  # MAVSDK's autopilot heartbeat says MAV_AUTOPILOT_GENERIC


def test_upload_is_received_by_mission_raw_server(vehicle):
    ap, link = vehicle
    items = crane_mission()
    assert len(items) == 20
    report = upload(link, items)
    assert report.item_count == 20 and report.timeouts <= STALL_RESENDS
    assert_identical(items, ap.next_incoming())


def test_download_from_mission_raw_server(vehicle):
    ap, link = vehicle
    items = crane_mission()
    upload(link, items)
    ap.next_incoming()
    assert_identical(items, download(link))


@pytest.mark.parametrize(
    "mission_type, command, frame",
    [
        (MISSION_TYPE_FENCE, CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, FRAME_GLOBAL_INT),
        (MISSION_TYPE_RALLY, CMD_NAV_RALLY_POINT, FRAME_GLOBAL_RELATIVE_ALT_INT),
    ],
)
def test_fence_and_rally_are_kept_apart_from_the_mission(vehicle, mission_type, command, frame):
    ap, link = vehicle
    mission = crane_mission()
    upload(link, mission)
    ap.next_incoming()
    other = [
        MissionItem(
            seq=i,
            frame=frame,
            command=command,
            current=0,
            autocontinue=1,
            param1=4.0 if mission_type == MISSION_TYPE_FENCE else 0.0,
            param2=0.0,
            param3=0.0,
            param4=0.0,
            x=LAT0_E7 + 1000 * (i % 2),
            y=LON0_E7 + 1000 * (i // 2),
            z=0.0 if mission_type == 1 else 30.0,
            mission_type=mission_type,
        )
        for i in range(4)
    ]
    upload(link, other, mission_type)
    assert_identical(other, ap.next_incoming())  # MAVSDK reports fence/rally uploads through the same callback
    assert_identical(other, download(link, mission_type))
    assert_identical(mission, download(link, MISSION_TYPE_MISSION))


def test_clear_reaches_mission_raw_server(vehicle):
    ap, link = vehicle
    upload(link, crane_mission())
    ap.next_incoming()
    clear(link, MISSION_TYPE_MISSION)
    assert ap.cleared.get(timeout=5.0) == MISSION_TYPE_MISSION
    assert download(link) == []


def test_200_items_upload_and_download_under_5_s(vehicle):
    ap, link = vehicle
    items = [
        MissionItem(
            seq=i,
            frame=FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=CMD_NAV_WAYPOINT,
            current=int(i == 0),
            autocontinue=1,
            param1=0.0,
            param2=1.0,
            param3=0.0,
            param4=NAN,
            x=LAT0_E7 + 50 * i,
            y=LON0_E7 + 30 * i,
            z=15.0 + i * 0.1,
        )
        for i in range(200)
    ]
    up = upload(link, items)
    back, down = download_with_report(link)
    assert_identical(items, back)
    assert up.duration_s + down.duration_s < 5.0, (up, down)
    assert ap.next_incoming() and up.timeouts <= STALL_RESENDS and down.timeouts <= STALL_RESENDS


@pytest.fixture
def vehicle_and_mavsdk_gcs(vehicle):
    """The MAVSDK vehicle plus a second, independent client: MAVSDK as a ground station with MissionRaw."""
    ap, link = vehicle
    gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert int(gcs.add_any_connection(f"udpout://127.0.0.1:{ap.port}")) == 0
        system = gcs.first_autopilot(10.0)
        assert system is not None, "MAVSDK ground station found no autopilot"
        yield ap, link, MissionRaw(system)
    finally:
        gcs.destroy()


def test_mavsdk_mission_raw_client_downloads_our_upload(vehicle_and_mavsdk_gcs):
    ap, link, mission_raw = vehicle_and_mavsdk_gcs
    items = crane_mission()
    upload(link, items)
    ap.next_incoming()
    assert_identical(items, [from_mavsdk(it) for it in mission_raw.download_mission()])


def test_we_download_what_mavsdk_mission_raw_client_uploaded(vehicle_and_mavsdk_gcs):
    ap, link, mission_raw = vehicle_and_mavsdk_gcs
    items = crane_mission(n_waypoints=7)
    mission_raw.upload_mission([to_mavsdk_client(it) for it in items])
    assert_identical(items, ap.next_incoming())
    assert_identical(items, download(link))
