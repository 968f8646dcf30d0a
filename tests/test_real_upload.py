"""`mission upload` against the real autopilots of ../shared/autopilots (PX4 SIH 752ecd3d1b, ArduCopter 90700977c5).

- the default parameters, speed-up 5, a short plan (L9, L8);
- mission, fence and rally verified by read-back as the first client after boot (ArduCopter refuses MISSION_COUNT
  while it still boots);
- the storage rules of docs/mission_protocol.md pinned to what the binaries really return (a new firmware that
  stores differently fails here first), and compare() still catching real differences: a changed read-back and a
  different mission really uploaded;
- PX4's RTL accepting our rally point (its frame), 200 items in under 10 s of the vehicle's clock.
What the items mean in flight (AUTO faces each target and holds there): tests/test_real_auto.py.

Skipped (with the reason) only where `harness.real_sitl.unavailable_reason` says the real SITL cannot run here.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
from realutil import REAL_SPEED, json_out, mission_cli, plan_short, require

from harness.real_sitl import RealAutopilot, client_priority, wait_heartbeat
from mavshared.mission_item import (
    CMD_DO_SET_ROI_LOCATION,
    CMD_NAV_RALLY_POINT,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission.flight.items.build import build_mission
from mission.flight.session.connect import connect
from mission.flight.session.link import mavlink
from mission.flight.transfer.download import download
from mission.flight.transfer.readback import compare
from mission.flight.transfer.verified_upload import upload_verified
from mission.planning.plan_io import load_plan

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots

FLAVOURS = ("px4", "ardupilot")


# ---------------------------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    d = plan_short(tmp_path_factory.mktemp("real_upload"))
    return d, load_plan(d)


@pytest.fixture(scope="module", params=FLAVOURS)
def vehicle(request):
    """One fresh vehicle per flavour for this module's upload tests (each test opens and closes its own link)."""
    require(request.param)
    with RealAutopilot(request.param, speed=REAL_SPEED) as ap:
        if request.param == "px4":  # PX4 boots on its own; ArduCopter waits for its first TCP client
            wait_heartbeat(ap)
        yield ap


def link_to(ap: RealAutopilot):
    """A link opened inside the vehicle's network namespace (the socket stays there)."""
    with ap.ns.entered():
        return connect(ap.url, flavour=ap.flavour, timeout_s=60.0)


def vehicle_time_s(link) -> float:
    """The vehicle's clock: SYSTEM_TIME.time_boot_ms, asked for with MAV_CMD_REQUEST_MESSAGE (both autopilots answer
    it; ArduCopter may miss the first request while it boots, hence the retries)."""
    for _ in range(10):
        link.send(
            link.mav.command_long_encode(
                link.target_system,
                link.target_component,
                mavlink.MAV_CMD_REQUEST_MESSAGE,
                0,
                mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        )
        msg = link.recv_match("SYSTEM_TIME", 1.0)
        if msg is not None:
            return msg.time_boot_ms / 1000.0
    raise AssertionError("no SYSTEM_TIME from the vehicle")


def cli_json(ap: RealAutopilot, *argv: str, timeout_s: float) -> dict:
    """`mission ARGV --connect URL` in the vehicle's namespace, its JSON; on failure the vehicle's console too. Exit 3
    (flown, with violations: e.g. no camera here, so no confirmed image) gives the JSON with its ``violations``."""
    r = mission_cli(ap, *argv, timeout_s=timeout_s)
    if r.returncode not in (0, 3):
        pytest.fail(
            f"mission {argv[0]}: exit {r.returncode}: {r.stderr[-2000:]}\n--- {ap.flavour} console:\n"
            f"{ap.console()[-3000:]}"
        )
    return json_out(r)


def item(
    command: int,
    frame: int,
    params=(0.0, 0.0, 0.0, 0.0),
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
    autocontinue: int = 1,
    mission_type: int = MISSION_TYPE_MISSION,
    seq: int = 0,
) -> MissionItem:
    return MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        current=0,
        autocontinue=autocontinue,
        param1=float(params[0]),
        param2=float(params[1]),
        param3=float(params[2]),
        param4=float(params[3]),
        x=x,
        y=y,
        z=float(z),
        mission_type=mission_type,
    )


