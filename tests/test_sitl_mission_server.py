"""MissionServer driven with real pymavlink messages from a fake GCS (sysid 255, compid 190).

Every message goes through pack() -> parse so headers (srcSystem/srcComponent), field types and MAVLink 2 extensions
are real.  Behaviour references: mavlink.io mission protocol, PX4 mavlink_mission.cpp, ArduPilot MissionItemProtocol,
and the recordings in /work/shared/reference/.
"""

from __future__ import annotations

import math

import pytest

from mavshared.mavlink import common as mavlink
from mavshared.mission_item import MISSION_TYPE_FENCE, MISSION_TYPE_MISSION, MISSION_TYPE_RALLY
from sitl.mission.server import MissionServer

HOME = (31.2304, 121.4737, 10.0)
GCS_SYS, GCS_COMP = 255, 190


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class Link:
    """Fake GCS <-> vehicle link: encodes with each side's MAVLink object and decodes with a fresh parser."""

    def __init__(self, flavour: str):
        self.clock = Clock()
        self.vehicle_mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.gcs_mav = mavlink.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
        self._veh_parser = mavlink.MAVLink(None)
        self._gcs_parser = mavlink.MAVLink(None)
        self.rx: list = []  # messages the vehicle sent, as decoded by the GCS
        self.server = MissionServer(flavour, self._vehicle_send, self.clock, self.vehicle_mav, home_lat_lon_alt=HOME)

    def _vehicle_send(self, msg) -> None:
        buf = msg.pack(self.vehicle_mav)
        self.rx.extend(self._gcs_parser.parse_buffer(buf) or [])

    def send(self, msg) -> bool:
        buf = msg.pack(self.gcs_mav)
        (decoded,) = self._veh_parser.parse_buffer(buf)
        return self.server.handle(decoded)

    def pop(self) -> list:
        out, self.rx = self.rx, []
        return out

    def types(self) -> list[str]:
        return [m.get_type() for m in self.pop()]

    # --- GCS-side helpers -------------------------------------------------------------------------------------
    def count(self, n: int, mtype: int = 0):
        return self.gcs_mav.mission_count_encode(1, 1, n, mtype)

    def item(self, seq, frame, cmd, p1=0.0, p2=0.0, p3=0.0, p4=0.0, lat=0.0, lon=0.0, z=0.0, mtype=0, current=0):
        return self.gcs_mav.mission_item_int_encode(
            1, 1, seq, frame, cmd, current, 1, p1, p2, p3, p4, int(round(lat * 1e7)), int(round(lon * 1e7)), z, mtype
        )

    def upload(self, items: list, mtype: int = 0, answer_legacy_with_unsupported: bool = True) -> list:
        """Upload like MAVSDK: answer each request with the item; a legacy MISSION_REQUEST is answered with
        MISSION_ACK MAV_MISSION_UNSUPPORTED if answer_legacy_with_unsupported (as MAVSDK did with PX4) else with the
        MISSION_ITEM_INT (as pymavlink did with ArduPilot).  Returns all vehicle messages seen."""
        seen = []
        self.send(self.count(len(items), mtype))
        for _ in range(4 * len(items) + 4):
            msgs = self.pop()
            seen.extend(msgs)
            reqs = [m for m in msgs if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
            if not reqs:
                break
            r = reqs[-1]
            if r.get_type() == "MISSION_REQUEST" and answer_legacy_with_unsupported:
                self.send(self.gcs_mav.mission_ack_encode(1, 1, mavlink.MAV_MISSION_UNSUPPORTED, mtype))
            else:
                self.send(items[r.seq])
        return seen

    def download(self, mtype: int = 0, use_int: bool = True) -> list:
        self.send(self.gcs_mav.mission_request_list_encode(1, 1, mtype))
        (cnt,) = [m for m in self.pop() if m.get_type() == "MISSION_COUNT"]
        assert cnt.mission_type == mtype
        out = []
        for seq in range(cnt.count):
            enc = self.gcs_mav.mission_request_int_encode if use_int else self.gcs_mav.mission_request_encode
            self.send(enc(1, 1, seq, mtype))
            (it,) = [m for m in self.pop() if m.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM")]
            out.append(it)
        self.send(self.gcs_mav.mission_ack_encode(1, 1, mavlink.MAV_MISSION_ACCEPTED, mtype))
        assert not self.server.busy
        return out


def acks(msgs) -> list[tuple[int, int]]:
    return [(m.type, m.mission_type) for m in msgs if m.get_type() == "MISSION_ACK"]


def recorded_px4_mission(link: Link) -> list:
    """The 3-item mission MAVSDK uploaded in px4_sih_mavsdk_session (takeoff, waypoint, RTL in frame 2)."""
    return [
        link.item(0, 6, 22, p4=math.nan, lat=31.2304, lon=121.4737, z=10.0, current=1),
        link.item(1, 6, 16, p1=1.0, p4=math.nan, lat=31.2305, lon=121.4737, z=12.0),
        link.item(2, 2, 20),
    ]


def recorded_ap_mission(link: Link) -> list:
    """The 6-item mission pymavlink uploaded in ardupilot_copter_pymavlink_session (seq 0 home placeholder)."""
    return [
        link.item(0, 0, 16),
        link.item(1, 6, 22, z=10.0),
        link.item(2, 6, 16, lat=31.2307593, lon=121.4737, z=10.0),
        link.item(3, 6, 16, lat=31.2307593, lon=121.4741202, z=15.0),
        link.item(4, 6, 16, lat=31.2304, lon=121.4741202, z=10.0),
        link.item(5, 6, 21, lat=31.2304, lon=121.4737, z=0.0),
    ]


# --- PX4 ----------------------------------------------------------------------------------------------------------
def test_px4_upload_matches_recording_legacy_request_first_then_int():
    link = Link("px4")
    changed = []
    link.server.on_mission_changed = lambda: changed.append(1)
    seen = link.upload(recorded_px4_mission(link))
    kinds = [(m.get_type(), getattr(m, "seq", None)) for m in seen if m.get_type().startswith("MISSION")]
    # recording: REQUEST(0), [client ACK 3], REQUEST_INT(0), REQUEST_INT(1), REQUEST_INT(2), ACK(0)
    assert kinds == [
        ("MISSION_REQUEST", 0),
        ("MISSION_REQUEST_INT", 0),
        ("MISSION_REQUEST_INT", 1),
        ("MISSION_REQUEST_INT", 2),
        ("MISSION_ACK", None),
    ]
    assert all(m.target_system == GCS_SYS and m.target_component == GCS_COMP for m in seen)
    assert all(m.mission_type == 0 for m in seen)
    assert acks(seen) == [(mavlink.MAV_MISSION_ACCEPTED, 0)]
    assert [i.command for i in link.server.mission] == [22, 16, 20]
    assert changed == [1]
    # a second upload in the same server lifetime asks with MISSION_REQUEST_INT straight away
    seen = link.upload(recorded_px4_mission(link))
    assert [m.get_type() for m in seen][0] == "MISSION_REQUEST_INT"


def test_px4_download_round_trip_equal_to_recording():
    link = Link("px4")
    link.upload(recorded_px4_mission(link))
    got = link.download()
    assert [m.get_type() for m in got] == ["MISSION_ITEM_INT"] * 3
    sent = recorded_px4_mission(link)
    for g, s in zip(got, sent):
        for f in (
            "seq",
            "frame",
            "command",
            "autocontinue",
            "param1",
            "param2",
            "param3",
            "x",
            "y",
            "z",
            "mission_type",
        ):
            assert getattr(g, f) == getattr(s, f), f
        assert (math.isnan(g.param4) and math.isnan(s.param4)) or g.param4 == s.param4
    assert [g.current for g in got] == [1, 0, 0]  # as recorded: the current item is flagged


def test_px4_readback_normalises_like_px4():
    """PX4 keeps only the params it stores: waypoint yaw comes back wrapped to [0, 360), takeoff param1 and
    waypoint param3 are dropped (format_mavlink_mission_item); MAV_FRAME_MISSION items come back unchanged."""
    link = Link("px4")
    items = [
        link.item(0, 6, 22, p1=15.0, p4=-90.0, lat=31.2304, lon=121.4737, z=10.0),
        link.item(1, 6, 16, p1=2.0, p2=0.5, p3=3.0, p4=-45.0, lat=31.2305, lon=121.4737, z=12.0),
        link.item(2, 2, 178, p1=1.0, p2=3.0, p3=-1.0, p4=0.0, z=math.nan),
        link.item(3, 3, 16, p4=math.nan, lat=31.2306, lon=121.4737, z=12.0),
    ]  # frame 3 in MISSION_ITEM_INT
    assert acks(link.upload(items)) == [(0, 0)]
    got = link.download()
    assert (got[0].param1, got[0].param4) == (0.0, 270.0)
    assert (got[1].param1, got[1].param2, got[1].param3, got[1].param4) == (2.0, 0.5, 0.0, 315.0)
    assert (got[2].param1, got[2].param2, got[2].param3, got[2].frame) == (1.0, 3.0, -1.0, 2) and math.isnan(got[2].z)
    assert got[3].frame == 6 and got[3].x == 312306000  # re-derived from the relative-altitude flag


def test_px4_legacy_download_gets_float_items():
    """PX4 answers the legacy MISSION_REQUEST with MISSION_ITEM (float mode), frame 3, lat/lon in degrees."""
    link = Link("px4")
    link.upload(recorded_px4_mission(link))
    got = link.download(use_int=False)
    assert [m.get_type() for m in got] == ["MISSION_ITEM"] * 3
    assert got[1].frame == 3 and got[1].x == pytest.approx(31.2305, abs=1e-5)
    assert got[2].frame == 2 and got[2].command == 20


def test_px4_rtl_in_frame6_rejects_whole_mission_and_keeps_previous():
    link = Link("px4")
    link.upload(recorded_px4_mission(link))
    before = list(link.server.mission)
    bad = recorded_px4_mission(link)
    bad[2] = link.item(2, 6, 20)  # RTL with MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    seen = link.upload(bad)
    assert acks(seen) == [(mavlink.MAV_MISSION_UNSUPPORTED, 0)]
    assert "IGN MISSION_ITEM: Invalid item" in link.server.statustexts
    assert link.server.mission == before
    assert not link.server.busy


@pytest.mark.parametrize("frame", [1, 7, 8, 9, 10, 11])  # LOCAL_NED, LOCAL_ENU, LOCAL_OFFSET_NED, BODY_*, terrain
def test_px4_local_and_unsupported_frames_rejected(frame):
    link = Link("px4")
    items = [link.item(0, frame, 16, lat=1.0, lon=2.0, z=5.0)]
    seen = link.upload(items)
    assert acks(seen) == [(mavlink.MAV_MISSION_UNSUPPORTED_FRAME, 0)]
    assert link.server.mission == []


def test_px4_invalid_items():
    link = Link("px4")
    cases = [
        (link.item(0, 6, 16, lat=91.0, lon=0.0, z=5.0), mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (link.item(0, 6, 16, lat=10.0, lon=-181.0, z=5.0), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (link.item(0, 6, 16, lat=10.0, lon=10.0, z=math.nan), mavlink.MAV_MISSION_INVALID_PARAM7),
        (link.item(0, 6, 31337, lat=10.0, lon=10.0, z=5.0), mavlink.MAV_MISSION_UNSUPPORTED),
        (link.item(0, 6, 178, p2=3.0), mavlink.MAV_MISSION_UNSUPPORTED),  # DO_CHANGE_SPEED needs frame 2
        (link.item(0, 2, 16, lat=10.0, lon=10.0, z=5.0), mavlink.MAV_MISSION_UNSUPPORTED),  # WP needs a position
        (link.item(0, 2, 195, lat=10.0, lon=10.0, z=5.0), mavlink.MAV_MISSION_UNSUPPORTED),  # ROI needs global
        (link.item(0, 6, 5100, lat=10.0, lon=10.0, z=5.0), mavlink.MAV_MISSION_ERROR),  # rally item in a mission
    ]
    for msg, expected in cases:
        seen = link.upload([msg])
        assert acks(seen) == [(expected, 0)], (msg.command, msg.frame)
    assert link.server.mission == []


def test_px4_legacy_mission_item_float_latlon_accepted():
    link = Link("px4")
    m = link.gcs_mav.mission_item_encode(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, math.nan, 31.2305, 121.4737, 12.0, 0)
    seen = link.upload([m])
    assert acks(seen) == [(mavlink.MAV_MISSION_ACCEPTED, 0)]
    # float32 lat/lon lose precision (why MISSION_ITEM is deprecated): ~1 m at this longitude
    assert abs(link.server.mission[0].x - 312305000) < 100 and abs(link.server.mission[0].y - 1214737000) < 100
    # in float mode PX4 does not accept the _INT frames
    m6 = link.gcs_mav.mission_item_encode(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 31.2305, 121.4737, 12.0, 0)
    assert acks(link.upload([m6], answer_legacy_with_unsupported=False)) == [(mavlink.MAV_MISSION_UNSUPPORTED_FRAME, 0)]


def test_px4_partial_upload_times_out_and_keeps_previous():
    link = Link("px4")
    link.upload(recorded_px4_mission(link))
    before = list(link.server.mission)
    items = recorded_px4_mission(link)
    link.send(link.count(3))
    link.pop()
    link.send(items[0])
    link.pop()  # request for seq 1 -- the client now goes silent
    requests = []
    while link.clock.t < 6.0:
        link.clock.t += 0.05
        link.server.tick()
        requests += [m for m in link.pop() if m.get_type() == "MISSION_REQUEST_INT"]
    assert link.server.mission == before and not link.server.busy
    assert "Operation timeout" in link.server.statustexts
    # PX4 re-requests the expected item every 250 ms until 5 s after the last received message
    assert all(r.seq == 1 for r in requests) and 15 <= len(requests) <= 21


def test_px4_out_of_sequence_item_dropped_and_rerequested():
    link = Link("px4")
    items = recorded_px4_mission(link)
    link.upload(items)  # gets the server into int mode
    link.send(link.count(3))
    link.pop()
    link.send(items[1])  # wrong: seq 1 while seq 0 expected
    assert link.pop() == []  # dropped silently ...
    link.clock.t += 0.3
    link.server.tick()
    (req,) = link.pop()
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0  # ... and re-requested on the retry timer


def test_fence_and_rally_stored_separately_px4():
    link = Link("px4")
    link.upload(recorded_px4_mission(link))
    fence = [
        link.item(
            i,
            6,
            5001,
            p1=4.0,
            lat=31.2300 + 0.001 * (i in (1, 2)),
            lon=121.4730 + 0.001 * (i in (2, 3)),
            mtype=MISSION_TYPE_FENCE,
        )
        for i in range(4)
    ]
    fence.append(link.item(4, 6, 5004, p1=15.0, lat=31.2305, lon=121.4735, mtype=MISSION_TYPE_FENCE))
    seen = link.upload(fence, MISSION_TYPE_FENCE)
    assert acks(seen) == [(mavlink.MAV_MISSION_ACCEPTED, MISSION_TYPE_FENCE)]
    rally = [link.item(0, 6, 5100, lat=31.2306, lon=121.4738, z=20.0, mtype=MISSION_TYPE_RALLY)]
    seen = link.upload(rally, MISSION_TYPE_RALLY)
    assert acks(seen) == [(mavlink.MAV_MISSION_ACCEPTED, MISSION_TYPE_RALLY)]
    assert [i.command for i in link.server.mission] == [22, 16, 20]
    assert [i.command for i in link.server.fence] == [5001] * 4 + [5004]
    assert [i.command for i in link.server.rally] == [5100]
    got = link.download(MISSION_TYPE_FENCE)
    assert [g.param1 for g in got] == [4.0] * 4 + [15.0] and all(g.mission_type == 1 for g in got)
    # polygon with fewer than 3 vertices is rejected (PX4 "Fence: too few vertices")
    bad = [
        link.item(0, 6, 5001, p1=2.0, lat=31.23, lon=121.47, mtype=1),
        link.item(1, 6, 5001, p1=2.0, lat=31.24, lon=121.47, mtype=1),
    ]
    assert acks(link.upload(bad, MISSION_TYPE_FENCE)) == [(mavlink.MAV_MISSION_ERROR, 1)]
    assert len(link.server.fence) == 5


def test_clear_all_and_count_zero():
    link = Link("px4")
    link.upload(recorded_px4_mission(link))
    link.upload([link.item(0, 6, 5100, lat=31.2306, lon=121.4738, z=20.0, mtype=2)], MISSION_TYPE_RALLY)
    link.send(link.gcs_mav.mission_clear_all_encode(1, 1, MISSION_TYPE_MISSION))
    assert acks(link.pop()) == [(mavlink.MAV_MISSION_ACCEPTED, 0)]
    assert link.server.mission == [] and len(link.server.rally) == 1
    link.send(link.count(0, MISSION_TYPE_RALLY))
    assert acks(link.pop()) == [(mavlink.MAV_MISSION_ACCEPTED, 2)]
    assert link.server.rally == []
    (cnt,) = [m for m in (link.send(link.gcs_mav.mission_request_list_encode(1, 1, 0)) and link.pop())]
    assert cnt.get_type() == "MISSION_COUNT" and cnt.count == 0


def test_set_current():
    link = Link("px4")
    link.upload(recorded_px4_mission(link))
    seen_cb = []
    link.server.on_current_changed = seen_cb.append
    link.send(link.gcs_mav.mission_set_current_encode(1, 1, 2))
    (mc,) = link.pop()
    assert mc.get_type() == "MISSION_CURRENT" and mc.seq == 2 and mc.total == 3
    assert link.server.current_seq == 2 and seen_cb == [2]
    link.send(link.gcs_mav.mission_set_current_encode(1, 1, 7))
    assert link.types() == ["STATUSTEXT"] and link.server.current_seq == 2
    assert link.server.set_current(1) and link.server.current_seq == 1


def test_messages_for_other_systems_not_consumed():
    link = Link("px4")
    assert not link.send(link.gcs_mav.mission_count_encode(42, 1, 3, 0))
    assert link.pop() == []
    assert not link.send(link.gcs_mav.heartbeat_encode(6, 8, 0, 0, 4))


# --- ArduPilot ------------------------------------------------------------------------------------------------------
def test_ardupilot_upload_matches_recording_and_home_is_seq0():
    link = Link("ardupilot")
    seen = link.upload(recorded_ap_mission(link), answer_legacy_with_unsupported=False)
    mission_msgs = [m for m in seen if m.get_type().startswith("MISSION")]
    assert [(m.get_type(), getattr(m, "seq", None)) for m in mission_msgs] == [
        ("MISSION_REQUEST", s) for s in range(6)
    ] + [("MISSION_ACK", None)]
    assert acks(seen) == [(mavlink.MAV_MISSION_ACCEPTED, 0)]
    assert "Flight plan received" in link.server.statustexts
    home = link.server.mission[0]
    assert (home.x, home.y, home.z, home.frame) == (312304000, 1214737000, 10.0, 0)
    assert [i.command for i in link.server.mission] == [16, 22, 16, 16, 16, 21]
    mc = link.server.mission_current_msg()
    assert mc.total == 5  # recording: MISSION_CURRENT total = count - 1


def test_ardupilot_download_frame3_home_and_land_param4():
    link = Link("ardupilot")
    sent = recorded_ap_mission(link)
    link.upload(sent, answer_legacy_with_unsupported=False)
    got = link.download()
    assert [m.get_type() for m in got] == ["MISSION_ITEM_INT"] * 6
    assert (got[0].frame, got[0].x, got[0].y, got[0].z) == (0, 312304000, 1214737000, 10.0)  # home, not the placeholder
    assert [g.frame for g in got[1:]] == [3] * 5  # sent as frame 6, read back as MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert got[5].command == 21 and got[5].param4 == 1.0  # NAV_LAND param4 0 -> 1
    for g, s in zip(got[1:5], sent[1:5]):
        assert (g.command, g.x, g.y, g.z, g.param1) == (s.command, s.x, s.y, s.z, s.param1)
    # the legacy request is answered with MISSION_ITEM (float lat/lon)
    link.send(link.gcs_mav.mission_request_encode(1, 1, 2, 0))
    (it,) = link.pop()
    assert it.get_type() == "MISSION_ITEM" and it.x == pytest.approx(31.2307593, abs=1e-5)


def test_ardupilot_accepts_rtl_any_frame_but_rejects_local_frame_and_bad_latlon():
    link = Link("ardupilot")
    ok = recorded_ap_mission(link)[:5] + [link.item(5, 6, 20)]
    assert acks(link.upload(ok, answer_legacy_with_unsupported=False)) == [(mavlink.MAV_MISSION_ACCEPTED, 0)]
    before = list(link.server.mission)
    for bad_item, code in [
        (link.item(1, 1, 16, lat=1.0, lon=1.0, z=5.0), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (link.item(1, 6, 16, lat=95.0, lon=1.0, z=5.0), mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (link.item(1, 6, 16, lat=5.0, lon=190.0, z=5.0), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (link.item(1, 6, 31337), mavlink.MAV_MISSION_UNSUPPORTED),
    ]:
        items = [link.item(0, 0, 16), bad_item]
        assert acks(link.upload(items, answer_legacy_with_unsupported=False)) == [(code, 0)]
        assert link.server.mission == before


def test_ardupilot_out_of_sequence_and_timeout_keep_previous():
    link = Link("ardupilot")
    link.upload(recorded_ap_mission(link), answer_legacy_with_unsupported=False)
    before = list(link.server.mission)
    items = recorded_ap_mission(link)
    link.send(link.count(6))
    link.pop()
    link.send(items[0])
    link.pop()
    link.send(items[3])  # out of sequence
    assert acks(link.pop()) == [(mavlink.MAV_MISSION_INVALID_SEQUENCE, 0)]
    link.send(items[1])  # the transfer continues
    (req,) = link.pop()
    assert req.get_type() == "MISSION_REQUEST" and req.seq == 2
    rerequests = []
    while link.clock.t < 9.0:
        link.clock.t += 0.1
        link.server.tick()
        msgs = link.pop()
        rerequests += [m.seq for m in msgs if m.get_type() == "MISSION_REQUEST"]
        if acks(msgs):
            assert acks(msgs) == [(mavlink.MAV_MISSION_OPERATION_CANCELLED, 0)]
            break
    assert 6 <= len(rerequests) <= 8 and set(rerequests) == {2}  # every 1 s, cancelled after 8 s
    assert link.server.mission == before and not link.server.busy


def test_ardupilot_fence_rally_clear_set_current():
    link = Link("ardupilot")
    link.upload(recorded_ap_mission(link), answer_legacy_with_unsupported=False)
    rally = [link.item(0, 6, 5100, lat=31.2306, lon=121.4738, z=20.0, mtype=2)]
    assert acks(link.upload(rally, 2, answer_legacy_with_unsupported=False)) == [(0, 2)]
    assert len(link.server.rally) == 1 and len(link.server.mission) == 6
    link.send(link.gcs_mav.mission_set_current_encode(1, 1, 3))
    (mc,) = link.pop()
    assert mc.seq == 3 and link.server.current_seq == 3
    link.send(link.gcs_mav.mission_clear_all_encode(1, 1, 0))
    assert acks(link.pop()) == [(0, 0)]
    assert link.server.mission == [] and len(link.server.rally) == 1
    got = link.download()
    assert len(got) == 1 and got[0].x == 312304000  # only home remains


# --- what the real binaries store (docs/mission_protocol.md "Storage on the real autopilots") -------------------
def test_ardupilot_readback_keeps_what_copter_stores():
    """ArduCopter 90700977c5 as measured: NAV_WAYPOINT keeps only the hold, truncated to whole seconds; NAV_TAKEOFF
    loses its yaw; DO_SET_ROI_LOCATION keeps only the gimbal id; NAV_LOITER_TIME param3 is the loiter direction (+1);
    items without a location come back in frame 0 with x = y = z = 0; fence vertices frame 0, autocontinue 0; rally
    autocontinue 0."""
    link = Link("ardupilot")
    sent = [
        link.item(0, 0, 16),
        link.item(1, 6, 22, p1=5.0, p4=45.0, lat=31.2304, lon=121.4737, z=10.0),
        link.item(2, 6, 16, p1=2.5, p2=0.3, p3=0.7, p4=123.4, lat=31.2305, lon=121.4737, z=10.0),
        link.item(3, 6, 16, p1=0.4, lat=31.2306, lon=121.4737, z=10.0),
        link.item(4, 3, 195, p1=1.0, p2=2.0, p3=3.0, p4=4.0, lat=31.2306, lon=121.4738, z=5.0),
        link.item(5, 6, 19, p1=3.9, p2=5.0, p3=0.0, lat=31.2306, lon=121.4737, z=10.0),
        link.item(6, 2, 178, p1=1.0, p2=2.5, p3=-1.0),
        link.item(7, 2, 2000, p2=0.0, p3=1.0, p4=3.0),
        link.item(8, 6, 21, lat=31.2304, lon=121.4737, z=0.0),
    ]
    assert acks(link.upload(sent, answer_legacy_with_unsupported=False)) == [(0, 0)]
    got = link.download()
    wp, wp2, roi, loiter = got[2], got[3], got[4], got[5]
    assert (wp.param1, wp.param2, wp.param3, wp.param4) == (2.0, 0.0, 0.0, 0.0)
    assert wp2.param1 == 0.0
    assert (got[1].param1, got[1].param4) == (5.0, 0.0)
    assert (roi.frame, roi.param1, roi.param2, roi.param3, roi.param4) == (3, 1.0, 0.0, 0.0, 0.0)
    assert (loiter.param1, loiter.param2, loiter.param3) == (3.0, 0.0, 1.0)
    for g, s in ((got[6], sent[6]), (got[7], sent[7])):  # no location: frame 0, x = y = z = 0, params as sent
        assert (g.frame, g.x, g.y, g.z) == (0, 0, 0, 0.0)
        assert (g.param1, g.param2, g.param3, g.param4) == pytest.approx((s.param1, s.param2, s.param3, s.param4))
    fence = [
        link.item(k, 5, 5001, p1=3.0, lat=31.2304 + 1e-4 * k, lon=121.4737 + 1e-4 * (k == 1), mtype=1) for k in range(3)
    ]
    assert acks(link.upload(fence, 1, answer_legacy_with_unsupported=False)) == [(0, 1)]
    assert {(g.frame, g.autocontinue, g.param1) for g in link.download(1)} == {(0, 0, 3.0)}
    rally = [link.item(0, 6, 5100, lat=31.2306, lon=121.4738, z=20.0, mtype=2)]
    link.upload(rally, 2, answer_legacy_with_unsupported=False)
    (r,) = link.download(2)
    assert (r.frame, r.autocontinue) == (3, 0)


def test_px4_readback_fence_autocontinue_0_rally_relabelled_and_condition_yaw_refused():
    """PX4 752ecd3d1b as measured: fence items come back with autocontinue 0, rally points keep it and come back in
    frame 5/6 for 0/3/5/6 (int mode); CONDITION_YAW is refused with MAV_MISSION_UNSUPPORTED."""
    link = Link("px4")
    fence = [
        link.item(k, 5, 5001, p1=3.0, lat=31.2304 + 1e-4 * k, lon=121.4737 + 1e-4 * (k == 1), mtype=1) for k in range(3)
    ]
    link.upload(fence, 1)
    assert {(g.frame, g.autocontinue) for g in link.download(1)} == {(5, 0)}
    for frame, back in ((0, 5), (3, 6), (5, 5), (6, 6)):
        link.upload([link.item(0, frame, 5100, lat=31.2306, lon=121.4738, z=20.0, mtype=2)], 2)
        (r,) = link.download(2)
        assert (r.frame, r.autocontinue) == (back, 1)
    seen = link.upload([link.item(0, 6, 22, lat=31.2304, lon=121.4737, z=10.0), link.item(1, 2, 115, p1=90.0)])
    assert acks(seen) == [(mavlink.MAV_MISSION_UNSUPPORTED, 0)]
