"""An upload proven by reading it back: upload, download, compare, again on a difference; ArduPilot's seq-0 home slot
added and stripped; a vehicle still booting (ArduCopter as the first client) waited for. What ``mission upload`` runs."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

from mavshared.errors import MissionError
from mavshared.mission_item import (
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL_INT,
    MISSION_TYPE_MISSION,
    MissionItem,
    mission_type_name,
)
from mission.flight.session.link import FLAVOUR_ARDUPILOT, Link, mavlink
from mission.flight.transfer.download import download_with_report
from mission.flight.transfer.mission_transfer import (
    DEFAULT_TIMEOUT_S,
    ITEM_TIMEOUT_S,
    MAX_RESTARTS,
    MAX_RETRIES,
    MissionTransferError,
    Progress,
    check_items,
    check_mission_type,
)
from mission.flight.transfer.readback import compare, tolerances_for
from mission.flight.transfer.upload import upload

#: How long (wall) `wait_booted` waits for an autopilot HEARTBEAT that no longer says MAV_STATE_BOOT.
BOOT_TIMEOUT_S = 30.0
_BOOTING = (mavlink.MAV_STATE_UNINIT, mavlink.MAV_STATE_BOOT)


def wait_booted(link: Link, timeout_s: float = BOOT_TIMEOUT_S) -> bool:
    """Wait (up to ``timeout_s``) for an autopilot HEARTBEAT whose ``system_status`` is not MAV_STATE_UNINIT/BOOT;
    True once one came, False if none did in time.

    Why: ArduCopter sends HEARTBEATs with MAV_STATE_BOOT while Copter::init_ardupilot() runs and refuses a
    MISSION_COUNT then with MAV_MISSION_NO_SPACE ("Only 0 items are supported": AP_Mission::init has not sized
    the store); measured on the real ArduCopter SITL as the first client after boot (GCS_MAVLINK_Copter::
    vehicle_system_status() reports MAV_STATE_STANDBY from the end of init). The refusal and the first STANDBY
    HEARTBEAT can be a few milliseconds apart, so the caller cannot tell from the HEARTBEAT alone that it was
    booting: it tries once more.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        hb = link.recv_match("HEARTBEAT", min(remaining, 3.0))
        if hb is not None and hb.system_status not in _BOOTING:
            return True


def ardupilot_home_placeholder(mission_type: int = MISSION_TYPE_MISSION) -> MissionItem:
    """Seq 0 of an ArduPilot MISSION: home. The vehicle overwrites it with its real home, so any value does."""
    return MissionItem(
        seq=0,
        frame=FRAME_GLOBAL_INT,
        command=CMD_NAV_WAYPOINT,
        current=0,
        autocontinue=1,
        param1=0.0,
        param2=0.0,
        param3=0.0,
        param4=0.0,
        x=0,
        y=0,
        z=0.0,
        mission_type=mission_type,
    )


def _has_home_slot(flavour: str, mission_type: int) -> bool:
    # Only ArduPilot's flight plan has home at seq 0; its fence and rally lists start at 0 with real items.
    return flavour == FLAVOUR_ARDUPILOT and mission_type == MISSION_TYPE_MISSION


def without_home_slot(items: Sequence[MissionItem], flavour: str, mission_type: int) -> list[MissionItem]:
    """The plan's items of a read-back: ArduPilot's seq-0 home dropped from a MISSION and the rest renumbered from 0;
    other flavours and types as they are."""
    if not _has_home_slot(flavour, mission_type):
        return list(items)
    return [replace(it, seq=it.seq - 1) for it in items[1:]]


