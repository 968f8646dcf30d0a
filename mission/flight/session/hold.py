"""Stopping safely: the hold after Ctrl-C, a stalled source, the fence or an error (PX4 AUTO.LOITER; ArduPilot a
zero-velocity setpoint, then LOITER), and what is done after a lost link (the hold sent once, then watch for the link
and leave the vehicle's own failsafe alone). A mixin of VehicleSession (mission/flight/session/session.py)."""

from __future__ import annotations

import time

import numpy as np

from mavshared.errors import MissionError
from mission.flight.session.autopilot_modes import mode_command_params
from mission.flight.session.link import FLAVOUR_ARDUPILOT, mavlink
from mission.flight.session.session_base import SessionBase
from mission.flight.stream.setpoint_sources import Setpoint
from mission.flight.stream.setpoint_stream import TYPE_MASK_POS_VEL


class Holding(SessionBase):
    """VehicleSession's hold and link-loss handling (uses its stream, commands and receive loop)."""

    def hold(self, why: str) -> None:
        """Stop streaming and hold here: PX4 AUTO.LOITER; ArduPilot a zero-velocity setpoint at the current position
        (it would keep flying the last velocity for GUID_TIMEOUT), then LOITER. Then, if the autopilot says it is on
        the ground, disarm: a vehicle is never left armed there (ArduCopter refuses LOITER on the ground without a
        position estimate; both refuse a disarm in the air, so a stale landed state cannot stop the motors).
        Best effort: never raises."""
        self.stop_stream(why)
        self.stalled_at_s = None  # reported already; the hold's own commands must not be refused for it
        self.fence_refused = None
        self.log.record("event", self._t(), text="hold", why=why)
        try:
            self._hold_mode()
        except MissionError as exc:
            self.log.record("event", self._t(), text=f"hold failed: {exc}")
        if self.state.armed and self.on_ground():
            try:
                self.disarm_on_ground()
            except MissionError as exc:
                self.log.record("event", self._t(), text=f"disarm failed: {exc}")

    def after_link_loss(self, flying_mode: str, wait_s: float) -> str:
        """The link was declared lost: stop the stream, ask for the hold once (it lands only if the uplink still
        works), then watch up to `wait_s` (wall) for the link to come back, and say what the vehicle does then.

        Not fighting the vehicle's own failsafe: no command repeated into a dead link (it would land late, on top
        of the failsafe), and once the link is back a vehicle in another mode than `flying_mode` is left in it:
        PX4 leaves OFFBOARD ~5 s after its last setpoint (COM_OF_LOSS_T, then COM_OBL_RC_ACT: Hold, Return, Land,
        or without RC the Position default that descends and lands; commander's offboard-loss failsafe, measured in
        docs/sitl.md "Offboard loss"); ArduCopter stays in GUIDED and stops once GUID_TIMEOUT passed without a
        setpoint (mode_guided.cpp), unless its GCS failsafe (FS_GCS_ENABLE, off by default) switched it to RTL/LAND.
        A vehicle still in `flying_mode` when the link returns has no failsafe running: it gets today's hold
        (`hold`). Returns the one-line account; the log has a "link back" event with mode, armed and position.
        """
        self.stop_stream("link lost")
        self.stalled_at_s = None
        self.log.record("event", self._t(), text="hold", why="link lost", once=True)
        hold_mode = "AUTO.LOITER" if self.flavour != FLAVOUR_ARDUPILOT else "LOITER"
        try:  # the hold, sent once: heard only if the uplink still works
            if self.flavour == FLAVOUR_ARDUPILOT and self.state.pos_ned_m is not None:
                sp = Setpoint(self.state.pos_ned_m.copy(), np.zeros(3), np.zeros(3), self.state.yaw_ned_rad or 0.0, 0.0)
                self._send_setpoint(self.clock.now() or 0.0, sp, TYPE_MASK_POS_VEL)
            self.send_command(mavlink.MAV_CMD_DO_SET_MODE, *mode_command_params(self.flavour, hold_mode, True))
        except (OSError, MissionError):
            pass
        lost_wall = time.perf_counter()
        deadline = lost_wall + wait_s
        while time.perf_counter() < deadline and self._last_rx_wall <= lost_wall:
            self._receive(0.05)
        if self._last_rx_wall <= lost_wall:
            self.log.record("event", self._t(), text="link not back", waited_s=round(wait_s, 1))
            return f"nothing for {wait_s:g} s more: the vehicle is on its own (its failsafe)"
        back_after_s = time.perf_counter() - lost_wall + self.link_timeout_s
        n_hb, pos0 = self._n_heartbeats, self.state.pos_ned_m
        fresh = time.perf_counter() + 3.0  # a HEARTBEAT (the mode now) and a position after the return
        while time.perf_counter() < fresh and (self._n_heartbeats == n_hb or self.state.pos_ned_m is pos0):
            self._receive(0.05)
        st = self.state
        mode, armed = st.mode, st.armed
        if not armed:
            verdict = "on the ground, disarmed: left as it is"
        elif mode == flying_mode:
            verdict = f"still in {flying_mode}, no failsafe running: holding"
        elif mode == hold_mode:
            verdict = f"left in {hold_mode} (its failsafe or our hold)"
        else:
            verdict = f"left in {mode} (its failsafe)"
        where = (
            "position unknown"
            if st.pos_ned_m is None
            else f"at N {st.pos_ned_m[0]:.1f} E {st.pos_ned_m[1]:.1f} m, {-st.pos_ned_m[2]:.1f} m up (local NED)"
        )
        self.log.record(
            "event",
            self._t(),
            text="link back",
            after_s=round(back_after_s, 2),
            mode=mode,
            armed=armed,
            pos_ned_m=None if st.pos_ned_m is None else st.pos_ned_m.tolist(),
        )
        if armed and mode == flying_mode:
            self.hold("link lost, back")
        return (
            f"back after {back_after_s:.1f} s: the vehicle is in {mode}, {'armed' if armed else 'disarmed'}, "
            f"{where}; {verdict}"
        )

    def _hold_mode(self) -> None:
        """The hold itself: PX4 AUTO.LOITER; ArduPilot a zero-velocity setpoint here, then LOITER."""
        if self.flavour != FLAVOUR_ARDUPILOT:
            self.set_mode("AUTO.LOITER", timeout_s=3.0, attempts=2)
            return
        if self.state.pos_ned_m is not None:
            sp = Setpoint(self.state.pos_ned_m.copy(), np.zeros(3), np.zeros(3), self.state.yaw_ned_rad or 0.0, 0.0)
            for _ in range(3):
                self._send_setpoint(self.clock.now() or 0.0, sp, TYPE_MASK_POS_VEL)
        self.set_mode("LOITER", timeout_s=3.0, attempts=2)
