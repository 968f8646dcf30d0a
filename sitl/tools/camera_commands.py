"""The camera protocol's commands as a MAVLink camera answers them (https://mavlink.io/en/services/camera.html): each
COMMAND_LONG / COMMAND_INT acknowledged once (a repeat re-acknowledged, not re-run), then dispatched to its handler."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavshared.mavlink import common as mavlink
from sitl.tools.camera_state import CameraState

#: the camera protocol's messages (common.xml)
MSG_CAMERA_INFORMATION, MSG_CAMERA_SETTINGS, MSG_STORAGE_INFORMATION = 259, 260, 261
MSG_CAMERA_CAPTURE_STATUS, MSG_CAMERA_IMAGE_CAPTURED = 262, 263
#: a single capture's sequence number repeated within this much vehicle time is a re-transmission
SEQ_REPEAT_WINDOW_MS = 5000
#: how long a command done is remembered for its re-transmissions (COMMAND_LONG confirmation > 0), in vehicle time:
#: PX4 re-sends a forwarded command up to RETRIES = 3 times, TIMEOUT_US = 500 ms apart on its own clock
#: (src/modules/mavlink/mavlink_command_sender.h), so its last repeat comes 1.5 s after the first send
RETRANSMIT_WINDOW_MS = 2000


# commands (common.xml); the deprecated request commands are what older MAVSDK / QGC send
CMD_REQUEST_MESSAGE = mavlink.MAV_CMD_REQUEST_MESSAGE  # 512


CMD_IMAGE_START = mavlink.MAV_CMD_IMAGE_START_CAPTURE  # 2000


CMD_IMAGE_STOP = mavlink.MAV_CMD_IMAGE_STOP_CAPTURE  # 2001


CMD_DIGICAM_CONTROL = mavlink.MAV_CMD_DO_DIGICAM_CONTROL  # 203


CMD_SET_CAMERA_MODE = 530


CMD_RESET_CAMERA_SETTINGS = 529


LEGACY_REQUESTS = {521: 259, 522: 260, 525: 261, 527: 262, 2002: 263}  # REQUEST_CAMERA_* -> message id


def _int(v: float, default: int = -1) -> int:
    """A command parameter that carries an integer; ``default`` for NaN/inf (a sender's garbage: the command is then
    refused, not raised on)."""
    return int(v) if math.isfinite(v) else default


@dataclass
class _Cmd:
    command: int
    params: tuple[float, ...]
    src_system: int
    src_component: int
    confirmation: int = 0

    def same_as(self, other: _Cmd | None) -> bool:
        return (
            other is not None
            and (self.command, self.src_system, self.src_component)
            == (other.command, other.src_system, other.src_component)
            and all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(self.params, other.params))
        )


class CameraCommands(CameraState):
    """MavlinkCamera's command handling: its state is the camera's attributes."""

    # ------------------------------------------------------------------------------------------ commands
    def _ack(self, cmd: _Cmd, result: int) -> None:
        self._last_result = result  # recorded with the command done (``_done``) for its re-transmissions
        self._send(self.conn.mav.command_ack_encode(cmd.command, result, 0, 0, cmd.src_system, cmd.src_component))

    def _command(self, cmd: _Cmd) -> None:
        key = (cmd.command, cmd.src_system, cmd.src_component)
        done = self._done.get(key)
        if cmd.confirmation > 0 and done is not None and cmd.same_as(done[0]):
            if self._time_ms() - done[2] <= RETRANSMIT_WINDOW_MS:
                # a re-transmission of a command done: our ACK was late or lost. PX4 re-sends a command it forwards
                # when no ACK came within its timeout (MavlinkCommandSender::check_timeout,
                # src/modules/mavlink/mavlink_command_sender.cpp), and other commands (an image fetched again, a
                # status asked for) may come between: remembered per command and sender, a second image is not shot
                self._ack(cmd, done[1])
                return
        self._dispatch(cmd)
        self._done[key] = (cmd, self._last_result, self._time_ms())

    def _dispatch(self, cmd: _Cmd) -> None:
        c, p = cmd.command, cmd.params
        if c == CMD_REQUEST_MESSAGE or c in LEGACY_REQUESTS:
            msg_id = _int(p[0]) if c == CMD_REQUEST_MESSAGE else LEGACY_REQUESTS[c]
            index = p[1] if c == CMD_REQUEST_MESSAGE else p[0]
            reply = self._message(msg_id, index)
            self._ack(
                cmd,
                mavlink.MAV_RESULT_ACCEPTED
                if reply is not None
                else (
                    mavlink.MAV_RESULT_DENIED if msg_id == MSG_CAMERA_IMAGE_CAPTURED else mavlink.MAV_RESULT_UNSUPPORTED
                ),
            )
            if reply is not None:
                self._send(reply)
        elif c == CMD_IMAGE_START:
            interval_s, total, seq = float(p[1]), _int(p[2]), _int(p[3], 0)
            if not (math.isfinite(interval_s) and interval_s >= 0 and total >= 0) or (total != 1 and interval_s <= 0):
                self._ack(cmd, mavlink.MAV_RESULT_DENIED)  # a sequence needs an interval
            elif self._pos is None:
                self._ack(cmd, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)  # nothing to geotag with yet
            elif total == 1 and seq > 0 and self._repeated_seq(seq):
                self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED)  # a re-transmission: already shot
            else:
                self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED)
                if total == 1:
                    self._last_single_seq = (seq, self._time_ms())
                self._capture()
                self._schedule.start(self._time_ms() / 1000.0, seq, interval_s, total)
        elif c == CMD_IMAGE_STOP:
            self._schedule.stop()
            self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED)
        elif c == CMD_DIGICAM_CONTROL:
            if _int(p[4]) != 1:
                self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED)  # zoom/focus/session: nothing to do for a fixed lens
            elif self._pos is None:
                self._ack(cmd, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
            else:
                self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED)
                self._capture()
        elif c == CMD_SET_CAMERA_MODE:
            self._ack(
                cmd,
                mavlink.MAV_RESULT_ACCEPTED if _int(p[1]) == mavlink.CAMERA_MODE_IMAGE else mavlink.MAV_RESULT_DENIED,
            )
        elif c == CMD_RESET_CAMERA_SETTINGS:
            self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, mavlink.MAV_RESULT_UNSUPPORTED)

    def _repeated_seq(self, seq: int) -> bool:
        """The last single capture's sequence number again within SEQ_REPEAT_WINDOW_MS: a re-transmission (a new
        flight that starts its numbers again, later, is a new picture)."""
        last = self._last_single_seq
        return last is not None and last[0] == seq and self._time_ms() - last[1] <= SEQ_REPEAT_WINDOW_MS
