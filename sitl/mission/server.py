"""Vehicle side of the MAVLink mission protocol (https://mavlink.io/en/services/mission.html).

Handles MISSION (0), FENCE (1) and RALLY (2) mission types for two flavours:

* ``"px4"`` -- modelled on PX4 ``src/modules/mavlink/mavlink_mission.cpp`` and the recorded PX4 SIH session
  (``/work/shared/reference/px4_sih_mavsdk_session.jsonl.gz``): the server starts in "float mode", so the very first
  upload request of its lifetime is the legacy MISSION_REQUEST; a MISSION_ACK of type MAV_MISSION_UNSUPPORTED from the
  client toggles it to MISSION_REQUEST_INT and the request is repeated.  A received MISSION_ITEM_INT /
  MISSION_REQUEST_INT switches to int mode, a MISSION_ITEM / MISSION_REQUEST back to float mode (as PX4 does).
  Items are validated like ``parse_mavlink_mission_item()``: position commands only in global frames, commands without
  a position only in MAV_FRAME_MISSION (so NAV_RETURN_TO_LAUNCH in frame 6 is rejected with MAV_MISSION_UNSUPPORTED,
  as the team measured), any other frame -> MAV_MISSION_UNSUPPORTED_FRAME.  Retry every 250 ms, give up 5 s after the
  last message from the client (STATUSTEXT "Operation timeout", no ACK -- like PX4).
* ``"ardupilot"`` -- modelled on ArduPilot ``GCS_MAVLink/MissionItemProtocol.cpp`` / ``AP_Mission.cpp`` and the recorded
  ArduCopter session: uploads are always requested with the legacy MISSION_REQUEST (MISSION_ITEM_INT answers accepted),
  seq 0 is the home position (the client's seq-0 item is replaced by the vehicle's home), out-of-sequence items are
  answered MAV_MISSION_INVALID_SEQUENCE, requests repeat every 1 s and the upload is cancelled with
  MAV_MISSION_OPERATION_CANCELLED 8 s after the last item.  Read-back returns frame 3 (GLOBAL_RELATIVE_ALT) for
  items sent in frame 6 and 0 (GLOBAL) for frame 5, and NAV_LAND param4 as +1/-1 (``mission_cmd_to_mavlink_int``).

Both flavours replace a stored list atomically, only when the final item has been accepted (the spec's "Mission update
must be robust" rule; real ArduPilot is not atomic, see the spec's ArduPilot notes).  All times come from ``now_s()``
(simulated time).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mavshared.mavlink import common as mavlink  # constants only; messages come from `mav`
from mavshared.mission_item import (
    MISSION_TYPE_ALL,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from sitl.link.statustext import StatusTextSender
from sitl.mission.download_handler import DownloadState, MissionDownloadHandler
from sitl.mission.upload_handler import MAV_SEVERITY_CRITICAL, MissionUploadHandler, UploadState

# --- timeouts (seconds) -------------------------------------------------------------------------------------------
SPEC_ITEM_TIMEOUT_S = 0.25  # mission.md "Timeouts and Retries": mission items 250 ms, default 1500 ms, 5 retries
PX4_RETRY_TIMEOUT_S = 0.25  # PX4 MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT (250000 us)
PX4_PROTOCOL_TIMEOUT_S = 5.0  # PX4 MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT (5000000 us), since the last message
AP_RETRY_TIMEOUT_S = 1.0  # ArduPilot MissionItemProtocol::update(): wp_recv_timeout_ms = 1000 + stream slowdown
AP_UPLOAD_TIMEOUT_S = 8.0  # ArduPilot MissionItemProtocol.h upload_timeout_ms = 8000

MAV_COMP_ID_MISSIONPLANNER = 190


class MissionServer(MissionDownloadHandler, MissionUploadHandler):
    """Vehicle-side mission protocol state machine (upload, download, clear, set current) for PX4 or ArduPilot.

    ``send(msg)`` is called with pymavlink message objects built with ``mav`` (the vehicle's own MAVLink instance).
    ``home_lat_lon_alt`` (deg, deg, m AMSL) is used by the ArduPilot flavour for seq 0; set it with ``set_home``."""

    def __init__(
        self,
        flavour: str,
        send: Callable[[Any], None],
        now_s: Callable[[], float],
        mav: Any,
        home_lat_lon_alt: tuple[float, float, float] | None = None,
        statustext: Callable[[str, int], None] | None = None,
    ):
        f = flavour.lower()
        if f in ("px4",):
            self.flavour = "px4"
        elif f in ("ardupilot", "apm", "arducopter", "ap"):
            self.flavour = "ardupilot"
        else:
            raise ValueError(f"unknown flavour {flavour!r} (px4 or ardupilot)")
        self._send = send
        self._now_s = now_s
        self._mav = mav
        self._lists: dict[int, list[MissionItem]] = {
            MISSION_TYPE_MISSION: [],
            MISSION_TYPE_FENCE: [],
            MISSION_TYPE_RALLY: [],
        }
        self.current_seq: int = 0
        self.on_mission_changed: Callable[[], None] | None = None
        self.on_current_changed: Callable[[int], None] | None = None
        self.home_lat_lon_alt = home_lat_lon_alt
        self._int_mode = False  # PX4: MavlinkMissionManager starts in float mode (first request is MISSION_REQUEST)
        self._upload: UploadState | None = None
        self._download: DownloadState | None = None
        self._last_upload_done: tuple[int, int, int, int] | None = None  # (sysid, compid, type, count) for dup ACK
        self.statustexts: list[str] = []  # every STATUSTEXT this server sent (for tests / logs)
        # the vehicle's STATUSTEXT sender (the autopilot's); standalone: our own
        self._statustext_out = statustext or StatusTextSender(send, mav, self.flavour, now_s)

    # --- public stores -----------------------------------------------------------------------------------------
    @property
    def mission(self) -> list[MissionItem]:
        return self._lists[MISSION_TYPE_MISSION]

    @property
    def fence(self) -> list[MissionItem]:
        return self._lists[MISSION_TYPE_FENCE]

    @property
    def rally(self) -> list[MissionItem]:
        return self._lists[MISSION_TYPE_RALLY]

    @property
    def busy(self) -> bool:
        """True while an upload or download transfer is in progress."""
        return self._upload is not None or self._download is not None

    @property
    def own_sysid(self) -> int:
        return int(getattr(self._mav, "srcSystem", 1))

    @property
    def own_compid(self) -> int:
        return int(getattr(self._mav, "srcComponent", 1))

    def set_home(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> None:
        """Vehicle home (ArduPilot flavour: returned as seq 0 on download and stored over the client's seq 0)."""
        self.home_lat_lon_alt = (lat_deg, lon_deg, alt_amsl_m)
        if self.flavour == "ardupilot" and self.mission:
            self.mission[0] = self._home_item()

    def set_current(self, seq: int) -> bool:
        """Set the current mission item (MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT).  On success broadcast
        MISSION_CURRENT (spec "Set Current Mission Item"); on failure a STATUSTEXT (PX4 wording)."""
        n = len(self.mission)
        if self.busy and self.flavour == "px4":
            self._statustext("WPM: IGN WP CURR CMD: Busy", MAV_SEVERITY_CRITICAL)
            return False
        if not 0 <= seq < n:
            self._statustext("WPM: WP CURR CMD: Not in list", MAV_SEVERITY_CRITICAL)
            return False
        self.current_seq = int(seq)
        self._send(self.mission_current_msg())
        if self.on_current_changed is not None:
            self.on_current_changed(self.current_seq)
        return True

    def mission_current_msg(self, mission_state: int = 0, mission_mode: int = 0) -> Any:
        """MISSION_CURRENT for the stored mission (PX4: total = count or UINT16_MAX when empty; ArduPilot:
        total = count - 1, i.e. without home, as in the recordings)."""
        n = len(self.mission)
        if self.flavour == "px4":
            total = n if n > 0 else 65535
        else:
            total = max(n - 1, 0)
        return self._mav.mission_current_encode(self.current_seq, total, mission_state, mission_mode)

    # --- message entry point -----------------------------------------------------------------------------------
    def handle(self, msg: Any) -> bool:
        """Process one received message; True if it was a mission-protocol message addressed to this vehicle."""
        t = msg.get_type()
        handler = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
        }.get(t)
        if handler is None:
            return False
        if not self._addressed_to_me(msg):
            return False
        handler(msg)
        return True

    def tick(self) -> None:
        """Retries and timeouts of an in-progress transfer (simulated time from now_s())."""
        now = self._now_s()
        up = self._upload
        if up is not None:
            if self.flavour == "px4":
                if now - up.last_recv_s > PX4_PROTOCOL_TIMEOUT_S:
                    self._upload = None
                    self._statustext("Operation timeout", MAV_SEVERITY_CRITICAL)
                elif now - up.last_request_s > PX4_RETRY_TIMEOUT_S:
                    self._request_item(up)
            else:
                if now - up.last_recv_s > AP_UPLOAD_TIMEOUT_S:
                    self._upload = None
                    self._ack(
                        up.partner_sysid, up.partner_compid, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type
                    )
                elif now - up.last_request_s > AP_RETRY_TIMEOUT_S:
                    self._request_item(up)
        dl = self._download
        if dl is not None and now - dl.last_recv_s > PX4_PROTOCOL_TIMEOUT_S:
            self._download = None
            if self.flavour == "px4":
                self._statustext("Operation timeout", MAV_SEVERITY_CRITICAL)

    # --- helpers -------------------------------------------------------------------------------------------------
    def _addressed_to_me(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", None)
        tc = getattr(msg, "target_component", None)
        if ts is None:
            return True
        if ts != self.own_sysid:
            return False
        return tc in (self.own_compid, MAV_COMP_ID_MISSIONPLANNER, 0)

    @staticmethod
    def _src(msg: Any) -> tuple[int, int]:
        return int(msg.get_srcSystem()), int(msg.get_srcComponent())

    def _ack(self, sysid: int, compid: int, result: int, mission_type: int) -> None:
        self._send(self._mav.mission_ack_encode(sysid, compid, result, mission_type))

    def _statustext(self, text: str, severity: int) -> None:
        self.statustexts.append(text)
        self._statustext_out(text, severity)

    def _on_ack(self, msg: Any) -> None:
        sysid, compid = self._src(msg)
        mtype = int(getattr(msg, "mission_type", 0))
        dl = self._download
        if dl is not None and (sysid, compid) == (dl.partner_sysid, dl.partner_compid) and mtype == dl.mission_type:
            self._download = None  # any ACK from the partner ends the download (PX4 SENDLIST -> IDLE)
            return
        up = self._upload
        if up is not None and self.flavour == "px4" and (sysid, compid) == (up.partner_sysid, up.partner_compid):
            if msg.type == mavlink.MAV_MISSION_UNSUPPORTED:
                # The client does not support the request variant we used: toggle int/float and ask again
                # (PX4 handle_mission_ack; recorded with MAVSDK: MISSION_REQUEST -> ACK 3 -> MISSION_REQUEST_INT).
                up.last_recv_s = self._now_s()
                self._int_mode = not self._int_mode
                self._request_item(up)
            elif msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED:
                self._upload = None
        # ArduPilot ignores MISSION_ACK during an upload (spec notes: a NACK does not terminate it)

    # --- clear / set current -----------------------------------------------------------------------------------
    def _on_clear_all(self, msg: Any) -> None:
        sysid, compid = self._src(msg)
        mtype = int(getattr(msg, "mission_type", 0))
        if self.busy:
            if self.flavour == "px4":
                self._statustext("WPM: IGN CLEAR CMD: Busy", MAV_SEVERITY_CRITICAL)
            else:
                self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR, mtype)
            return
        if mtype == MISSION_TYPE_ALL and self.flavour == "px4":
            for t in (MISSION_TYPE_MISSION, MISSION_TYPE_FENCE, MISSION_TYPE_RALLY):
                self._store(t, [])
        elif mtype in self._lists:
            self._store(mtype, [])
        else:
            self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR, mtype)
            return
        self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED, mtype)

    def _on_set_current(self, msg: Any) -> None:
        self.set_current(int(msg.seq))
