"""The vehicle side of a mission download (https://mavlink.io/en/services/mission.html "Download a Mission from the
Vehicle"): MISSION_REQUEST_LIST answered with the count, each requested item sent as the flavour's store returns
it (ArduPilot's home at seq 0), the partner's MISSION_ACK ending it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mavshared.mavlink import common as mavlink  # constants only; messages come from `mav`
from mavshared.mission_item import (
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    MISSION_TYPE_MISSION,
    MissionItem,
)
from sitl.mission.items import deg_to_e7
from sitl.mission.readback import ardupilot_readback, px4_readback
from sitl.mission.server_state import MissionServerState
from sitl.mission.upload_handler import MAV_SEVERITY_CRITICAL, MAV_SEVERITY_INFO


@dataclass
class DownloadState:
    partner_sysid: int
    partner_compid: int
    mission_type: int
    count: int
    next_seq: int = 0
    last_recv_s: float = 0.0


class MissionDownloadHandler(MissionServerState):
    """MissionServer's download: its state is the server's attributes."""

    def _home_item(self) -> MissionItem:
        lat, lon, alt = self.home_lat_lon_alt if self.home_lat_lon_alt is not None else (0.0, 0.0, 0.0)
        return MissionItem(
            seq=0,
            frame=FRAME_GLOBAL,
            command=CMD_NAV_WAYPOINT,
            current=0,
            autocontinue=1,
            param1=0.0,
            param2=0.0,
            param3=0.0,
            param4=0.0,
            x=deg_to_e7(lat),
            y=deg_to_e7(lon),
            z=float(alt),
            mission_type=MISSION_TYPE_MISSION,
        )

    # --- download ----------------------------------------------------------------------------------------------
    def _download_list(self, mtype: int) -> list[MissionItem]:
        items = self._lists[mtype]
        if self.flavour == "ardupilot" and mtype == MISSION_TYPE_MISSION:
            home = self._home_item()
            return [home] + items[1:] if items else [home]
        return items

    def _on_request_list(self, msg: Any) -> None:
        sysid, compid = self._src(msg)
        mtype = int(getattr(msg, "mission_type", 0))
        if mtype not in self._lists:
            self._ack(sysid, compid, mavlink.MAV_MISSION_INVALID, mtype)
            return
        if self._upload is not None:
            if self.flavour == "px4":
                self._statustext("Mission download request ignored, already active", MAV_SEVERITY_INFO)
            else:
                self._ack(sysid, compid, mavlink.MAV_MISSION_DENIED, mtype)
            return
        count = len(self._download_list(mtype))
        if self.flavour == "px4":
            dl = self._download
            if (
                dl is not None
                and dl.next_seq < dl.count
                and (sysid, compid, mtype) != (dl.partner_sysid, dl.partner_compid, dl.mission_type)
            ):
                self._statustext("Mission download request ignored, already active", MAV_SEVERITY_INFO)
                return
            self._download = DownloadState(sysid, compid, mtype, count, last_recv_s=self._now_s())
        self._send(self._mav.mission_count_encode(sysid, compid, count, mtype))

    def _on_request(self, msg: Any) -> None:
        sysid, compid = self._src(msg)
        mtype = int(getattr(msg, "mission_type", 0))
        is_int = msg.get_type() == "MISSION_REQUEST_INT"
        if self.flavour == "px4":
            self._int_mode = is_int  # PX4 handle_mission_request(_int)
            dl = self._download
            if dl is None:
                return  # PX4 silently ignores requests without a transfer (also our own upload requests echoed)
            if (sysid, compid) != (dl.partner_sysid, dl.partner_compid):
                self._statustext("WPM: REJ. CMD: partner id mismatch", MAV_SEVERITY_CRITICAL)
                return
            if mtype != dl.mission_type:
                return
            dl.last_recv_s = self._now_s()
            if msg.seq == dl.next_seq and dl.next_seq < dl.count:
                dl.next_seq += 1
            elif msg.seq == dl.next_seq - 1:
                pass  # repeated request
            else:
                self._download = None
                self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR, mtype)
                self._statustext("WPM: REJ. CMD: Req. WP was unexpected", MAV_SEVERITY_CRITICAL)
                return
            items = self._download_list(mtype)
            if msg.seq >= len(items):
                self._download = None
                self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR, mtype)
                return
            self._send_item(sysid, compid, px4_readback(items[msg.seq], is_int), as_int=is_int)
            return
        # ArduPilot: stateless read of any item; denied during an upload
        if self._upload is not None:
            self._ack(sysid, compid, mavlink.MAV_MISSION_DENIED, mtype)
            return
        if mtype not in self._lists:
            self._ack(sysid, compid, mavlink.MAV_MISSION_INVALID, mtype)
            return
        items = self._download_list(mtype)
        if not 0 <= msg.seq < len(items):
            self._ack(sysid, compid, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        self._send_item(sysid, compid, ardupilot_readback(items[msg.seq]), as_int=is_int)

    def _send_item(self, sysid: int, compid: int, item: MissionItem, as_int: bool) -> None:
        current = (
            1
            if (item.mission_type == MISSION_TYPE_MISSION and item.seq == self.current_seq and self.flavour == "px4")
            else 0
        )
        if as_int:
            m = self._mav.mission_item_int_encode(
                sysid,
                compid,
                item.seq,
                item.frame,
                item.command,
                current,
                item.autocontinue,
                item.param1,
                item.param2,
                item.param3,
                item.param4,
                int(item.x),
                int(item.y),
                item.z,
                item.mission_type,
            )
        else:
            if item.has_position:
                x, y = item.x * 1e-7, item.y * 1e-7
            else:
                x, y = float(item.x), float(item.y)
            m = self._mav.mission_item_encode(
                sysid,
                compid,
                item.seq,
                item.frame,
                item.command,
                current,
                item.autocontinue,
                item.param1,
                item.param2,
                item.param3,
                item.param4,
                x,
                y,
                item.z,
                item.mission_type,
            )
        self._send(m)
