"""The PARAM protocol over the flavour's parameter table (sitl/autopilot/param_table.py): list, read, set with each
autopilot's ranges, PX4's bytewise int encoding (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)."""

from __future__ import annotations

import math
import struct
from typing import Any

from sitl.autopilot.mavlink_enums import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
from sitl.autopilot.param_table import AP_PARAM_RANGES, AP_SIGNED_PARAMS, PX4_PARAM_RANGES
from sitl.autopilot.state import AutopilotState


class ParamProtocol(AutopilotState):
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET on `sitl.autopilot.core.Autopilot`'s ``params``."""

    def _on_param_request_list(self) -> None:
        for i, name in enumerate(self.params):
            self._send_param(name, i)

    def _param_id(self, raw: Any) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode(errors="ignore")
        return str(raw).split("\x00", 1)[0].strip()

    def _encode_param(self, name: str) -> tuple[float, int]:
        value = self.params[name]
        is_int = self.param_table[name][1]
        if not is_int:
            return float(value), MAV_PARAM_TYPE_REAL32
        if self.px4:  # PX4 encodes ints bytewise in the float field (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
            return struct.unpack("<f", struct.pack("<i", int(value)))[0], MAV_PARAM_TYPE_INT32
        return float(int(value)), MAV_PARAM_TYPE_INT32

    def _decode_param(self, name: str, value: float, ptype: int) -> float:
        if self.param_table[name][1] and self.px4 and ptype in (1, 2, 3, 4, 5, 6):
            return float(struct.unpack("<i", struct.pack("<f", value))[0])
        return float(value)

    def _send_param(self, name: str, index: int | None = None) -> None:
        names = list(self.params)
        idx = names.index(name) if index is None else index
        value, ptype = self._encode_param(name)
        self.send(self.mav.param_value_encode(name.encode(), value, ptype, len(names), idx))

    def _on_param_read(self, msg: Any) -> None:
        names = list(self.params)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._send_param(names[msg.param_index], msg.param_index)
            return
        name = self._param_id(msg.param_id)
        if name in self.params:
            self._send_param(name)

    def _on_param_set(self, msg: Any) -> None:
        name = self._param_id(msg.param_id)
        if name not in self.params:
            return  # PX4 and ArduPilot stay silent for unknown parameters
        value = self._decode_param(name, float(msg.param_value), int(msg.param_type))
        lo, hi = (
            PX4_PARAM_RANGES.get(name, (-math.inf, math.inf))
            if self.px4
            else AP_PARAM_RANGES.get(
                name, (0.0 if self.params[name] >= 0 and name not in AP_SIGNED_PARAMS else -math.inf, math.inf)
            )
        )
        if self.param_table[name][1]:  # an integer parameter is an int32 on both autopilots
            lo, hi = max(lo, -(2.0**31)), min(hi, 2.0**31 - 1)
        if math.isfinite(value) and lo <= value <= hi:  # else refused: the current value goes back
            self.params[name] = value
        self._send_param(name)
