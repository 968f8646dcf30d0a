"""What every transfer of the MAVLink mission protocol client shares (https://mavlink.io/en/services/mission.html,
sections cited as [spec §...]): the spec's timeouts and retries, the one-line errors naming the MAV_MISSION_RESULT
[spec §Errors/Completion], the cancel [spec §Canceling Operations], the checks of what is sent, and the transfer's
report. The operations: upload.py (upload, clear), download.py, verified_upload.py; the link estimate: link_quality.py."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from mavshared.errors import MissionError
from mavshared.mission_item import (
    MISSION_TYPE_ALL,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MISSION_TYPES,
    MissionItem,
    enum_name,
    frame_name,
    mission_type_name,
)
from mission.flight.session.link import Link, mavlink
from mission.flight.transfer.link_quality import LinkQuality

# [spec §Timeouts and Retries]: "Timeout (default): 1500 ms, Timeout (mission items): 250 ms, Retries (max): 5".
DEFAULT_TIMEOUT_S = 1.5
ITEM_TIMEOUT_S = 0.25
MAX_RETRIES = 5

MAV_MISSION_ACCEPTED = mavlink.MAV_MISSION_ACCEPTED

#: What each MAV_MISSION_RESULT error means for the operator (pymavlink's description is the fallback).
RESULT_MEANING: dict[int, str] = {
    mavlink.MAV_MISSION_ERROR: "generic error: the vehicle is not accepting mission commands right now (busy, armed, or another transfer running)",
    mavlink.MAV_MISSION_UNSUPPORTED_FRAME: "the coordinate frame of an item is not supported by this autopilot",
    mavlink.MAV_MISSION_UNSUPPORTED: "a command (MAV_CMD) of the mission is not supported by this autopilot",
    mavlink.MAV_MISSION_NO_SPACE: "the mission has more items than the vehicle can store",
    mavlink.MAV_MISSION_INVALID: "one of the parameters of an item has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM1: "param1 of an item has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM2: "param2 of an item has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM3: "param3 of an item has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM4: "param4 of an item has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM5_X: "x / param5 (latitude in global frames) of an item has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM6_Y: "y / param6 (longitude in global frames) of an item has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM7: "z / param7 (altitude in global frames) of an item has an invalid value",
    mavlink.MAV_MISSION_INVALID_SEQUENCE: "an item was received out of sequence",
    mavlink.MAV_MISSION_DENIED: "the vehicle does not accept mission commands from this GCS (sysid/compid)",
    mavlink.MAV_MISSION_OPERATION_CANCELLED: "the vehicle cancelled the transfer",
}

# Which field an INVALID_PARAMn result points at (to print the offending value).
_RESULT_FIELD = {
    mavlink.MAV_MISSION_INVALID_PARAM1: "param1",
    mavlink.MAV_MISSION_INVALID_PARAM2: "param2",
    mavlink.MAV_MISSION_INVALID_PARAM3: "param3",
    mavlink.MAV_MISSION_INVALID_PARAM4: "param4",
    mavlink.MAV_MISSION_INVALID_PARAM5_X: "x",
    mavlink.MAV_MISSION_INVALID_PARAM6_Y: "y",
    mavlink.MAV_MISSION_INVALID_PARAM7: "z",
    mavlink.MAV_MISSION_UNSUPPORTED_FRAME: "frame",
    mavlink.MAV_MISSION_UNSUPPORTED: "command",
}


class MissionTransferError(MissionError):
    """A mission transfer that failed: refused by the vehicle (`result` set) or timed out (`result` None).

    `uncertain` is True when the failure came only after every item had been sent and the vehicle then
    went quiet (or NACKed our re-sent last item): its final ACCEPTED may just have been lost, so the
    mission may be stored after all. Only a download can tell (`upload_verified` does that).
    """

    def __init__(self, message: str, result: int | None = None, seq: int | None = None, uncertain: bool = False):
        super().__init__(message)
        self.result = result
        self.seq = seq
        self.uncertain = uncertain


@dataclass(frozen=True)
class TransferReport:
    """What a transfer took (for logs and tests): message counts and wall time on the link."""

    mission_type: int
    item_count: int
    duration_s: float
    count_sends: int = 0  # MISSION_COUNT sent (upload) or MISSION_REQUEST_LIST sent (download)
    item_sends: int = 0  # MISSION_ITEM_INT sent (upload) or MISSION_REQUEST_INT sent (download)
    legacy_requests: int = 0  # deprecated MISSION_REQUEST answered (upload)
    timeouts: int = 0  # retries after a timeout
    restarts: int = 0  # whole transfers started again after the vehicle gave up
    srtt_s: float = math.nan  # the link's smoothed round-trip time at the end (LinkQuality)
    loss: float = 0.0  # the link's measured share of unanswered sends at the end
    operation: str = "upload"  # or "download"


def _result_text(result: int) -> str:
    name = enum_name("MAV_MISSION_RESULT", result)
    meaning = RESULT_MEANING.get(result)
    if meaning is None:
        entry = mavlink.enums.get("MAV_MISSION_RESULT", {}).get(result)
        meaning = entry.description if entry is not None and entry.description else "unknown result code"
    return f"{name} ({meaning})"


def refused(
    link: Link, operation: str, mission_type: int, result: int, *, item: MissionItem | None = None, where: str = ""
) -> MissionTransferError:
    msg = f"{link.connection_string}: vehicle refused the {mission_type_name(mission_type)} {operation}: {_result_text(result)}"
    if item is not None:
        msg += f" at {item.describe()} ({frame_name(item.frame)})"
        name = _RESULT_FIELD.get(result)
        if name is not None and name not in ("frame", "command"):
            msg += f", {name}={getattr(item, name)!r}"
    elif where:
        msg += f" {where}"
    return MissionTransferError(msg, result=result, seq=item.seq if item is not None else None)


def timed_out(
    link: Link, what: str, timeout_s: float, retries: int, waited_s: float | None = None
) -> MissionTransferError:
    waited = f"{timeout_s:g} s x {retries + 1} tries" if waited_s is None else f"{waited_s:.1f} s, {retries + 1} tries"
    return MissionTransferError(
        f"{link.connection_string}: mission protocol timeout: {what} (waited {waited}, "
        "per mavlink.io mission protocol, re-sent as the link's measured loss needs)"
    )


def cancel_transfer(link: Link, mission_type: int) -> None:
    """Best effort MISSION_ACK OPERATION_CANCELLED so the vehicle returns to idle [spec §Canceling Operations]."""
    try:
        link.send(
            link.mav.mission_ack_encode(
                link.target_system, link.target_component, mavlink.MAV_MISSION_OPERATION_CANCELLED, mission_type
            )
        )
    except OSError:
        pass


def check_mission_type(mission_type: int, *, allow_all: bool = False) -> None:
    ok = MISSION_TYPES + ((MISSION_TYPE_ALL,) if allow_all else ())
    if isinstance(mission_type, bool) or mission_type not in ok:
        raise MissionError(
            f"mission_type={mission_type!r} is not MISSION (0), FENCE (1) or RALLY (2)"
            + (" or ALL (255)" if allow_all else "")
        )


def check_items(items: Sequence[MissionItem], mission_type: int) -> list[MissionItem]:
    items = list(items)
    if len(items) > 65535:
        raise MissionError(f"{len(items)} mission items: MISSION_COUNT holds at most 65535")
    for i, item in enumerate(items):
        if not isinstance(item, MissionItem):
            raise MissionError(f"mission item {i} is a {type(item).__name__}, not a MissionItem")
        if item.seq != i:
            raise MissionError(f"mission item at position {i} has seq {item.seq}: seq must be 0..N-1 in order")
        if item.mission_type != mission_type:
            raise MissionError(
                f"mission item seq {i} has mission_type {item.mission_type} but the upload is "
                f"{mission_type_name(mission_type)} ({mission_type})"
            )
    return items


def of_type(mission_type: int):
    return lambda m: getattr(m, "mission_type", 0) == mission_type


#: Whole-transfer restarts when the vehicle gives up mid-transfer (its own timeout, MISSION_ACK ERROR/CANCELLED).
MAX_RESTARTS = 3
#: Re-send back-off within one exchange (RFC 6298 doubles; 1.5 keeps a lossy link's second try quick).
BACKOFF = 1.5

Progress = Callable[[str, int, int], None]
SHORT_NAMES = {MISSION_TYPE_MISSION: "mission", MISSION_TYPE_FENCE: "fence", MISSION_TYPE_RALLY: "rally"}


class GaveUp(Exception):
    """The vehicle gave up the transfer (or went idle) while still talking to us: start it again."""

    def __init__(self, error: MissionTransferError, wait_for_text: str | None = None, settle_s: float = 0.0):
        super().__init__(str(error))
        self.error = error
        self.wait_for_text = wait_for_text
        self.settle_s = settle_s

    def wait(self, link: Link, timeout_s: float = 2.0) -> None:
        """Before the restart: wait (at most `timeout_s`) for the vehicle's STATUSTEXT saying it went idle; with
        `settle_s`, first let the answers to our other messages of the old transfer arrive and drop them (an idle
        PX4 answers every item with MAV_MISSION_ERROR: the one to the item we sent ahead would otherwise meet the
        new MISSION_COUNT and read as "busy")."""
        if self.settle_s > 0.0:
            for _ in range(8):
                if link.recv_match("MISSION_ACK", self.settle_s) is None:
                    break
        if self.wait_for_text:
            link.recv_match("STATUSTEXT", timeout_s, condition=lambda m: self.wait_for_text in m.text)


class TransferCounters:
    def __init__(self) -> None:
        self.count_sends = self.item_sends = self.legacy = self.timeouts = self.restarts = 0
        self.heartbeat_s = time.monotonic()  # last HEARTBEAT from the vehicle seen during the transfer


def transfer_report(mission_type: int, n: int, t0: float, c: TransferCounters, q: LinkQuality) -> TransferReport:
    return TransferReport(
        mission_type,
        n,
        time.monotonic() - t0,
        c.count_sends,
        c.item_sends,
        c.legacy,
        c.timeouts,
        c.restarts,
        q.srtt_s if q.srtt_s is not None else math.nan,
        q.loss,
    )
