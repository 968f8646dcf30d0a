"""Missions: the mission server (sitl/mission/server.py) and executor (sitl/mission/executor.py) the autopilot drives,
AUTO.MISSION / AUTO flown item by item, a mission's RTL (PX4 switches to AUTO.RTL, ArduCopter flies it inside AUTO)
and the mission commands MISSION_START, DO_SET_MISSION_CURRENT, DO_PAUSE_CONTINUE."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mavshared.mission_item import MissionItem
from sitl.autopilot.commands import CommandArgs, finite_or
from sitl.autopilot.flight_modes import BEHAVIOUR
from sitl.autopilot.mavlink_enums import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
)
from sitl.autopilot.state import AutopilotState
from sitl.link.statustext import SEV_CRITICAL
from sitl.mission.executor import MissionExecutor
from sitl.mission.server import MissionServer
from sitl.vehicle.simulator import Setpoint


class MissionMode(AutopilotState):
    """The mission side of `sitl.autopilot.core.Autopilot`: ``_mission_server``, ``_executor`` and the mission flags."""

    def _init_mission_server(self) -> None:
        self._mission_server = MissionServer(
            self.flavour,
            self.send,
            lambda: self.t_s,
            self.mav,
            home_lat_lon_alt=(self.home_lat_deg, self.home_lon_deg, self.home_alt_m),
            statustext=self._statustext,
        )
        if hasattr(self._mission_server, "on_current_changed"):
            self._mission_server.on_current_changed = self._on_mission_current_changed

    def _on_mission_current_changed(self, seq: int) -> None:
        """MISSION_SET_CURRENT while a mission runs: jump there (the executor restarts that item)."""
        ex = self._executor
        if ex is not None and hasattr(ex, "set_current"):
            ex.set_current(int(seq))

    @property
    def mission_items(self) -> list[MissionItem]:
        return list(self._mission_server.mission) if self._mission_server is not None else []

    def _mission_has_nav_items(self) -> bool:
        items = self.mission_items
        if not self.px4:
            items = items[1:]  # ArduPilot seq 0 is home
        return len(items) > 0

    def _make_executor(self) -> MissionExecutor:
        """MissionExecutor (sitl/mission/executor.py) for the stored mission, starting at the mission server's current
        item, with this autopilot's speed/acceptance parameters."""
        start = getattr(self._mission_server, "current_seq", None)
        if not self.px4 and not start:
            start = None  # ArduPilot: seq 0 is home, the executor starts at 1
        shared = {k: v for k, v in self.params.items()}
        if self.xy_speed_override_m_s is not None:
            shared["MPC_XY_CRUISE" if self.px4 else "WPNAV_SPEED"] = (
                self.xy_speed_override_m_s if self.px4 else 100.0 * self.xy_speed_override_m_s
            )
        return MissionExecutor(
            self.mission_items,
            self.home_lat_deg,
            self.home_lon_deg,
            self.home_alt_m,
            self.flavour,
            self.send,
            self.mav,
            params=shared,
            start_seq=start,
            origin=(self.cfg.home_lat_deg, self.cfg.home_lon_deg, self.cfg.home_alt_m),
            camera=self.camera,
            statustext=self._statustext,
        )

    def _enter_mission(self) -> None:
        """AUTO.MISSION / AUTO entered: resume the executor's current item (or drop the RTL stand-in)."""
        self._mission_finished_announced = False
        ex = self._executor
        if isinstance(ex, _RtlInAuto):
            self._executor = None
        elif ex is not None and hasattr(ex, "set_current") and not getattr(ex, "finished", False):
            # resume: restart the current item from where the vehicle is (its legs are time-parameterised)
            ex.set_current(int(getattr(ex, "current_seq", 0)))
        if self.px4:
            self._statustext("Executing Mission")

    def _mission_step(self, dt_s: float) -> Setpoint | None:
        """AUTO.MISSION / AUTO: fly the executor's setpoints; it flies NAV_LAND itself (``wants_land`` only
        changes the reported landed state), NAV_RETURN_TO_LAUNCH hands over to RTL (``wants_rtl``)."""
        key = tuple((i.seq, i.command, i.x, i.y, i.z) for i in self.mission_items)
        if self._executor is None or (key != self._executor_items_key and not isinstance(self._executor, _RtlInAuto)):
            self._executor = self._make_executor()
            self._executor_items_key = key
            self._mission_started = True
            if self._executor is None:
                self._set_mode("AUTO.LOITER" if self.px4 else "LOITER")
                return None
        ex = self._executor
        if isinstance(ex, _RtlInAuto):
            return ex.update(self.t_s, None)
        try:
            sp = ex.update(self.t_s, self._estimate())
        except Exception as exc:
            self._event(f"mission executor error: {exc!r}")
            self._statustext("Mission failed", SEV_CRITICAL)
            self._set_mode("AUTO.LOITER" if self.px4 else "LOITER")
            return None
        self._mission_land = bool(getattr(ex, "wants_land", False))
        if getattr(ex, "wants_rtl", False):
            if self.px4:  # PX4 switches the navigation state to RTL for a mission RTL item
                self._set_mode("AUTO.RTL")
                return self._rtl_step(dt_s)
            self._rtl_in_auto()  # ArduCopter flies the RTL inside AUTO
            return self._rtl_step(dt_s)
        if getattr(ex, "finished", False) and not self._mission_finished_announced:
            self._mission_finished_announced = True
            self._event("mission finished")
            if self.px4 and not self._mission_land:
                self._statustext("Mission finished, loitering")
        if self.landed and (self._mission_land or getattr(ex, "finished", False)):
            return None  # on the ground after the mission's landing: idle until auto-disarm
        if sp is None:
            return None if self.landed else self._cruise_step(dt_s)
        # keep the reference in sync so that a later hold starts from where the mission was
        if sp.pos_ned_m is not None and not np.any(np.isnan(sp.pos_ned_m)):
            self._goal = np.array(sp.pos_ned_m, dtype=float)
        return sp

    def _rtl_in_auto(self) -> None:
        s = self._estimate()
        self._mission_land = False
        self._rtl_phase = "climb"
        self._start_ref(s)
        self._goal = np.array([s.pos_ned_m[0], s.pos_ned_m[1], self._rtl_climb_z_ned(s.pos_ned_m)])
        self._executor = _RtlInAuto(self, self._executor)

    def _cmd_mission_start(self, cmd: CommandArgs) -> None:
        """PX4 (Commander.cpp): no valid mission -> DENIED + text; param1 (first item) not finite, < -1 or past the
        end -> DENIED; else AUTO.MISSION and, if disarmed, arm ("Armed by mission start"), TEMPORARILY_REJECTED if
        the arming checks refuse; param1 >= 0 restarts from that item. ArduCopter: armed only (FAILED otherwise)."""
        if not self._mission_has_nav_items():
            if self.px4:
                self._statustext("Mission start denied! No valid mission", SEV_CRITICAL)
            self._ack(cmd, MAV_RESULT_FAILED if not self.px4 else MAV_RESULT_DENIED)
            return
        if not self.px4 and not self.armed:
            self._ack(cmd, MAV_RESULT_FAILED)
            return
        p1 = finite_or(cmd.p[0])
        if self.px4:
            if not math.isfinite(p1) or p1 < -1 or p1 >= len(self.mission_items):
                self._ack(cmd, MAV_RESULT_DENIED)
                return
            first = int(p1)
        else:
            first = int(p1) if math.isfinite(p1) and p1 > 0 else -1  # ArduCopter: 0 = continue from the current item
        if first >= 0 and self._mission_server is not None and hasattr(self._mission_server, "set_current"):
            self._mission_server.set_current(first)
        self._executor = None  # restart from the current item
        self._set_mode("AUTO.MISSION" if self.px4 else "AUTO")
        if self.px4 and not self.armed:
            reason = self._arming_refusal()
            if reason is not None:
                self._statustext("Switching to Mission is currently not available", SEV_CRITICAL)
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self._arm("Armed by mission start")
        self._ack(cmd, MAV_RESULT_ACCEPTED)

    def _cmd_set_mission_current(self, cmd: CommandArgs) -> None:
        """MAV_CMD_DO_SET_MISSION_CURRENT: same as MISSION_SET_CURRENT (mission server validates the index)."""
        seq = int(finite_or(cmd.p[0], -1.0))
        srv = self._mission_server
        ok = srv is not None and hasattr(srv, "set_current") and seq >= 0 and bool(srv.set_current(seq))
        self._ack(cmd, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)

    def _cmd_pause_continue(self, cmd: CommandArgs) -> None:
        """MAV_CMD_DO_PAUSE_CONTINUE: 0 = pause (hold), 1 = continue the mission."""
        if finite_or(cmd.p[0], 1.0) < 0.5:
            self._ack(cmd, MAV_RESULT_ACCEPTED)
            if BEHAVIOUR[self.mode] == "mission":
                self._set_mode("AUTO.LOITER" if self.px4 else "LOITER")
            return
        if not self._mission_has_nav_items():
            self._ack(cmd, MAV_RESULT_DENIED)
            return
        self._ack(cmd, MAV_RESULT_ACCEPTED)
        self._set_mode("AUTO.MISSION" if self.px4 else "AUTO")


class _RtlInAuto:
    """Stands in for the mission executor while ArduCopter flies a mission RTL item inside AUTO."""

    finished = False
    wants_land = False
    wants_rtl = False

    def __init__(self, ap: Any, replaced: Any):
        self.ap = ap
        self.current_seq = int(getattr(replaced, "current_seq", 0))

    def update(self, t_s: float, est: Any) -> Setpoint | None:
        return self.ap._rtl_step(self.ap._control_dt_s)