def upload_verified(
    link: Link,
    items: Sequence[MissionItem],
    mission_type: int = MISSION_TYPE_MISSION,
    flavour: str | None = None,
    attempts: int = 3,
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    item_timeout_s: float = ITEM_TIMEOUT_S,
    retries: int = MAX_RETRIES,
    boot_timeout_s: float = BOOT_TIMEOUT_S,
    restarts: int = MAX_RESTARTS,
    progress: Progress | None = None,
    reports: list | None = None,
) -> list[MissionItem]:
    """Upload, download, `compare`; re-upload on a difference, up to `attempts` times; return the read-back.

    Worth it because an ACCEPTED upload is not proof: ArduPilot writes items one by one as they arrive
    (not atomic), so a transfer interrupted or raced by another GCS leaves a mixed mission.
    `flavour` defaults to `link.flavour`. For ArduPilot MISSION uploads pass the real items (seq 0..N-1):
    a home placeholder is prepended (MISSION_COUNT = N+1) and the vehicle's seq 0 (its home) is
    stripped from the read-back before comparing; the returned items are the stripped ones, seq 0..N-1.
    An upload that failed only after every item was sent (`MissionTransferError.uncertain`: the final
    ACK lost) is judged by the read-back instead of failing. A refusal of MISSION_COUNT is tried once more
    when the vehicle's HEARTBEAT says it has booted (`wait_booted`: ArduCopter as the first client), and a
    MAV_MISSION_ERROR ("not accepting mission commands right now") is tried again: both count as attempts. Raises MissionError naming the
    differences (or the last error) if they persist; other refusals (UNSUPPORTED, INVALID_*) at once.
    `restarts` and `progress` go to `upload` and `download`; each transfer's TransferReport is appended to `reports`.
    """
    flavour = flavour or link.flavour
    tolerances_for(flavour)
    check_mission_type(mission_type)
    items = check_items(items, mission_type)
    if isinstance(attempts, bool) or not isinstance(attempts, int) or attempts < 1:
        raise MissionError(f"attempts={attempts!r}: must be an integer >= 1")
    home = _has_home_slot(flavour, mission_type)
    wire = (
        ([ardupilot_home_placeholder(mission_type)] + [replace(it, seq=it.seq + 1) for it in items]) if home else items
    )
    diffs: list[str] = []
    waited_for_boot = False
    last_error: MissionTransferError | None = None
    for _attempt in range(attempts):
        last_error = None
        try:
            rep = upload(
                link, wire, mission_type, timeout_s=timeout_s, retries=retries, restarts=restarts, progress=progress
            )
            if reports is not None:
                reports.append(rep)
        except MissionTransferError as exc:
            if exc.result is not None and exc.seq is None and not waited_for_boot and wait_booted(link, boot_timeout_s):
                # refused in reply to MISSION_COUNT, maybe by a vehicle still booting (ArduCopter answers NO_SPACE,
                # "Only 0 items are supported", before AP_Mission::init): once its HEARTBEAT says it is up, one
                # more attempt (a booted vehicle that really has no space refuses again, and that is raised)
                waited_for_boot = True
                last_error = exc
                continue
            if exc.result == mavlink.MAV_MISSION_ERROR and not exc.uncertain:
                # "not accepting mission commands right now": PX4 answers an item with it when its dataman write
                # timed out or its own transfer timeout (scaled down by the SITL speed-up) fired first and it went
                # idle (MavlinkMissionManager::handle_mission_item_both); measured on a loaded 2-core machine. It is
                # idle again at once: another attempt, after one HEARTBEAT (no sleep)
                last_error = exc
                link.recv_match("HEARTBEAT", timeout_s)
                continue
            if not exc.uncertain:
                raise
            # Every item went out and only the final ACK is missing: the read-back decides.
        back, rep = download_with_report(
            link,
            mission_type,
            timeout_s=timeout_s,
            item_timeout_s=item_timeout_s,
            retries=retries,
            restarts=restarts,
            progress=progress,
        )
        if reports is not None:
            reports.append(rep)
        if home:
            if not back:
                diffs = ["vehicle returned no items, not even its home at seq 0"]
                continue
            back = without_home_slot(back, flavour, mission_type)
        diffs = compare(items, back, flavour)
        if not diffs:
            return back
    if last_error is not None:
        raise last_error
    shown = "; ".join(diffs[:5]) + (f"; and {len(diffs) - 5} more" if len(diffs) > 5 else "")
    raise MissionError(
        f"{link.connection_string}: {mission_type_name(mission_type)} read back from the vehicle differs "
        f"from the upload after {attempts} attempt(s): {shown}"
    )