def numbered(items: list[MissionItem]) -> list[MissionItem]:
    return [replace(it, seq=k) for k, it in enumerate(items)]


def read_back(link, mission_type: int) -> list[MissionItem]:
    """The vehicle's list as it holds it, ArduPilot's home (seq 0 of its mission) stripped."""
    back = download(link, mission_type)
    if link.flavour == "ardupilot" and mission_type == MISSION_TYPE_MISSION:
        back = [replace(it, seq=it.seq - 1) for it in back[1:]]
    return back


# ---------------------------------------------------------------------------------------------- upload
def test_mission_upload_verified_as_the_first_client(vehicle, short_plan):
    """What the issue measured failing on both (PX4: fence autocontinue; ArduCopter: waypoint params, fence and
    rally autocontinue): `mission upload` of a plan, the CLI as a crew runs it, now verified on both. On ArduCopter
    this is the first client of a vehicle that is still booting."""
    plan_dir, plan = short_plan
    out = cli_json(vehicle, "upload", str(plan_dir), "--json", "--end", "land", timeout_s=120)
    ms = build_mission(plan, end="land", flavour=vehicle.flavour)
    for name, items in (("mission", ms.mission), ("fence", ms.fence), ("rally", ms.rally)):
        assert out[name]["verified"] and out[name]["items"] == out[name]["read_back"] == len(items), out
    link = link_to(vehicle)
    try:  # what is stored is this plan's: commands and positions (altitudes depend on the home the CLI found)
        for items, mtype in (
            (ms.mission, MISSION_TYPE_MISSION),
            (ms.fence, MISSION_TYPE_FENCE),
            (ms.rally, MISSION_TYPE_RALLY),
        ):
            back = read_back(link, mtype)
            assert [(b.command, b.x, b.y) for b in back] == [(a.command, a.x, a.y) for a in items]
    finally:
        link.close()


def test_real_differences_still_fail(vehicle, short_plan):
    """The rules are per field and per autopilot, not a loosening: against what the real vehicle returned, a
    changed position, command, hold or count is reported, and so is a different mission really uploaded."""
    _, plan = short_plan
    link = link_to(vehicle)
    try:
        ms = build_mission(plan, home_enu_m=None, end="land", flavour=link.flavour)
        back = upload_verified(link, ms.mission, MISSION_TYPE_MISSION)
        assert compare(ms.mission, back, link.flavour) == []
        vp = ms.viewpoint_seqs["L9"]
        changed = {
            "x": lambda b: replace(b, x=b.x + 10),  # 1.1 m north
            "z": lambda b: replace(b, z=b.z + 0.5),
            "command": lambda b: replace(b, command=mavlink.MAV_CMD_NAV_LOITER_UNLIM),
            "param1": lambda b: replace(b, param1=b.param1 - 1.0),  # one second less hold
        }
        for field, change in changed.items():
            corrupt = back[:vp] + [change(back[vp])] + back[vp + 1 :]
            diffs = compare(ms.mission, corrupt, link.flavour)
            assert len(diffs) == 1 and diffs[0].startswith(f"seq {vp} ") and field in diffs[0], (field, diffs)
        assert compare(ms.mission, back[:-1], link.flavour)[0].startswith("item count")

        # a different mission really on the vehicle: L9's hold 1 s shorter, L8's viewpoint 1 m further north
        vp8 = ms.viewpoint_seqs["L8"]
        other = list(ms.mission)
        other[vp] = replace(other[vp], param1=other[vp].param1 - 1.0)
        other[vp8] = replace(other[vp8], x=other[vp8].x + 90)
        upload_verified(link, other, MISSION_TYPE_MISSION)
        diffs = compare(ms.mission, read_back(link, MISSION_TYPE_MISSION), link.flavour)
        assert [d.split(":")[0] for d in diffs] == [f"seq {vp} MAV_CMD_NAV_WAYPOINT", f"seq {vp8} MAV_CMD_NAV_WAYPOINT"]
        assert "param1" in diffs[0] and "x sent" in diffs[1], diffs

        # fence: a vertex moved 1.1 m is a difference, the autocontinue the autopilot drops is not
        fence = upload_verified(link, ms.fence, MISSION_TYPE_FENCE)
        assert compare(ms.fence, fence, link.flavour) == []
        moved = [replace(fence[0], y=fence[0].y + 10)] + fence[1:]
        assert len(compare(ms.fence, moved, link.flavour)) == 1
    finally:
        link.close()


