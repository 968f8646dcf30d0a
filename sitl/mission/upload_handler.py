"""The vehicle side of a mission upload (https://mavlink.io/en/services/mission.html "Upload a Mission to the Vehicle"):
MISSION_COUNT, each item requested in turn and validated as the flavour's store does, the list stored on the last."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from mavshared.mavlink import common as mavlink  # constants only; messages come from `mav`
from mavshared.mission_item import (
    MISSION_TYPE_MISSION,
    MissionItem,
)
from sitl.mission.items import received_item, validate_item_ardupilot, validate_item_px4
from sitl.mission.server_state import MissionServerState

MAX_ITEMS = 2000


MAV_SEVERITY_CRITICAL = 2


MAV_SEVERITY_INFO = 6


@dataclass
class UploadState:
    partner_sysid: int
    partner_compid: int
    mission_type: int
    count: int
    next_seq: int = 0
    items: list[MissionItem] = field(default_factory=list)  # accepted so far, in order
    last_request_s: float = 0.0
    last_recv_s: float = 0.0
    requests_sent: int = 0


class MissionUploadHandler(MissionServerState):
    """MissionServer's upload: its state is the server's attributes."""

    def _request_item(self, up: UploadState) -> None:
        """Send the request for up.next_seq: PX4 uses MISSION_REQUEST_INT in int mode, MISSION_REQUEST otherwise;
        ArduPilot always the legacy MISSION_REQUEST (as recorded)."""
        use_int = self.flavour == "px4" and self._int_mode
        enc = self._mav.mission_request_int_encode if use_int else self._mav.mission_request_encode
        self._send(enc(up.partner_sysid, up.partner_compid, up.next_seq, up.mission_type))
        up.last_request_s = self._now_s()
        up.requests_sent += 1

    def _validate(self, item: MissionItem, mission_type: int) -> int:
        if self.flavour == "px4":
            return validate_item_px4(item, self._int_mode, mission_type)
        return validate_item_ardupilot(item, mission_type)

    # --- upload ------------------------------------------------------------------------------------------------
    def _on_count(self, msg: Any) -> None:
        sysid, compid = self._src(msg)
        mtype = int(getattr(msg, "mission_type", 0))
        now = self._now_s()
        if mtype not in self._lists:
            self._ack(sysid, compid, mavlink.MAV_MISSION_INVALID, mtype)
            return
        up = self._upload
        if up is not None:
            same_partner = (sysid, compid) == (up.partner_sysid, up.partner_compid)
            if self.flavour == "px4":
                if not same_partner:
                    self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR, mtype)
                    return
                if up.next_seq == 0 and up.mission_type == mtype and up.count == msg.count:
                    up.last_recv_s = now  # our first request was probably lost: ask again (PX4 "again")
                    self._request_item(up)
                    return
                self._statustext("WPM: REJ. CMD: Busy", MAV_SEVERITY_CRITICAL)
                self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR, mtype)
                return
            if not same_partner:  # ArduPilot: only the uploading GCS may restart
                self._ack(sysid, compid, mavlink.MAV_MISSION_DENIED, mtype)
                return
            self._upload = None  # ArduPilot: same GCS restarts the upload
        if self._download is not None and self.flavour == "px4":
            self._statustext("WPM: IGN MISSION_COUNT: Busy", MAV_SEVERITY_CRITICAL)
            self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR, mtype)
            return
        if msg.count > MAX_ITEMS:
            self._ack(sysid, compid, mavlink.MAV_MISSION_NO_SPACE, mtype)
            return
        if msg.count == 0:  # spec: an empty upload is the same as clearing
            self._store(mtype, [])
            self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED, mtype)
            return
        self._upload = UploadState(sysid, compid, mtype, int(msg.count), items=[], last_recv_s=now)
        self._request_item(self._upload)

    def _on_item(self, msg: Any) -> None:
        sysid, compid = self._src(msg)
        is_int = msg.get_type() == "MISSION_ITEM_INT"
        mtype = int(getattr(msg, "mission_type", 0))
        if self.flavour == "px4":
            self._int_mode = is_int  # PX4 handle_mission_item(_int) switches mode to what it receives
        up = self._upload
        if up is None:
            done = self._last_upload_done
            if (
                self.flavour == "px4"
                and done is not None
                and done[:2] == (sysid, compid)
                and done[2] == mtype
                and msg.seq == done[3] - 1
            ):
                # duplicate of the last item: the GCS did not get our final ACK (PX4 behaviour)
                self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED, mtype)
            elif self.flavour == "px4":
                self._statustext("IGN MISSION_ITEM: No transfer", MAV_SEVERITY_CRITICAL)
                self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR, mtype)
            return
        if (sysid, compid) != (up.partner_sysid, up.partner_compid):
            if self.flavour == "px4":
                self._statustext("REJ. MIS ITEM: partner id mismatch", MAV_SEVERITY_CRITICAL)
            else:
                self._ack(sysid, compid, mavlink.MAV_MISSION_DENIED, mtype)
            return
        if mtype != up.mission_type:
            self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR, mtype)
            return
        now = self._now_s()
        up.last_recv_s = now
        if msg.seq != up.next_seq:
            # Spec: out-of-sequence items are dropped and the expected one re-requested (not an error).
            # PX4 drops silently and its 250 ms retry re-requests; ArduPilot answers MAV_MISSION_INVALID_SEQUENCE.
            if self.flavour == "ardupilot":
                self._ack(sysid, compid, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        item = replace(received_item(msg), mission_type=mtype)
        result = self._validate(item, mtype)
        if self.flavour == "ardupilot" and mtype == MISSION_TYPE_MISSION and item.seq == 0:
            result = mavlink.MAV_MISSION_ACCEPTED  # seq 0 is home: whatever the GCS sent is replaced
        if result != mavlink.MAV_MISSION_ACCEPTED:
            if self.flavour == "px4":
                self._statustext("IGN MISSION_ITEM: Invalid item", MAV_SEVERITY_CRITICAL)
            self._ack(sysid, compid, result, mtype)
            self._upload = None  # the stored list is unchanged (atomic replace)
            return
        up.items.append(item)
        up.next_seq += 1
        if up.next_seq < up.count:
            self._request_item(up)
            return
        self._upload = None
        self._last_upload_done = (sysid, compid, mtype, up.count)
        items = up.items
        if self.flavour == "ardupilot" and mtype == MISSION_TYPE_MISSION:
            items[0] = self._home_item()
        self._store(mtype, items)
        self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED, mtype)
        if self.flavour == "ardupilot" and mtype == MISSION_TYPE_MISSION:
            self._statustext("Flight plan received", MAV_SEVERITY_INFO)  # as in the ArduCopter recording

    def _store(self, mtype: int, items: list[MissionItem]) -> None:
        self._lists[mtype] = list(items)
        if mtype == MISSION_TYPE_MISSION:
            current = [i.seq for i in items if i.current]
            self.current_seq = current[0] if (self.flavour == "px4" and current) else 0
            if self.on_mission_changed is not None:
                self.on_mission_changed()