def test_storage_rules_are_what_the_binaries_return(vehicle, short_plan):
    """The per-autopilot table of docs/mission_protocol.md, item by item, on the real vehicle: what comes back for
    each item type we generate (plus variants), and that compare() with that autopilot's rules accepts exactly
    it (and the generic, exact rules would not)."""
    _, plan = short_plan
    link = link_to(vehicle)
    px4 = link.flavour == "px4"
    try:
        ms = build_mission(plan, end="land", flavour="px4")
        takeoff = next(it for it in ms.mission if it.command == CMD_NAV_TAKEOFF)  # the plan's start (1e-7 deg)
        lat, lon = takeoff.x, takeoff.y
        sent = numbered(
            [
                item(CMD_NAV_TAKEOFF, FRAME_GLOBAL_RELATIVE_ALT_INT, (5.0, 0.0, 0.0, 45.0), lat, lon, 5.0),
                item(
                    CMD_NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT_INT, (2.5, 0.3, 0.7, -90.0), lat + 100, lon + 100, 14.25
                ),
                item(
                    CMD_DO_SET_ROI_LOCATION, FRAME_GLOBAL_RELATIVE_ALT_INT, (1.0, 2.0, 3.0, 4.0), lat + 200, lon, 14.3
                ),
                item(mavlink.MAV_CMD_IMAGE_START_CAPTURE, FRAME_MISSION, (0.0, 0.0, 1.0, 3.0)),
                item(mavlink.MAV_CMD_DO_CHANGE_SPEED, FRAME_MISSION, (1.0, 3.5, -1.0, 0.0)),
            ]
        )
        back = upload_verified(link, sent, MISSION_TYPE_MISSION)
        got = [(b.frame, b.params) for b in back]
        if px4:
            assert got == [
                (FRAME_GLOBAL_RELATIVE_ALT_INT, (0.0, 0.0, 0.0, pytest.approx(45.0))),  # pitch dropped
                (FRAME_GLOBAL_RELATIVE_ALT_INT, (2.5, pytest.approx(0.3), 0.0, 270.0)),  # pass radius dropped
                (FRAME_GLOBAL_RELATIVE_ALT_INT, (0.0, 0.0, 0.0, 0.0)),  # ROI params dropped
                (FRAME_MISSION, (0.0, 0.0, 1.0, 3.0)),
                (FRAME_MISSION, (1.0, 3.5, -1.0, 0.0)),
            ]
        else:
            assert got == [
                (FRAME_GLOBAL_RELATIVE_ALT, (5.0, 0.0, 0.0, 0.0)),  # yaw dropped
                (FRAME_GLOBAL_RELATIVE_ALT, (2.0, 0.0, 0.0, 0.0)),  # whole seconds, nothing else
                (FRAME_GLOBAL_RELATIVE_ALT, (1.0, 0.0, 0.0, 0.0)),
                (FRAME_GLOBAL, (0.0, 0.0, 1.0, 3.0)),
                (FRAME_GLOBAL, (1.0, 3.5, -1.0, 0.0)),
            ]
        assert back[1].z == pytest.approx(14.25, abs=0.01)
        assert compare(sent, back, "generic") != []  # the exact rules would call this a different mission

        fence = [replace(it, autocontinue=1) for it in ms.fence]  # as QGC and our older builds sent them
        back = upload_verified(link, fence, MISSION_TYPE_FENCE)
        assert {b.autocontinue for b in back} == {0}
        assert {b.frame for b in back} == {FRAME_GLOBAL_INT if px4 else FRAME_GLOBAL}
        assert [b.param1 for b in back] == [float(len(fence))] * len(fence)

        rally = [
            item(
                CMD_NAV_RALLY_POINT, frame, (0, 0, 0, 0), lat, lon, 5.0, autocontinue=1, mission_type=MISSION_TYPE_RALLY
            )
            for frame in (FRAME_GLOBAL_RELATIVE_ALT,)
        ]
        back = upload_verified(link, rally, MISSION_TYPE_RALLY)
        # PX4 keeps frame 3 for its RTL but answers with the INT twin; ArduPilot returns 3 and drops autocontinue
        assert (back[0].frame, back[0].autocontinue) == (
            (FRAME_GLOBAL_RELATIVE_ALT_INT, 1) if px4 else (FRAME_GLOBAL_RELATIVE_ALT, 0)
        )
    finally:
        link.close()


@pytest.mark.parametrize("vehicle", ["px4"], indirect=True)
def test_px4_rtl_takes_our_rally_point(vehicle, short_plan):
    """PX4's RTL reads safe points in frames 0 and 3 only (navigator rtl.cpp setSafepointAsDestination): a frame-6
    rally point gives "RTL: unsupported MAV_FRAME" every time it computes its RTL destination (several times a
    second, on the ground too). Ours (frame 3) gives none in 5 s of the vehicle's clock; frame 6, as we sent it
    before, gives it within that time (so the check can fail)."""
    _, plan = short_plan
    link = link_to(vehicle)
    try:
        ours = build_mission(plan, flavour="px4").rally

        def complaints(rally) -> list[str]:
            """STATUSTEXTs about the frame from 1 s to 6 s of vehicle time after the upload (the navigator takes
            up new safe points at its next cycle; what it printed about the previous ones may still be queued)."""
            upload_verified(link, rally, MISSION_TYPE_RALLY)
            t_up = vehicle_time_s(link)
            texts, now = [], t_up
            while now < t_up + 6.0:
                msg = link.recv_match(("STATUSTEXT", "SYSTEM_TIME"), 1.0)
                if msg is None:
                    now = vehicle_time_s(link)
                elif msg.get_type() == "SYSTEM_TIME":
                    now = msg.time_boot_ms / 1000.0
                elif "MAV_FRAME" in msg.text and now >= t_up + 1.0:
                    texts.append(msg.text)
            return texts

        assert ours[0].frame == FRAME_GLOBAL_RELATIVE_ALT
        assert complaints(ours) == []
        assert complaints([replace(ours[0], frame=FRAME_GLOBAL_RELATIVE_ALT_INT)]) != []
        assert complaints(ours) == []
    finally:
        link.close()


def test_200_items_in_under_10_s_of_vehicle_time(vehicle):
    """The issue's target: 200 mission items uploaded and read back (upload_verified) in < 10 s of the vehicle's
    clock. Measured: PX4 0.60-0.74 s, ArduCopter 2.7-4.7 s (ArduCopter re-requests each item from its main loop).
    Our client at the vehicle's priority, as the suite runs every client of a real vehicle, and real-time: the
    vehicle waits for each of its replies (harness.real_sitl.client_priority). Under two CPU burners,
    ArduCopter: nice -10 alone 3.06, 4.58, 8.84 s (11.4-11.6 s in the suite); real-time 1.01-2.13 s in four runs;
    idle, real-time: 2.43 s, PX4 0.63-0.70 s."""
    with client_priority(realtime=True):
        _upload_200_items(vehicle)


def _upload_200_items(vehicle) -> None:
    link = link_to(vehicle)
    try:
        lat, lon = 312304000, 1214737000
        items = [
            item(
                CMD_NAV_WAYPOINT,
                FRAME_GLOBAL_RELATIVE_ALT_INT,
                (float(k % 3), 0.0, 0.0, 0.0),
                lat + 50 * k,
                lon + 30 * k,
                10.0 + 0.1 * k,
                seq=k,
            )
            for k in range(200)
        ]
        t0 = vehicle_time_s(link)
        back = upload_verified(link, items, MISSION_TYPE_MISSION)
        took = vehicle_time_s(link) - t0
        assert len(back) == 200 and compare(items, back, link.flavour) == []
        print(f"{link.flavour}: 200 items uploaded and verified in {took:.2f} s of vehicle time")
        assert took < 10.0, f"{took:.2f} s of vehicle time"
    finally:
        link.close()
